"""The dynamic plant: a robot that differs from the controller's model the way Pepper does.

Every effect has its own key in ``sim`` (:class:`~pepper_mpc.config.SimConfig`) and 0 turns
it off. Notation: ``b`` the base CoM (height ``l``, mass ``m_b``), ``c`` the upper-body CoM
(height ``h``, mass ``m_c``), ``M = m_b + m_c``, ``o = c - b`` the body offset, ``r`` the
inradius of the support triangle D, ``g`` gravity. Horizontal vectors are world (x, y).

1. Wheels (``wheel_lag`` tau, ``wheel_tracking_error`` e, ``wheel_acceleration_limit``
   a_max). The wheels are velocity-controlled: the wheel velocity ``w`` (the base velocity
   the wheels produce, world axes) follows the commanded base velocity profile ``u(t)`` of
   the :class:`~pepper_mpc.model.Command` (quadratic in t) through a first-order lag that
   settles a fraction ``e`` short (a velocity loop under rolling friction)::

       w' = ((1 - e) u - w) / tau.

   With ``tau = 0`` the wheels follow ``(1 - e) u`` exactly. The acceleration limit is
   on ``|w'|`` (Euclidean norm, the base's omni wheels have no preferred axis): on an
   internal step whose starting ``|w'|`` exceeds ``a_max`` the wheels accelerate at
   ``a_max`` along the same direction for the whole step (that step is then exact for a
   constant acceleration; the switching is decided once per internal step). The yaw rate
   follows the commanded yaw rate through the same lag, without limit and without slip.

2. Slip (``slip`` s, ``slip_noise`` sigma_n). The ground moves the base at::

       b' = (1 - s) w + n(t),

   ``n`` a random ground velocity, piecewise linear in time between knots drawn once per
   control period, ``n_k ~ N(0, sigma_n^2)`` per axis (``n_0 = 0`` at reset), so ``b''``
   stays bounded and the noise does not depend on ``dt``. The base's true acceleration is
   ``b'' = (1 - s) w' + n'``.

3. Sensors. The controller reads positions: the base's is the wheels' odometry
   ``integral of w``, which does not see the slip (over a straight run it overestimates the
   distance by ``s`` times the odometry distance); the body's is that plus the encoders'
   offset (item 4); the yaw is the odometry yaw (equal to the true yaw: no rotational slip
   is modelled). Velocities and accelerations are *derived* from those readings as a
   controller that reads them once a period can: backward differences over the period of
   the positions, then of those velocities (at a reset, the reset state's rates). The true
   wheel velocity is :attr:`DynamicSimulator.wheel_velocity`.

4. Upper-body servo (``body_stiffness`` k, ``body_damping`` d, ``body_force_limit``
   F_max). The joints are velocity-controlled: their reference offset ``o_ref``
   integrates the commanded offset velocity ``u_c(t) - u(t)`` (body minus base profile of
   the command) continuously from the true offset at reset, like a real joint servo that
   integrates velocity commands. A spring-damper between base and body holds ``o`` on it::

       F_s = k (o_ref - o) + d (o_ref' - o'),        m_c c'' = F_s + F_push,

   and since ``c'' = b'' + o''``::

       m_c o'' = F_s + F_push - m_c b''.

   A steady push ``F`` therefore moves the body by ``F / k``. ``F_s`` is limited to
   ``F_max`` per axis: on an internal step whose starting ``|F_s|`` exceeds it, the servo
   force is held at ``+-F_max`` for that step. ``k = 0`` makes the body rigid on its
   reference (``o = o_ref``, pushes do not move it). The encoders report ``o`` plus
   Gaussian noise of std ``encoder_noise`` per axis, drawn once per control period.

5. CoP. Eq 4 on the true motion, plus the moment of the push about the ground, ``h F``::

       p = (m_b (g b - l b'') + m_c (g c - h c'') + h F_push) / (M g)
         = b + (m_c g o - (m_b l + m_c h) b'' - m_c h o'' + h F_push) / (M g).

   (With the servo acting, ``- m_c h o'' + h F_push = - h F_s + m_c h b''``: the push
   acts through the servo.)

6. Tipping. D is the equilateral triangle of inradius ``r`` centred on ``b``, one vertex at
   the back, turning with the yaw (``geometry.py``); edge ``e`` has outward normal ``n_e``
   at distance ``r`` from ``b``. While every wheel is on the ground the CoP lies in D.
   When it leaves D (checked at the start of each internal step) the robot lifts off
   about the most violated edge and rotates about it by the tilt ``psi >= 0``. In the
   vertical plane of ``n``, with ``u_i`` the horizontal distance of mass ``i`` beyond the
   edge when untilted (``u_b = -r``, ``u_c = n.o - r``) and ``z_i`` its height, a tilt
   ``psi`` carries it to ``u_i' = u_i cos psi + z_i sin psi``,
   ``z_i' = -u_i sin psi + z_i cos psi``. The robot turns as a rigid body about the edge;
   the edge moves with the wheels still on the ground (acceleration ``a = b''``, a
   pseudo-force ``-m_i a`` on each mass) and the body's servo still moves ``o`` in the
   tilted frame (its acceleration ``o''`` is prescribed, a pseudo-force ``-m_c o''`` along
   the tilted frame's horizontal axis; its coupling back from the tilt and the change of
   inertia are neglected). D'Alembert's principle about the edge gives::

       I psi'' = g sum_i m_i u_i'  +  F_n z_c'  -  a_n sum_i m_i z_i'  -  m_c h o''_n,
       I = m_b (u_b^2 + l^2) + m_c (u_c^2 + h^2),

   with ``x_n = n . x``. At ``psi = 0`` the right side is ``M g (n.(p - b) - r)``: the robot
   starts to tip exactly when the CoP leaves D, and on the side it leaves by. It is
   integrated with RK4 on each internal step, the forcing linearly interpolated over the
   step. **Landing**: when ``psi`` returns to 0 the contact is inelastic: ``psi = psi' =
   0`` and all three wheels are down again (the impact's effect on the horizontal motion
   is neglected). **Falling**: the robot is fallen once the combined CoM passes over the
   edge, ``U cos psi + Z sin psi > 0`` with ``U = (m_b u_b + m_c u_c) / M`` and
   ``Z = (m_b l + m_c h) / M`` (the tilt exceeds ``atan(-U / Z)``). A fallen robot stays
   fallen until :meth:`DynamicSimulator.reset`: its wheels stop (the edge stays put), the
   body freezes, and it keeps rotating under gravity and the push until it lies at
   ``psi = pi / 2``.

   Hand solution from rest (tests): for a static robot with its CoM beyond the edge
   (``U > 0``) only gravity acts, ``I psi'' = M g R sin(psi + alpha)`` with
   ``R = sqrt(U^2 + Z^2)``, ``alpha = atan(U / Z)``; linearised in ``phi = psi + alpha``
   (the angle of the CoM past the vertical of the edge), ``phi(t) = alpha cosh(omega t)``
   with ``omega = sqrt(M g R / I)``.

7. Integration (``dt``). A control period ``T`` is cut into ``n = ceil(T / dt)`` equal
   internal steps. Items 1-4 are linear in the augmented state (per horizontal axis)
   ``z = [w, w'_hold, b, b_odom, o, o', o_ref, u, u', u'', q, q', q'', n, n', F]`` (``q`` the
   commanded offset velocity; the command polynomials and the noise ramp are states with
   zero last derivative, the push ``F`` is held over each internal step), so each step is
   ``z+ = expm(A dt) z`` exactly. The matrix exponentials are computed once per ``dt``.
   The linear states do not depend on the tilt (the tilt does not feed back into the
   wheels or the servo), so while no limit is active the whole period is one precomputed
   matrix product (the states and the tilt's forcing at every internal step are linear in
   ``z_0`` and the push samples), exactly equal to stepping; the tilt is then integrated
   along that forcing. From the first internal step at which a limit is active, the period
   is stepped one internal step at a time, the modes decided at each step's start.

The true positions reported while tilted are the tilted ones (horizontal projections of
the rotated masses), so drawings and the CSV show the tilt. Every random draw comes from
one ``numpy.random.Generator`` seeded from ``sim.seed`` at each reset: a run is
deterministic for a given seed.

Why one module of ~800 lines (half of it this derivation and the docstrings): the equations
above, the exact discretisation and the two ways of integrating a period (the one-product
fast path and internal stepping, which must agree to round-off) share the state layout and
the mode switching; apart, each half would have to re-state the other's conventions.
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np

from ..config import Config
from ..geometry import EDGE_ANGLES, octagon_ratio, support_margin, triangle_edge_normals
from ..model import Command, RobotState
from .base import CopExtremes, PlantState, Simulator

# Indices of the augmented state (one column per horizontal axis, a third for the yaw).
W, WH, B, OD, O, OV, R, U0, U1, U2, Q0, Q1, Q2, N0, N1, F = range(16)  # noqa: E741
STATE_SIZE = 16
#: The linear part without the held push F (the fast path treats F as an input).
REDUCED = 15
#: Tilt at which a fallen robot lies on the ground (rad).
LYING_TILT = math.pi / 2


class WheelMode(StrEnum):
    """How the wheel velocity moves over an internal step (item 1)."""

    LAG = "lag"  # w' = ((1 - e) u - w) / tau
    FOLLOW = "follow"  # tau = 0: w = (1 - e) u
    HOLD = "hold"  # at the acceleration limit: w' held (the WH state)


class ServoMode(StrEnum):
    """How the upper-body servo acts over an internal step, per axis (item 4)."""

    SPRING = "spring"  # k, d toward the reference offset
    FORCE = "force"  # at the force limit: held in the F state with the push
    RIGID = "rigid"  # k = 0: the offset is its reference


def cop_offset(p: _Params, offset, base_acc, body_acc, push):
    """CoP minus base (item 5), ``(m_c g o - (m_b l + m_c h) b'' - m_c h o'' + h F) / (M g)``.

    The one place this formula is written: the arguments are the offset ``o``, base and
    offset accelerations and the push, as arrays (2,) of values or as rows of the linear
    maps of :class:`_Discretisation` (anything that scales and adds).
    """
    return (
        p.mc * p.g * offset
        - (p.mb * p.l + p.mc * p.h) * base_acc
        - p.mc * p.h * body_acc
        + p.h * push
    ) * (1.0 / (p.M * p.g))


def expm(A: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (A square, small).

    Accurate to round-off for the small, well-scaled generators used here (the series is
    summed to 30 terms after scaling ``A`` to norm <= 1/2).
    """
    norm = float(np.max(np.sum(np.abs(A), axis=1))) if A.size else 0.0
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    X = A / (2.0**squarings)
    term = np.eye(A.shape[0])
    out = term.copy()
    for i in range(1, 30):
        term = term @ X / i
        out = out + term
    for _ in range(squarings):
        out = out @ out
    return out


