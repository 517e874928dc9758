# Paper, Fig. 8: open loop (the controller feeds back its own prediction), 2-mass model,
# weight set 1, on the dynamic plant (open loop only differs from closed loop on a plant
# that differs from the model). Physical values: configs/default.yaml.
weights:
  alpha1: 10.0
  alpha2: 10.0
  alpha3: 1.0
  alpha4: 1e-5
  zeta_f: 0.5
controller:
  model: two_mass
  loop: open
  horizon: 20
  period: 0.1
  yaw: fixed
sim:
  kind: dynamic
