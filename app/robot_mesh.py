"""A stylised Pepper built with trimesh (no GUI here; the poses are in :mod:`app.pose`).

The robot is two rigid groups in its own frame (x forward, y left, z up, origin on the ground
under the base CoM ``b``):

* ``lower``: the rounded-triangle base skirt and its three omni wheels, fixed to the base;
* ``upper``: leg, torso with its tablet, arms, neck and head. It turns about a pivot on top of
  the base (``PIVOT_HEIGHT``) so that the point of the group at the upper-body CoM height
  ``h`` sits above ``c``: the torso leans by ``asin(|c - b| / (h - PIVOT_HEIGHT))``.

On the dynamic plant a tipping robot turns about the edge of the wheel triangle D it tips
over (``geometry.triangle_edge_normals``). Sizes are metres; Pepper is about 1.2 m tall with a
42 cm base (paper, Sec. I). Quaternions are ``(w, x, y, z)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from pepper_mpc.geometry import WHEEL_ANGLES

from .pose import (  # noqa: F401 - re-exported
    PIVOT_HEIGHT,
    RobotPose,
    quat_about,
    quat_rotate,
    robot_pose,
)

WHITE = (236, 238, 242)
GREY = (70, 74, 84)
SCREEN = (36, 48, 72)
EYE = (70, 170, 255)


@dataclass(frozen=True)
class Part:
    """One coloured piece of the robot: vertices (V, 3) m in its group's frame, faces (F, 3)."""

    name: str
    group: str  # "lower" (fixed to the base) or "upper" (leans about the pivot)
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int]


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def _ring(center_xy: np.ndarray, radius: float, z: float, count: int = 24) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
    return np.column_stack(
        [center_xy[0] + radius * np.cos(a), center_xy[1] + radius * np.sin(a), np.full(count, z)]
    )


def _frustum(z0: float, r0: float, z1: float, r1: float, sx: float = 1.0) -> trimesh.Trimesh:
    """A truncated cone along z (x scaled by ``sx`` for an elliptic section)."""
    pts = np.vstack([_ring(np.zeros(2), r0, z0), _ring(np.zeros(2), r1, z1)])
    pts[:, 0] *= sx
    return _hull(pts)


def _ellipsoid(
    center: tuple[float, float, float], radii: tuple[float, float, float]
) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    mesh.apply_scale(radii)
    mesh.apply_translation(center)
    return mesh


def _capsule(
    start: tuple[float, float, float], end: tuple[float, float, float], radius: float
) -> trimesh.Trimesh:
    """A capsule from ``start`` to ``end``, as the hull of two spheres."""
    s = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    return _hull(np.vstack([s.vertices + start, s.vertices + end]))


def pepper_parts(wheel_radius_from_center: float = 0.18) -> list[Part]:
    """The stylised Pepper as coloured parts.

    Args:
        wheel_radius_from_center: distance (m) of the wheels from b; the default 0.18 m is the
            circumradius of D for the default ``r = 0.09 m`` (twice the inradius).
    """
    wr = wheel_radius_from_center
    wheel_angles = WHEEL_ANGLES
    corners = wr * 0.72 * np.column_stack([np.cos(wheel_angles), np.sin(wheel_angles)])
    # Base skirt: rounded triangle, wide at the floor and narrowing to the knee.
    skirt_pts = np.vstack(
        [_ring(c, 0.11, 0.035) for c in corners]
        + [_ring(c * 0.55, 0.085, PIVOT_HEIGHT - 0.02) for c in corners]
    )
    parts = [Part("base", "lower", *_arrays(_hull(skirt_pts)), WHITE)]
    bumper = np.vstack(
        [_ring(c, 0.114, 0.012) for c in corners] + [_ring(c, 0.114, 0.05) for c in corners]
    )
    parts.append(Part("bumper", "lower", *_arrays(_hull(bumper)), GREY))
    for i, a in enumerate(wheel_angles):
        wheel = trimesh.creation.icosphere(subdivisions=2, radius=0.045)
        wheel.apply_translation((wr * math.cos(a) * 0.85, wr * math.sin(a) * 0.85, 0.045))
        parts.append(Part(f"wheel{i}", "lower", *_arrays(wheel), GREY))

    # The upper group, in the pivot's frame (z measured from the pivot).
    upper = [
        ("knee", _ellipsoid((0.0, 0.0, 0.0), (0.085, 0.095, 0.06)), GREY),
        ("leg", _frustum(0.0, 0.095, 0.36, 0.075, sx=0.85), WHITE),
        ("hip", _ellipsoid((0.0, 0.0, 0.38), (0.09, 0.12, 0.06)), GREY),
        (
            "torso",
            _hull(
                np.vstack(
                    [
                        _ring(np.zeros(2), 0.11, 0.40) * [1.0, 1.25, 1.0],
                        _ring(np.zeros(2), 0.13, 0.60) * [1.0, 1.25, 1.0],
                        _ring(np.zeros(2), 0.10, 0.72) * [1.0, 1.4, 1.0],
                    ]
                )
            ),
            WHITE,
        ),
        ("tablet", trimesh.creation.box(extents=(0.02, 0.2, 0.14)), SCREEN),
        ("neck", _frustum(0.70, 0.045, 0.78, 0.04), GREY),
        ("head", _ellipsoid((0.0, 0.0, 0.87), (0.115, 0.125, 0.12)), WHITE),
        ("eye_l", _ellipsoid((0.105, 0.042, 0.885), (0.012, 0.022, 0.022)), EYE),
        ("eye_r", _ellipsoid((0.105, -0.042, 0.885), (0.012, 0.022, 0.022)), EYE),
    ]
    upper[4][1].apply_translation((0.135, 0.0, 0.55))
    for side, y in (("l", 1.0), ("r", -1.0)):
        upper.append(
            (f"shoulder_{side}", _ellipsoid((0.0, y * 0.2, 0.68), (0.05, 0.05, 0.05)), WHITE)
        )
        upper.append(
            (f"arm_{side}", _capsule((0.0, y * 0.21, 0.66), (0.06, y * 0.23, 0.46), 0.038), WHITE)
        )
        upper.append(
            (
                f"forearm_{side}",
                _capsule((0.06, y * 0.23, 0.46), (0.16, y * 0.2, 0.36), 0.032),
                WHITE,
            )
        )
        upper.append(
            (f"hand_{side}", _ellipsoid((0.18, y * 0.19, 0.34), (0.03, 0.02, 0.035)), GREY)
        )
    for name, mesh, color in upper:
        parts.append(Part(name, "upper", *_arrays(mesh), color))
    return parts


def _arrays(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return (np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
