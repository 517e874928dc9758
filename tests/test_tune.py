"""``pepper-mpc tune``: the front, its presets, worst cases, resume, export, bad inputs.

The front is checked against a brute-force dominance test written here (not Optuna's), and
front presets against ``pepper-mpc run`` itself (values equal to the bit). Short runs (3 s,
daqp) and few trials keep the module quick; no timing is asserted.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

from pepper_mpc.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PATH_FILE = "waypoints: [[0, 0], [1.0, 0], [1.0, 0.8]]\nspeed: 0.6\n"
OBJECTIVES = "tracking_rms,min_support_margin:max"


def tune(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["tune", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def read_csv(file: Path) -> list[dict[str, str]]:
    with open(file, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One small study: a scenario and a path, a minimised and a maximised objective."""
    folder = tmp_path_factory.mktemp("tune")
    path = folder / "corner.yaml"
    path.write_text(PATH_FILE)
    out = folder / "out"
    args = [
        "--preset", "default", "--set", "controller.solver=daqp",
        "--scenario", "sharp_turn", "--path", str(path), "--duration", "3",
        "--objectives", OBJECTIVES, "--trials", "10", "--seed", "0",
        "--out", str(out), "--json",
    ]  # fmt: skip
    mp = pytest.MonkeyPatch()
    mp.chdir(folder)
    try:
        code = main(["tune", *args])
    finally:
        mp.undo()
    assert code == 0
    return {"out": out, "args": args, "folder": folder}


def last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def objectives() -> list[tuple[str, bool]]:
    return [(o.split(":")[0], o.endswith(":max")) for o in OBJECTIVES.split(",")]


def brute_front(rows: list[dict[str, str]]) -> set[int]:
    """Non-dominated feasible complete trials, by an O(n^2) comparison written here."""
    labels = OBJECTIVES.split(",")
    signs = [-1.0 if o.endswith(":max") else 1.0 for o in labels]
    pool = [
        (int(r["number"]), [s * float(r[o]) for s, o in zip(signs, labels, strict=True)])
        for r in rows
        if r["state"] == "COMPLETE" and r["feasible"] == "1"
    ]

    def dominated(v, by):
        return all(b <= a for a, b in zip(v, by, strict=True)) and by != v

    return {n for n, v in pool if not any(dominated(v, w) for _, w in pool)}


def test_front_is_the_non_dominated_feasible_trials(study):
    rows = read_csv(study["out"] / "trials.csv")
    assert len(rows) == 10
    front = {int(r["trial"]) for r in read_csv(study["out"] / "pareto.csv")}
    assert front and front == brute_front(rows)
    feasible = {int(r["number"]) for r in rows if r["feasible"] == "1"}
    assert front <= feasible


def test_values_are_the_worst_case_over_the_runs(study):
    for row in read_csv(study["out"] / "trials.csv"):
        for key, maximize in objectives():
            runs = [float(row[f"{label}.{key}"]) for label in ("sharp_turn", "corner")]
            label = f"{key}:max" if maximize else key
            assert float(row[label]) == (min(runs) if maximize else max(runs))


def test_json_line_and_files(study, capsys):
    args = list(study["args"])
    args[args.index("--trials") + 1] = "0"
    code, out, _ = tune(capsys, *args)
    assert code == 0
    summary = last_json(out)
    assert set(summary) == {"study", "storage", "trials", "pareto", "seconds"}
    assert summary["study"] == "default-sharp_turn+corner"
    assert summary["trials"]["complete"] == 10
    assert set(summary["trials"]) == {"complete", "failed", "infeasible"}
    for point in summary["pareto"]:
        assert set(point) == {"trial", "params", "values", "preset"}
        assert set(point["values"]) == set(OBJECTIVES.split(","))
        assert Path(point["preset"]).is_file()
    for name in ("trials.csv", "pareto.csv", "pareto.png", "report.md", "paths/corner.yaml"):
        assert (study["out"] / name).is_file(), name
    report = (study["out"] / "report.md").read_text()
    assert "## Parameter importances" in report and "pepper-mpc tune --preset default" in report


