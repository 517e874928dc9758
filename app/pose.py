"""Where to draw the robot: quaternions and the pose of the stylised Pepper (no trimesh).

The scene moves two frames per robot: the robot frame (yaw, and the tilt about an edge of D
when the dynamic plant tips) and the upper group turned about the pivot so that the body's
mass point c sits on its axis. :func:`robot_pose` computes both from the plant's state; the
meshes themselves are in :mod:`app.robot_mesh`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pepper_mpc.geometry import triangle_edge_normals

#: Height (m) of the joint about which the upper group leans (top of the base skirt).
PIVOT_HEIGHT = 0.27
#: Largest drawn lean (rad); the model's H keeps c - b far below this.
MAX_LEAN = math.radians(40.0)


def quat_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Quaternion (4,) of a turn by ``angle`` (rad) about ``axis`` (3,); identity if axis is 0."""
    axis = np.asarray(axis, dtype=float)
    n = float(np.linalg.norm(axis))
    if n < 1e-12 or angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = angle / 2.0
    return np.concatenate([[math.cos(half)], math.sin(half) * axis / n])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate the vector ``v`` (3,) by the unit quaternion ``q``."""
    qv = np.concatenate([[0.0], v])
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    return quat_mul(quat_mul(q, qv), conj)[1:]


@dataclass(frozen=True)
class RobotPose:
    """Where to draw the robot: the base frame in the world and the lean of the upper group.

    Attributes:
        position: (3,) origin of the robot frame in the world (m).
        wxyz: (4,) orientation of the robot frame (yaw, and the tilt about an edge of D).
        upper_wxyz: (4,) orientation of the upper group relative to the robot frame.
        pivot: (3,) position of the pivot in the robot frame (m).
    """

    position: np.ndarray
    wxyz: np.ndarray
    upper_wxyz: np.ndarray
    pivot: np.ndarray


def robot_pose(
    base: np.ndarray,
    yaw: float,
    body: np.ndarray,
    body_height: float,
    support_radius: float,
    tilt: float = 0.0,
    tilt_edge: int = -1,
) -> RobotPose:
    """Pose of the drawn robot.

    Args:
        base: (2,) b in the world (m). body: (2,) c in the world (m).
        yaw: heading of the base (rad).
        body_height: h, height of c (m).
        support_radius: r, inradius of D (m): the tipping edge lies at r from b.
        tilt: angle (rad) the base has turned about edge ``tilt_edge`` of D (-1: none).
    """
    yaw_q = quat_about(np.array([0.0, 0.0, 1.0]), yaw)
    position = np.array([base[0], base[1], 0.0])
    wxyz = yaw_q
    if tilt_edge >= 0 and tilt != 0.0:
        n = triangle_edge_normals(yaw)[tilt_edge]
        normal = np.array([n[0], n[1], 0.0])
        axis = np.cross([0.0, 0.0, 1.0], normal)  # turning about it moves the top along n
        turn = quat_about(axis, tilt)
        edge_point = position + support_radius * normal
        position = edge_point + quat_rotate(turn, position - edge_point)
        wxyz = quat_mul(turn, yaw_q)
    # Lean: the offset c - b in the base frame, turned into an angle about the pivot.
    d = np.asarray(body, dtype=float) - np.asarray(base, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], 0.0])
    arm = max(body_height - PIVOT_HEIGHT, 1e-3)
    lean = math.asin(min(1.0, float(np.linalg.norm(local)) / arm))
    upper = quat_about(np.cross([0.0, 0.0, 1.0], local), min(lean, MAX_LEAN))
    return RobotPose(position, wxyz, upper, np.array([0.0, 0.0, PIVOT_HEIGHT]))
