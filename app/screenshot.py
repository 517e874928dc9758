"""Take the README's picture: the dashboard with the robot mid-turn, in headless Chromium.

``python -m app.screenshot assets/dashboard.png [--time 5.3] [--scenario loop]`` starts a
dashboard on a free loopback port, paused, runs the loop to ``--time`` seconds of simulated
time (by default 5.3 s: on the dashboard's loop, 2.5 m at 0.5 m/s, the reference turned the
first corner at 5.0 s and the robot is in the turn), opens the page in Debian's Chromium
(``/usr/bin/chromium``, through Playwright) and saves a PNG.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from pepper_mpc.config import resolve_preset
from pepper_mpc.files import write_bytes

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="PNG file to write")
    parser.add_argument("--time", type=float, default=5.3, help="simulated seconds (s)")
    parser.add_argument("--scenario", default="loop")
    parser.add_argument("--preset", default="default")
    parser.add_argument("--compare", default="", help="ghost preset (compare mode)")
    parser.add_argument("--view", choices=("robot", "top"), default="robot")
    parser.add_argument("--see-through", action="store_true")
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--height", type=int, default=1000)
    parser.add_argument(
        "--settle",
        type=float,
        default=8.0,
        help="wall seconds for the page to render (software WebGL)",
    )
    args = parser.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from .cli import Dashboard

    with tempfile.TemporaryDirectory() as presets:
        dash = Dashboard(
            "127.0.0.1",
            0,
            presets,
            resolve_preset(args.preset),
            args.preset,
            playing=False,
            scenario=args.scenario,
        )
        session = dash.session
        if args.compare:
            session.set_compare(resolve_preset(args.compare), preset=args.compare)
            session.apply_pending()
        while session.snapshot().time < args.time - 1e-9:
            session.step_once()
        # Frame the robot: from its front right (or from above, --view top).
        bx, by = session.snapshot().main.pose.base
        camera = dash.server.initial_camera
        if args.view == "top":
            camera.look_at = (bx, by, 0.0)
            camera.position = (bx + 0.01, by - 0.35, 1.3)
        else:
            camera.look_at = (bx - 0.2, by + 0.2, 0.4)
            camera.position = (bx + 0.85, by - 1.5, 1.45)
        if args.see_through:
            dash.panel.see_through.value = True
        dash.start_frame_thread()
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
                page = browser.new_page(viewport={"width": args.width, "height": args.height})
                page.goto(f"http://127.0.0.1:{dash.port}/")
                page.wait_for_function(
                    "() => !document.body.innerText.includes('Connecting...')", timeout=30_000
                )
                time.sleep(args.settle)
                # Close viser's "software WebGL" notice: it is about this headless browser.
                for button in page.locator(".mantine-Notification-root button").all():
                    button.click()
                time.sleep(1.0)
                png = page.screenshot()
                browser.close()
        finally:
            dash.stop()
    write_bytes(Path(args.out), png)
    print(f"wrote {args.out} (t = {session.snapshot().time:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
