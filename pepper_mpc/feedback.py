"""The feedback comparison (issue 12): four ways to close the loop, on a grid of paths,
speeds and wheel lags on the dynamic plant.

Variants (:data:`VARIANTS`, overrides on top of a preset):

* ``open``: open loop (the controller feeds back its own prediction; Fig. 8);
* ``full``: closed loop from the whole measured state (the first implementation);
* ``position``: closed loop from the measured positions, predicted rates (the default);
* ``position_ff``: ``position`` plus the wheel feed-forward with the default plant's
  constants (``wheel_lag_compensation`` 0.05 s, ``wheel_gain_compensation`` 0.03), whatever
  the plant's lag.

``python -m pepper_mpc.feedback`` prints the README's grid (JSON lines, then a summary).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Iterator

from .config import Config, resolve_preset, with_overrides
from .metrics import Metrics
from .reference import Path, arc_polyline
from .runner import simulate
from .scenarios import Scenario

VARIANTS: dict[str, tuple[str, ...]] = {
    "open": ("controller.loop=open",),
    "full": ("controller.loop=closed", "controller.feedback=full"),
    "position": ("controller.loop=closed", "controller.feedback=position"),
    "position_ff": (
        "controller.loop=closed",
        "controller.feedback=position",
        "controller.wheel_lag_compensation=0.05",
        "controller.wheel_gain_compensation=0.03",
    ),
}
SPEEDS = (0.5, 1.0, 1.3)
LAGS = (0.0, 0.01, 0.02, 0.05, 0.1)


def grid_paths() -> dict[str, Path]:
    """The grid's paths at 1 m/s (:func:`run` sets the speed): a sharp 90-degree turn, an
    S-curve (two quarter circles of radius 0.8 m between 0.8 m straights), the closed
    3 m x 2 m rectangle."""
    quarter = math.pi / 2 * 0.8
    s_curve = arc_polyline([(0.8, 0.0), (quarter, 1 / 0.8), (quarter, -1 / 0.8), (0.8, 0.0)])
    return {
        "sharp_turn": Path([[0.0, 0.0], [2.0, 0.0], [2.0, 2.5]], 1.0),
        "s_curve": Path(s_curve, 1.0),
        "rectangle": Path([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]], 1.0, closed=True),
    }


def variant_config(base: Config, variant: str, lag: float | None = None) -> Config:
    """``base`` on the dynamic plant under ``variant`` (and ``sim.wheel_lag = lag``)."""
    overrides = ["sim.kind=dynamic", *VARIANTS[variant]]
    if lag is not None:
        overrides.append(f"sim.wheel_lag={lag}")
    return with_overrides(base, overrides)


def grid_duration(path: Path) -> float:
    """Length / speed (at most 8 s) + 2 s; a closed path 8 s."""
    return 8.0 if path.closed else min(path.length / path.speed, 8.0) + 2.0


def run(
    name: str,
    speed: float,
    lag: float,
    variant: str,
    duration: float | None = None,
    preset: str = "default",
) -> Metrics:
    """Metrics of one cell of the grid under one variant."""
    template = grid_paths()[name]
    path = Path(template.waypoints, speed, template.closed)
    scenario = Scenario(name, path, duration or grid_duration(path))
    config = variant_config(resolve_preset(preset), variant, lag)
    return simulate(config, scenario, keep=False).metrics


def grid(
    names=None, speeds=SPEEDS, lags=LAGS, variants=tuple(VARIANTS), preset: str = "default"
) -> Iterator[dict]:
    """One dict a cell: path, speed, lag and, per variant, its :class:`Metrics`."""
    for name in names or grid_paths():
        for speed in speeds:
            for lag in lags:
                cell: dict = {"path": name, "speed": speed, "lag": lag}
                for variant in variants:
                    cell[variant] = run(name, speed, lag, variant, preset=preset)
                yield cell


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pepper_mpc.feedback", description=__doc__)
    parser.add_argument("--preset", default="default")
    args = parser.parse_args(argv)
    wins = {v: 0 for v in VARIANTS if v != "open"}
    cells = 0
    for cell in grid(preset=args.preset):
        cells += 1
        opened = cell["open"]
        line = {k: cell[k] for k in ("path", "speed", "lag")}
        for variant in VARIANTS:
            m = cell[variant]
            line[variant] = {
                "rms": round(m.tracking_rms, 4),
                "cop_ratio": round(m.max_cop_octagon_ratio, 3),
                "margin_mm": round(m.min_support_margin * 1000, 1),
                "fell": m.fell,
            }
            if variant != "open":
                wins[variant] += m.tracking_rms < opened.tracking_rms
        print(json.dumps(line), flush=True)
    print(json.dumps({"cells": cells, "beats_open_loop": wins}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
