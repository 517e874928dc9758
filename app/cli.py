"""``pepper-mpc dashboard``: the live tuning dashboard on a viser server.

It prints the URL it really got (a line beginning ``http://``; viser moves to the next port
when the asked one is busy), serves the page, runs the MPC loop in real time and stops on
Ctrl-C or after ``--max-seconds``. The default host is loopback; any other host is warned
about on stderr, and the page then needs the secret token printed in the URL. The server
answers only to its own address (and ``--allow-host`` names) and only to its own page
(``app/security.py``).
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import math
import sys
import threading
import time
from pathlib import Path

from pepper_mpc.presets import DEFAULT_PRESETS_DIR

#: Frame rate of the scene (Hz).
FRAME_RATE = 30.0
#: The first camera, relative to the robot's base (m): where it is and what it looks at.
CAMERA_OFFSET = (0.85, -1.5, 1.45)
CAMERA_LOOK = (-0.2, 0.2, 0.4)

#: Shortest rest between two frames (s), even when late.
MIN_FRAME_REST = 0.005

_log = logging.getLogger("pepper_mpc.dashboard")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The dashboard's options (called by ``pepper_mpc.cli``)."""
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1, this machine only)",
    )
    parser.add_argument(
        "--port",
        type=int,
        default=8080,
        help="port (default 8080; the next free one if busy; 0: any free)",
    )
    parser.add_argument(
        "--presets-dir",
        default=str(DEFAULT_PRESETS_DIR),
        metavar="DIR",
        help=f"folder of your presets (default {DEFAULT_PRESETS_DIR})",
    )
    parser.add_argument(
        "--preset",
        default="default",
        metavar="NAME_OR_PATH",
        help="initial preset: shipped name, user preset name, or a file",
    )
    parser.add_argument(
        "--scenario",
        default=None,
        metavar="NAME",
        help="initial path: 'loop' or a named scenario (default: the preset's path, else 'loop')",
    )
    parser.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="another name the page may be reached by (repeatable); requests naming any "
        "other host are refused (DNS rebinding)",
    )
    parser.add_argument("--paused", action="store_true", help="start paused")
    parser.add_argument(
        "--sim-speed",
        type=_sim_speed,
        default=1.0,
        metavar="X",
        help="simulated seconds per wall second (default 1)",
    )
    parser.add_argument(
        "--max-seconds",
        type=_seconds,
        default=None,
        metavar="S",
        help="stop by itself after S wall seconds (tests, demos)",
    )


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= 7 * 24 * 3600):
        raise argparse.ArgumentTypeError(f"must be > 0 and at most a week, got {text!r}")
    return value


def _sim_speed(text: str) -> float:
    lo, hi = 0.05, 8.0  # backend.SIM_SPEED_RANGE (not imported: keeps --help light)
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a factor, got {text!r}") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {text!r}")
    return value


