"""The paper's reported behaviours (docs/MATH_NOTES.md) that hold on a kinematic plant.

Every scenario with every paper preset stays within the constraints; then one test per
claim of Section IV, each measured on the run's own rows.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc.geometry import octagon_ratio

KINEMATIC = ["sim.kind=kinematic"]


@functools.cache
def run(preset: str, scenario: str, *overrides: str, duration: float | None = None):
    cfg = pm.with_overrides(pm.resolve_preset(preset), list(KINEMATIC + list(overrides)))
    return pm.simulate(cfg, pm.Scenario.named(scenario), duration)


def offsets(log, a: str, b: str) -> np.ndarray:
    c = log.columns
    return np.stack([c[f"{a}_x"] - c[f"{b}_x"], c[f"{a}_y"] - c[f"{b}_y"]], axis=1)


@pytest.mark.parametrize("preset", ["paper_set1", "paper_set2", "paper_one_mass", "default"])
@pytest.mark.parametrize("scenario", ["sharp_turn", "complex", "high_speed", "push"])
def test_every_scenario_stays_within_the_constraints(preset: str, scenario: str) -> None:
    log = run(preset, scenario)
    cfg = log.config
    c = log.columns
    tol = 1e-6  # solver tolerance on unit-length rows (m)
    assert log.metrics.qp_failures == 0
    assert set(c["qp_status"]) == {"solved"}
    r = cfg.robot.support_radius
    ratio = octagon_ratio(offsets(log, "cop", "base"), r)
    assert ratio.max() <= 1.0 + tol / (3 * r / np.sqrt(10))
    assert np.abs(c["base_vx"]).max() <= cfg.limits.base_velocity + tol
    assert np.abs(c["base_vy"]).max() <= cfg.limits.base_velocity + tol
    assert np.abs(c["base_ax"]).max() <= cfg.limits.base_acceleration + tol
    off = offsets(log, "body", "base")
    assert np.abs(off[:, 0]).max() <= cfg.robot.body_reach_x + tol
    assert np.abs(off[:, 1]).max() <= cfg.robot.body_reach_y + tol
    assert log.metrics.min_support_margin > 0 and not log.metrics.fell
    assert np.isfinite(np.column_stack([c[k] for k in pm.CSV_COLUMNS if k != "qp_status"])).all()


def corner_time() -> float:
    s = pm.Scenario.named("sharp_turn")
    return float(np.linalg.norm(s.path.waypoints[1] - s.path.waypoints[0]) / s.path.speed)


def test_sharp_turn_base_turns_before_the_corner() -> None:
    log = run("paper_set1", "sharp_turn")
    c, t0 = log.columns, corner_time()
    before = c["t"] < t0 - 0.05
    assert c["ref_y"][before].max() == 0.0
    assert c["base_y"][before].max() > 1e-3  # anticipation: it leaves the straight line


def test_sharp_turn_body_leans_inside_and_cop_stays_in_octagon() -> None:
    log = run("paper_set1", "sharp_turn")
    c, t0 = log.columns, corner_time()
    near = (c["t"] > t0 - 0.4) & (c["t"] < t0 + 0.3)
    lean = offsets(log, "body", "base")[near]
    # The turn is to the left (+y) and the base must brake in x: the body leans into +y
    # (inside the turn) and -x (into the deceleration).
    assert lean[:, 1].max() > 0.01 and lean[:, 1].mean() > 0.005
    assert lean[:, 0].mean() < 0
    assert log.metrics.max_cop_octagon_ratio <= 1.0 + 1e-4


def test_large_alpha3_keeps_cop_nearer_the_centre_at_the_cost_of_tracking() -> None:
    s1, s2 = run("paper_set1", "sharp_turn"), run("paper_set2", "sharp_turn")
    assert s2.metrics.max_cop_octagon_ratio < 0.5 * s1.metrics.max_cop_octagon_ratio
    assert s2.metrics.tracking_rms > 2.0 * s1.metrics.tracking_rms


def test_one_mass_tracks_but_its_cop_goes_closer_to_the_boundary() -> None:
    two, one = run("paper_set1", "sharp_turn"), run("paper_one_mass", "sharp_turn")
    assert one.metrics.max_body_offset == 0.0  # the upper body does not help any more
    assert one.metrics.tracking_rms < 1.2 * two.metrics.tracking_rms + 0.01
    assert one.metrics.max_cop_octagon_ratio > two.metrics.max_cop_octagon_ratio + 0.05
    assert one.metrics.min_support_margin < two.metrics.min_support_margin


def test_zeta_f_zero_with_large_alpha3_keeps_the_body_straight() -> None:
    log = run("paper_set1", "sharp_turn", "weights.zeta_f=0", "weights.alpha3=5e4")
    assert log.metrics.max_body_offset < 2e-3  # m; 45 mm with set 1
    assert run("paper_set1", "sharp_turn").metrics.max_body_offset > 0.03


def test_zeta_f_near_one_starts_backwards_like_an_inverted_pendulum() -> None:
    log = run("paper_set1", "sharp_turn", "weights.zeta_f=1", "weights.alpha3=5e4", duration=2.0)
    start = log.columns["base_x"][log.columns["t"] < 1.0]
    assert start.min() < -0.01  # backwards (m) before going forward
    assert log.columns["base_x"][-1] > 0.1
    straight = run(
        "paper_set1", "sharp_turn", "weights.zeta_f=0", "weights.alpha3=5e4", duration=2.0
    )
    assert straight.columns["base_x"].min() >= -1e-6


def test_complex_path_body_leans_inside_every_curve() -> None:
    log = run("paper_set1", "complex")
    c = log.columns
    v = np.stack([c["base_vx"], c["base_vy"]], 1)
    a = np.stack([c["base_ax"], c["base_ay"]], 1)
    speed = np.linalg.norm(v, axis=1)
    moving = speed > 0.3
    left = np.stack([-v[:, 1], v[:, 0]], 1) / np.maximum(speed, 1e-9)[:, None]
    lateral_acc = np.einsum("ij,ij->i", a, left)
    lean = np.einsum("ij,ij->i", offsets(log, "body", "base"), left)
    turning = moving & (np.abs(lateral_acc) > 0.5)
    assert turning.sum() > 20
    agree = np.sign(lateral_acc[turning]) == np.sign(lean[turning])
    assert agree.mean() > 0.95
