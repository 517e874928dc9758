"""The command line's edges: help, closed pipes, where --out writes, warnings, hostile files.

Every special file (FIFO, link, link to a device) is made inside ``tmp_path``; ``/dev/null``,
``/dev/full`` and ``/dev/zero`` are only reached through links there, and only written to or
refused. Runs are short (``--duration 0.3``).
"""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHORT = ("--duration", "0.3")
NINES = "9" * 400
#: The 574-byte YAML bomb of issue 14: nine levels of nested aliases (about 10^9 leaves).
BOMB = (
    'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
    "b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
    "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]\n"
    "d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
    "e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\n"
    "f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]\n"
    "g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]\n"
    "h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]\n"
    "i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]\n"
)


def cli(*args: str, cwd: Path, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "pepper_mpc.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        env=env,
        **kwargs,
    )


def run(tmp_path: Path, *args: str, preset: str = "default") -> subprocess.CompletedProcess:
    return cli("run", "--preset", preset, *args, cwd=tmp_path)


# ----------------------------------------------------------------------------- help


def test_alone_prints_usage_and_the_sub_commands(tmp_path: Path) -> None:
    proc = cli(cwd=tmp_path)
    assert proc.returncode == 2
    for command in ("run", "presets", "validate", "dashboard", "bench", "report"):
        assert command in proc.stderr
    assert "usage:" in proc.stderr


def test_version_and_help_without_rest_markup(tmp_path: Path) -> None:
    version = cli("--version", cwd=tmp_path)
    assert version.returncode == 0 and version.stdout.startswith("pepper-mpc ")
    top = cli("--help", cwd=tmp_path)
    assert top.returncode == 0 and "``" not in top.stdout
    helped = cli("run", "--help", cwd=tmp_path)
    for name in ("sharp_turn", "complex", "high_speed", "push", "loop"):
        assert name in helped.stdout


def test_presets_into_a_closed_pipe_exits_quietly(tmp_path: Path) -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has gone, as `| head -1` goes after its line
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-m", "pepper_mpc.cli", "presets"],
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    os.close(write_end)
    assert proc.returncode == 0
    assert proc.stderr == ""


