"""The MuJoCo plant: rigid bodies, unilateral wheel contacts and servos, stepped by MuJoCo.

``sim.kind: mujoco`` (optional extra ``[mujoco]``; every parameter is a key of the
``mujoco`` section, :class:`~pepper_mpc.config.MujocoConfig`). Where the dynamic plant
(``dynamic.py``) is a model we derived by hand, this one leaves the contact mechanics, the
tipping and the coupling of the two bodies to a physics engine, to check the paper's
two-point-mass linear model against them (``pepper_mpc/crosscheck.py``).

The model (generated from the configuration by :func:`mjcf`, no meshes):

* **Floor**: a plane. **Base**: a body on a free joint, mass ``robot.base_mass``, its CoM
  ``b`` (the body's frame) at ``robot.base_height`` ``l`` above the floor when the wheels are
  down, inertia of a solid cylinder of radius ``mujoco.base_radius`` and height ``2 l``.
* **Wheels**: three spheres of radius ``mujoco.wheel_radius`` fixed to the base, touching the
  floor at the vertices of the triangle D (inradius ``r = robot.support_radius``, one vertex
  at the back; ``geometry.triangle_vertices``). The wheel-floor contacts are frictionless
  and unilateral (MuJoCo's soft contacts, time constant ``mujoco.contact_timeconst``): the
  floor pushes up on a wheel only while it touches.
* **Upper body**: a body of mass ``robot.body_mass`` on a two-axis hip (pitch about the base's
  y axis, then roll about the pitched x axis) whose pivot is at ``mujoco.hip_height`` ``z_p``
  above the floor, straight above ``b``. Its CoM is ``L = h - z_p`` above the pivot, so at
  ``robot.body_height`` ``h`` when upright; a lean ``(theta_p, theta_r)`` puts it at
  ``L (cos theta_r sin theta_p, -sin theta_r, cos theta_r cos theta_p)`` from the pivot in
  the base's frame: it moves on a sphere and drops by ``L (1 - cos)`` as it leans (the paper
  keeps ``h`` constant). Inertia of a solid cylinder of radius ``mujoco.body_radius`` and
  length ``mujoco.body_length`` about its CoM.

The actuators (MuJoCo ``general`` actuators). The integrator is MuJoCo's semi-implicit
``Euler``: every actuator force is then explicit, so the acceleration MuJoCo computes with the
contact forces is the one it integrates, and the contact CoP and the bodies' accelerations
agree (Newton-Euler closes to 1e-6 m, ``ContactState.cop_full``). With ``implicitfast`` the
servos' damping is integrated implicitly: stabler, but the reported ``qacc`` then differs from
the velocity change by ~25 % under acceleration. Explicit is stable here since the servos'
rates ``K h / M`` and ``kd h / I`` are ~0.1-0.2 at ``h = 2 ms``.

* **Omniwheels**. Wheel ``i`` drives along its rolling direction ``d_i`` (tangent to the
  circle of the wheels, counter-clockwise, in the base's frame) and is free across it (the
  rollers): a force ``F_i d_i`` applied at the wheel's contact point by a velocity servo,
  ``F_i = K (s*_i - v_i)``, ``K = mujoco.wheel_gain``, ``v_i`` the contact point's velocity
  along ``d_i`` and ``s*_i`` the commanded wheel speed after a first-order lag
  ``mujoco.wheel_lag`` (MuJoCo's ``filterexact`` dynamics). The command is the period's
  base velocity profile and yaw rate, ``s_i = d_i . u_base + 2 r omega`` (turned into the
  base's frame with the odometry's yaw). ``|F_i|`` is limited to
  ``min(mujoco.wheel_force_limit, mujoco.friction * N_i)``, ``N_i`` the wheel's normal
  contact force of the previous MuJoCo step (its actuator's force range is rewritten before
  each step): a lifted wheel (``N_i = 0``) drives nothing, and a wheel whose servo asks for
  more than friction gives is *slipping*. The model is a friction-limited traction force, not
  a wheel with rollers: three force directions and one clamp per step cost nothing, keep the
  contacts frictionless across (what rollers do), and still make traction depend on the load
  as on the robot. Rolling resistance and the rollers' own dynamics are neglected.
* **Hip**. Position servos on the two hip joints track the commanded offset ``o = c - b``
  converted to angles (inverse of the lean formula above), torque ``kp (theta_ref - theta) +
  kd (theta'_ref - theta') + tau_g``, limited to ``mujoco.hip_torque_limit`` per axis, with
  ``kp = mujoco.hip_stiffness``, ``kd = mujoco.hip_damping`` and ``tau_g`` the gravity
  torque of the upper body about each axis at the reference pose on an upright base, fed
  forward (``mujoco.gravity_compensation``; without it the body sags ``m_c g o / kp``). As in the
  dynamic plant the reference offset integrates the commanded offset velocity (body minus
  base profile) from the true offset at reset, like a joint servo fed velocity commands.

Sensors (:meth:`MujocoSimulator.measure`):

* **Odometry** from the wheel speeds: a rolling wheel turns at its contact point's speed
  ``v_i``, a slipping or lifted one at its lagged command ``s*_i`` (the motor wins against
  the floor); the base's planar velocity and yaw rate solve the three wheel equations
  ``s_i = d_i . v + 2 r omega`` (base frame, base assumed flat), integrated every MuJoCo step
  from the step's starting speeds (MuJoCo integrates positions with the step's end velocity:
  a constant offset of ``h v``, about 1 mm at 0.6 m/s, that does not accumulate). The
  acceleration is the change of that velocity over the last MuJoCo step.
* **Gyro**: the base's yaw rate, noise-free, used only to turn the lean's rates into the
  world (:meth:`MujocoSimulator.measure`).
* **Encoders**: the hip angles plus Gaussian noise ``mujoco.encoder_noise`` (rad, drawn once
  per control period from a generator seeded with ``sim.seed``); the body's offset is the
  lean formula of the measured angles, turned by the odometry's yaw.

Truth (:meth:`MujocoSimulator.truth`): ``b``, ``c`` are the two bodies' CoMs (horizontal
position, velocity and acceleration from MuJoCo); the CoP is the centre of the three normal
contact forces, ``sum N_i p_i / sum N_i`` (it stays in D: what leaves D in the model shows
here as a lifted wheel); ``tilt`` is the angle between the base's axis and the vertical while a
wheel is off the floor (0 with three wheels down, where only the contacts' millimetre
compression tilts it), about the edge opposite the highest wheel; **fallen** once the
combined CoM's ground projection has passed the line through the two wheels still down (the
dynamic plant's criterion: gravity then turns it further over) or any part other than a wheel
touches the floor; it stays fallen until :meth:`MujocoSimulator.reset`, its wheels brake and
its hip holds its angles. Pushes are real forces at the upper body's CoM.
:meth:`MujocoSimulator.contact_state` gives what the cross-check needs beyond
:class:`~pepper_mpc.sim.base.PlantState` (normal forces, the CoP of eq 4 on the true motion).

MuJoCo is deterministic: a run depends only on the configuration, ``sim.seed`` (the encoder
noise) and the commands.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from ..config import Config
from ..errors import ConfigError
from ..geometry import rotation
from ..model import Command, RobotState, cop
from .base import PlantState, Simulator

#: Vertex angles of D in the base's frame (rad): front right, front left, rear
#: (``geometry.triangle_vertices``). Wheel ``i`` is opposite edge ``OPPOSITE_EDGE[i]``.
WHEEL_ANGLES = np.radians([-60.0, 60.0, 180.0])
OPPOSITE_EDGE = (1, 2, 0)
#: Settling time at construction (s): the contacts compress under the robot's weight.
SETTLE_TIME = 0.3
#: Largest ``3 K dt / m_b`` and ``kd dt / I_c`` accepted (explicit servos; see check_config).
STABLE_RATE = 1.5
#: Largest lean the hip servos are asked for, as a fraction of L (keeps asin defined).
MAX_LEAN_FRACTION = 0.95


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.atleast_1d(values))


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal moments (kg m^2) of a solid cylinder along z: (Ixx, Iyy, Izz)."""
    side = mass * (3.0 * radius * radius + length * length) / 12.0
    return side, side, mass * radius * radius / 2.0


