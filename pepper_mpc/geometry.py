"""The support shapes of Fig. 3: triangle D, circle D', octagon D'' and rectangle H.

* D: the real support polygon, the triangle of the three wheel contacts. Here it is
  equilateral with inradius ``r`` (so D' is its inscribed circle), centred on the base CoM,
  one vertex at the back (Pepper has two front wheels and one rear wheel), turning with the
  base's yaw.
* D': the circle of radius ``r`` inscribed in D; it lies inside D whatever the yaw.
* D'': the octagon of eqs 28-31, in the *world's* axes, with ``r~ = r / sqrt(10)``:
  ``|x| <= 3r~, |y| <= 3r~, |x + y| <= 4r~, |x - y| <= 4r~``. Its vertices such as
  ``(3r~, r~)`` lie on D' (``9 + 1 = 10``); it is not a regular octagon.
* H: the rectangle of half sizes ``k^x, k^y`` bounding ``c - b`` (eqs 37-40). In the paper
  (fixed yaw) it is axis-aligned; in ``follow_path`` yaw mode it turns with the base.

All points are horizontal ``(x, y)`` in metres. Functions take arrays of shape ``(..., 2)``.
"""

from __future__ import annotations

import math

import numpy as np

#: Normals of the four double-sided octagon rows, in the order of eq 29 (x, y, x+y, x-y).
OCTAGON_NORMALS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])
OCTAGON_NORMALS.flags.writeable = False
#: Directions (rad, base frame) of the wheel contacts, D's vertices: the two front wheels
#: at -60 and 60 deg, the rear wheel at 180 deg. The one place these angles are written.
WHEEL_ANGLES = np.radians([-60.0, 60.0, 180.0])
WHEEL_ANGLES.flags.writeable = False
#: Directions (rad, base frame) of the outward normals of D's edges: edge 0 the front edge
#: (between the front wheels), edges 1 and 2 the left-rear and right-rear edges.
EDGE_ANGLES = np.radians([0.0, 120.0, 240.0])
EDGE_ANGLES.flags.writeable = False
#: Those normals (3, 2) in the base frame.
EDGE_NORMALS = np.stack([np.cos(EDGE_ANGLES), np.sin(EDGE_ANGLES)], axis=1)
EDGE_NORMALS.flags.writeable = False


def octagon_half_widths(r: float) -> np.ndarray:
    """Bounds of the four octagon rows: ``[3r~, 3r~, 4r~, 4r~]`` with ``r~ = r/sqrt(10)``."""
    rt = r / math.sqrt(10.0)
    return np.array([3 * rt, 3 * rt, 4 * rt, 4 * rt])


def octagon_ratio(p_rel: np.ndarray, r: float) -> np.ndarray:
    """How far ``p_rel`` (CoP minus base, world axes) uses D'': 1 on its boundary.

    ``max(|x|/3r~, |y|/3r~, |x+y|/4r~, |x-y|/4r~)``; shape ``p_rel.shape[:-1]``.
    """
    p_rel = np.asarray(p_rel, dtype=float)
    rows = np.abs(p_rel @ OCTAGON_NORMALS.T) / octagon_half_widths(r)
    return rows.max(axis=-1)


def octagon_vertices(r: float) -> np.ndarray:
    """The eight vertices of D'' in counter-clockwise order, shape (8, 2)."""
    rt = r / math.sqrt(10.0)
    return rt * np.array(
        [[3, -1], [3, 1], [1, 3], [-1, 3], [-3, 1], [-3, -1], [-1, -3], [1, -3]], dtype=float
    )


def rotation(yaw: float) -> np.ndarray:
    """2-D rotation matrix of angle ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def triangle_vertices(center: np.ndarray, yaw: float, r: float) -> np.ndarray:
    """Vertices of D in the world (counter-clockwise), shape (3, 2).

    The circumradius of an equilateral triangle is twice its inradius. In the base frame the
    vertices are at angles 60 deg and -60 deg (front wheels) and 180 deg (rear wheel).
    """
    local = 2.0 * r * np.stack([np.cos(WHEEL_ANGLES), np.sin(WHEEL_ANGLES)], axis=1)
    return np.asarray(center, dtype=float) + local @ rotation(yaw).T


def triangle_edge_normals(yaw: float) -> np.ndarray:
    """Outward unit normals of D's edges in the world, shape (3, 2), at distance r from b.

    Edge 0 is the front edge (between the front wheels), edges 1 and 2 the left-rear and
    right-rear edges; each normal points away from the opposite vertex.
    """
    angles = EDGE_ANGLES + yaw
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def support_margin(
    point: np.ndarray, center: np.ndarray, yaw: float | np.ndarray, r: float
) -> np.ndarray:
    """Signed distance (m) from ``point`` to the boundary of D: positive inside.

    Inside, it is the distance to the nearest edge; outside, minus the Euclidean distance to
    the triangle. Broadcasts over leading axes of ``point``, ``center`` and ``yaw``.
    """
    point = np.asarray(point, dtype=float)
    center = np.asarray(center, dtype=float)
    yaw = np.asarray(yaw, dtype=float)
    d = point - center
    # Express d in the base frame.
    c, s = np.cos(yaw), np.sin(yaw)
    local = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
    edge = r - local @ EDGE_NORMALS.T  # distance inside each edge's half plane
    inside = edge.min(axis=-1)
    # Outside: distance to the nearest point of the triangle.
    verts = 2.0 * r * np.stack([np.cos(WHEEL_ANGLES), np.sin(WHEEL_ANGLES)], axis=1)
    best = np.full(local.shape[:-1], np.inf)
    for i in range(3):
        a, b = verts[i], verts[(i + 1) % 3]
        ab = b - a
        t = np.clip(((local - a) @ ab) / (ab @ ab), 0.0, 1.0)
        nearest = a + t[..., None] * ab
        best = np.minimum(best, np.linalg.norm(local - nearest, axis=-1))
    return np.where(inside >= 0.0, inside, -best)


def rectangle_vertices(center: np.ndarray, yaw: float, kx: float, ky: float) -> np.ndarray:
    """Corners of H (half sizes kx, ky) centred on ``center``, turned by ``yaw``, shape (4, 2)."""
    local = np.array([[kx, ky], [-kx, ky], [-kx, -ky], [kx, -ky]])
    return np.asarray(center, dtype=float) + local @ rotation(yaw).T


def circle_points(center: np.ndarray, r: float, count: int = 64) -> np.ndarray:
    """Points of the circle D' (closed: first point repeated), shape (count + 1, 2)."""
    angles = np.linspace(0.0, 2.0 * math.pi, count + 1)
    return np.asarray(center, dtype=float) + r * np.stack([np.cos(angles), np.sin(angles)], 1)
