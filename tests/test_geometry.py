"""Shapes of Fig. 3 against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pepper_mpc.geometry import (
    octagon_half_widths,
    octagon_ratio,
    octagon_vertices,
    rectangle_vertices,
    support_margin,
    triangle_edge_normals,
    triangle_vertices,
)


def test_octagon_vertices_lie_on_the_circle_and_on_the_rows() -> None:
    r = 0.09
    verts = octagon_vertices(r)
    np.testing.assert_allclose(np.linalg.norm(verts, axis=1), r)  # 9 + 1 = 10
    np.testing.assert_allclose(octagon_ratio(verts, r), 1.0)
    rt = r / math.sqrt(10)
    np.testing.assert_allclose(octagon_half_widths(r), [3 * rt, 3 * rt, 4 * rt, 4 * rt])
    assert octagon_ratio(np.array([0.0, 0.0]), r) == 0.0


@pytest.mark.parametrize("yaw", [0.0, 0.4, 2.0, -1.3])
def test_triangle_has_inradius_r_and_a_rear_vertex(yaw: float) -> None:
    r = 0.1
    v = triangle_vertices(np.zeros(2), yaw, r)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 2 * r)  # circumradius = 2 r
    sides = np.linalg.norm(v - np.roll(v, 1, axis=0), axis=1)
    np.testing.assert_allclose(sides, 2 * math.sqrt(3) * r)
    rear = v[2]
    np.testing.assert_allclose(rear, 2 * r * np.array([-math.cos(yaw), -math.sin(yaw)]), atol=1e-12)
    # Each edge lies at distance r along its outward normal.
    for n in triangle_edge_normals(yaw):
        assert np.max(v @ n) == pytest.approx(r)


def test_support_margin_inside_outside_and_corners() -> None:
    r = 0.1
    c = np.zeros(2)
    assert support_margin(c, c, 0.0, r) == pytest.approx(r)
    assert support_margin(np.array([0.05, 0.0]), c, 0.0, r) == pytest.approx(0.05)
    assert support_margin(np.array([0.13, 0.0]), c, 0.0, r) == pytest.approx(-0.03)
    # Beyond the rear vertex (-2r, 0), the distance is to the vertex itself.
    assert support_margin(np.array([-0.25, 0.0]), c, 0.0, r) == pytest.approx(-0.05)
    # D' lies inside D for any yaw: points on the circle have margin >= 0.
    angles = np.linspace(0, 2 * np.pi, 50)
    circle = r * np.stack([np.cos(angles), np.sin(angles)], 1)
    for yaw in (0.0, 0.3, 1.0):
        assert np.all(support_margin(circle, c, yaw, r) >= -1e-12)


def test_rectangle_turns_with_yaw() -> None:
    v = rectangle_vertices(np.array([1.0, 2.0]), math.pi / 2, 0.2, 0.1)
    np.testing.assert_allclose(v[0], [1.0 - 0.1, 2.0 + 0.2])
