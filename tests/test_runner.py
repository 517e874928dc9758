"""Runner and metrics: rows, CSV streaming, metrics against a direct computation."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc.geometry import octagon_ratio, support_margin
from pepper_mpc.runner import COLUMNS, CSV_COLUMNS, CsvWriter


def test_rows_are_the_true_state_before_the_command(tmp_path) -> None:
    cfg = pm.resolve_preset("paper_set1")
    scenario = pm.Scenario.named("sharp_turn")
    log = pm.simulate(cfg, scenario, duration=1.0, csv_path=tmp_path / "a.csv")
    c = log.columns
    assert len(c["t"]) == 11 and c["t"][0] == 0.0
    # Row k + 1's base is row k's state integrated with its jerk (base_a jumps by j T).
    T = 0.1
    for k in range(10):
        expected = c["base_x"][k] + c["base_vx"][k] * T + c["base_ax"][k] * T * T / 2
        jerk = (c["base_ax"][k + 1] - c["base_ax"][k]) / T
        assert c["base_x"][k + 1] == pytest.approx(expected + jerk * T**3 / 6, abs=1e-12)
    with open(tmp_path / "a.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS and tuple(rows[0][:20]) == CSV_COLUMNS
    assert len(rows) == 12
    np.testing.assert_allclose([float(r[5]) for r in rows[1:]], c["base_x"], rtol=1e-9, atol=1e-12)


def test_metrics_match_a_direct_computation() -> None:
    cfg = pm.resolve_preset("paper_one_mass")
    log = pm.simulate(cfg, pm.Scenario.named("high_speed"), duration=5.0)
    c, m = log.columns, log.metrics
    err = np.hypot(c["base_x"] - c["ref_x"], c["base_y"] - c["ref_y"])
    cop_rel = np.stack([c["cop_x"] - c["base_x"], c["cop_y"] - c["base_y"]], 1)
    base = np.stack([c["base_x"], c["base_y"]], 1)
    cop = np.stack([c["cop_x"], c["cop_y"]], 1)
    r = cfg.robot.support_radius
    assert m.tracking_rms == pytest.approx(np.sqrt(np.mean(err**2)))
    assert m.max_tracking_error == pytest.approx(err.max())
    assert m.max_cop_octagon_ratio == pytest.approx(octagon_ratio(cop_rel, r).max())
    assert m.min_support_margin == pytest.approx(support_margin(cop, base, c["base_yaw"], r).min())
    assert m.solve_us_median == pytest.approx(np.median(c["solve_us"]))
    assert m.periods == len(c["t"]) and m.qp_failures == 0 and m.fell is False


def test_streaming_without_keeping_rows(tmp_path) -> None:
    cfg = pm.resolve_preset("default")
    log = pm.simulate(
        cfg, pm.Scenario.named("push"), duration=2.0, csv_path=tmp_path / "s.csv", keep=False
    )
    assert len(log.columns["t"]) == 0 and log.metrics.periods == 21
    assert sum(1 for _ in open(tmp_path / "s.csv")) == 22


def test_csv_writer_is_atomic(tmp_path) -> None:
    target = tmp_path / "keep.csv"
    target.write_text("old contents\n")
    with pytest.raises(RuntimeError):
        with CsvWriter(target) as writer:
            writer.write([0.0] * len(COLUMNS))
            raise RuntimeError("killed mid-run")
    assert target.read_text() == "old contents\n"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.csv"]


def test_written_files_are_readable_by_others(tmp_path) -> None:
    import os
    import stat

    from pepper_mpc.files import write_text

    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.txt", "x")
        with CsvWriter(tmp_path / "b.csv") as writer:
            writer.write([0.0] * len(COLUMNS))
    finally:
        os.umask(old)
    for name in ("a.txt", "b.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644


def test_leftovers_of_killed_writes_are_removed_once_stale(tmp_path) -> None:
    import os

    from pepper_mpc.files import write_text

    target = tmp_path / "p.yaml"
    old = tmp_path / ".p.yaml.0123456789ab.tmp"
    young = tmp_path / ".p.yaml.ba9876543210.tmp"
    other = tmp_path / ".q.yaml.0123456789ab.tmp"
    for f in (old, young, other):
        f.write_text("half")
    two_hours_ago = os.path.getmtime(old) - 7200
    os.utime(old, (two_hours_ago, two_hours_ago))
    os.utime(other, (two_hours_ago, two_hours_ago))
    write_text(target, "whole")
    assert target.read_text() == "whole"
    assert not old.exists()  # stale leftover of this file: removed
    assert young.exists()  # may belong to a write in progress: kept
    assert other.exists()  # another file's: not ours to touch