def wheel_layout(r: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact points (3, 2) and rolling directions (3, 2) of the wheels, base frame (m)."""
    points = 2.0 * r * np.stack([np.cos(WHEEL_ANGLES), np.sin(WHEEL_ANGLES)], axis=1)
    rolling = np.stack([-np.sin(WHEEL_ANGLES), np.cos(WHEEL_ANGLES)], axis=1)
    return points, rolling


def check_config(config: Config) -> None:
    """Refuse what the MJCF cannot be built from (ConfigError naming the key)."""
    robot, mj = config.robot, config.mujoco
    if not mj.hip_height < robot.body_height:
        raise ConfigError(
            f"must be below robot.body_height ({robot.body_height} m), got {mj.hip_height}",
            "mujoco.hip_height",
        )
    if not mj.hip_height > robot.base_height:
        raise ConfigError(
            f"must be above robot.base_height ({robot.base_height} m), got {mj.hip_height}",
            "mujoco.hip_height",
        )
    # Explicit servos (Euler): measured stable to 4000 N s/m at 2 ms, diverging at 6000.
    rate = 3.0 * mj.wheel_gain * mj.dt / robot.base_mass
    if rate > STABLE_RATE:
        raise ConfigError(
            f"3 K dt / m_b = {rate:.2f} > {STABLE_RATE}: the explicit wheel servos would "
            "diverge; lower mujoco.wheel_gain or mujoco.dt",
            "mujoco.wheel_gain",
        )
    own = robot.body_mass * (3 * mj.body_radius**2 + mj.body_length**2) / 12.0
    if mj.hip_damping * mj.dt / own > STABLE_RATE:
        raise ConfigError(
            f"kd dt / I_c = {mj.hip_damping * mj.dt / own:.2f} > {STABLE_RATE}: the explicit "
            "hip servos would diverge; lower mujoco.hip_damping or mujoco.dt",
            "mujoco.hip_damping",
        )
    if not mj.wheel_radius < robot.base_height:
        raise ConfigError(
            f"must be below robot.base_height ({robot.base_height} m), got {mj.wheel_radius}",
            "mujoco.wheel_radius",
        )


def mjcf(config: Config) -> str:
    """The MJCF text of the robot on its floor, at rest at the origin (see the module text)."""
    check_config(config)
    robot, mj = config.robot, config.mujoco
    l, h, r = robot.base_height, robot.body_height, robot.support_radius  # noqa: E741
    L = h - mj.hip_height
    base_inertia = _cylinder_inertia(robot.base_mass, mj.base_radius, 2.0 * l)
    body_inertia = _cylinder_inertia(robot.body_mass, mj.body_radius, mj.body_length)
    points, rolling = wheel_layout(r)
    tc = max(mj.contact_timeconst, 2.0 * mj.dt)  # MuJoCo's own floor (refsafe)
    wheels, sites, drives, touches = [], [], [], []
    for i, (p, d) in enumerate(zip(points, rolling, strict=True)):
        heading = math.atan2(d[1], d[0])  # rad (compiler angle="radian")
        wheels.append(
            f'<geom name="wheel{i}" class="wheel" pos="{_fmt([p[0], p[1], mj.wheel_radius - l])}"/>'
        )
        sites.append(
            f'<site name="contact{i}" pos="{_fmt([p[0], p[1], -l])}" euler="0 0 {heading:.9g}" '
            f'type="sphere" size="{mj.wheel_radius / 2.0:.9g}"/>'
        )
        touches.append(f'<touch name="touch{i}" site="contact{i}"/>')
        dyn = (
            f'dyntype="filterexact" dynprm="{mj.wheel_lag:.9g}"'
            if mj.wheel_lag > 0
            else 'dyntype="none"'
        )
        K, F = mj.wheel_gain, mj.wheel_force_limit
        drives.append(
            f'<general name="drive{i}" site="contact{i}" gear="1 0 0 0 0 0" {dyn} '
            f'gainprm="{K:.9g}" biastype="affine" biasprm="0 0 {-K:.9g}" '
            f'forcelimited="true" forcerange="{-F:.9g} {F:.9g}"/>'
        )
    kp, kd, tmax = mj.hip_stiffness, mj.hip_damping, mj.hip_torque_limit
    hips = [
        f'<general name="{joint}" joint="{joint}" gainprm="{kp:.9g}" biastype="affine" '
        f'biasprm="0 {-kp:.9g} {-kd:.9g}" forcelimited="true" forcerange="{-tmax:.9g} {tmax:.9g}"/>'
        for joint in ("hip_pitch", "hip_roll")
    ]
    base_bottom = mj.wheel_radius  # the base's collision cylinder spans wheel_radius..2l
    base_half = (2.0 * l - base_bottom) / 2.0
    body_top = max(L + mj.body_length / 2.0, 2 * mj.body_radius)  # the body's capsule
    body_inertial = (
        f'pos="0 0 {L:.9g}" mass="{robot.body_mass:.9g}" diaginertia="{_fmt(body_inertia)}"'
    )
    wheel_geom = (
        f'type="sphere" size="{mj.wheel_radius:.9g}" condim="1" priority="1" solref="{tc:.9g} 1"'
    )
    return f"""<mujoco model="pepper_mpc">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{mj.dt:.9g}" gravity="0 0 {-robot.gravity:.9g}" integrator="Euler"
          cone="pyramidal"/>
  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="{mj.friction:.9g} 0.005 0.0001"/>
    <default class="wheel">
      <geom {wheel_geom} mass="0" rgba="0.2 0.2 0.2 1"/>
    </default>
    <default class="shell">
      <geom mass="0" rgba="0.9 0.9 0.9 0.5"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" rgba="0.8 0.8 0.8 1"/>
    <body name="base" pos="0 0 {l:.9g}">
      <freejoint name="base"/>
      <inertial pos="0 0 0" mass="{robot.base_mass:.9g}" diaginertia="{_fmt(base_inertia)}"/>
      <geom name="base_shell" class="shell" type="cylinder" size="{2.0 * r:.9g} {base_half:.9g}"
            pos="0 0 {base_bottom + base_half - l:.9g}"/>
      {chr(10).join("      " + w for w in wheels).strip()}
      {chr(10).join("      " + s for s in sites).strip()}
      <site name="base_com" pos="0 0 0"/>
      <body name="body" pos="0 0 {mj.hip_height - l:.9g}">
        <joint name="hip_pitch" type="hinge" axis="0 1 0"/>
        <joint name="hip_roll" type="hinge" axis="1 0 0"/>
        <inertial {body_inertial}/>
        <geom name="body_shell" class="shell" type="capsule" size="{mj.body_radius:.9g}"
              fromto="0 0 {mj.body_radius:.9g} 0 0 {body_top:.9g}"/>
        <site name="body_com" pos="0 0 {L:.9g}"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    {chr(10).join("    " + a for a in drives + hips).strip()}
  </actuator>
  <sensor>
    {chr(10).join("    " + t for t in touches).strip()}
  </sensor>
</mujoco>
"""


@dataclass(frozen=True)
class ContactState:
    """What MuJoCo says about the contacts now, beyond :class:`PlantState`.

    Attributes:
        normal: (3,) normal force of each wheel (N), 0 for a lifted wheel.
        points: (3, 2) ground contact points of the wheels (world, m).
        cop: (2,) centre of the normal forces (the measured CoP).
        cop_eq4: (2,) CoP of eq 4 from the true horizontal motion of the two CoMs, with the
            paper's constant heights ``l`` and ``h``.
        cop_heights: (2,) the same point-mass formula with the true heights and vertical
            accelerations, ``sum m_i ((z_i'' + g) x_i - z_i x_i'') / sum m_i (z_i'' + g)``.
        cop_full: (2,) Newton-Euler about the ground: ``cop_heights`` plus the rate of the
            bodies' angular momenta about their CoMs and the push's moment,
            ``p_x = (sum m_i (x_i f_i,z - z_i f_i,x) - H'_y + z_c F_x) / sum m_i f_i,z``,
            ``p_y = (sum m_i (y_i f_i,z - z_i f_i,y) + H'_x + z_c F_y) / sum m_i f_i,z``,
            ``f_i = a_i + g z``; it equals ``cop`` up to the solver's tolerance (a check).
        body_height: true height of the upper body's CoM (m).
        slipping: (3,) whether each wheel's servo force is at its friction limit.
        lifted: (3,) whether each wheel is off the floor.
    """

    normal: np.ndarray
    points: np.ndarray
    cop: np.ndarray
    cop_eq4: np.ndarray
    cop_heights: np.ndarray
    cop_full: np.ndarray
    body_height: float
    slipping: np.ndarray
    lifted: np.ndarray


class MujocoSimulator(Simulator):
    """The robot as MuJoCo bodies on a floor (see the module docstring).

    Attributes:
        model, data: MuJoCo's model and state.
        step_seconds: wall time (s) of the last :meth:`step` (the plant's cost per period).
        lifted_in_step, slipped_in_step: (3,) whether each wheel was off the floor (normal
            force 0) or slipping at any MuJoCo step of the last :meth:`step`.
    """

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self.model = mujoco.MjModel.from_xml_string(mjcf(config))
        self.data = mujoco.MjData(self.model)
        m = self.model
        robot, mj = config.robot, config.mujoco
        self._mj = mj
        self._l, self._r = robot.base_height, robot.support_radius
        self._L = robot.body_height - mj.hip_height
        self._points, self._rolling = wheel_layout(self._r)
        self._base = m.body("base").id
        self._body = m.body("body").id
        self._floor = m.geom("floor").id
        self._drives = np.array([m.actuator(f"drive{i}").id for i in range(3)])
        self._hips = np.array([m.actuator(j).id for j in ("hip_pitch", "hip_roll")])
        self._hip_joints = np.array([m.joint(j).id for j in ("hip_pitch", "hip_roll")])
        self._hip_qpos = m.jnt_qposadr[self._hip_joints]
        self._hip_dof = m.jnt_dofadr[self._hip_joints]
        self._touch = np.array([m.sensor(f"touch{i}").adr[0] for i in range(3)])
        self._contact_sites = np.array([m.site(f"contact{i}").id for i in range(3)])
        self._base_site = m.site("base_com").id
        self._body_site = m.site("body_com").id
        self._body_weight = robot.body_mass * robot.gravity
        wheel_geoms = [m.geom(f"wheel{i}").id for i in range(3)]
        self._geom_wheel = np.full(m.ngeom, -1)
        self._geom_wheel[wheel_geoms] = np.arange(3)
        if not (np.array_equal(self._drives, [0, 1, 2]) and np.array_equal(self._hips, [3, 4])):
            raise AssertionError("actuator order of mjcf() changed")  # controls are (n, 5)
        self._lagged = mj.wheel_lag > 0
        self._drive_act = m.actuator_actadr[self._drives] if self._lagged else None
        self._hold_controls = np.zeros(5)
        # Odometry: base-frame (v_x, v_y, omega) from the three wheel speeds.
        A = np.column_stack([self._rolling, np.full(3, 2.0 * self._r)])
        self._odometry_map = np.linalg.inv(A)
        self._settled = self._settle()
        self.step_seconds = 0.0
        self.reset(RobotState.at_rest(np.zeros(2)))

    # ----------------------------------------------------------------- interface

    def reset(self, state: RobotState) -> None:
        m, d = self.model, self.data
        qpos, qvel, act = self._settled
        d.qpos[:], d.qvel[:], d.act[:] = qpos, qvel, act
        d.ctrl[:] = 0.0
        d.xfrc_applied[:] = 0.0
        yaw = float(state.yaw)
        d.qpos[0:2] = state.base[0]
        d.qpos[3:7] = [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
        offset = np.asarray(state.body[0], dtype=float) - np.asarray(state.base[0], dtype=float)
        d.qpos[self._hip_qpos] = self._angles(rotation(yaw).T @ offset)
        d.qvel[0:2] = state.base[1]
        d.qvel[5] = state.yaw_rate
        mujoco.mj_forward(m, d)
        self.time = 0.0
        self.pushes = []
        self.fallen = False
        self.rng = np.random.default_rng(self.config.sim.seed)
        self._encoder_noise = self._draw()
        self._offset_ref = offset.copy()
        self._normal = d.sensordata[self._touch].copy()
        self._slipping = np.zeros(3, dtype=bool)
        self._odo_pos = np.array(state.base[0], dtype=float)
        self._odo_yaw = yaw
        self._odo_vel = np.array(state.base[1], dtype=float)
        self._odo_rate = float(state.yaw_rate)
        self._odo_acc = np.array(state.base[2], dtype=float)
        self._yaw = yaw
        self._hold_controls = np.zeros(5)
        self._offset_acc = np.zeros(2)
        self.lifted_in_step = np.zeros(3, dtype=bool)
        self.slipped_in_step = np.zeros(3, dtype=bool)
        self._truth: PlantState | None = None
        self._contact: ContactState | None = None

    def step(self, command: Command) -> None:
        """Advance by ``command.duration`` in ``n`` equal MuJoCo steps of at most ``mujoco.dt``.

        The controls of every MuJoCo step are computed for the whole period at once from the
        command's profile at each step's middle (:meth:`_controls`). Each MuJoCo step then
        sets the wheels' force ranges from the normal forces of the step before, its
        controls and the push, and calls ``mj_step``; the wheel speeds, filter states and
        normal forces it used are recorded, and the odometry integrates them at the end.
        """
        start = time.perf_counter()
        m, d, mj = self.model, self.data, self._mj
        T = command.duration
        n = max(1, int(math.ceil(T / mj.dt - 1e-9)))
        h = T / n
        m.opt.timestep = h
        ranges = m.actuator_forcerange
        drives = self._drives
        controls = self._controls(command, (np.arange(n) + 0.5) * h)
        push_rows = self._push_rows(n, h)
        speeds, filters, normals = np.empty((n, 3)), np.empty((n, 3)), np.empty((n + 1, 3))
        normals[0] = self._normal
        grip_factor, f_max = mj.friction, mj.wheel_force_limit
        hip_rates_before_last = d.qvel[self._hip_dof].copy()
        for i in range(n):
            limit = np.minimum(f_max, grip_factor * normals[i])
            ranges[drives, 0] = -limit
            ranges[drives, 1] = limit
            d.ctrl[:] = self._hold_controls if self.fallen else controls[i]
            if push_rows is not None:
                d.xfrc_applied[self._body, :2] = push_rows[i]
            filters[i] = d.act[self._drive_act] if self._lagged else d.ctrl[drives]
            if i == n - 1:
                hip_rates_before_last = d.qvel[self._hip_dof].copy()
            mujoco.mj_step(m, d)
            speeds[i] = d.actuator_velocity[drives]
            normals[i + 1] = d.sensordata[self._touch]
            if not self.fallen and (d.ncon > 3 or normals[i + 1].min() <= 0.0):
                self._normal = normals[i + 1]
                if self._floor_touched() or self._tipped_over():
                    self._fall()
        self._normal = normals[n].copy()
        self._odometry(h, speeds, filters, normals[:n])
        if not self.fallen:
            sb, sc = command.base_start, command.body_start
            dv, da, dj = sc[1] - sb[1], sc[2] - sb[2], command.body_jerk - command.base_jerk
            self._offset_ref = self._offset_ref + dv * T + da * (T * T / 2.0) + dj * (T**3 / 6.0)
        hip_acc = (d.qvel[self._hip_dof] - hip_rates_before_last) / h
        self._offset_acc = self._lean(d.qpos[self._hip_qpos])[1] @ hip_acc
        self.time += T
        self.lifted_in_step = (normals[1:] <= 0.0).any(axis=0)
        d.xfrc_applied[self._body, :2] = self.push_force(self.time + 1e-9)
        self._encoder_noise = self._draw()
        self._truth = None
        self._contact = None
        self.step_seconds = time.perf_counter() - start

    def _controls(self, command: Command, taus: np.ndarray) -> np.ndarray:
        """Controls (n, 5) of the MuJoCo steps at times ``taus`` (n,) into the period.

        Wheels: the commanded speed of each wheel, ``d_i . u_local + 2 r omega``, the base
        velocity profile turned into the base's frame with the heading the robot expects
        (odometry yaw at the period's start plus the commanded yaw change). Hips: the
        angles of the reference offset, plus ``(kd theta'_ref + tau_g) / kp`` so that the
        actuator's ``kp (ctrl - theta) - kd theta'`` is the servo's torque; ``tau_g`` is the
        upper body's gravity torque at the reference pose on an upright base
        (``-m_c g L (cos r sin p, sin r cos p)``).
        """
        mj, r, L = self._mj, self._r, self._L
        sb, sc = command.base_start, command.body_start
        t = taus[:, None]
        yaw = self._odo_yaw + command.yaw_rate * taus + command.yaw_acceleration * taus**2 / 2.0
        cos, sin = np.cos(yaw), np.sin(yaw)

        def local(v: np.ndarray) -> np.ndarray:  # (n, 2) world -> base frame
            return np.stack([cos * v[:, 0] + sin * v[:, 1], -sin * v[:, 0] + cos * v[:, 1]], 1)

        base_velocity = sb[1] + sb[2] * t + command.base_jerk * (t * t / 2.0)
        rate = command.yaw_rate + command.yaw_acceleration * taus
        out = np.empty((len(taus), 5))
        out[:, :3] = local(base_velocity) @ self._rolling.T + (2.0 * r) * rate[:, None]
        dv, da, dj = sc[1] - sb[1], sc[2] - sb[2], command.body_jerk - command.base_jerk
        offset = local(self._offset_ref + dv * t + da * (t * t / 2.0) + dj * (t**3 / 6.0))
        # The base turns under the offset: d/dt (R^T o) = R^T o' - omega z x (R^T o).
        offset_rate = local(dv + da * t + dj * (t * t / 2.0))
        offset_rate = offset_rate + rate[:, None] * np.stack([offset[:, 1], -offset[:, 0]], 1)
        size = np.hypot(offset[:, 0], offset[:, 1])
        scale = np.minimum(1.0, MAX_LEAN_FRACTION * L / np.maximum(size, 1e-300))
        x, y = offset[:, 0] * scale, offset[:, 1] * scale
        roll = -np.arcsin(y / L)
        cr, sr = np.cos(roll), np.sin(roll)
        pitch = np.arcsin(x / (L * cr))
        cp, sp = np.cos(pitch), np.sin(pitch)
        roll_rate = offset_rate[:, 1] / (-L * cr)
        pitch_rate = (offset_rate[:, 0] + L * sr * sp * roll_rate) / (L * cr * cp)
        extra_p, extra_r = mj.hip_damping * pitch_rate, mj.hip_damping * roll_rate
        if mj.gravity_compensation:
            extra_p = extra_p - self._body_weight * L * cr * sp
            extra_r = extra_r - self._body_weight * L * sr * cp
        out[:, 3] = pitch + extra_p / mj.hip_stiffness
        out[:, 4] = roll + extra_r / mj.hip_stiffness
        return out

    def _push_rows(self, n: int, h: float) -> np.ndarray | None:
        """Push force (n, 2) held over each MuJoCo step, from its start; None if none."""
        end = self.time + n * h
        if not any(p.start < end and p.start + p.duration > self.time for p in self.pushes):
            d = self.data
            d.xfrc_applied[self._body, :2] = 0.0
            return None
        return np.array([self.push_force(self.time + i * h + 1e-9) for i in range(n)])

    def _fall(self) -> None:
        """Fallen: the wheels brake (speed 0) and the hip holds its present angles."""
        self.fallen = True
        hold = self.data.qpos[self._hip_qpos].copy()
        self._hold_controls = np.zeros(5)
        tau_g = np.zeros(2)
        if self._mj.gravity_compensation:
            tau_g = self._gravity_torque()
        self._hold_controls[3:] = hold + tau_g / self._mj.hip_stiffness

    def measure(self) -> RobotState:
        """Odometry for ``b``; ``c = b + R o`` with ``o`` the encoders' lean in the base frame
        turned by the odometry's yaw ``R``: ``c' - b' = R (o' + w z x o)``, ``c'' - b'' =
        R (o'' + 2 w z x o' - w^2 o)`` (the yaw acceleration's term neglected), ``w`` the
        base gyro's yaw rate (Pepper's base has an IMU; the odometry's rate is wrong exactly
        when a wheel slips or lifts, and fed back here it made ``high_speed`` fall)."""
        d = self.data
        offset, jac = self._lean(d.qpos[self._hip_qpos] + self._encoder_noise)
        rate = jac @ d.qvel[self._hip_dof]
        w = self._gyro()
        turn = rotation(self._odo_yaw)
        base = np.array([self._odo_pos, self._odo_vel, self._odo_acc])

        def z_cross(v: np.ndarray) -> np.ndarray:
            return np.array([-v[1], v[0]])

        lean = np.array(
            [
                offset,
                rate + w * z_cross(offset),
                self._offset_acc + 2.0 * w * z_cross(rate) - w * w * offset,
            ]
        )
        return RobotState(
            base=base, body=base + lean @ turn.T, yaw=self._odo_yaw, yaw_rate=self._odo_rate
        )

    def _gyro(self) -> float:
        """The base's yaw rate (rad/s) as its gyro reads it: world z of its angular velocity."""
        d = self.data
        return float(d.xmat[self._base].reshape(3, 3)[2] @ d.qvel[3:6])

    def truth(self) -> PlantState:
        if self._truth is None:
            self._evaluate()
        assert self._truth is not None
        return self._truth

    def contact_state(self) -> ContactState:
        """Normal forces, both CoPs and the wheels' states now (for the cross-check)."""
        if self._contact is None:
            self._evaluate()
        assert self._contact is not None
        return self._contact

    # ----------------------------------------------------------------- internals

    def _settle(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Let the robot sink into its contacts at rest, upright at the origin."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.ctrl[:] = 0.0  # wheels at rest, hips upright (no gravity torque there)
        mujoco.mj_step(m, d, int(round(SETTLE_TIME / m.opt.timestep)))
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        qpos[0:2] = 0.0
        qvel[:] = 0.0
        return qpos, qvel, d.act.copy()

    def _draw(self) -> np.ndarray:
        std = self._mj.encoder_noise
        return self.rng.normal(0.0, std, 2) if std > 0.0 else np.zeros(2)

    def _angles(self, offset_local: np.ndarray) -> np.ndarray:
        """Hip (pitch, roll) angles (rad) putting the body's CoM at ``offset_local`` (2,)
        from the pivot, horizontally, in the base's frame (clipped to 0.95 L)."""
        L = self._L
        x, y = float(offset_local[0]), float(offset_local[1])
        size = math.hypot(x, y)
        if size > MAX_LEAN_FRACTION * L:
            x, y = x * (MAX_LEAN_FRACTION * L / size), y * (MAX_LEAN_FRACTION * L / size)
        roll = -math.asin(y / L)
        return np.array([math.asin(x / (L * math.cos(roll))), roll])

    def _lean(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal offset (2,) of the body's CoM from the pivot for hip ``angles``, and
        its Jacobian (2, 2) d offset / d angles."""
        L = self._L
        cp, sp = math.cos(angles[0]), math.sin(angles[0])
        cr, sr = math.cos(angles[1]), math.sin(angles[1])
        offset = np.array([L * cr * sp, -L * sr])
        jac = np.array([[L * cr * cp, -L * sr * sp], [0.0, -L * cr]])
        return offset, jac

    def _gravity_torque(self) -> np.ndarray:
        """Torque (2,) about each hip axis that holds the upper body against gravity: the
        moment of an upward force ``m_c g`` at its CoM, ``axis . (arm x m_c g z)``."""
        d = self.data
        arm = d.xipos[self._body] - d.xanchor[self._hip_joints[0]]
        axes = d.xaxis[self._hip_joints]
        return self._body_weight * (axes[:, 0] * arm[1] - axes[:, 1] * arm[0])

    def _odometry(
        self, h: float, speeds: np.ndarray, filters: np.ndarray, normals: np.ndarray
    ) -> None:
        """Odometry over the period's MuJoCo steps from the wheel speeds at each step's start.

        Args:
            speeds: (n, 3) contact-point speeds along the rolling directions.
            filters: (n, 3) lagged wheel commands then. normals: (n, 3) the normal forces
                that set each step's force limit.
        """
        mj = self._mj
        grip = mj.friction * normals
        slipping = (mj.wheel_gain * np.abs(filters - speeds) > grip) & (grip < mj.wheel_force_limit)
        wheels = np.where(slipping, filters, speeds)
        local = wheels @ self._odometry_map.T  # (n, 3): v_x, v_y, omega in the base frame
        yaw = self._odo_yaw + h * np.concatenate([[0.0], np.cumsum(local[:-1, 2])])
        cos, sin = np.cos(yaw), np.sin(yaw)
        velocity = np.stack(
            [cos * local[:, 0] - sin * local[:, 1], sin * local[:, 0] + cos * local[:, 1]], 1
        )
        previous = velocity[-2] if len(velocity) > 1 else self._odo_vel
        self._odo_acc = (velocity[-1] - previous) / h
        self._odo_vel = velocity[-1]
        self._odo_rate = float(local[-1, 2])
        self._odo_pos = self._odo_pos + h * velocity.sum(axis=0)
        self._odo_yaw = float(yaw[-1] + h * local[-1, 2])
        self._slipping = slipping[-1]
        self.slipped_in_step = slipping.any(axis=0)

    def _floor_touched(self) -> bool:
        """Whether a geom other than a wheel touches the floor."""
        d = self.data
        geoms = d.contact.geom
        on_floor = (geoms[:, 0] == self._floor) | (geoms[:, 1] == self._floor)
        other = np.where(geoms[:, 0] == self._floor, geoms[:, 1], geoms[:, 0])
        return bool((on_floor & (self._geom_wheel[other] < 0)).any())

    def _tipped_over(self) -> bool:
        """The combined CoM's ground projection beyond the line of the two wheels down (or
        two wheels up and the base tilted by more than 0.05 rad)."""
        lifted = self._normal <= 0.0
        if lifted.sum() != 1:
            return bool(lifted.sum() >= 2 and self._tilt_angle() > 0.05)
        sites = self.data.site_xpos[self._contact_sites][:, :2]
        up = int(np.argmax(lifted))
        a, b = sites[(up + 1) % 3], sites[(up + 2) % 3]
        edge = b - a
        normal = np.array([edge[1], -edge[0]])
        if normal @ (sites[up] - a) > 0:
            normal = -normal  # away from the lifted wheel
        return bool(normal @ (self._combined_com() - a) > 0.0)

    def _combined_com(self) -> np.ndarray:
        d, robot = self.data, self.config.robot
        return (
            robot.base_mass * d.xipos[self._base, :2] + robot.body_mass * d.xipos[self._body, :2]
        ) / robot.total_mass

    def _tilt_angle(self) -> float:
        z = self.data.xmat[self._base][8]
        return float(math.acos(max(-1.0, min(1.0, z))))

    def _evaluate(self) -> None:
        """Consistent contact forces and accelerations at the present state (``mj_forward``
        and ``mj_rnePostConstraint`` recompute derived quantities only)."""
        m, d, robot = self.model, self.data, self.config.robot
        mujoco.mj_forward(m, d)
        mujoco.mj_rnePostConstraint(m, d)
        normal = d.sensordata[self._touch].copy()
        lifted = normal <= 0.0
        points = d.site_xpos[self._contact_sites][:, :2].copy()
        for j in range(d.ncon):  # where the spheres touch the floor
            wheel = self._geom_wheel[d.contact.geom[j]].max()
            if wheel >= 0:
                points[wheel] = d.contact.pos[j, :2]
        states = []
        spin = np.zeros(3)  # sum of the bodies' angular momentum rates about their CoMs
        for body, site in ((self._base, self._base_site), (self._body, self._body_site)):
            vel6, acc6 = np.zeros(6), np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, site, vel6, 0)
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, site, acc6, 0)
            states.append((d.site_xpos[site].copy(), vel6[3:], acc6[3:]))
            R_i = d.ximat[body].reshape(3, 3)
            inertia = R_i @ np.diag(m.body_inertia[body]) @ R_i.T
            spin += inertia @ acc6[:3] + np.cross(vel6[:3], inertia @ vel6[:3])
        (pb, vb, ab), (pc, vc, ac) = states
        com = self._combined_com()
        total = normal.sum()
        cop_contact = (normal @ points) / total if total > 0 else com
        num, den = np.zeros(2), 0.0
        for mass, (p, _, a) in zip((robot.base_mass, robot.body_mass), states, strict=True):
            # mj_objectAcceleration's linear part includes +g upwards (accelerometer frame).
            num += mass * (a[2] * p[:2] - p[2] * a[:2])
            den += mass * a[2]
        push = d.xfrc_applied[self._body, :2]
        full = num + np.array([-spin[1], spin[0]]) + d.xipos[self._body, 2] * push
        R = d.xmat[self._base].reshape(3, 3)
        yaw = self._yaw + math.remainder(math.atan2(R[1, 0], R[0, 0]) - self._yaw, 2 * math.pi)
        self._yaw = yaw
        tilt, edge = 0.0, -1
        if lifted.any():
            tilt = self._tilt_angle()
            edge = OPPOSITE_EDGE[int(np.argmax(d.site_xpos[self._contact_sites][:, 2]))]
        self._truth = PlantState(
            time=self.time,
            base=np.array([pb[:2], vb[:2], ab[:2]]),
            body=np.array([pc[:2], vc[:2], ac[:2]]),
            yaw=yaw,
            yaw_rate=float((R @ d.qvel[3:6])[2]),
            cop=cop_contact,
            push_force=np.array(d.xfrc_applied[self._body, :2]),
            tilt=tilt,
            tilt_edge=edge,
            fallen=self.fallen,
        )
        self._contact = ContactState(
            normal=normal,
            points=points,
            cop=cop_contact,
            cop_eq4=cop(pb[:2], ab[:2], pc[:2], ac[:2], robot),
            cop_heights=num / den if den > 0 else com,
            cop_full=full / den if den > 0 else com,
            body_height=float(pc[2]),
            slipping=self._slipping.copy(),
            lifted=lifted,
        )