def test_front_presets_validate_and_reproduce_their_values(study, capsys, monkeypatch):
    out = study["out"]
    points = read_csv(out / "pareto.csv")
    for point in points[:2]:
        preset = out / point["preset"]
        assert main(["validate", str(preset)]) == 0
        header = [ln[1:].strip() for ln in preset.read_text().splitlines() if ln.startswith("#")]
        assert f"trial {point['trial']} " in header[0]
        commands = [shlex.split(ln) for ln in header if ln.startswith("pepper-mpc run")]
        assert len(commands) == 2
        runs = []
        for command in commands:
            command[command.index("--out") + 1] = str(out / "run.csv")
            monkeypatch.chdir(out)  # the commands' paths are relative to the tune folder
            assert main(command[1:]) == 0
            runs.append(last_json(capsys.readouterr().out))
        for key, maximize in objectives():
            label = f"{key}:max" if maximize else key
            worst = (min if maximize else max)(r[key] for r in runs)
            assert worst == float(point[label])  # exactly: same runs, same bits
            assert f"{label} = {point[label]}" in header[1]


def test_resume_adds_trials_and_trials_zero_only_exports(study, capsys, tmp_path):
    out = study["out"]
    args = list(study["args"])
    args[args.index("--trials") + 1] = "3"
    code, stdout, _ = tune(capsys, *args)
    assert code == 0 and last_json(stdout)["trials"]["complete"] == 13
    (out / "trials.csv").unlink()
    args[args.index("--trials") + 1] = "0"
    code, stdout, _ = tune(capsys, *args)
    assert code == 0 and last_json(stdout)["trials"]["complete"] == 13
    assert len(read_csv(out / "trials.csv")) == 13
    # --trials 0 on a study that does not exist: nothing is created
    code, _, err = tune(
        capsys, "--preset", "default", "--scenario", "push", "--trials", "0", "--out",
        str(tmp_path / "none"),
    )  # fmt: skip
    assert code == 2 and "nothing to export" in err
    assert not (tmp_path / "none" / "trials.csv").exists()


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--objectives", "tracking"], "--objectives: tracking: not a metric"),
        (["--objectives", "fell"], "not a metric"),
        (["--objectives", "tracking_rms:up"], "KEY:max"),
        (["--params", "weights.alpha9"], "--params: weights.alpha9: not a numeric"),
        (["--params", "controller.solver"], "not a numeric"),
        (["--range", "weights.alpha1=5:1"], "LOW < HIGH"),
        (["--range", "weights.alpha1=0:10"], "log scale"),
        (["--range", "weights.zeta_f=0:2"], "weights.zeta_f: must be <= 1.0"),
        (["--range", "weights.alpha4=1:2"], "not among --params"),
        (["--range", "weights.alpha1"], "KEY=LOW:HIGH"),
        (["--set", "weights.alpha5=1"], "weights.alpha5"),
        (["--storage", "nosuchdb://x/y"], "--storage"),
        (["--storage", "postgresql://u@127.0.0.1:1/db"], "--storage"),
    ],
)
def test_bad_inputs_exit_2_with_one_line_before_the_study(capsys, tmp_path, extra, words):
    out = tmp_path / "out"
    code, stdout, err = tune(
        capsys, "--preset", "default", "--scenario", "push", "--trials", "2", "--out", str(out),
        *extra,
    )  # fmt: skip
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (out / "study.db").exists() or "--storage" not in words
    assert not (out / "trials.csv").exists()


def test_resume_with_other_settings_is_refused(study, capsys):
    args = list(study["args"])
    args[args.index("--objectives") + 1] = "tracking_rms"
    code, _, err = tune(capsys, *args)
    assert code == 2 and "other --objectives" in err


def test_without_optuna_refuses_with_the_hint(capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "optuna" else real(name, *a)
    )
    code, _, err = tune(capsys, "--preset", "default", "--scenario", "push", "--trials", "1",
                        "--out", "unused")  # fmt: skip
    assert code == 2 and "pip install 'pepper-mpc[tune]'" in err


