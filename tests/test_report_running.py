"""``pepper_mpc.report.running`` and the table: a run whose plant is not available is
reported as not run, saying why, never faked; the progress bar falls back to stderr lines."""

from __future__ import annotations

import sys

from pepper_mpc import report
from pepper_mpc.report import running

MISSING = "not run: this plant is switched off for the test"


def test_missing_plant_is_reported_not_faked(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(
        running, "plant_unavailable", lambda kind: MISSING if kind == "dynamic" else None
    )
    exps = [e for e in report.experiments(quick=True) if e.key in ("fig5", "fig8")]
    results = report.run_experiments(exps, progress=False)
    assert set(results.logs) == {"fig5"}
    assert results.missing == {"fig8_open": MISSING, "fig8_closed": MISSING}
    claims = exps[1].claims(results)
    assert [c.holds for c in claims] == [None, None]
    assert all("not run" in c.evidence for c in claims)
    rows = report.table_rows(exps, results)
    assert sum(MISSING in row for row in rows) == 2
    made = report.draw_figures(exps[1:], results, tmp_path)  # the placeholder, not a plot
    assert made == {"fig8": "fig8.png"}
    assert (tmp_path / "fig8.png").read_bytes()[:4] == b"\x89PNG"


def test_a_plant_outside_the_registry_is_not_run(monkeypatch) -> None:
    monkeypatch.delitem(running.SIMULATORS, "mujoco", raising=False)  # as without MuJoCo
    assert "MuJoCo is not installed" in running.plant_unavailable("mujoco")
    assert "no simulator 'other'" in running.plant_unavailable("other")
    assert running.plant_unavailable("dynamic") is None
    assert running.plant_unavailable("kinematic") is None


def test_progress_falls_back_to_a_stderr_counter(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)  # import tqdm -> ImportError
    bar = report.Progress(total=10, runs=2)
    for key in ("a", "b"):
        bar.start(key)
        bar.update(5, 5)
    bar.close()
    err = capsys.readouterr().err
    assert "run 1/2 a" in err and "run 2/2 b" in err
