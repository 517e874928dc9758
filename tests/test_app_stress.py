"""The dashboard under stress: long runs, killed saves, hostile names and files, concurrency.

* Long run: three real browser clients (headless Chromium) watch the dashboard for three
  simulated minutes at 8x; the server's memory (RSS of this process, which hosts it) and every
  history buffer stay bounded.
* Presets on disk: a save killed with SIGKILL mid-save (before the rename, or halfway through
  writing the temporary file, or at random moments of a save loop) leaves the old file intact;
  names that would leave the folder, oversize uploads and YAML tags are refused with a message.
* Many clients: threads changing the same and different settings at once end in one
  consistent configuration, applied whole between periods; a page closed in the middle of a
  callback does not disturb the loop.
* Exposure: the command line listens on loopback by default (the bound socket is read from
  ``/proc``), warns when told to listen elsewhere, and a browser session that saves, uploads
  and downloads writes nothing outside the presets folder (every write-like system call of the
  server traced with ``strace``).

Browser tests skip when ``/usr/bin/chromium`` or Playwright is missing, unless
``PEPPER_MPC_REQUIRE_BROWSER=1`` (then they fail). Servers listen on 127.0.0.1, on free ports,
and are stopped by the fixtures. No timing asserts: wall-clock limits only bound the waits.
"""

from __future__ import annotations

import dataclasses
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import app.backend as backend
import app.lane as lane_module
from app.backend import DASHBOARD_PATH, PLOT_ROWS, TRAIL_POINTS, Session
from app.presets import MAX_NAME_LENGTH, PresetStore
from pepper_mpc.config import MAX_PRESET_BYTES, Config, default_config, dump_config, load_config
from pepper_mpc.errors import ConfigError

from .helpers import rss_bytes, wait_until

ROOT = Path(__file__).resolve().parent.parent
#: Figures printed for the notes (run with ``-s`` to see them).
FIGURES: dict[str, str] = {}


def _figure(key: str, text: str) -> None:
    FIGURES[key] = text
    print(f"\n[figure] {key}: {text}")


def _wait(predicate, timeout: float = 15.0, step: float = 0.02) -> bool:
    return wait_until(predicate, timeout, step)


# ----------------------------------------------------------------------------- browser


def _open_page(browser, url: str, downloads: bool = False):
    context = browser.new_context(
        viewport={"width": 1200, "height": 800}, accept_downloads=downloads
    )
    page = context.new_page()
    page.goto(url)
    # 60 s as in test_app_browser.py: a loaded machine renders WebGL in software.
    page.wait_for_function(
        "() => !document.body.innerText.includes('Connecting...')", timeout=60_000
    )
    page.wait_for_function(
        "() => window.__viserMutable && "
        "window.__viserMutable.nodeRefFromName['/robot'] !== undefined",
        timeout=60_000,
    )
    return page


def _slider(page, label: str):
    ident = page.locator("label", has_text=label).first.get_attribute("for")
    assert ident, f"no label {label!r}"
    return page.locator(f'[id="{ident}"]').get_by_role("slider")


def _robot_xy(page) -> np.ndarray:
    return np.array(
        page.evaluate(
            "() => { const n = window.__viserMutable.nodeRefFromName['/robot'];"
            " return [n.position.x, n.position.y]; }"
        ),
        dtype=float,
    )


class _Running:
    """A dashboard in this process with its 30 Hz frame loop in a thread."""

    def __init__(self, presets: Path, playing: bool = False) -> None:
        from app.cli import Dashboard

        self.dash = Dashboard("127.0.0.1", 0, presets, default_config(), "default", playing=playing)
        self.frame_errors: list[BaseException] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._frames, daemon=True)
        self.dash.start()
        self._thread.start()

    def _frames(self) -> None:
        while not self._stop.is_set():
            try:
                self.dash.frame()
            except Exception as exc:  # noqa: BLE001 - recorded, the test asserts on it
                self.frame_errors.append(exc)
            time.sleep(1 / 30)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.dash.port}/"

    def clients(self) -> int:
        return len(self.dash.server.get_clients())

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.dash.stop()


@pytest.fixture
def thread_errors(monkeypatch: pytest.MonkeyPatch) -> list:
    """Exceptions that end any thread (the loop thread included) during the test."""
    errors: list = []
    previous = threading.excepthook

    def hook(args) -> None:
        errors.append(args)
        previous(args)

    monkeypatch.setattr(threading, "excepthook", hook)
    return errors