class _Params:
    """Plain floats from the configuration (read once)."""

    def __init__(self, config: Config) -> None:
        robot, sim = config.robot, config.sim
        self.mb, self.mc, self.M = robot.base_mass, robot.body_mass, robot.total_mass
        self.l, self.h, self.g = robot.base_height, robot.body_height, robot.gravity
        self.r = robot.support_radius
        self.Z = robot.combined_height
        self.tau = sim.wheel_lag
        self.a_max = sim.wheel_acceleration_limit
        self.wheel_gain = 1.0 - sim.wheel_tracking_error
        self.k, self.d = sim.body_stiffness, sim.body_damping
        self.f_max = sim.body_force_limit
        self.slip, self.slip_noise = sim.slip, sim.slip_noise
        self.encoder_noise = sim.encoder_noise
        self.dt = sim.dt
        self.seed = sim.seed
        self.rigid = self.k <= 0.0


def generator(p: _Params, slip: float, wheel: WheelMode, servo: ServoMode) -> np.ndarray:
    """Continuous-time matrix ``A`` (16, 16) of ``z' = A z`` for one axis.

    Args:
        p: plant parameters.
        slip: the fraction s (0 for the yaw column).
        wheel: ``lag`` (w' = (u - w)/tau), ``follow`` (tau = 0: w' = u') or ``hold``
            (w' = the held acceleration state, the acceleration limit).
        servo: ``spring`` (k, d), ``force`` (servo force held in the F state with the push)
            or ``rigid`` (o follows o_ref exactly).
    """
    A = np.zeros((STATE_SIZE, STATE_SIZE))
    if wheel == WheelMode.LAG:
        A[W, U0], A[W, W] = p.wheel_gain / p.tau, -1.0 / p.tau
    elif wheel == WheelMode.FOLLOW:
        A[W, U1] = p.wheel_gain
    else:
        A[W, WH] = 1.0
    base_acc = (1.0 - slip) * A[W] + np.eye(STATE_SIZE)[N1]
    A[B, W], A[B, N0] = 1.0 - slip, 1.0
    A[OD, W] = 1.0
    if servo == ServoMode.RIGID:
        A[O, Q0] = 1.0
        A[OV, Q1] = 1.0
    else:
        A[O, OV] = 1.0
        A[OV] = -base_acc
        A[OV, F] += 1.0 / p.mc
        if servo == ServoMode.SPRING:
            A[OV, R] += p.k / p.mc
            A[OV, O] -= p.k / p.mc
            A[OV, Q0] += p.d / p.mc
            A[OV, OV] -= p.d / p.mc
    A[R, Q0] = 1.0
    A[U0, U1], A[U1, U2] = 1.0, 1.0
    A[Q0, Q1], A[Q1, Q2] = 1.0, 1.0
    A[N0, N1] = 1.0
    return A


