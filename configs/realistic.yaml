# Realistic: closed loop, 2-mass model, weight set 1, on the dynamic plant with Pepper-like
# imperfections. Sources per value; "choice" means no source gives the number (the
# physics of each key: pepper_mpc/sim/dynamic.py). Robot values: configs/default.yaml.
weights:
  alpha1: 10.0
  alpha2: 10.0
  alpha3: 1.0
  alpha4: 1e-5
  zeta_f: 0.5            # choice (the paper gives none; MATH_NOTES.md)
controller:
  model: two_mass
  loop: closed           # states estimated from wheel and joint sensors (paper, Sec. IV)
  feedback: position     # plan from the measured positions of b and c, rates from the
                         # controller's prediction ("wheel and joint position sensors", Sec. IV)
  horizon: 20            # N = 20, T = 0.1 s (paper, Sec. IV)
  period: 0.1
  yaw: fixed
limits:
  base_velocity: 1.4     # m/s, Pepper's short-period maximum (paper, Sec. I)
  base_acceleration: 1.7 # m/s^2, same
sim:
  kind: dynamic
  seed: 0
  dt: 0.005              # s: T / 20
  wheel_lag: 0.05        # s: choice, the wheels' velocity response (~3 Hz): geared DC motors
                         # under a local velocity loop carrying the 28 kg robot; no source
                         # gives Pepper's (README: the choice and 0..0.1 s measured)
  wheel_tracking_error: 0.02     # choice: the velocity loop settles 2 % short under rolling
                                 # friction; the wheel encoders see it
  wheel_acceleration_limit: 2.5  # m/s^2: choice, motor torque above the 1.7 m/s^2 Pepper
                                 # realises for short periods (paper, Sec. I)
  body_stiffness: 8000.0         # N/m: choice, ~3.9 Hz with m_c = 13.5 kg: a geared 3-DoF
                                 # leg (paper, Sec. I) is stiff but not rigid
  body_damping: 330.0            # N s/m: damping ratio ~0.5 (d = 2 zeta sqrt(k m_c))
  body_force_limit: 200.0        # N: choice, ~1.5 g on the upper body
  slip: 0.01                     # fraction: choice, small: "the wheel material has been chosen
                                 # carefully to minimize slippage" (paper, Sec. IV); odometry
                                 # does not see it
  slip_noise: 0.01               # m/s: choice: "normal forces ... strongly dependant on the
                                 # position and acceleration of the body" (paper, Sec. I)
  encoder_noise: 0.001           # m: choice, ~0.1 deg of joint angle at a 0.6 m lever
