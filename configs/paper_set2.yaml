# Paper, Fig. 6: weight set 2, alpha_3 = 5e4 (CoP closer to the centre, larger tracking
# error). zeta_f = 0.5 is a choice (the paper gives none). Physical values: default.yaml.
weights:
  alpha1: 10.0
  alpha2: 10.0
  alpha3: 5e4
  alpha4: 1e-5
  zeta_f: 0.5
controller:
  model: two_mass
  loop: closed
  horizon: 20
  period: 0.1
  yaw: fixed
sim:
  kind: kinematic