def is_loopback(host: str) -> bool:
    """Whether ``host`` only reaches this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _initial_config(args: argparse.Namespace, store):  # -> (Config, str)
    return store.resolve(args.preset)  # the rule of pepper-mpc run --preset too


class Dashboard:
    """The server, the session, the panel and the scene, wired together.

    Args:
        host, port: where to listen (``port=0``: any free port).
        presets_dir: folder of the user's presets.
        config: initial configuration; preset: its name.
        playing: start playing.
        allowed_hosts: other names the page may be reached by (``--allow-host``).
        token: secret the page's URL must carry (``None``: none; required off loopback by
            :func:`run`).
    """

    def __init__(
        self,
        host: str,
        port: int,
        presets_dir: str | Path,
        config,
        preset: str,
        playing: bool = True,
        scenario: str | None = None,
        allowed_hosts: tuple[str, ...] = (),
        token: str | None = None,
    ) -> None:
        from .page import serving_page
        from .panel import Panel
        from .presets import PresetStore
        from .scene import Scene
        from .security import Guard, make_server
        from .session import Session

        self.store = PresetStore(presets_dir)
        self.session = Session(config, preset=preset, playing=playing)
        if scenario is not None:
            self.session.load_scenario(scenario)
            self.session.apply_pending()
        self.guard = Guard(host, allowed_hosts, token)
        with serving_page():  # viser's page with the dashboard's script (app/page.py)
            self.server = make_server(self.guard, port)
        self.scene = Scene(self.server)
        self.panel = Panel(
            self.server, self.session, self.store, see_through=self.scene.robot.see_through
        )
        from .tune_panel import attach_tune  # the Tune folder (issue 16), with Optuna only

        self.tune = attach_tune(
            self.server.gui,
            self.session,
            self.store,
            Path(presets_dir).expanduser().parent / "tune",
            self.panel.say,
        )
        # The first view: the robot close, from its front right, as in the README's
        # picture; the page's follow-robot camera then keeps it in view.
        bx, by = self.session.snapshot().main.pose.base
        camera = self.server.initial_camera
        camera.position = (bx + CAMERA_OFFSET[0], by + CAMERA_OFFSET[1], CAMERA_OFFSET[2])
        camera.look_at = (bx + CAMERA_LOOK[0], by + CAMERA_LOOK[1], CAMERA_LOOK[2])
        camera.up = (0.0, 0.0, 1.0)
        self.frames = 0
        self.frame_errors = 0
        self._stop_frames = threading.Event()
        self._frame_thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self.server.get_port()

    def start(self) -> None:
        self.session.start()

    def frame(self) -> None:
        """Draw one frame (the frame loop calls this at ``FRAME_RATE``)."""
        now = time.monotonic()
        snap = self.session.frame(now)
        self.panel.sync(snap, now)
        if self.tune is not None:
            self.tune.sync()
        self.scene.draw(snap)
        self.frames += 1

    def run_frames(self, max_seconds: float | None = None) -> None:
        """Draw at ``FRAME_RATE`` until ``max_seconds``, :meth:`stop` or Ctrl-C."""
        start = time.monotonic()
        next_frame = start
        period = 1.0 / FRAME_RATE
        while not self._stop_frames.is_set() and (
            max_seconds is None or time.monotonic() - start < max_seconds
        ):
            try:
                self.frame()
            except Exception:  # noqa: BLE001 - the page and the loop go on; logged
                self.frame_errors += 1
                if self.frame_errors <= 10 or self.frame_errors % 1000 == 0:
                    _log.exception("frame %d failed (%d so far)", self.frames, self.frame_errors)
            next_frame += period
            delay = next_frame - time.monotonic()
            if delay < -period:
                next_frame = time.monotonic()  # more than a frame late: do not catch up
            # Rest even when late, so that the server's own threads run.
            time.sleep(max(delay, MIN_FRAME_REST))

    def start_frame_thread(self) -> None:
        """Run :meth:`run_frames` in a background thread (tests, screenshots) until
        :meth:`stop`."""
        self._frame_thread = threading.Thread(
            target=self.run_frames, daemon=True, name="dashboard-frames"
        )
        self._frame_thread.start()

    def stop(self) -> None:
        self._stop_frames.set()
        if self._frame_thread is not None:
            self._frame_thread.join(5)
        if self.tune is not None:
            self.tune.job.stop()  # its worker processes
        self.session.stop()
        self.server.stop()


def run(args: argparse.Namespace) -> int:
    """Start the dashboard and serve until Ctrl-C or ``--max-seconds``."""
    from .presets import PresetStore

    store = PresetStore(args.presets_dir)
    config, preset = _initial_config(args, store)
    token = None
    if not is_loopback(args.host):
        from .security import Guard

        token = Guard.new_token()
        print(
            f"pepper-mpc dashboard: warning: listening on {args.host}, reachable from other "
            "machines; the page needs the token in the URL below (keep it secret: it can "
            "write presets), and the connection is not encrypted",
            file=sys.stderr,
        )
    if not 0 <= args.port <= 65535:
        print(f"pepper-mpc: error: --port must be in 0..65535, got {args.port}", file=sys.stderr)
        return 2
    dash = Dashboard(
        args.host,
        args.port,
        args.presets_dir,
        config,
        preset,
        playing=not args.paused,
        scenario=args.scenario,
        allowed_hosts=tuple(args.allow_host),
        token=token,
    )
    dash.session.set_sim_speed(args.sim_speed)
    print(dash.guard.url(args.host), flush=True)
    print(
        f"pepper-mpc dashboard: preset {preset!r}, user presets in {store.user_dir}; "
        "Ctrl-C to stop",
        file=sys.stderr,
        flush=True,
    )
    dash.start()
    try:
        dash.run_frames(args.max_seconds)
    except KeyboardInterrupt:
        print("pepper-mpc dashboard: stopped", file=sys.stderr)
    finally:
        dash.stop()
    return 0