def test_presets_lists_whole_sentences_and_yours_apart(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "fast.yaml").write_text("# My fast tuning. Second sentence.\nweights: {alpha3: 2}\n")
    proc = cli("presets", "--presets-dir", str(mine), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    shipped, yours = proc.stdout.split("your presets")
    assert "fast" not in shipped and "paper_set1" in shipped
    assert "fast" in yours and "My fast tuning." in yours and "Second" not in yours
    entries = [" ".join(e.split()) for e in re.split(r"\n  (?=\S)", shipped)][1:]
    assert len(entries) == len(list((REPO / "configs").glob("*.yaml")))
    for entry in entries:  # a description ends a sentence, never mid-way
        assert entry.endswith("."), entry
    assert "Paper, Fig. 7: closed loop, 1-mass model (upper body held straight above the base," in (
        " ".join(shipped.split())
    )


# ----------------------------------------------------------------------------- presets dir


def test_run_and_validate_find_your_presets_by_name(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "slow.yaml").write_text("weights: {alpha3: 3}\n")
    proc = run(tmp_path, "--presets-dir", str(mine), "--scenario", "loop", *SHORT, "--out", "o.csv")
    assert proc.returncode == 0, proc.stderr
    missing = run(tmp_path, "--scenario", "loop", *SHORT, "--out", "o.csv", preset="slow")
    assert missing.returncode == 2 and "no preset of that name" in missing.stderr


def test_a_preset_linked_from_outside_the_folder_is_not_followed(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    secret = tmp_path / "secret.yaml"
    secret.write_text("weights: {alpha3: 7}  # SECRET-CONTENT\n")
    (mine / "leak.yaml").symlink_to(secret)
    proc = run(
        tmp_path, "--presets-dir", str(mine), "--scenario", "loop", *SHORT, "--out", "o.csv",
        preset="leak",
    )  # fmt: skip
    assert proc.returncode == 2
    assert "outside the presets folder" in proc.stderr and "SECRET" not in proc.stderr
    listed = cli("presets", "--presets-dir", str(mine), cwd=tmp_path)
    assert "leak" not in listed.stdout


# ----------------------------------------------------------------------------- --out


def test_out_dash_is_standard_output_and_a_link_is_written_through(tmp_path: Path) -> None:
    proc = run(tmp_path, "--scenario", "sharp_turn", *SHORT, "--out", "-")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("t,ref_x,") and len(proc.stdout.splitlines()) == 5
    assert not (tmp_path / "-").exists()
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    (tmp_path / "link.csv").symlink_to(real)
    proc = run(tmp_path, "--scenario", "sharp_turn", *SHORT, "--out", "link.csv")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "link.csv").is_symlink() and real.read_text().startswith("t,ref_x,")


def test_out_fifo_is_streamed_and_devices_are_written_not_replaced(tmp_path: Path) -> None:
    fifo = tmp_path / "rows"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    proc = run(tmp_path, "--scenario", "sharp_turn", *SHORT, "--out", str(fifo))
    reader.join(30)
    assert proc.returncode == 0, proc.stderr
    assert got and got[0].startswith(b"t,ref_x,") and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    null = tmp_path / "null"
    null.symlink_to("/dev/null")
    proc = run(tmp_path, "--scenario", "sharp_turn", *SHORT, "--out", str(null))
    assert proc.returncode == 0, proc.stderr
    assert null.is_symlink() and stat.S_ISCHR(os.stat(null).st_mode)


def test_out_full_device_fails_with_the_error(tmp_path: Path) -> None:
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    full = tmp_path / "full"
    full.symlink_to("/dev/full")
    proc = run(tmp_path, "--scenario", "sharp_turn", *SHORT, "--out", str(full))
    assert proc.returncode == 2
    assert "No space left on device" in proc.stderr and "Traceback" not in proc.stderr


def test_out_folder_is_refused_before_running_and_nothing_is_left(tmp_path: Path) -> None:
    folder = tmp_path / "out"
    folder.mkdir()
    started = time.monotonic()
    proc = run(tmp_path, "--scenario", "complex", "--out", str(folder))
    assert proc.returncode == 2 and "folder" in proc.stderr
    assert list(folder.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert time.monotonic() - started < 120  # refused, not run (generous: loaded machines)


# ----------------------------------------------------------------------------- warnings


def test_settings_without_effect_are_warned_about(tmp_path: Path) -> None:
    push = run(tmp_path, "--scenario", "push", *SHORT, "--out", "o.csv")
    assert push.returncode == 0 and "warning" in push.stderr and "push" in push.stderr
    dynamic = run(
        tmp_path, "--scenario", "push", *SHORT, "--set", "sim.kind=dynamic", "--out", "o.csv"
    )
    assert dynamic.returncode == 0 and "warning" not in dynamic.stderr
    fast = tmp_path / "fast.yaml"
    fast.write_text("waypoints: [[0, 0], [10, 0]]\nspeed: 3.0\n")
    proc = run(tmp_path, "--path", str(fast), *SHORT, "--out", "o.csv")
    assert proc.returncode == 0 and "limits.base_velocity" in proc.stderr
    noise = run(tmp_path, "--scenario", "loop", *SHORT, "--set", "sim.slip=0.1", "--out", "o.csv")
    assert "sim.slip has no effect on the kinematic plant" in noise.stderr


def test_scenario_loop_runs_the_dashboards_path(tmp_path: Path) -> None:
    proc = run(tmp_path, "--scenario", "loop", *SHORT, "--out", "o.csv", "--json")
    assert proc.returncode == 0, proc.stderr
    assert '"scenario": "loop"' in proc.stdout


# ----------------------------------------------------------------------------- files


def test_validate_refuses_empty_files_as_the_dashboard_does(tmp_path: Path) -> None:
    from app.presets import PresetStore
    from pepper_mpc.errors import ConfigError

    for text in ("", "\n  \n", "# only a comment\n"):
        empty = tmp_path / "empty.yaml"
        empty.write_text(text)
        proc = cli("validate", str(empty), cwd=tmp_path)
        assert proc.returncode == 2 and "empty" in proc.stderr, proc.stdout
        with pytest.raises(ConfigError, match="empty"):
            PresetStore.parse_upload("empty.yaml", text.encode())
    (tmp_path / "defaults.yaml").write_text("{}\n")
    assert cli("validate", "defaults.yaml", cwd=tmp_path).returncode == 0


def test_duplicate_keys_are_refused_naming_key_and_line(tmp_path: Path) -> None:
    (tmp_path / "dup.yaml").write_text("weights:\n  alpha1: 1\n  alpha3: 2\n  alpha1: 3\n")
    proc = cli("validate", "dup.yaml", cwd=tmp_path)
    assert proc.returncode == 2
    assert "duplicate key 'alpha1'" in proc.stderr and "line 4" in proc.stderr
    (tmp_path / "dup.json").write_text('{"waypoints": [[0, 0], [1, 0]], "speed": 1, "speed": 2}')
    proc = run(tmp_path, "--path", "dup.json", *SHORT, "--out", "o.csv")
    assert proc.returncode == 2 and "duplicate key 'speed'" in proc.stderr


def test_every_error_of_a_file_is_reported(tmp_path: Path) -> None:
    (tmp_path / "three.yaml").write_text(
        "weights: {alpha1: -1, alpha2: abc}\ncontroller: {horizon: 0}\n"
    )
    proc = cli("validate", "three.yaml", cwd=tmp_path)
    assert proc.returncode == 2
    for key in ("weights.alpha1", "weights.alpha2", "controller.horizon"):
        assert key in proc.stderr
    many = "weights:\n" + "".join(f"  x{i}: 1\n" for i in range(500))
    (tmp_path / "many.yaml").write_text(many)
    proc = cli("validate", "many.yaml", cwd=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) < 30  # bounded


def test_path_key_messages_list_what_is_accepted(tmp_path: Path) -> None:
    (tmp_path / "p.yaml").write_text("waypoints: [[0, 0], [1, 0]]\nspeed: 0.5\nsped: 1\n")
    proc = run(tmp_path, "--path", "p.yaml", *SHORT, "--out", "o.csv")
    assert proc.returncode == 2
    assert "known: closed, duration, pushes, speed, waypoints" in proc.stderr
    (tmp_path / "preset.yaml").write_text(
        "path: {waypoints: [[0, 0], [1, 0]], speed: 1, duration: 3}\n"
    )
    proc = cli("validate", "preset.yaml", cwd=tmp_path)
    assert proc.returncode == 2
    assert "known: closed, speed, waypoints" in proc.stderr and "--path file" in proc.stderr


def test_the_yaml_bomb_is_refused_at_once_everywhere(tmp_path: Path) -> None:
    assert len(BOMB.encode()) < 600
    (tmp_path / "bomb.yaml").write_text(BOMB)
    started = time.monotonic()
    for proc in (
        cli("validate", "bomb.yaml", cwd=tmp_path),
        run(tmp_path, "--path", "bomb.yaml", *SHORT, "--out", "o.csv"),
        run(tmp_path, "--scenario", "loop", "--set", "weights.alpha1=&a [1]", "--out", "o.csv"),
    ):
        assert proc.returncode == 2, proc.stderr
        assert "anchors" in proc.stderr or "aliases" in proc.stderr
        assert len(proc.stderr) < 400
    assert time.monotonic() - started < 120  # seconds, where the bomb took minutes


def test_devices_and_fifos_as_preset_or_path_files_are_refused_unread(tmp_path: Path) -> None:
    (tmp_path / "zero.yaml").symlink_to("/dev/zero")
    os.mkfifo(tmp_path / "fifo.yaml")  # no writer: reading it would hang
    for name in ("zero.yaml", "fifo.yaml"):
        for proc in (
            cli("validate", name, cwd=tmp_path),
            run(tmp_path, "--scenario", "loop", *SHORT, "--out", "o.csv", preset=f"./{name}"),
            run(tmp_path, "--path", name, *SHORT, "--out", "o.csv"),
        ):
            assert proc.returncode == 2, proc.stderr
            assert "not a regular file" in proc.stderr


def test_huge_integers_exit_2_with_a_bounded_message(tmp_path: Path) -> None:
    for key in ("weights.alpha1", "controller.horizon", "sim.seed"):
        proc = run(tmp_path, "--scenario", "loop", "--set", f"{key}={NINES}", "--out", "o.csv")
        assert proc.returncode == 2, proc.stderr
        assert key in proc.stderr and NINES[:50] not in proc.stderr
    (tmp_path / "big.yaml").write_text(f"weights: {{alpha3: {NINES}}}\n")
    proc = cli("validate", "big.yaml", cwd=tmp_path)
    assert (
        proc.returncode == 2 and "weights.alpha3" in proc.stderr and NINES[:50] not in proc.stderr
    )


def test_a_refused_file_is_not_echoed(tmp_path: Path) -> None:
    (tmp_path / "text.yaml").write_text("root:x:0:0:root:/root:/bin/bash SECRET-LINE\n" * 50)
    proc = cli("validate", "text.yaml", cwd=tmp_path)
    assert proc.returncode == 2 and "SECRET" not in proc.stderr and "root:x" not in proc.stderr


def test_bench_names_the_install_command_for_what_is_missing(monkeypatch) -> None:
    import importlib.util

    from pepper_mpc import bench

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "daqp" else real(name, *a)
    )
    hints = bench.install_hints()
    assert any("daqp" in h and "pip install 'pepper-mpc[bench]'" in h for h in hints)


def test_validate_checks_your_presets_by_name_or_all_of_them(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "good.yaml").write_text("weights: {alpha3: 2}\n")
    assert cli("validate", "good", "--presets-dir", str(mine), cwd=tmp_path).returncode == 0
    (mine / "bad.yaml").write_text("weights: {alpha3: -2}\n")
    proc = cli("validate", "--presets-dir", str(mine), cwd=tmp_path)
    assert proc.returncode == 2 and "weights.alpha3" in proc.stderr