# ----------------------------------------------------------------------------- long run


@pytest.mark.browser
def test_three_browser_clients_for_three_simulated_minutes_bounded_memory(
    browser, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, thread_errors
) -> None:
    """Three Chromium pages watch a playing dashboard at 8x until t = 180 s (simulated).

    The CSV history is shrunk to 300 rows (30 s at T = 0.1 s) so that every buffer wraps within
    the first 30 simulated seconds: from then on the memory must stay flat. Bound: RSS growth
    of this process (server, session and frame loop) between t = 45 s and t = 180 s < 5 MiB.
    """
    rows_cap = 300
    monkeypatch.setattr(lane_module, "HISTORY_ROWS", rows_cap)
    running = _Running(tmp_path / "presets")
    contexts = []
    try:
        pages = [_open_page(browser, running.url) for _ in range(3)]
        contexts = [p.context for p in pages]
        assert _wait(lambda: running.clients() == 3, 30), running.clients()
        session = running.dash.session
        session.set_sim_speed(8.0)
        wall0 = time.monotonic()
        session.play()
        assert _wait(lambda: session.snapshot().time >= 45.0, 60, 0.1), session.snapshot().time
        rss_45, wall_45 = rss_bytes(), time.monotonic()
        assert _wait(lambda: session.snapshot().time >= 180.0, 90, 0.1), session.snapshot().time
        rss_180, wall_180 = rss_bytes(), time.monotonic()
        snap = session.snapshot()
        # Every page still receives the scene: the robot moves on each of them (0.3 s wall
        # is about 1 m of path at 8x).
        starts = [_robot_xy(p) for p in pages]
        time.sleep(0.3)
        moved = [
            float(np.linalg.norm(_robot_xy(p) - s)) for p, s in zip(pages, starts, strict=True)
        ]
        assert running.clients() == 3
    finally:
        for context in contexts:
            context.close()
        running.stop()
    lane = session.main
    assert len(lane.rows) == lane.rows.maxlen == rows_cap
    assert len(lane.trail_base) == len(lane.trail_cop) == TRAIL_POINTS
    assert len(snap.main.plots.t) == PLOT_ROWS
    assert len(snap.main.trail_base) == TRAIL_POINTS
    assert session.latencies.maxlen is not None and session._rtf.maxlen is not None
    assert snap.main.numbers.errors == 0 and snap.main.numbers.failures == 0
    assert not thread_errors and not running.frame_errors
    assert all(m > 0.05 for m in moved), moved
    growth = rss_180 - rss_45
    periods = snap.main.numbers.periods
    _figure(
        "long_run",
        f"3 Chromium clients, t = {snap.time:.1f} s simulated in "
        f"{wall_180 - wall0:.1f} s wall (x{snap.time / (wall_180 - wall0):.2f}), "
        f"{periods} periods, {running.dash.frames} frames, missed deadlines "
        f"{session.missed_deadlines}; RSS {rss_45 / 2**20:.1f} MiB at t=45 s -> "
        f"{rss_180 / 2**20:.1f} MiB at t=180 s ({growth / 2**20:+.2f} MiB over "
        f"{wall_180 - wall_45:.1f} s wall); rows {len(lane.rows)}/{rows_cap}, trail "
        f"{len(lane.trail_base)}/{TRAIL_POINTS}, plot {len(snap.main.plots.t)}/"
        f"{PLOT_ROWS}; robot moved {min(moved):.2f}..{max(moved):.2f} m on the pages",
    )
    assert growth < 5 * 2**20, f"RSS grew by {growth / 2**20:.2f} MiB with full buffers"


def test_full_history_buffer_has_a_bounded_size() -> None:
    """The real cap: HISTORY_ROWS rows of the size a period's row has (sys.getsizeof of the
    row list and its values), per lane. The bound is what a full buffer can cost."""
    session = Session(dataclasses.replace(default_config(), path=DASHBOARD_PATH), playing=False)
    for _ in range(20):
        session.step_once()
    row = session.main.rows[-1]
    per_row = sys.getsizeof(row) + sum(sys.getsizeof(v) for v in row)
    full = per_row * backend.HISTORY_ROWS
    _figure(
        "history_cap",
        f"{backend.HISTORY_ROWS} rows x {per_row} B = "
        f"{full / 2**20:.1f} MiB per lane at most (2 lanes in compare mode)",
    )
    assert session.main.rows.maxlen == backend.HISTORY_ROWS
    assert full < 32 * 2**20


