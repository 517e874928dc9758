# Paper, Fig. 7: closed loop, 1-mass model (upper body held straight above the base, only
# the base controlled), weight set 1. Physical values: configs/default.yaml.
weights:
  alpha1: 10.0
  alpha2: 10.0
  alpha3: 1.0
  alpha4: 1e-5
  zeta_f: 0.5
controller:
  model: one_mass
  loop: closed
  horizon: 20
  period: 0.1
  yaw: fixed
sim:
  kind: kinematic
