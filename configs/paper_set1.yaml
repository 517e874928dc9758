# Paper, Fig. 5: closed loop, 2-mass model, weight set 1 (alpha = 10, 10, 1, 1e-5).
# zeta_f = 0.5 is a choice (the paper gives none). Physical values: configs/default.yaml.
weights:
  alpha1: 10.0
  alpha2: 10.0
  alpha3: 1.0
  alpha4: 1e-5
  zeta_f: 0.5
controller:
  model: two_mass
  loop: closed
  horizon: 20   # N = 20, T = 0.1 s: 2 s preview (paper, Sec. IV)
  period: 0.1
  yaw: fixed
sim:
  kind: kinematic