class _Discretisation:
    """Everything precomputed for one internal step length and count per period."""

    def __init__(self, p: _Params, n: int, h: float) -> None:
        self.n, self.h = n, h
        wheel = WheelMode.LAG if p.tau > 0 else WheelMode.FOLLOW
        self.nominal = (wheel, ServoMode.RIGID if p.rigid else ServoMode.SPRING)
        self._p = p
        self._phi: dict[tuple[float, WheelMode, ServoMode], np.ndarray] = {}
        self._gen: dict[tuple[float, WheelMode, ServoMode], np.ndarray] = {}
        A = self.phi(p.slip, *self.nominal)
        G = self.gen(p.slip, *self.nominal)
        Ar, Bf = A[:REDUCED, :REDUCED], A[:REDUCED, F]
        # State at the start of internal step i (i = 0..n), linear in [z0 (15); F_0..F_{n-1}].
        starts = np.zeros((n + 1, REDUCED, REDUCED + n))
        starts[0, :, :REDUCED] = np.eye(REDUCED)
        for i in range(n):
            starts[i + 1] = Ar @ starts[i]
            starts[i + 1, :, REDUCED + i] += Bf
        # Outputs at the start of each internal step (F_i acting then).
        push_now = np.zeros((n, REDUCED + n))
        push_now[np.arange(n), REDUCED + np.arange(n)] = 1.0
        S = starts[:n]

        def out(row: np.ndarray) -> np.ndarray:  # (16,) derivative row -> (n, 15 + n)
            return np.einsum("s,nsk->nk", row[:REDUCED], S) + row[F] * push_now

        wheel_acc = out(G[W])
        base_acc = (1.0 - p.slip) * wheel_acc + S[:, N1]
        body_acc = out(G[OV])
        cop_rel = cop_offset(p, S[:, O], base_acc, body_acc, push_now)
        servo = p.k * (S[:, R] - S[:, O]) + p.d * (S[:, Q0] - S[:, OV])
        # The tilt's forcing at the end of each internal step (push F_i still held).
        E = starts[1:]
        body_acc_end = np.einsum("s,nsk->nk", G[OV, :REDUCED], E) + G[OV, F] * push_now
        base_acc_end = (1.0 - p.slip) * (
            np.einsum("s,nsk->nk", G[W, :REDUCED], E) + G[W, F] * push_now
        ) + E[:, N1]
        # One matrix for the period: the final state, then per-internal-step outputs.
        blocks = {
            "final": starts[n],
            "cop_rel": cop_rel,
            "wheel_acc": wheel_acc,
            "servo": servo,
            "o": S[:, O],
            "base_acc": base_acc,
            "body_acc": body_acc,
            "o_end": E[:, O],
            "base_acc_end": base_acc_end,
            "body_acc_end": body_acc_end,
        }
        self.rows: dict[str, slice] = {}
        at = 0
        for name, block in blocks.items():
            self.rows[name] = slice(at, at + block.shape[0])
            at += block.shape[0]
        self.period = np.vstack(list(blocks.values()))
        self.period.flags.writeable = False
        self.starts = starts
        Y = self.phi(0.0, wheel, ServoMode.RIGID)  # the yaw column: no slip, no push, no offset
        yaw_starts = [np.eye(STATE_SIZE)]
        for _ in range(n):
            yaw_starts.append(Y @ yaw_starts[-1])
        self.yaw_maps = np.array(yaw_starts)  # (n + 1, 16, 16): yaw column at step starts
        self.yaw_final = yaw_starts[n]
        self.yaw_at_starts = self.yaw_maps[:n, B]  # (n, 16)

    def phi(self, slip: float, wheel: WheelMode, servo: ServoMode) -> np.ndarray:
        key = (slip, wheel, servo)
        if key not in self._phi:
            self._phi[key] = expm(self.gen(*key) * self.h)
        return self._phi[key]

    def gen(self, slip: float, wheel: WheelMode, servo: ServoMode) -> np.ndarray:
        key = (slip, wheel, servo)
        if key not in self._gen:
            self._gen[key] = generator(self._p, slip, wheel, servo)
        return self._gen[key]


