"""The two point-mass model of Pepper (eqs 1-6).

Per horizontal axis, each mass has the state ``(x, x', x'')`` and is driven by its jerk,
constant over a period ``T`` (eq 6). The CoP on flat ground (eq 4) is

    p = (m_b g b + m_c g c - m_b l b'' - m_c h c'') / (M g),      M = m_b + m_c.

With ``c == b`` at all times (the 1-mass model of Fig. 7, eq 5 with the combined height)
the robot is one point mass at height ``h_eff = (m_b l + m_c h) / M`` and ``p = b - h_eff b''/g``.

States are arrays of shape ``(3, 2)``: rows position (m), velocity (m/s), acceleration
(m/s^2); columns x, y (world axes).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .config import RobotConfig


def transition(T: float) -> tuple[np.ndarray, np.ndarray]:
    """Matrices of eq 6: ``s_k = A s_{k-1} + B j_{k-1}`` for one axis, A (3, 3), B (3,)."""
    A = np.array([[1.0, T, T * T / 2.0], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    B = np.array([T**3 / 6.0, T * T / 2.0, T])
    return A, B


def integrate(state: np.ndarray, jerk: np.ndarray, tau: float) -> np.ndarray:
    """Exact state after ``tau`` seconds of constant ``jerk`` (2,) from ``state`` (3, 2)."""
    A, B = transition(tau)
    return A @ state + np.outer(B, jerk)


def cop(
    base: np.ndarray,
    base_acc: np.ndarray,
    body: np.ndarray,
    body_acc: np.ndarray,
    robot: RobotConfig,
) -> np.ndarray:
    """CoP of eq 4 from positions and accelerations of b and c, shapes (..., 2)."""
    g, mb, mc = robot.gravity, robot.base_mass, robot.body_mass
    num = mb * (g * base - robot.base_height * base_acc) + mc * (
        g * body - robot.body_height * body_acc
    )
    return num / (robot.total_mass * g)


@dataclass(frozen=True)
class RobotState:
    """What the controller needs of the robot at the start of a period.

    Attributes:
        base: (3, 2) position, velocity, acceleration of the base CoM b, world axes.
        body: (3, 2) the same for the upper-body CoM c.
        yaw: base heading (rad).
        yaw_rate: its rate (rad/s).
    """

    base: np.ndarray
    body: np.ndarray
    yaw: float = 0.0
    yaw_rate: float = 0.0

    @staticmethod
    def at_rest(position: np.ndarray, yaw: float = 0.0) -> RobotState:
        """At rest at ``position`` (2,), upper body straight above the base."""
        base = np.zeros((3, 2))
        base[0] = position
        return RobotState(base=base, body=base.copy(), yaw=yaw)

    def replace(self, **changes) -> RobotState:
        return dataclasses.replace(self, **changes)

    def is_finite(self) -> bool:
        return bool(
            np.isfinite(self.base).all()
            and np.isfinite(self.body).all()
            and np.isfinite(self.yaw)
            and np.isfinite(self.yaw_rate)
        )

    def cop(self, robot: RobotConfig) -> np.ndarray:
        """CoP of eq 4 for this state (2,)."""
        return cop(self.base[0], self.base[2], self.body[0], self.body[2], robot)


@dataclass(frozen=True)
class Command:
    """What the controller sends for one period: eq 6 integrated into velocity commands.

    The wheels and joints are velocity-controlled. The command is the *velocity profile*
    over the period, ``v(tau) = v0 + a0 tau + j tau^2 / 2`` for ``0 <= tau <= T``, where
    ``v0, a0`` are the velocity and acceleration of the state the controller planned from
    and ``j`` the first jerk of its plan (not the end value held). The kinematic simulator
    integrates the jerk exactly, which is the same motion; the dynamic simulator feeds the
    profile to its velocity servos.

    *Feed-forward* (``controller.wheel_lag_compensation`` tau_c, ``wheel_gain_compensation``
    e_c, both 0 by default): a first-order wheel velocity loop ``w' = ((1 - e) u - w) / tau``
    follows ``u = (v + tau a) / (1 - e)`` exactly when ``tau = tau_c`` and ``e = e_c`` (then
    ``w = v`` whenever it starts equal), so the wheels are sent that instead of ``v`` (and the
    same for the yaw rate). It assumes such a loop; the joints are sent the planned offset
    velocity unchanged. :meth:`wheel_profile` gives the polynomial sent to the wheels.

    Attributes:
        duration: T (s).
        base_start, body_start: (3, 2) states the profile starts from.
        base_jerk, body_jerk: (2,) jerks (m/s^3).
        yaw_rate: yaw rate at tau = 0 (rad/s); yaw_acceleration constant over the period.
        lag_compensation, gain_compensation: tau_c (s) and e_c of the feed-forward.
    """

    duration: float
    base_start: np.ndarray
    body_start: np.ndarray
    base_jerk: np.ndarray
    body_jerk: np.ndarray
    yaw_rate: float = 0.0
    yaw_acceleration: float = 0.0
    lag_compensation: float = 0.0
    gain_compensation: float = 0.0

    @property
    def compensated(self) -> bool:
        return self.lag_compensation != 0.0 or self.gain_compensation != 0.0

    def wheel_profile(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The wheel velocity command ``u`` and its first two derivatives at tau = 0, each
        (2,): ``u = (v + tau_c a) / (1 - e_c)`` with ``v, a`` the planned base velocity and
        acceleration; ``(v0, a0, j)`` without feed-forward."""
        s, j = self.base_start, self.base_jerk
        if not self.compensated:
            return s[1], s[2], j
        tc, g = self.lag_compensation, 1.0 / (1.0 - self.gain_compensation)
        return g * (s[1] + tc * s[2]), g * (s[2] + tc * j), g * j

    def yaw_rate_profile(self) -> tuple[float, float]:
        """The yaw rate command and its slope at tau = 0 (the same feed-forward)."""
        if not self.compensated:
            return self.yaw_rate, self.yaw_acceleration
        tc, g = self.lag_compensation, 1.0 / (1.0 - self.gain_compensation)
        return g * (self.yaw_rate + tc * self.yaw_acceleration), g * self.yaw_acceleration

    def base_velocity(self, tau: float) -> np.ndarray:
        s = self.base_start
        return s[1] + s[2] * tau + self.base_jerk * tau * tau / 2.0

    def body_velocity(self, tau: float) -> np.ndarray:
        s = self.body_start
        return s[1] + s[2] * tau + self.body_jerk * tau * tau / 2.0

    def yaw_rate_at(self, tau: float) -> float:
        return self.yaw_rate + self.yaw_acceleration * tau

    def base_end(self) -> np.ndarray:
        """Planned base state at the end of the period (3, 2)."""
        return integrate(self.base_start, self.base_jerk, self.duration)

    def body_end(self) -> np.ndarray:
        return integrate(self.body_start, self.body_jerk, self.duration)
