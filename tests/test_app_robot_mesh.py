"""The stylised Pepper (app/robot_mesh.py): its parts, its lean and its tilt about an edge.

Poses are checked against hand calculations (rotations written out below); tolerance 1e-12.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from app.robot_mesh import PIVOT_HEIGHT, pepper_parts, quat_rotate, robot_pose

Z = np.array([0.0, 0.0, 1.0])


def test_parts_are_closed_meshes_of_a_robot_sized_robot() -> None:
    parts = pepper_parts()
    names = {p.name for p in parts}
    assert {"base", "leg", "torso", "head", "tablet", "wheel0"} <= names
    top = 0.0
    for part in parts:
        mesh = trimesh.Trimesh(part.vertices, part.faces)
        assert mesh.is_watertight, part.name
        z = part.vertices[:, 2] + (PIVOT_HEIGHT if part.group == "upper" else 0.0)
        assert z.min() >= -1e-6, part.name  # nothing below the floor
        top = max(top, float(z.max()))
    assert 1.1 < top < 1.4  # Pepper is about 1.2 m tall


def test_upright_pose_and_yaw() -> None:
    pose = robot_pose(np.array([1.0, 2.0]), math.pi / 2, np.array([1.0, 2.0]), 0.73, 0.09)
    np.testing.assert_allclose(pose.position, [1.0, 2.0, 0.0])
    # Yaw pi/2 turns the robot's x axis onto the world's y axis.
    np.testing.assert_allclose(
        quat_rotate(pose.wxyz, np.array([1.0, 0.0, 0.0])), [0, 1, 0], atol=1e-12
    )
    np.testing.assert_allclose(pose.upper_wxyz, [1, 0, 0, 0])


def test_lean_puts_the_body_com_above_c() -> None:
    h, d = 0.73, 0.06
    for yaw in (0.0, 0.7):
        pose = robot_pose(np.zeros(2), yaw, np.array([0.0, d]), h, 0.09)
        # The point of the upper group at height h (distance h - pivot on its axis), in the
        # world: rotate by the lean, then by the yaw.
        axis_point = quat_rotate(pose.upper_wxyz, (h - PIVOT_HEIGHT) * Z)
        world = quat_rotate(pose.wxyz, axis_point)
        np.testing.assert_allclose(world[:2], [0.0, d], atol=1e-12)


def test_tilt_about_the_front_edge() -> None:
    r = 0.09
    # Edge 0 (front) has outward normal +x at yaw 0. Lying (tilt pi/2): the robot frame's
    # origin turned a quarter turn about the edge line x = r, z = 0: from (0, 0, 0) to
    # (r, 0, r); the robot's up axis now points along +x.
    pose = robot_pose(np.zeros(2), 0.0, np.zeros(2), 0.73, r, tilt=math.pi / 2, tilt_edge=0)
    np.testing.assert_allclose(pose.position, [r, 0.0, r], atol=1e-12)
    np.testing.assert_allclose(quat_rotate(pose.wxyz, Z), [1.0, 0.0, 0.0], atol=1e-12)
    # A small tilt: the origin moves by r (1 - cos psi) along n and r sin psi up.
    psi = 0.2
    pose = robot_pose(np.zeros(2), 0.0, np.zeros(2), 0.73, r, tilt=psi, tilt_edge=0)
    np.testing.assert_allclose(
        pose.position, [r * (1 - math.cos(psi)), 0.0, r * math.sin(psi)], atol=1e-12
    )


@pytest.mark.parametrize("edge", [1, 2])
def test_tilt_about_the_rear_edges_goes_outward(edge: int) -> None:
    pose = robot_pose(np.zeros(2), 0.3, np.zeros(2), 0.73, 0.09, tilt=0.5, tilt_edge=edge)
    up = quat_rotate(pose.wxyz, Z)
    normal = np.array(
        [math.cos(0.3 + edge * 2 * math.pi / 3), math.sin(0.3 + edge * 2 * math.pi / 3)]
    )
    assert up[:2] @ normal == pytest.approx(math.sin(0.5), abs=1e-12)
    assert up[2] == pytest.approx(math.cos(0.5), abs=1e-12)
