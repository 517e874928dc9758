"""The command-line contract: arguments, CSV, JSON and exit codes."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pepper_mpc.runner import CSV_COLUMNS

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pepper_mpc.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or REPO,
        timeout=300,
    )


def read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def test_run_writes_the_csv_contract_and_json(tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    proc = cli(
        "run",
        "--preset",
        "paper_set1",
        "--scenario",
        "sharp_turn",
        "--duration",
        "2.5",
        "--out",
        str(out),
        "--json",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    header, rows = read_csv(out)
    assert tuple(header[: len(CSV_COLUMNS)]) == CSV_COLUMNS
    assert len(rows) == 26  # t = kT for k = 0..round(2.5 / 0.1)
    t = np.array([float(r["t"]) for r in rows])
    np.testing.assert_allclose(t, 0.1 * np.arange(26), atol=1e-9)
    first = rows[0]
    assert float(first["base_x"]) == 0.0 and float(first["base_vx"]) == 0.0  # at rest
    assert float(first["body_x"]) == float(first["base_x"])  # body straight above the base
    assert {r["qp_status"] for r in rows} <= {"solved", "fallback", "fallback_unconstrained"}
    assert all(r["fallen"] == "0" for r in rows)
    record = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in (
        "tracking_rms",
        "max_tracking_error",
        "max_cop_octagon_ratio",
        "min_support_margin",
        "max_body_offset",
        "qp_failures",
        "solve_us_median",
        "solve_us_p99",
        "fell",
        "config",
        "scenario",
        "seed",
        "version",
    ):
        assert key in record
    assert record["scenario"] == "sharp_turn" and record["fell"] is False
    assert record["config"]["weights"]["alpha3"] == 1.0
    # The JSON's metrics are those of the CSV's rows.
    err = np.hypot(
        [float(r["base_x"]) - float(r["ref_x"]) for r in rows],
        [float(r["base_y"]) - float(r["ref_y"]) for r in rows],
    )
    assert record["max_tracking_error"] == pytest.approx(err.max(), rel=1e-6)
    assert record["tracking_rms"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-6)


def test_path_file_and_default_duration(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("waypoints: [[1, 1], [2, 1]]\nspeed: 0.5\n")
    out = tmp_path / "o.csv"
    proc = cli(
        "run",
        "--preset",
        str(REPO / "configs" / "paper_set2.yaml"),
        "--path",
        str(path),
        "--out",
        str(out),
        "--set",
        "weights.alpha3=2e3",
        "controller.horizon=10",
    )
    assert proc.returncode == 0, proc.stderr
    _header, rows = read_csv(out)
    assert len(rows) == 51  # (1 m / 0.5 m/s + 3 s) / 0.1 s + 1
    assert float(rows[0]["base_x"]) == 1.0 and float(rows[0]["ref_y"]) == 1.0


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["run", "--preset", "nope", "--scenario", "sharp_turn", "--out", "x.csv"], "nope"),
        (["run", "--preset", "default", "--scenario", "moon", "--out", "x.csv"], "scenario"),
        (["run", "--preset", "default", "--out", "x.csv"], "--scenario"),
        (
            [
                "run",
                "--preset",
                "default",
                "--scenario",
                "push",
                "--path",
                "p.yaml",
                "--out",
                "x.csv",
            ],
            "not allowed",
        ),
        (
            [
                "run",
                "--preset",
                "default",
                "--scenario",
                "push",
                "--set",
                "weights.alpha3=abc",
                "--out",
                "x.csv",
            ],
            "weights.alpha3",
        ),
        (
            [
                "run",
                "--preset",
                "default",
                "--scenario",
                "push",
                "--set",
                "controller.horizon=0",
                "--out",
                "x.csv",
            ],
            "controller.horizon",
        ),
        (
            [
                "run",
                "--preset",
                "default",
                "--scenario",
                "push",
                "--duration",
                "-1",
                "--out",
                "x.csv",
            ],
            "duration",
        ),
        (
            ["run", "--preset", "default", "--scenario", "push", "--out", "/no/such/dir/x.csv"],
            "does not exist",
        ),
        (
            ["run", "--preset", "missing.yaml", "--scenario", "push", "--out", "x.csv"],
            "missing.yaml",
        ),
        (["validate", "broken.yaml"], "broken.yaml"),
    ],
)
def test_bad_input_exits_2_with_a_short_message(tmp_path: Path, args, fragment) -> None:
    (tmp_path / "broken.yaml").write_text("weights: {alpha1: [\n")
    proc = cli(*args, cwd=tmp_path)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert fragment in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3
    assert not (tmp_path / "x.csv").exists()


def test_presets_and_validate(tmp_path: Path) -> None:
    proc = cli("presets", cwd=tmp_path)
    assert proc.returncode == 0
    names = [line.split()[0] for line in proc.stdout.splitlines()]
    assert {"default", "paper_set1", "paper_set2", "paper_one_mass", "paper_open_loop"} <= set(
        names
    )
    good = tmp_path / "good.yaml"
    good.write_text("weights: {alpha3: 5e4}\n")
    assert cli("validate", str(good)).returncode == 0


def test_run_does_not_import_the_dashboard(tmp_path: Path) -> None:
    code = (
        "import sys; from pepper_mpc.cli import main; "
        f"rc = main(['run', '--preset', 'default', '--scenario', 'sharp_turn', '--duration', '0.3',"
        f" '--out', {str(tmp_path / 'o.csv')!r}]); "
        "assert rc == 0; bad = [m for m in ('viser', 'app', 'trimesh', 'matplotlib') "
        "if m in sys.modules]; assert not bad, bad"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