def test_failed_and_infeasible_trials(capsys, tmp_path, monkeypatch):
    """A raising trial is FAIL and the study goes on; an infeasible one is never on the front
    (whatever its values)."""
    from pepper_mpc.tune import spec as spec_module
    from pepper_mpc.tune import study as study_module

    calls = {"n": 0}

    def fake(spec, config, scenarios):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            raise RuntimeError("a trial that raises")
        ev = spec_module.evaluate(spec, config, scenarios)
        if calls["n"] % 3 == 1:  # infeasible, with values better than any other trial
            return spec_module.Evaluation((0.0, 0.0), ev.metrics, True, 0)
        return ev

    out = tmp_path / "out"
    common = ["--preset", "default", "--set", "controller.solver=daqp", "--scenario", "push",
              "--duration", "2", "--out", str(out), "--json"]  # fmt: skip
    monkeypatch.setattr(study_module, "evaluate", fake)
    code, stdout, _ = tune(capsys, *common, "--trials", "9", "--seed", "1")
    assert code == 0
    summary = last_json(stdout)
    assert summary["trials"]["failed"] == 3 and summary["trials"]["complete"] == 6
    assert summary["trials"]["infeasible"] == 3
    rows = read_csv(out / "trials.csv")
    assert len(rows) == 9 and sum(r["state"] == "FAIL" for r in rows) == 3
    infeasible = {
        int(r["number"]) for r in rows if r["state"] == "COMPLETE" and r["feasible"] == "0"
    }
    front = {p["trial"] for p in summary["pareto"]}
    assert len(infeasible) == 3 and front and not front & infeasible


def test_real_falls_are_infeasible(capsys, tmp_path):
    """The dynamic plant tips over on a small support: those trials are infeasible."""
    out = tmp_path / "out"
    code, stdout, _ = tune(
        capsys, "--preset", "default", "--set", "controller.solver=daqp", "sim.kind=dynamic",
        "--scenario", "sharp_turn", "--duration", "3", "--objectives", "tracking_rms",
        "--params", "robot.support_radius", "--range", "robot.support_radius=0.01:0.03",
        "--trials", "6", "--seed", "2", "--out", str(out), "--json",
    )  # fmt: skip
    assert code == 0
    rows = read_csv(out / "trials.csv")
    fell = {int(r["number"]) for r in rows if r["fell"] == "1.0"}
    assert fell and all(r["feasible"] == "0" for r in rows if int(r["number"]) in fell)
    assert not {p["trial"] for p in last_json(stdout)["pareto"]} & fell


def test_seed_makes_a_one_job_study_reproducible(capsys, tmp_path):
    params = []
    for name in ("a", "b"):
        tune(capsys, "--preset", "default", "--set", "controller.solver=daqp", "--scenario",
             "push", "--duration", "1", "--trials", "3", "--seed", "7", "--out",
             str(tmp_path / name))  # fmt: skip
        params.append([r["weights.alpha1"] for r in read_csv(tmp_path / name / "trials.csv")])
    assert params[0] == params[1]


# ----------------------------------------------------------------------------- processes


