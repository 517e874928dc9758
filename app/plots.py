"""The status table and the live plots (uPlot, a panel docked left) of a snapshot."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import viser
import viser.uplot

from pepper_mpc.config import Config

from .security import escape_markdown
from .view import Numbers, Snapshot


def _fmt(value: float, digits: int = 3) -> str:
    return f"{value:.{digits}g}"


def status_markdown(snap: Snapshot, config: Config) -> str:
    """The live numbers as a small markdown table (main lane, and the ghost beside it)."""
    lanes = [snap.main] + ([snap.ghost] if snap.ghost is not None else [])
    head = (
        "| | "
        + " | ".join(
            "main" if lane.label == "main" else f"ghost ({escape_markdown(lane.preset)})"
            for lane in lanes
        )
        + " |"
    )
    rows = [head, "|---|" + "---|" * len(lanes)]

    def row(name: str, fn: Callable[[Numbers], str]) -> None:
        rows.append(f"| {name} | " + " | ".join(fn(lane.numbers) for lane in lanes) + " |")

    row("tracking error (cm)", lambda n: f"{n.tracking_error * 100:.1f}")
    row("rms, last 20 s (cm)", lambda n: f"{n.tracking_rms_window * 100:.1f}")
    row(
        "CoP use of D'' (%)",
        lambda n: f"{n.cop_ratio * 100:.0f} (max {n.max_cop_ratio * 100:.0f})",
    )
    row("CoP margin to D (mm)", lambda n: f"{n.margin_d * 1000:.0f}")
    row("QP status", lambda n: n.status + (" FALLEN" if n.fallen else ""))
    row(
        "QP failures",
        lambda n: f"{n.failures}" + (f" ({n.errors} errors)" if n.errors else ""),
    )
    row("QP form", lambda n: n.formulation)
    row("solve time (ms)", lambda n: f"{n.solve_ms:.2f} (med {n.solve_ms_median:.2f})")
    n = snap.main.numbers
    w = config.weights
    weights = (
        f"alpha = {_fmt(w.alpha1)}, {_fmt(w.alpha2)}, {_fmt(w.alpha3)}, "
        f"{_fmt(w.alpha4)}; zeta_f = {_fmt(w.zeta_f)}"
    )
    state = "playing" if snap.playing else "paused"
    fall = "\n\n**The robot has fallen.** Reset to continue." if snap.main.fallen else ""
    rtf = f"{n.rtf:.2f}" if snap.playing and n.rtf > 0 else "-"
    return (
        f"t = {snap.time:.1f} s · {state} · x{snap.sim_speed:.2g} · real-time factor "
        f"{rtf} · missed deadlines {n.missed_deadlines}\n\n"
        f"{weights}\n\n"
        + "\n".join(rows)
        + fall
        + (f"\n\n{escape_markdown(snap.lag)}" if snap.lag else "")
    )


class Plots:
    """The live uPlot charts in a panel docked to the left (rolling window)."""

    SPECS = {
        "base": (
            "base position vs reference (m)",
            ("base x", "ref x", "base y", "ref y"),
            ("#1f6fe0", "#f0b400", "#9b30d0", "#f07000"),
            (1, 5, 1, 5),
        ),
        "cop": (
            "CoP - b (m), bounds of D''",
            ("x", "y", "+3r~", "-3r~"),
            ("#d03020", "#20a050", "#999999", "#999999"),
            (1, 1, 4, 4),
        ),
        "body": (
            "c - b (m), bounds of H",
            ("x", "y", "+k_x", "-k_x", "+k_y", "-k_y"),
            ("#d03090", "#3060d0", "#999999", "#999999", "#bbbbbb", "#bbbbbb"),
            (1, 1, 4, 4, 2, 2),
        ),
        "vel": (
            "base velocity (m/s), limits",
            ("vx", "vy", "+v", "-v"),
            ("#1f6fe0", "#20a050", "#999999", "#999999"),
            (1, 1, 4, 4),
        ),
        "acc": (
            "base acceleration (m/s^2), limits",
            ("ax", "ay", "+a", "-a"),
            ("#1f6fe0", "#20a050", "#999999", "#999999"),
            (1, 1, 4, 4),
        ),
        "qp": ("QP solve time (ms)", ("solve",), ("#555555",), (1,)),
    }

    def __init__(self, server: viser.ViserServer) -> None:
        self.panel = server.gui.add_panel()
        self.handles: dict[str, Any] = {}
        self._ghost = False
        with self.panel.add_tab("Live plots"):
            for key, (title, names, colors, dash) in self.SPECS.items():
                self.handles[key] = server.gui.add_uplot(
                    data=tuple(np.zeros(2) for _ in range(len(names) + 1)),
                    series=self._series(names, colors, dash),
                    title=title,
                    height=150,
                    legend={"show": True},
                    scales={"x": {"time": False}},
                )
        self.panel.dock_left()

    @staticmethod
    def _series(names: tuple[str, ...], colors: tuple[str, ...], dash: tuple[int, ...]) -> tuple:
        series: list[viser.uplot.Series] = [{"label": "t (s)"}]
        for name, color, d in zip(names, colors, dash, strict=True):
            s: viser.uplot.Series = {"label": name, "stroke": color, "width": 1.5}
            if d > 1:
                s["dash"] = [d, d]
            series.append(s)
        return tuple(series)

    def update(self, snap: Snapshot) -> None:
        p = snap.main.plots
        if p is None or len(p.t) < 2:
            return
        n = snap.main.numbers
        t = p.t
        ones = np.ones_like(t)
        data = {
            "base": (t, p.base_x, p.ref_x, p.base_y, p.ref_y),
            "cop": (
                t,
                p.cop_rel_x,
                p.cop_rel_y,
                n.bound_cop * ones,
                -n.bound_cop * ones,
            ),
            "body": (
                t,
                p.body_rel_x,
                p.body_rel_y,
                n.bound_kx * ones,
                -n.bound_kx * ones,
                n.bound_ky * ones,
                -n.bound_ky * ones,
            ),
            "vel": (t, p.vx, p.vy, n.bound_v * ones, -n.bound_v * ones),
            "acc": (t, p.ax, p.ay, n.bound_a * ones, -n.bound_a * ones),
            "qp": (t, p.solve_ms),
        }
        g = snap.ghost_plots
        ghost_on = g is not None
        if ghost_on != self._ghost:
            self._ghost = ghost_on
            for key, (_title, names, colors, dash) in self.SPECS.items():
                series = self._series(names, colors, dash)
                if ghost_on and key in ("base", "cop", "body", "qp"):
                    series = series + (
                        {
                            "label": "ghost " + names[0],
                            "stroke": "#ff8c1e",
                            "width": 1.5,
                            "dash": [2, 2],
                        },
                    )
                    if key != "qp":
                        series = series + (
                            {
                                "label": "ghost " + names[1 if key != "base" else 2],
                                "stroke": "#ffb060",
                                "width": 1.5,
                                "dash": [2, 2],
                            },
                        )
                self.handles[key].series = series
        if ghost_on:
            data["base"] += (g.base_x, g.base_y)
            data["cop"] += (g.cop_rel_x, g.cop_rel_y)
            data["body"] += (g.body_rel_x, g.body_rel_y)
            data["qp"] += (g.solve_ms,)
        for key, arrays in data.items():
            self.handles[key].data = tuple(np.asarray(a, dtype=float) for a in arrays)
