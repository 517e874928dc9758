"""The cross-check's computations (pepper_mpc/crosscheck.py) and its report section
(pepper_mpc/report/crosscheck.py), against hand values; the section says plainly when MuJoCo
is missing."""

from __future__ import annotations

import math
import os

import pytest

import pepper_mpc as pm
from pepper_mpc import crosscheck as cc
from pepper_mpc.report import crosscheck as section
from pepper_mpc.report.spec import Results


def need_mujoco() -> None:
    if not os.environ.get("PEPPER_MPC_REQUIRE_MUJOCO"):
        pytest.importorskip("mujoco", reason="the cross-check needs the [mujoco] extra")


def test_model_threshold_is_m_g_d_over_h():
    robot = pm.Config().robot
    # Along +y the first edge met is the left-rear one (normal at 120 deg): d = r / sin 60.
    d = robot.support_radius / math.sin(math.radians(60.0))
    expected = robot.total_mass * robot.gravity * d / robot.body_height
    assert cc.model_threshold(pm.Config()) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(41.9, abs=0.05)


def test_servo_overshoot_matches_a_stepped_spring_damper():
    m, k, d = 13.5, 12000.0, 560.0  # the dynamic plant's upper-body servo
    x = v = peak = 0.0
    dt = 1e-5
    for _ in range(50_000):  # 0.5 s of a unit step force on the mass, semi-implicit Euler
        v += (1.0 - k * x - d * v) / m * dt
        x += v * dt
        peak = max(peak, k * x + d * v)
    assert cc.servo_overshoot(m, k, d) == pytest.approx(peak, rel=1e-3)
    assert cc.servo_overshoot(1.0, 1.0, 3.0) == 1.0  # overdamped: no overshoot


def test_section_without_mujoco_says_so(monkeypatch, tmp_path):
    monkeypatch.setattr(section, "_available", lambda: False)
    results = Results()
    exps = section.experiments(quick=True)
    for exp in exps:
        results.computed[exp.key] = exp.compute(True)
    claims = [c for exp in exps for c in exp.claims(results)]
    assert claims and all(c.holds is None and "not installed" in c.evidence for c in claims)
    pytest.importorskip("matplotlib", reason="the figures need the [report] extra")
    for exp in exps:  # each figure says it was not run
        exp.plot(exp, results, tmp_path / exp.figure)
        assert (tmp_path / exp.figure).read_bytes()[:4] == b"\x89PNG"


def test_newton_euler_closes_the_contact_cop_and_eq4_is_within_a_centimetre():
    need_mujoco()
    c = cc.cop_comparison("paper_set1", "sharp_turn", duration=4.5)
    assert c.residual_max < 0.05  # mm: the contact forces are the bodies' motion
    assert 0.0 < c.rms < 5.0 and c.max < 10.0  # mm
    assert c.inertia_rms > c.heights_rms  # the body's rotation, not the arc, dominates
    # The body's own rotational inertia explains the largest difference (within 30 %).
    assert c.spin_estimate_at_max == pytest.approx(c.max, rel=0.3)


def test_a_long_push_lifts_a_wheel_near_the_model_threshold():
    need_mujoco()
    (tip,) = cc.tipping_thresholds(durations=(0.5,), resolution=2.0)
    assert 0.7 * tip.model < tip.mujoco < 1.1 * tip.model
    assert 0.7 * tip.model < tip.dynamic < 1.1 * tip.model
    # The servo's overshoot explains the gap to the static model (within 6 %).
    assert tip.mujoco == pytest.approx(tip.servo_model, rel=0.06)