# ----------------------------------------------------------------------------- presets

#: The child saves preset "mine" over an existing one and is told where to stop.
_CHILD = textwrap.dedent("""
    import dataclasses, os, sys, time
    sys.path.insert(0, {root!r})
    import pepper_mpc.files as files
    from app.presets import PresetStore
    from pepper_mpc.config import default_config

    mode, folder = sys.argv[1], sys.argv[2]
    store = PresetStore(folder)
    base = default_config()

    def config(alpha1):
        return dataclasses.replace(base, weights=dataclasses.replace(base.weights,
                                                                     alpha1=alpha1))

    def block(*args, **kwargs):
        print("blocked", flush=True)
        time.sleep(60)  # killed long before
        sys.exit(3)

    if mode == "before_rename":
        files.os.replace = block
    elif mode == "mid_write":
        real_write = os.write

        def half(fd, data):  # files.Output writes through os.write
            real_write(fd, bytes(data)[: len(data) // 2])
            block()

        files.os.write = half
    if mode == "loop":
        print("looping", flush=True)
        for i in range(1_000_000):
            store.save("mine", config(2.0 if i % 2 else 3.0), overwrite=True)
    else:
        store.save("mine", config(99.0), overwrite=True)
        print("saved (not expected)", flush=True)
""")


def _child(mode: str, folder: Path) -> subprocess.Popen:
    script = folder.parent / "child.py"
    script.write_text(_CHILD.format(root=str(ROOT)))
    return subprocess.Popen(
        [sys.executable, str(script), mode, str(folder)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _old_preset(tmp_path: Path) -> tuple[PresetStore, Path, bytes, Config]:
    store = PresetStore(tmp_path / "presets")
    base = default_config()
    old = dataclasses.replace(base, weights=dataclasses.replace(base.weights, alpha1=7.0))
    file = store.save("mine", old)
    return store, file, file.read_bytes(), old


@pytest.mark.parametrize("mode", ["before_rename", "mid_write"])
def test_save_killed_mid_save_leaves_the_old_preset(tmp_path: Path, mode: str) -> None:
    """SIGKILL while the temporary file is written (half of it) or complete but not renamed:
    the preset keeps its old bytes, loads as before, and the leftover temporary file is
    neither listed nor loadable as a preset."""
    store, file, before, old = _old_preset(tmp_path)
    proc = _child(mode, store.user_dir)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline().strip()
        assert line == "blocked", (line, proc.stderr.read() if proc.poll() is not None else "")
        temps = list(store.user_dir.glob(".mine.yaml.*.tmp"))
        assert len(temps) == 1, temps  # the save really was in progress
        written = temps[0].stat().st_size
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    assert file.read_bytes() == before
    assert load_config(file) == old and store.load("mine") == old
    assert [e.name for e in store.entries() if not e.shipped] == ["mine"]
    new_text = dump_config(
        dataclasses.replace(old, weights=dataclasses.replace(old.weights, alpha1=99.0))
    )
    if mode == "mid_write":
        assert 0 < written < len(new_text.encode())  # a half file existed, beside the old one
    _figure(f"kill_{mode}", f"killed with a {written} B temporary file; old preset intact")


def test_saves_killed_at_random_moments_leave_a_whole_preset(tmp_path: Path) -> None:
    """A child saves two configurations alternately as fast as it can; it is SIGKILLed at 8
    random moments (seeded). After each kill the file is one of the two, whole."""
    store, file, _, _ = _old_preset(tmp_path)
    rng = random.Random(8)
    seen: set[float] = set()
    saves = 0
    for _ in range(8):
        proc = _child("loop", store.user_dir)
        try:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "looping"
            time.sleep(rng.uniform(0.05, 0.4))
            proc.send_signal(signal.SIGKILL)
            assert proc.wait(10) == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()
        alpha1 = load_config(file).weights.alpha1  # whole and valid, else ConfigError
        assert alpha1 in (2.0, 3.0, 7.0)
        seen.add(alpha1)
        saves += 1
    leftovers = list(store.user_dir.glob(".mine.yaml.*.tmp"))
    assert [e.name for e in store.entries() if not e.shipped] == ["mine"]
    _figure(
        "kill_random",
        f"{saves} kills at random moments: file always whole "
        f"(values seen {sorted(seen)}), {len(leftovers)} orphan temporary files left",
    )


BAD_NAMES = [
    "..",
    "../evil",
    "../../etc/passwd",
    "/tmp/evil",
    "/etc/passwd",
    "a/b",
    "a\\b",
    "..\\evil",
    "x\x00y",
    "\x00",
    "",
    "   ",
    "a" * (MAX_NAME_LENGTH + 1),
    "a" * 10_000,
    ".hidden",
    "~/evil",
    "C:\\evil",
    "a\u2215b",
    "ev\nil",
    "evil\n.yaml",
    "ñ/../x",
    "a/../../b.yaml",
]


@pytest.mark.parametrize("name", BAD_NAMES, ids=lambda n: repr(n)[:20])
def test_names_that_leave_the_folder_are_refused(tmp_path: Path, name: str) -> None:
    home = tmp_path / "home"
    (home / "presets").mkdir(parents=True)
    store = PresetStore(home / "presets")
    with pytest.raises(ConfigError) as info:
        store.save(name, default_config())
    assert str(info.value) and "name" in str(info.value)
    with pytest.raises(ConfigError):
        store.user_path(name)
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


@settings(max_examples=500, deadline=None)
@given(st.text(max_size=80) | st.sampled_from(["evil\n.yaml", "a\r", "x.yml", " b ", "c\t"]))
def test_any_accepted_name_lands_directly_in_the_folder(name: str) -> None:
    """Whatever text a client sends as a name: refused, or a file directly in the folder
    whose name is on the allow-list (no separators, no control characters)."""
    store = PresetStore("/nonexistent/presets")
    try:
        path = store.user_path(name)
    except ConfigError as exc:
        assert "name" in str(exc)
        return
    assert path.parent == store.user_dir
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_. -]*\.yaml", path.name), repr(path.name)
    assert ".." not in path.name


def test_panel_save_with_a_bad_name_says_why_and_writes_nothing(tmp_path: Path) -> None:
    """Through the page's callback (a Save click from Python): a message, no file."""
    running = _Running(tmp_path / "presets")
    try:
        panel = running.dash.panel
        for name in ("../evil", "/tmp/evil", "a/b", "", "x\x00y", "a" * 200):
            panel.preset_name.value = name
            panel._save_preset(None)
            assert panel.message.content.startswith("**Error:**"), (name, panel.message.content)
            assert "name" in panel.message.content
    finally:
        running.stop()
    assert not (tmp_path / "presets").exists() or not any((tmp_path / "presets").iterdir())
    assert not (tmp_path / "evil.yaml").exists() and not Path("/tmp/evil.yaml").exists()


def test_a_symlink_in_the_folder_is_replaced_not_followed(tmp_path: Path) -> None:
    """A preset file that is a symlink to a file outside: saving replaces the link (rename
    over it) and the outside file keeps its bytes."""
    store = PresetStore(tmp_path / "presets")
    store.user_dir.mkdir()
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me\n")
    (store.user_dir / "mine.yaml").symlink_to(outside)
    store.save("mine", default_config(), overwrite=True)
    assert outside.read_text() == "keep me\n"
    assert not (store.user_dir / "mine.yaml").is_symlink()
    assert load_config(store.user_dir / "mine.yaml") == default_config()


TAGGED = [
    b"weights: !!python/object/apply:os.system ['touch /tmp/pepper_pwned']\n",
    b"!!python/object/new:os.system [echo pwned]\n",
    b"weights: !!python/name:os.system\n",
    b"weights: {alpha1: !!python/object/apply:float ['3']}\n",
    b"controller: !custom {horizon: 10}\n",
    b"weights: &a {alpha1: 1.0}\nother: *a\n",
]


@pytest.mark.parametrize("content", TAGGED, ids=range(len(TAGGED)))
def test_yaml_tags_are_refused(tmp_path: Path, content: bytes) -> None:
    store = PresetStore(tmp_path / "presets")
    with pytest.raises(ConfigError) as info:
        store.parse_upload("evil.yaml", content)
    assert str(info.value)
    store.user_dir.mkdir()
    (store.user_dir / "evil.yaml").write_bytes(content)
    with pytest.raises(ConfigError):
        store.load("evil")
    assert not Path("/tmp/pepper_pwned").exists()


def test_panel_upload_over_the_limit_or_tagged_is_refused(tmp_path: Path) -> None:
    """Through the upload callback: refusal in the page, the configuration unchanged."""
    from viser._gui_handles import UploadedFile

    running = _Running(tmp_path / "presets")
    try:
        panel, session = running.dash.panel, running.dash.session
        before = session.desired_config()
        big = b"# padding\n" * (MAX_PRESET_BYTES // 10 + 1)
        cases = [
            ("big.yaml", big, "larger than"),
            ("tag.yaml", TAGGED[0], "tag"),
            ("junk.yaml", bytes(range(256)) * 4, ""),
        ]
        for filename, content, expect in cases:
            panel.upload._impl.value = UploadedFile(name=filename, content=content)
            panel._upload_preset(None)
            assert panel.message.content.startswith("**Error:**"), panel.message.content
            assert expect in panel.message.content
            assert session.desired_config() is before
        good = dump_config(
            dataclasses.replace(before, weights=dataclasses.replace(before.weights, alpha1=5.0))
        ).encode()
        assert len(big) > MAX_PRESET_BYTES > len(good)
        panel.upload._impl.value = UploadedFile(name="good.yaml", content=good)
        panel._upload_preset(None)
        assert session.desired_config().weights.alpha1 == 5.0
    finally:
        running.stop()
    assert not (tmp_path / "presets").exists()  # an upload alone writes nothing


# ----------------------------------------------------------------------------- many clients


def test_concurrent_changes_apply_whole_between_periods(thread_errors) -> None:
    """Eight threads change settings while the loop plays at 8x.

    Threads 0-2 set (alpha1, alpha2, alpha3) = (v, v, v) (the same keys), threads 3-4 set
    (v max, a max) = (u, 2 u), threads 5-6 set horizon N, thread 7 the reference speed, each
    value unique. Every configuration the loop published and every controller it ran must be
    one a client set (never a mix inside one change), versions only increase, and the final
    applied configuration is the desired one, holding the last value some thread wrote.
    """
    session = Session(dataclasses.replace(default_config(), path=DASHBOARD_PATH), playing=True)
    session.set_sim_speed(8.0)
    applied: list[tuple[int, Config, object, float]] = []

    def listener(snap) -> None:  # loop thread
        applied.append(
            (snap.config_version, snap.config, session.main.controller.config, snap.time)
        )

    session.add_listener(listener)
    desired: list[Config] = [session.desired_config()]
    desired_lock = threading.Lock()
    last: dict[int, float] = {}
    rounds = 40

    def client(i: int) -> None:
        rng = random.Random(i)
        for k in range(rounds):
            if i <= 2:
                v = 1.0 + 100 * i + k
                changes = {"weights": {"alpha1": v, "alpha2": v, "alpha3": v}}
            elif i <= 4:
                v = round(0.2 + 0.6 * (i - 3) + 0.01 * k, 6)
                changes = {"limits": {"base_velocity": v, "base_acceleration": 2 * v}}
            elif i <= 6:
                v = 8 + (i - 5) * 20 + (k % 20)
                changes = {"controller": {"horizon": v}}
            else:
                v = 0.2 + 0.01 * k
                new_path = session.set_speed(v)
                with desired_lock:
                    desired.append(dataclasses.replace(session.desired_config(), path=new_path))
                last[i] = v
                time.sleep(rng.uniform(0.0, 0.01))
                continue
            config = session.update_config(changes)
            with desired_lock:
                desired.append(config)
            last[i] = v
            time.sleep(rng.uniform(0.0, 0.01))

    session.start()
    try:
        threads = [threading.Thread(target=client, args=(i,)) for i in range(8)]
        t_start = session.snapshot().time
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert _wait(lambda: session.snapshot().config == session.desired_config(), 10)
        t_end = session.snapshot().time
        assert _wait(lambda: session.snapshot().time > t_end + 0.5, 10)  # still advancing
        alive = session._thread is not None and session._thread.is_alive()
    finally:
        session.stop()
    assert alive and not thread_errors
    final = session.desired_config()
    snap = session.snapshot()
    assert snap.config == final
    assert snap.main.numbers.errors == 0 and snap.message == ""

    def sections(c) -> tuple:
        return (c.weights, c.limits, c.controller, c.robot, c.sim)

    # Each set_speed records a config only approximately (read after its own change): use
    # the paths set as the reference for the path, the update_config results for the rest.
    whole = {sections(c) for c in desired}
    paths = {c.path for c in desired}
    versions = [v for v, _, _, _ in applied]
    assert versions == sorted(versions)
    for _, config, ran, _ in applied:
        w, lim = config.weights, config.limits
        assert (
            w.alpha1 == w.alpha2 == w.alpha3
            or (w.alpha1, w.alpha2)
            == (default_config().weights.alpha1, default_config().weights.alpha2)
            and w.alpha3 == default_config().weights.alpha3
        )
        assert (
            lim.base_acceleration == pytest.approx(2 * lim.base_velocity)
            or lim == default_config().limits
        )
        assert sections(ran) == sections(config)  # the controller runs the published config
        assert config.path in paths
        if sections(config) not in whole:
            # Only a speed change can interleave: the rest must be some client's config.
            assert any(sections(config)[:3] == sections(c)[:3] for c in desired)
    fw, fl = final.weights, final.limits
    assert fw.alpha1 in {last[i] for i in range(3)}
    assert fl.base_velocity in {last[i] for i in (3, 4)}
    assert final.controller.horizon in {last[i] for i in (5, 6)}
    assert final.path.speed == pytest.approx(last[7])
    distinct = len({sections(c) for _, c, _, _ in applied})
    _figure(
        "concurrency",
        f"8 threads x {rounds} changes ({len(desired) - 1} accepted), "
        f"{len(applied)} publications with {distinct} distinct configurations, "
        f"t {t_start:.1f} -> {t_end:.1f} s simulated during the changes; "
        f"median change-to-controller latency "
        f"{1e3 * float(np.median(list(session.latencies))):.1f} ms",
    )


@pytest.mark.browser
def test_page_closed_mid_callback_does_not_disturb_the_loop(
    browser, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd, thread_errors
) -> None:
    """A slider callback from a page is held inside ``Session.update_config`` while the test
    closes that page; the callback then finishes with a refusal, so the panel notifies a
    client that is gone (viser only warns). The loop keeps advancing, no thread dies, no
    traceback is printed, and the other page's change still applies."""
    running = _Running(tmp_path / "presets", playing=True)
    contexts = []
    session = running.dash.session
    entered, release = threading.Event(), threading.Event()
    real = session.update_config
    held: list[str] = []

    def slow_update(changes, ghost=False):
        if not held:
            held.append(threading.current_thread().name)
            entered.set()
            release.wait(20)
            raise ConfigError("refused on purpose", "weights.alpha3", "test")
        return real(changes, ghost)

    try:
        watcher = _open_page(browser, running.url)
        doomed = _open_page(browser, running.url)
        contexts = [watcher.context, doomed.context]
        assert _wait(lambda: running.clients() == 2, 20)
        session.set_sim_speed(8.0)
        monkeypatch.setattr(session, "update_config", slow_update)
        slider = _slider(doomed, "alpha_3")
        slider.focus()
        doomed.keyboard.press("End")
        assert entered.wait(20), "the callback never reached the session"
        doomed.context.close()
        contexts.remove(doomed.context)
        assert _wait(lambda: running.clients() == 1, 20)
        t_closed = session.snapshot().time
        release.set()
        assert _wait(lambda: session.snapshot().time > t_closed + 2.0, 20)
        assert session.desired_config().weights.alpha3 == 1.0
        # The remaining page still drives the session.
        other = _slider(watcher, "alpha_1")
        other.focus()
        watcher.keyboard.press("Home")
        assert _wait(
            lambda: session.main.controller.config.weights.alpha1 == pytest.approx(1e-3), 15
        )
        alive = session._thread is not None and session._thread.is_alive()
    finally:
        release.set()
        for context in contexts:
            context.close()
        running.stop()
    out, err = capfd.readouterr()
    assert alive and not thread_errors and not running.frame_errors
    assert "Traceback" not in out + err, out + err
    assert session.snapshot().main.numbers.errors == 0
    _figure(
        "disconnect",
        f"page closed inside the callback at t = {t_closed:.1f} s; loop at "
        f"t = {session.snapshot().time:.1f} s at the end; loop thread alive; no traceback",
    )


# ----------------------------------------------------------------------------- exposure


def _listening(pid: int) -> list[tuple[str, int]]:
    """(address, port) of the TCP sockets ``pid`` listens on, from ``/proc``."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table, v6 in (("tcp", False), ("tcp6", True)):
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            parts = line.split()
            local, state, inode = parts[1], parts[3], parts[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            addr_hex, port_hex = local.split(":")
            raw = bytes.fromhex(addr_hex)
            if v6:
                import ipaddress

                words = [raw[i : i + 4][::-1] for i in range(0, 16, 4)]
                addr = str(ipaddress.IPv6Address(b"".join(words)))
            else:
                addr = ".".join(str(b) for b in raw[::-1])
            out.append((addr, int(port_hex, 16)))
    return out


def _start_cli(
    extra: list[str],
    tmp_path: Path,
    env: dict | None = None,
    prefix: list[str] | None = None,
    cwd: Path | None = None,
):
    cmd = (prefix or []) + [
        sys.executable,
        "-m",
        "pepper_mpc.cli",
        "dashboard",
        "--port",
        "0",
        "--presets-dir",
        str(tmp_path / "presets"),
        *extra,
    ]
    full_env = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.Popen(
        cmd,
        cwd=cwd or ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=full_env,
    )


def _read_url(proc) -> str:
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("http://"):
            return line.strip()
    raise AssertionError(f"no URL; stderr: {proc.stderr.read() if proc.stderr else ''}")


def _finish(proc, timeout: float = 30) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return proc.returncode, err


def _server_pid(proc) -> int:
    """The Python process (the child of strace when traced)."""
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children")
    kids = children.read_text().split() if children.exists() else []
    return int(kids[0]) if kids else proc.pid


def test_cli_listens_on_loopback_by_default(tmp_path: Path) -> None:
    proc = _start_cli(["--max-seconds", "3"], tmp_path)
    try:
        url = _read_url(proc)
        port = int(url.rsplit(":", 1)[1].strip("/"))
        sockets = _listening(proc.pid)
    finally:
        code, err = _finish(proc)
    assert code == 0, err
    assert sockets and all(addr == "127.0.0.1" for addr, _ in sockets), sockets
    assert ("127.0.0.1", port) in sockets
    assert "warning" not in err.lower()
    _figure("bind_default", f"listening sockets {sockets}, no warning")


def test_cli_warns_when_told_to_listen_elsewhere(tmp_path: Path) -> None:
    """--host 0.0.0.0: a warning on stderr and a socket on 0.0.0.0. No traffic is sent to
    it at all (not even over loopback); the server stops by itself after 2 s."""
    proc = _start_cli(["--host", "0.0.0.0", "--max-seconds", "2"], tmp_path)
    try:
        url = _read_url(proc)
        sockets = _listening(proc.pid)
    finally:
        code, err = _finish(proc)
    assert code == 0, err
    assert url.startswith("http://0.0.0.0:")
    assert [addr for addr, _ in sockets] == ["0.0.0.0"], sockets
    assert "warning: listening on 0.0.0.0" in err and "token" in err
    assert "?token=" in url
    _figure(
        "bind_other", f"--host 0.0.0.0: sockets {sockets}; stderr warns: {err.splitlines()[0]!r}"
    )


_WRITES = re.compile(
    r"^\d+\s+(openat|open|creat|rename|renameat2?|mkdir|mkdirat|unlink|"
    r"unlinkat|truncate|link|linkat|symlink|symlinkat|chmod|fchmodat)"
    r"\((.*)\)\s+=\s+(-?\d+)"
)


def _written_paths(trace: Path, cwd: Path) -> list[str]:
    """Paths the traced processes opened for writing, created, renamed, removed or chmodded
    (successfully or not)."""
    out = []
    for line in trace.read_text(errors="replace").splitlines():
        m = _WRITES.match(line)
        if not m:
            continue
        call, args = m.group(1), m.group(2)
        if call in ("openat", "open") and not re.search(r"O_WRONLY|O_RDWR|O_CREAT|O_TRUNC", args):
            continue
        for path in re.findall(r'"((?:[^"\\]|\\.)*)"', args):
            p = Path(path)
            out.append(str(p if p.is_absolute() else cwd / p))
    return out


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in folder.rglob("*")
    }


@pytest.mark.browser
def test_a_browser_session_writes_only_inside_the_presets_folder(browser, tmp_path: Path) -> None:
    """The command line under ``strace -f`` with HOME, cwd and TMPDIR in empty folders and
    the default presets folder (~/.config/pepper-mpc/presets). A page saves a preset twice
    (overwrite), uploads one, downloads the YAML and the CSV. Every write-like system call
    of the server names a path inside the presets folder (or /dev/null); HOME outside the
    presets folder, cwd and TMPDIR end as they began."""
    if shutil.which("strace") is None:
        pytest.skip("strace is not installed")
    home, cwd, tmp = tmp_path / "home", tmp_path / "cwd", tmp_path / "tmp"
    for d in (home, cwd, tmp):
        d.mkdir()
    (home / "keep.txt").write_text("x\n")
    presets = home / ".config" / "pepper-mpc" / "presets"
    trace = tmp_path / "trace.txt"
    before = {"home": _tree(home), "cwd": _tree(cwd), "tmp": _tree(tmp)}
    calls = (
        "openat,open,creat,rename,renameat,renameat2,mkdir,mkdirat,unlink,unlinkat,"
        "truncate,link,linkat,symlink,symlinkat,chmod,fchmodat"
    )
    cmd = [
        sys.executable,
        "-m",
        "pepper_mpc.cli",
        "dashboard",
        "--port",
        "0",
        "--paused",
        "--max-seconds",
        "180",  # a bound only: the test stops it with Ctrl-C (40 s ran out under load)
    ]
    env = dict(
        os.environ,
        PYTHONPATH=str(ROOT),
        HOME=str(home),
        TMPDIR=str(tmp),
        PYTHONDONTWRITEBYTECODE="1",
        XDG_CONFIG_HOME="",
        XDG_CACHE_HOME="",
    )
    for key in ("XDG_CONFIG_HOME", "XDG_CACHE_HOME"):
        env.pop(key)
    proc = subprocess.Popen(
        ["strace", "-f", "-qq", "-e", f"trace={calls}", "-o", str(trace), *cmd],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    context = None
    try:
        url = _read_url(proc)
        page = _open_page(browser, url, downloads=True)
        context = page.context
        name_input = page.locator(
            "xpath=//label[text()='preset name']/ancestor::div"
            "[contains(@class, 'mantine-Flex-root')][1]//input"
        )
        name_input.fill("browser_saved")
        name_input.press("Enter")
        page.get_by_role("button", name="Save preset").click()
        assert _wait(lambda: (presets / "browser_saved.yaml").exists(), 20)
        page.get_by_role("button", name="Save preset").click()
        page.get_by_role("button", name="Overwrite").click()
        time.sleep(0.5)
        upload = tmp_path / "up.yaml"
        upload.write_bytes(
            dump_config(
                dataclasses.replace(
                    default_config(),
                    weights=(dataclasses.replace(default_config().weights, alpha1=4.0)),
                )
            ).encode()
        )
        with page.expect_file_chooser(timeout=10_000) as chooser:
            page.get_by_role("button", name="Upload YAML").click()
        chooser.value.set_files(str(upload))
        assert _wait(lambda: "Loaded 'up.yaml'" in page.inner_text("body"), 20)
        for button, filename in (
            ("Download YAML", ".yaml"),
            ("Download run CSV", "run.csv"),
            ("Export path (--path YAML)", "path.yaml"),
        ):
            with page.expect_download(timeout=20_000) as info:
                page.get_by_role("button", name=button).click()
            assert info.value.suggested_filename.endswith(filename)
        name_input.fill("../escape")
        name_input.press("Enter")
        page.get_by_role("button", name="Save preset").click()
        assert _wait(lambda: "may not contain" in page.inner_text("body"), 10)
    finally:
        if context is not None:
            context.close()
        if proc.poll() is None:
            os.kill(_server_pid(proc), signal.SIGINT)  # the traced dashboard stops on Ctrl-C
        code, err = _finish(proc)
    assert code == 0, err
    written = _written_paths(trace, cwd)
    allowed = (str(presets) + os.sep, "/dev/null", "/dev/shm/", "/dev/tty")
    outside = sorted(
        {
            p
            for p in written
            if not (p == str(presets) or p.startswith(allowed))
            and not str(presets).startswith(p + os.sep)
        }
    )
    assert not outside, outside
    after_home = {k: v for k, v in _tree(home).items() if not k.startswith(".config")}
    assert after_home == before["home"]
    assert sorted(_tree(home)) == sorted(
        [
            *before["home"],
            ".config",
            ".config/pepper-mpc",
            ".config/pepper-mpc/presets",
            ".config/pepper-mpc/presets/browser_saved.yaml",
        ]
    )
    assert _tree(cwd) == before["cwd"] and _tree(tmp) == before["tmp"]
    assert not (home / ".config" / "pepper-mpc" / "escape.yaml").exists()
    in_presets = sorted({p for p in written if p.startswith(str(presets))})
    _figure(
        "writes",
        f"{len(written)} write-like calls traced, all inside the presets "
        f"folder: {[Path(p).name for p in in_presets]}",
    )
