# The default preset: Pepper-like values, the paper's weight set 1, kinematic plant.
# Every key of every preset is optional; an omitted key takes the value given here.
# Where a value comes from is written next to it. "choice" means no source gives it.
robot:
  base_mass: 16.5        # kg, m_b: MPC-Walkgen's Pepper ("zebulon") demo (MATH_NOTES.md)
  base_height: 0.13      # m, l: height of the base CoM, same source
  body_mass: 13.5        # kg, m_c: same source; m_b + m_c = 30 kg as in the paper (Sec. I)
  body_height: 0.73      # m, h: height of the upper-body CoM, same source
  support_radius: 0.09   # m, r of D': choice, inradius of an equilateral wheel triangle of
                         # side ~0.31 m (r = side / (2 sqrt 3)), about Pepper's wheel spacing
                         # inside its 42 cm base (paper, Sec. I)
  body_reach_x: 0.1      # m, k^x of H: choice, a conservative lean of the upper-body CoM
  body_reach_y: 0.1      # m, k^y of H: choice, same
  gravity: 9.81          # m/s^2
weights:                 # the paper's weight set 1 (Fig. 5): alpha_1 = alpha_2 = 10,
  alpha1: 10.0           #   alpha_3 = 1, alpha_4 = 1e-5
  alpha2: 10.0
  alpha3: 1.0
  alpha4: 1.0e-05
  zeta_f: 0.5            # choice: the paper gives no zeta_f (MATH_NOTES.md says why 0.5)
controller:
  model: two_mass        # two_mass | one_mass (Fig. 7)
  loop: closed           # closed | open (Fig. 8)
  horizon: 20            # N: 2 s of preview at T = 0.1 s (paper, Sec. IV)
  period: 0.1            # s, T (paper, Sec. IV)
  solver: piqp           # piqp | daqp (optional extra)
  yaw: fixed             # fixed (the paper) | follow_path (extension, see README)
  feedback: position     # position (measured positions, predicted rates) | full (README)
  wheel_lag_compensation: 0.0   # s: feed-forward (v + tau a) / (1 - e) of the wheel loop; off
  wheel_gain_compensation: 0.0  # fraction e of that feed-forward; off
  formulation: auto      # dense | sparse | auto: the QP's form (README, "Long horizons");
                         # auto: sparse with piqp from N = 21 on; daqp is always dense
limits:
  base_velocity: 1.4     # m/s: Pepper's maximum for short periods (paper, Sec. I)
  base_acceleration: 1.7 # m/s^2: same
  yaw_rate: 2.0          # rad/s: choice (only used with yaw: follow_path)
  yaw_acceleration: 4.0  # rad/s^2: choice (only used with yaw: follow_path)
  acceleration_shape: box  # box (the paper's per-axis rows) | polygon (|a| bounded, README)
  acceleration_sides: 8    # sides of the inscribed polygon (acceleration_shape: polygon)
sim:
  kind: kinematic        # kinematic (exact model) | dynamic (lag, slip, noise, tipping)
  seed: 0                # seed of the dynamic plant's numpy Generator (slip and encoder noise)
  dt: 0.005              # s: internal step of the dynamic plant (T / 20; exact where linear)
  wheel_lag: 0.05        # s: choice, a ~3 Hz wheel velocity loop carrying the 28 kg robot
                         # (no published value for Pepper; README: why, and 0..0.1 s measured)
  wheel_tracking_error: 0.03     # fraction: choice, the wheel loop settles 3 % short of its
                                 # command (rolling friction); odometry sees it
  wheel_acceleration_limit: 4.0  # m/s^2: choice, above the controller's 1.7 (motor torque)
  body_stiffness: 12000.0        # N/m: choice, ~4.8 Hz with m_c = 13.5 kg (sqrt(k/m_c)/2pi)
  body_damping: 560.0            # N s/m: damping ratio ~0.7 (d = 2 zeta sqrt(k m_c))
  body_force_limit: 300.0        # N: choice, about 2.3 g on the upper body
  slip: 0.02                     # fraction: choice, "slippage" (paper, Sec. I), small;
                                 # odometry does not see it
  slip_noise: 0.005              # m/s: choice, std of the ground velocity noise (per period)
  encoder_noise: 0.0005          # m: choice, std on the measured c - b (joint encoders)
mujoco:                  # the MuJoCo plant (sim.kind: mujoco, extra [mujoco]); README table
  dt: 0.002              # s: MuJoCo's default step; explicit servos stable (K h / M ~ 0.1)
  hip_height: 0.33       # m: choice, about Pepper's lowest leg joint; L = h - 0.33 = 0.4 m,
                         # so a 0.1 m lean is 14 deg and drops the body's CoM by 13 mm
  base_radius: 0.21      # m: Pepper's 42 cm base (paper, Sec. I); inertia only
  body_radius: 0.15      # m: choice, upper body inertia as a solid cylinder
  body_length: 0.6       # m: choice, same (about the torso and head)
  wheel_radius: 0.07     # m: choice, a 14 cm omniwheel; where the contact sits when tilted
  wheel_gain: 1500.0     # N s/m: choice, 3 wheels x 1.5 / 30 kg: a 13 ms velocity loop
  wheel_lag: 0.01        # s: choice, with the loop's 13 ms ~ the dynamic plant's 0.02 s
  wheel_force_limit: 100.0       # N: choice, motor limit per wheel (30 kg x 1.7 m/s^2 = 51 N)
  friction: 0.8                  # choice: rubber on an indoor floor
  hip_stiffness: 2000.0          # N m/rad: choice, ~4.4 Hz on the body's 2.6 kg m^2 about
                                 # the pivot (dynamic plant: 4.8 Hz)
  hip_damping: 100.0             # N m s/rad: damping ratio ~0.7
  hip_torque_limit: 120.0        # N m: 300 N (dynamic plant's force limit) x L = 0.4 m
  gravity_compensation: true     # the hip servo holds the body's weight (a servo with
                                 # integral action would); false: it sags m_c g o / kp
  contact_timeconst: 0.005       # s: stiff wheel contacts (13 um sink at rest), >= 2 dt
  encoder_noise: 0.001           # rad: choice, 0.4 mm at L = 0.4 m (dynamic plant 0.5 mm)