def cli(*argv: str, **kwargs) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "pepper_mpc.cli", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def two_workers_one_study(storage: str, out: Path) -> None:
    """Two ``tune`` processes at once on one storage: one study with both processes' trials."""
    common = ["tune", "--preset", "default", "--set", "controller.solver=daqp", "--scenario",
              "push", "--duration", "1.5", "--storage", storage, "--study", "shared"]  # fmt: skip
    procs = [cli(*common, "--trials", "4", "--out", str(out / f"w{i}")) for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    done = cli(*common, "--trials", "0", "--out", str(out / "all"), "--json")
    stdout, err = done.communicate(timeout=300)
    assert done.returncode == 0, err
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["trials"]["complete"] == 8 and summary["pareto"]
    assert len(read_csv(out / "all" / "trials.csv")) == 8


def test_two_processes_on_one_sqlite_storage(tmp_path):
    two_workers_one_study(f"sqlite:///{tmp_path / 'shared.db'}", tmp_path)


def _spawned_workers(parent: int) -> list[int]:
    """PIDs of the multiprocessing workers (``spawn_main``) whose parent is ``parent``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and b"spawn_main" in cmdline:
            found.append(int(entry.name))
    return found


def test_ctrl_c_while_the_workers_start_prints_no_traceback(tmp_path):
    """Ctrl-C to the process group while --jobs 2 workers are still importing (spawned
    processes take about a second before their own code runs): no worker prints a
    KeyboardInterrupt traceback (they inherit SIGINT ignored; the parent handles it)."""
    out = tmp_path / "out"
    p = cli("tune", "--preset", "default", "--set", "controller.solver=daqp", "--scenario",
            "push", "--duration", "1.5", "--trials", "500", "--jobs", "2", "--out", str(out),
            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(_spawned_workers(p.pid)) < 2:
        time.sleep(0.02)
    assert len(_spawned_workers(p.pid)) == 2, "the two workers never started"
    os.killpg(p.pid, signal.SIGINT)  # the workers exist and are still importing
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_keeps_finished_trials(tmp_path, jobs):
    """In this process or in worker processes (--jobs 2), Ctrl-C (SIGINT to the process
    group, as a terminal sends it) ends the study after the running trials, keeps every
    finished trial, still writes the files, exits 130."""
    out = tmp_path / "out"
    p = cli("tune", "--preset", "default", "--set", "controller.solver=daqp", "--scenario",
            "push", "--duration", "1.5", "--trials", "500", "--jobs", jobs, "--out", str(out),
            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    complete = 0
    storage = None
    while time.monotonic() < deadline and complete < 3:
        time.sleep(0.5)
        try:
            if storage is None and (out / "study.db").exists():
                storage = optuna.storages.RDBStorage(f"sqlite:///{out / 'study.db'}")
            trials = storage.get_all_trials(storage.get_study_id_from_name("default-push"))
        except Exception:  # noqa: BLE001 - the study may not exist yet
            continue
        complete = sum(t.state.name == "COMPLETE" for t in trials)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    rows = read_csv(out / "trials.csv")
    assert sum(r["state"] == "COMPLETE" for r in rows) >= 3 and len(rows) < 500
    assert all(r["state"] == "COMPLETE" for r in rows)  # the running trials were finished
    assert re.search(r"tune: \d+/500 trials", err)


# ----------------------------------------------------------------------------- PostgreSQL


@pytest.fixture
def postgres(tmp_path):
    """A throwaway PostgreSQL cluster on 127.0.0.1 (a free port), its own database dropped at
    the end. Skipped with the reason where none can be started, except in CI."""
    from tests.pg_server import PostgresServer

    try:
        import psycopg2  # noqa: F401
    except ImportError:
        why = "psycopg2 is not installed (pip install 'pepper-mpc[tune]')"
    else:
        why = ""
    server = None
    if not why:
        try:
            server = PostgresServer(tmp_path / "pg")
            server.start()
        except Exception as exc:  # noqa: BLE001 - the reason is shown by the skip
            why = f"no PostgreSQL server could be started: {exc}"
    if why:
        if os.environ.get("CI") == "true":
            pytest.fail(why)
        pytest.skip(why)
    try:
        yield server.create_database(f"pepper_mpc_tune_test_{os.getpid()}")
    finally:
        server.stop()


def test_two_processes_on_one_postgresql_storage(postgres, tmp_path):
    two_workers_one_study(postgres, tmp_path)


def test_the_starting_weights_are_the_first_trial(study):
    """So the front is never worse than where the user started."""
    first = read_csv(study["out"] / "trials.csv")[0]
    assert first["number"] == "0"
    start = {"weights.alpha1": 10.0, "weights.alpha2": 10.0, "weights.alpha3": 1.0,
             "weights.zeta_f": 0.5}  # fmt: skip
    assert {k: float(first[k]) for k in start} == start
