"""Yaw of the base: an extension of the paper (which keeps the yaw fixed).

``controller.yaw: fixed`` (the paper) holds the heading the run started with.
``controller.yaw: follow_path`` turns the base toward the direction of the reference
velocity, within ``limits.yaw_rate`` and ``limits.yaw_acceleration``. The yaw is planned
*before* the QP, over the same horizon, by a rate- and acceleration-limited tracker
(bang-bang with a braking curve, constant acceleration over each period). The planned yaw
is then known, so H's rows turned with the base stay linear (``qp.MPCProblem.turned``).
The octagon D'' stays in world axes, so the balance constraint does not depend on the yaw.
"""

from __future__ import annotations

import math

import numpy as np


def wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def desired_headings(velocities: np.ndarray, current: float, min_speed: float = 1e-3) -> np.ndarray:
    """Heading of each reference velocity (N, 2), unwrapped to stay continuous from
    ``current``; where the reference stops, the previous heading is kept."""
    out = np.empty(len(velocities))
    last = current
    for i, (vx, vy) in enumerate(velocities):
        if math.hypot(vx, vy) > min_speed:
            last = last + wrap(math.atan2(vy, vx) - last)
        out[i] = last
    return out


def _held(yaw: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The plan of a heading already held with zero rate: the yaw stays, no acceleration.

    This is what the loop of :func:`plan_yaw` computes then, exactly (zero error and zero
    rate give brake = 0, since sqrt(T*T/4) == T/2 in IEEE arithmetic, so target = acc =
    new_rate = 0), without its n Python iterations: every period of ``fixed`` mode once the
    heading is held takes this path.
    """
    return np.full(n, float(yaw)), np.zeros(n)


def plan_yaw_to(
    yaw: float, rate: float, target: float, n: int, T: float, rate_max: float, acc_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`plan_yaw` toward the constant heading ``target`` over ``n`` samples (the
    ``fixed`` mode), without building the desired headings when it is already held."""
    if rate == 0.0 and yaw == target:
        return _held(yaw, n)
    return plan_yaw(yaw, rate, np.full(n, target), T, rate_max, acc_max)


def plan_yaw(
    yaw: float, rate: float, desired: np.ndarray, T: float, rate_max: float, acc_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Yaw (N,) and yaw acceleration (N,) over the horizon toward ``desired`` (N,).

    Each period aims at the end rate ``v`` from which braking at ``acc_max`` stops exactly
    on the heading: with ``e`` the error left after this period's first half,
    ``v^2 / (2 a) + T v / 2 = e``, so ``v = a (sqrt(T^2/4 + 2|e|/a) - T/2)``, capped by
    ``2|e|/T`` and ``rate_max``; the acceleration is clipped to ``acc_max``. Yaw and rate
    then follow exactly (constant acceleration over T). Discrete steps leave a residual
    wobble below 1e-3 rad near the target.
    """
    n = len(desired)
    if rate == 0.0 and bool((desired == yaw).all()):
        return _held(yaw, n)
    yaws, accs = np.empty(n), np.empty(n)
    for i in range(n):
        err = desired[i] - yaw - T * rate / 2.0
        brake = acc_max * (math.sqrt(T * T / 4.0 + 2.0 * abs(err) / acc_max) - T / 2.0)
        target = math.copysign(min(rate_max, brake, 2.0 * abs(err) / T), err)
        acc = min(acc_max, max(-acc_max, (target - rate) / T))
        new_rate = min(rate_max, max(-rate_max, rate + acc * T))
        acc = (new_rate - rate) / T
        yaw += T * (rate + new_rate) / 2.0
        rate = new_rate
        yaws[i], accs[i] = yaw, acc
    return yaws, accs