class DynamicSimulator(Simulator):
    """Wheel lag and acceleration limit, slip, odometry, a compliant upper body, pushes,
    tipping about an edge of D and falling (see the module docstring for the equations).

    Attributes:
        fast_path: use the one-product period when nothing nonlinear happens in it
            (exactly equal to internal stepping; False forces stepping, for tests).
    """

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self.p = _Params(config)
        self.fast_path = True
        self._cache: dict[tuple[int, float], _Discretisation] = {}
        self.reset(RobotState.at_rest(np.zeros(2)))

    # ----------------------------------------------------------------- interface

    def reset(self, state: RobotState) -> None:
        p = self.p
        self.rng = np.random.default_rng(p.seed)
        self.time = 0.0
        self.pushes = []
        z = np.zeros((STATE_SIZE, 2))
        z[W] = state.base[1]
        z[B] = z[OD] = state.base[0]
        z[O] = z[R] = state.body[0] - state.base[0]
        z[OV] = z[Q0] = state.body[1] - state.base[1]
        z[U0] = state.base[1]
        self.z = z
        zy = np.zeros(STATE_SIZE)
        zy[B] = zy[OD] = state.yaw
        zy[W] = zy[U0] = state.yaw_rate
        self.zy = zy
        self.tilt = 0.0
        self.tilt_rate = 0.0
        self.tilt_acc = 0.0
        self.tilt_edge = -1
        self.fallen = False
        self.max_tilt = 0.0
        self._wheel_mode = self._discretisation(1, p.dt).nominal[0]
        self._servo_modes = [ServoMode.RIGID if p.rigid else ServoMode.SPRING] * 2
        self._encoder = self._draw(p.encoder_noise)
        self._acc_cache = None
        # Sensor rates at the reset: the reset state's (a robot started at rest knows it).
        self._measured = RobotState(
            base=np.array(state.base, dtype=float),
            body=np.array(state.body, dtype=float),
            yaw=float(state.yaw),
            yaw_rate=float(state.yaw_rate),
        )
        self._read_sensors(0.0)
        self._extremes: CopExtremes | None = None

    @property
    def wheel_velocity(self) -> np.ndarray:
        """The wheels' velocity ``w`` (2,) now (what the wheel loop does; before slip)."""
        return self.z[W].copy()

    def period_extremes(self) -> CopExtremes | None:
        """The CoP's extremes at the internal steps' starts of the last period (while not
        fallen), relative to the untilted base."""
        return self._extremes

    def _note_cop(self, rel: np.ndarray, yaw: np.ndarray) -> None:
        """Fold CoP points relative to b (k, 2) at headings (k,) into the period's extremes."""
        if len(rel) == 0:
            return
        ratio = float(octagon_ratio(rel, self.p.r).max())
        margin = float(support_margin(rel, np.zeros(2), yaw, self.p.r).min())
        old = self._extremes
        if old is not None:
            ratio = max(ratio, old.max_octagon_ratio)
            margin = min(margin, old.min_support_margin)
        self._extremes = CopExtremes(ratio, margin)

    def add_push(self, push) -> None:
        super().add_push(push)
        self._acc_cache = None

    def step(self, command: Command) -> None:
        p = self.p
        T = float(command.duration)
        if not T > 0.0:
            return
        n = max(1, int(math.ceil(T / p.dt - 1e-9)))
        disc = self._discretisation(n, T / n)
        z, zy = self.z, self.zy
        # The command's polynomials: base velocity u, offset velocity q, yaw rate.
        z[U0], z[U1], z[U2] = command.wheel_profile()
        z[Q0] = command.body_start[1] - command.base_start[1]
        z[Q1] = command.body_start[2] - command.base_start[2]
        z[Q2] = command.body_jerk - command.base_jerk
        zy[U0], zy[U1] = command.yaw_rate_profile()
        zy[U2] = 0.0
        # The ground-noise ramp to the next knot.
        knot = self._draw(p.slip_noise)
        z[N1] = (knot - z[N0]) / T
        if p.rigid:
            z[O], z[OV] = z[R], z[Q0]
        times = self.time + disc.h * np.arange(n)
        pushes = self._push_samples(times)
        self._extremes = None
        if self.fallen:
            for i in range(n):
                self._fall_step(disc.h, pushes[i])
        else:
            first = self._fast(disc, pushes) if self.fast_path else 0
            if first < n:
                self._stepped(disc, pushes, first)
        self.time += T
        z, zy = self.z, self.zy
        z[N0], z[N1] = (0.0, 0.0) if self.fallen else (knot, 0.0)
        self._encoder = self._draw(p.encoder_noise)
        self._acc_cache = None
        self._read_sensors(T)

    def measure(self) -> RobotState:
        """What the sensors give: positions from odometry (base: integral of w; yaw) and the
        joint encoders (body: odometry base plus the offset with its noise). Velocities and
        accelerations are derived from those readings as a controller reading positions
        once a period can derive them: backward differences over the last period of the
        positions (velocity) and of those velocities (acceleration); at a reset, the reset
        state's. They lag the true rates by about half a period and a period."""
        return self._measured

    def _read_sensors(self, duration: float) -> None:
        """Take this instant's sensor readings (after a reset: duration 0, rates given)."""
        z, zy = self.z, self.zy
        base_pos = z[OD].copy()
        body_pos = z[OD] + z[O] + self._encoder
        yaw = float(zy[OD])
        previous = self._measured
        base = np.empty((3, 2))
        body = np.empty((3, 2))
        base[0], body[0] = base_pos, body_pos
        if duration > 0.0:
            inv = 1.0 / duration
            base[1] = (base_pos - previous.base[0]) * inv
            body[1] = (body_pos - previous.body[0]) * inv
            base[2] = (base[1] - previous.base[1]) * inv
            body[2] = (body[1] - previous.body[1]) * inv
            rate = (yaw - previous.yaw) * inv
        else:
            base[1:], body[1:] = previous.base[1:], previous.body[1:]
            rate = previous.yaw_rate
        self._measured = RobotState(base=base, body=body, yaw=yaw, yaw_rate=rate)

    def truth(self) -> PlantState:
        """The true state; positions tilted (horizontal projections) while the robot tips."""
        p, z = self.p, self.z
        _, base_acc, body_acc = self._accelerations()
        force = self.push_force(self.time)
        base = np.empty((3, 2))
        body = np.empty((3, 2))
        base[0] = z[B]
        base[1] = 0.0 if self.fallen else (1.0 - p.slip) * z[W] + z[N0]
        base[2] = base_acc
        body[0] = z[B] + z[O]
        body[1] = base[1] + z[OV]
        body[2] = base_acc + body_acc
        cop = z[B] + cop_offset(p, z[O], base_acc, body_acc, force)
        if self.tilt_edge >= 0:
            normal = triangle_edge_normals(float(self.zy[B]))[self.tilt_edge]
            base += self._tilt_offsets(-p.r, p.l, normal)
            u_c = float(normal @ z[O]) - p.r
            body += self._tilt_offsets(u_c, p.h, normal)
        return PlantState(
            time=self.time,
            base=base,
            body=body,
            yaw=float(self.zy[B]),
            yaw_rate=float(self.zy[W]),
            cop=cop,
            push_force=force,
            tilt=self.tilt,
            tilt_edge=self.tilt_edge,
            fallen=self.fallen,
        )

    # ----------------------------------------------------------------- internals

    def _draw(self, std: float) -> np.ndarray:
        return self.rng.normal(0.0, std, 2) if std > 0.0 else np.zeros(2)

    def _discretisation(self, n: int, h: float) -> _Discretisation:
        key = (n, round(h, 12))
        if key not in self._cache:
            self._cache[key] = _Discretisation(self.p, n, h)
        return self._cache[key]

    def _push_samples(self, times: np.ndarray) -> np.ndarray:
        """Push force (N) held over each internal step, from its value at the step's start."""
        out = np.zeros((len(times), 2))
        eps = 1e-9  # s: times are sums of periods; a push at 0.52 s starts at 0.52 s
        for push in self.pushes:
            active = (times >= push.start - eps) & (times < push.start + push.duration - eps)
            if active.any():
                out[active] += push.force
        return out

    def _fast(self, disc: _Discretisation, pushes: np.ndarray) -> int:
        """The period's linear states as one product, the tilt integrated along them.

        Exact as long as no limit is active: the linear states do not depend on the tilt.
        Returns the first internal step that needs :meth:`_stepped` (a limit is active
        there), ``n`` when none does; the state is then advanced to that step's start.
        """
        p, n, rows = self.p, disc.n, disc.rows
        if disc.nominal[0] == WheelMode.FOLLOW:
            if p.a_max > 0.0 and (np.any(self.z[W] != p.wheel_gain * self.z[U0])):
                return 0
            self.z[W] = p.wheel_gain * self.z[U0]
        X = np.vstack([self.z[:REDUCED], pushes])
        Y = disc.period @ X
        first = n
        if p.a_max > 0.0:
            acc = Y[rows["wheel_acc"]]
            over = np.einsum("ij,ij->i", acc, acc) > p.a_max * p.a_max
            if over.any():
                first = int(np.argmax(over))
        if p.f_max > 0.0 and not p.rigid:
            over = (np.abs(Y[rows["servo"]]) > p.f_max).any(axis=1)
            if over[:first].any():
                first = int(np.argmax(over))
        yaw = disc.yaw_at_starts @ self.zy
        angles = yaw[:, None] + EDGE_ANGLES
        cos, sin = np.cos(angles), np.sin(angles)
        cop_rel = Y[rows["cop_rel"]]
        margins = cos * cop_rel[:, :1] + sin * cop_rel[:, 1:] - p.r  # (n, 3)
        self._note_cop(cop_rel[:first], yaw[:first])
        if self.tilt_edge >= 0 or bool((margins[:first] > 0.0).any()):
            fell_at = self._tilt_along(disc, Y, pushes, margins, cos, sin, first)
            if fell_at is not None:  # fallen inside the period: freeze from there
                self.z[:REDUCED] = disc.starts[fell_at + 1] @ X
                self.zy = disc.yaw_maps[fell_at + 1] @ self.zy
                self._fall_step(disc.h, pushes[fell_at], rotate=False)
                for i in range(fell_at + 1, n):
                    self._fall_step(disc.h, pushes[i])
                return n
        if first == n:
            self.z[:REDUCED] = Y[rows["final"]]
            self.zy = disc.yaw_final @ self.zy
            self._wheel_mode = disc.nominal[0]
            self._servo_modes = [disc.nominal[1]] * 2
            return n
        if first > 0:
            self.z[:REDUCED] = disc.starts[first] @ X
            self.zy = disc.yaw_maps[first] @ self.zy
        return first

    def _tilt_along(
        self,
        disc: _Discretisation,
        Y: np.ndarray,
        pushes: np.ndarray,
        margins: np.ndarray,
        cos: np.ndarray,
        sin: np.ndarray,
        stop: int,
    ) -> int | None:
        """Onset, RK4 tilt, landing and falling over internal steps ``0..stop-1``, the
        forcing read from the period's product ``Y``. Returns the internal step in which
        the robot fell, or None."""
        rows = disc.rows
        o, o_end = Y[rows["o"]], Y[rows["o_end"]]
        a, a_end = Y[rows["base_acc"]], Y[rows["base_acc_end"]]
        q, q_end = Y[rows["body_acc"]], Y[rows["body_acc_end"]]
        for i in range(stop):
            if self.tilt_edge < 0:
                edge = int(np.argmax(margins[i]))
                if not margins[i, edge] > 0.0:
                    continue
                self.tilt_edge, self.tilt, self.tilt_rate = edge, 0.0, 0.0
            normal = np.array([cos[i, self.tilt_edge], sin[i, self.tilt_edge]])
            f_n = float(pushes[i] @ normal)
            start = (float(o[i] @ normal), float(a[i] @ normal), float(q[i] @ normal), f_n)
            end = (
                float(o_end[i] @ normal),
                float(a_end[i] @ normal),
                float(q_end[i] @ normal),
                f_n,
            )
            self._tilt_step(disc.h, start, end)
            if self.fallen:
                return i
        return None

    def _modes(self, disc: _Discretisation, push: np.ndarray) -> None:
        """Decide the wheel and servo modes of the coming internal step (sets held states)."""
        p, z, h = self.p, self.z, disc.h
        z[F] = push
        wheel = disc.nominal[0]
        if wheel == WheelMode.LAG:
            acc = (p.wheel_gain * z[U0] - z[W]) / p.tau
            if p.a_max > 0.0 and float(acc @ acc) > p.a_max * p.a_max:
                wheel, z[WH] = WheelMode.HOLD, acc * (p.a_max / math.sqrt(float(acc @ acc)))
        else:  # tau = 0: the wheels follow the command, within the limit if any
            gain = p.wheel_gain
            target = gain * (z[U0] + z[U1] * h + z[U2] * h * h / 2.0)
            on = bool(np.all(np.abs(z[W] - gain * z[U0]) < 1e-12))
            if p.a_max <= 0.0:
                z[W] = gain * z[U0]
            elif not (on and gain * gain * float(z[U1] @ z[U1]) <= p.a_max * p.a_max):
                acc = (target - z[W]) / h
                size = math.sqrt(float(acc @ acc))
                wheel = WheelMode.HOLD
                z[WH] = acc * min(1.0, p.a_max / size) if size > 0 else 0.0
        self._wheel_mode = wheel
        modes = []
        for axis in range(2):
            servo = ServoMode.RIGID if p.rigid else ServoMode.SPRING
            if servo == ServoMode.SPRING and p.f_max > 0.0:
                force = p.k * (z[R, axis] - z[O, axis]) + p.d * (z[Q0, axis] - z[OV, axis])
                if abs(force) > p.f_max:
                    servo = ServoMode.FORCE
                    z[F, axis] = push[axis] + math.copysign(p.f_max, force)
            modes.append(servo)
        self._servo_modes = modes

    def _accelerations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wheel acceleration w', base acceleration b'' and offset acceleration o'' (2,)
        now, in the modes of the last internal step, under the push acting now (cached
        until the state changes)."""
        if self._acc_cache is None:
            self._acc_cache = self._compute_accelerations()
        return self._acc_cache

    def _compute_accelerations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.fallen:
            return np.zeros(2), np.zeros(2), np.zeros(2)
        p = self.p
        disc = self._discretisation(1, p.dt)
        z = self.z.copy()
        z[F] = self.push_force(self.time)
        for axis in range(2):
            if self._servo_modes[axis] == ServoMode.FORCE:
                force = p.k * (z[R, axis] - z[O, axis]) + p.d * (z[Q0, axis] - z[OV, axis])
                z[F, axis] += math.copysign(p.f_max, force)
        wheel_acc, base_acc, body_acc = self._derivatives(disc, z)
        return wheel_acc, base_acc, body_acc

    def _derivatives(
        self, disc: _Discretisation, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """w', b'', o'' (2,) of the state ``z`` (16, 2) in the current modes."""
        modes = self._servo_modes
        if modes[0] == modes[1]:
            G = disc.gen(self.p.slip, self._wheel_mode, modes[0])
            wheel_acc, body_acc = G[W] @ z, G[OV] @ z
        else:
            wheel_acc, body_acc = np.empty(2), np.empty(2)
            for axis in range(2):
                G = disc.gen(self.p.slip, self._wheel_mode, modes[axis])
                wheel_acc[axis] = G[W] @ z[:, axis]
                body_acc[axis] = G[OV] @ z[:, axis]
        return wheel_acc, (1.0 - self.p.slip) * wheel_acc + z[N1], body_acc

    def _stepped(self, disc: _Discretisation, pushes: np.ndarray, first: int) -> None:
        """Internal steps ``first..n-1`` one at a time: limits, tipping, landing, falling."""
        p, h = self.p, disc.h
        for i in range(first, disc.n):
            if self.fallen:
                self._fall_step(h, pushes[i])
                continue
            self._modes(disc, pushes[i])
            start = self._forcing(disc, pushes[i])
            yaw = float(self.zy[B])
            self._note_cop(start[3:4], np.array([yaw]))
            normals = triangle_edge_normals(yaw)
            if self.tilt_edge < 0:
                margins = normals @ start[3] - p.r
                if margins.max() > 0.0:
                    self.tilt_edge, self.tilt, self.tilt_rate = int(np.argmax(margins)), 0.0, 0.0
            # The linear states, exactly for this step's modes.
            z = self.z
            modes = self._servo_modes
            if modes[0] == modes[1]:
                z[:] = disc.phi(p.slip, self._wheel_mode, modes[0]) @ z
            else:
                for axis in range(2):
                    z[:, axis] = disc.phi(p.slip, self._wheel_mode, modes[axis]) @ z[:, axis]
            self.zy = disc.phi(0.0, disc.nominal[0], ServoMode.RIGID) @ self.zy
            if self.tilt_edge >= 0:
                normal = normals[self.tilt_edge]
                end = self._forcing(disc, pushes[i])
                s, e = start @ normal, end @ normal  # o, b'', o'', cop - b, F (along n)
                self._tilt_step(h, (s[0], s[1], s[2], s[4]), (e[0], e[1], e[2], e[4]))
                if self.fallen:
                    self._fall_step(h, pushes[i], rotate=False)

    def _forcing(self, disc: _Discretisation, push: np.ndarray) -> np.ndarray:
        """(5, 2): offset o, base acceleration b'', offset acceleration o'', CoP relative to
        the base and push (all at this instant, in this internal step's modes)."""
        p, z = self.p, self.z
        _, base_acc, body_acc = self._derivatives(disc, z)
        rel = cop_offset(p, z[O], base_acc, body_acc, push)
        return np.array([z[O], base_acc, body_acc, rel, push])

    def _tilt_rhs(self, psi: float, u_c: float, a_n: float, oacc_n: float, f_n: float) -> float:
        p = self.p
        cos, sin = math.cos(psi), math.sin(psi)
        u_b = -p.r
        zb = -u_b * sin + p.l * cos
        zc = -u_c * sin + p.h * cos
        gravity = p.g * (p.mb * (u_b * cos + p.l * sin) + p.mc * (u_c * cos + p.h * sin))
        inertia = p.mb * (u_b * u_b + p.l * p.l) + p.mc * (u_c * u_c + p.h * p.h)
        torque = gravity + f_n * zc - a_n * (p.mb * zb + p.mc * zc) - p.mc * p.h * oacc_n
        return torque / inertia

    def _tilt_step(self, h: float, start: tuple, end: tuple) -> None:
        """RK4 on the tilt over one internal step; ``start`` and ``end`` are (o_n, b''_n,
        o''_n, F_n) along the edge's normal, interpolated linearly in between."""
        r = self.p.r
        o0, a0, q0, f0 = start
        do, da, dq, df = end[0] - o0, end[1] - a0, end[2] - q0, end[3] - f0

        def f(frac: float, psi: float) -> float:
            return self._tilt_rhs(
                psi, o0 + frac * do - r, a0 + frac * da, q0 + frac * dq, f0 + frac * df
            )

        self._rk4(f, h)
        self._after_tilt(end[0] - r)

    def _rk4(self, f, h: float) -> None:
        y, v = self.tilt, self.tilt_rate
        k1y, k1v = v, f(0.0, y)
        k2y, k2v = v + h / 2 * k1v, f(0.5, y + h / 2 * k1y)
        k3y, k3v = v + h / 2 * k2v, f(0.5, y + h / 2 * k2y)
        k4y, k4v = v + h * k3v, f(1.0, y + h * k3y)
        self.tilt = y + h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
        self.tilt_rate = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self.tilt_acc = f(1.0, self.tilt)

    def _after_tilt(self, u_c: float) -> None:
        p = self.p
        if self.tilt <= 0.0 and not self.fallen:  # landing: inelastic
            self.tilt, self.tilt_rate, self.tilt_acc, self.tilt_edge = 0.0, 0.0, 0.0, -1
            return
        self.max_tilt = max(self.max_tilt, self.tilt)
        U = (p.mb * -p.r + p.mc * u_c) / p.M
        if U * math.cos(self.tilt) + p.Z * math.sin(self.tilt) > 0.0:
            self.fallen = True
        if self.fallen and self.tilt >= LYING_TILT:
            self.tilt, self.tilt_rate, self.tilt_acc = LYING_TILT, 0.0, 0.0

    def _fall_step(self, h: float, push: np.ndarray, rotate: bool = True) -> None:
        """A fallen robot: wheels stopped, body frozen, rotating about the edge to the floor
        (``rotate=False`` only freezes, for the step in which it fell)."""
        p, z = self.p, self.z
        z[W] = z[WH] = z[OV] = 0.0
        z[N0] = z[N1] = 0.0
        z[R] = z[O]
        self.zy[W] = 0.0
        self._wheel_mode = WheelMode.HOLD
        if not rotate or self.tilt_edge < 0 or self.tilt >= LYING_TILT:
            return
        normal = triangle_edge_normals(float(self.zy[B]))[self.tilt_edge]
        u_c = float(normal @ z[O]) - p.r
        f_n = float(normal @ push)
        self._rk4(lambda frac, psi: self._tilt_rhs(psi, u_c, 0.0, 0.0, f_n), h)
        self._after_tilt(u_c)

    def _tilt_offsets(self, u: float, height: float, normal: np.ndarray) -> np.ndarray:
        """(3, 2) change of position, velocity, acceleration of a point (u, height) of the
        tilted plane from the tilt (horizontal components)."""
        psi, rate, acc = self.tilt, self.tilt_rate, self.tilt_acc
        cos, sin = math.cos(psi), math.sin(psi)
        dpos = u * cos + height * sin - u
        dvel = (-u * sin + height * cos) * rate
        dacc = (-u * cos - height * sin) * rate * rate + (-u * sin + height * cos) * acc
        return np.outer([dpos, dvel, dacc], normal)
