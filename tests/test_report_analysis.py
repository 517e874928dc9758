"""``pepper_mpc.report.analysis``: the per-row measures are the metrics' own (their extremes
are the run's metrics to the bit), the first corner and the backward start by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc.report import analysis

# sharp_turn: 2 m along +x then left (+y) at 0.6 m/s: the reference reaches the corner at
T_CORNER = 2.0 / 0.6  # s


@pytest.mark.parametrize(
    ("preset", "overrides", "scenario", "duration"),
    [
        ("paper_set1", [], "sharp_turn", 6.0),
        ("paper_one_mass", ["sim.kind=dynamic"], "high_speed", 5.0),  # tips: margin < 0
        ("paper_open_loop", [], "push", 4.0),
    ],
)
def test_measures_are_the_metrics_per_row(preset, overrides, scenario, duration) -> None:
    cfg = pm.with_overrides(pm.resolve_preset(preset), overrides)
    log = pm.simulate(cfg, pm.Scenario.named(scenario), duration)
    m = analysis.measures(log)
    # Bit for bit: the same functions as MetricsAccumulator.add, on the same floats. On the
    # dynamic plant the CoP metrics also cover the plant's internal steps inside each period
    # (issue 12: Period.extremes), so the rows bound them.
    if cfg.sim.kind == "kinematic":
        assert m.octagon_ratio.max() == log.metrics.max_cop_octagon_ratio
        assert m.support_margin.min() == log.metrics.min_support_margin
    else:
        assert m.octagon_ratio.max() <= log.metrics.max_cop_octagon_ratio
        assert m.support_margin.min() >= log.metrics.min_support_margin
    assert m.tracking_error.max() == log.metrics.max_tracking_error
    assert m.body_offset.max() == log.metrics.max_body_offset
    assert math.sqrt(np.mean(m.tracking_error**2)) == pytest.approx(
        log.metrics.tracking_rms, rel=1e-12
    )
    # And they are what their names say (eqs 28-31 written out, 1e-12 as a ratio / m).
    c = log.columns
    rel = np.stack([c["cop_x"] - c["base_x"], c["cop_y"] - c["base_y"]], axis=1)
    rt = cfg.robot.support_radius / math.sqrt(10.0)
    rows = np.abs(rel @ np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]]).T)
    ratio = (rows / np.array([3 * rt, 3 * rt, 4 * rt, 4 * rt])).max(axis=1)
    np.testing.assert_allclose(m.octagon_ratio, ratio, rtol=0, atol=1e-12)
    error = np.hypot(c["base_x"] - c["ref_x"], c["base_y"] - c["ref_y"])
    np.testing.assert_allclose(m.tracking_error, error, rtol=0, atol=1e-12)


def test_first_corner_and_backward_excursion_by_hand() -> None:
    corner = analysis.first_corner(pm.Scenario.named("sharp_turn"))
    assert corner is not None
    np.testing.assert_allclose(corner.point, [2.0, 0.0])
    assert corner.turn == 1.0 and corner.time == pytest.approx(T_CORNER, abs=1e-12)
    cfg = pm.with_overrides(
        pm.resolve_preset("paper_set1"), ["weights.alpha3=5e4", "weights.zeta_f=1"]
    )
    log = pm.simulate(cfg, pm.Scenario.named("sharp_turn"), 2.0)
    first = log.columns["t"] <= 1.0
    by_hand = -min(0.0, float((log.columns["base_x"] - log.columns["base_x"][0])[first].min()))
    assert analysis.backward_excursion(log) == pytest.approx(by_hand, abs=1e-12)
