"""The figures: matplotlib (Agg backend, no display), imported only when figures are drawn.

Each experiment carries its plot function (``plot(exp, results, path)``): :func:`plot_run`
(top view and time plots of one run, Figs. 5, 6, 7, 9), :func:`plot_open_closed` (Fig. 8),
:func:`figure_zeta`, :func:`figure_alpha3`, :func:`figure_high_speed`, :func:`figure_push`;
:func:`figure_missing` stands in when none of an experiment's runs could be made. The
per-row CoP ratio, margin and tracking error come from :func:`analysis.measures` (the
metrics' own functions).

The module is longer than most of the package's: the figures share their drawing helpers
(the shapes D and D'', the top view, the three time plots), which would otherwise be split
from their only users.
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from .. import geometry
from ..files import write_bytes
from ..runner import RunLog
from .analysis import (
    BACKWARD_WINDOW,
    TURN_WINDOW,
    backward_excursion,
    body_offset_in_base,
    cop_relative,
    first_corner,
    measures,
    phase_ratios,
    push_deviation,
)
from .claims import (
    BACKWARD_MIN,
    DIAGNOSTIC_ZETA,
    HIGH_SPEED_PLANTS,
    LARGE_ALPHA3,
    PRESET_ZETA,
    RECOVERY_TIME,
    alpha3_series,
    balance_words,
    fmt_m,
    sweep_logs,
    zeta_of,
)
from .spec import Experiment, Results

COLORS = {
    "ref": "0.25",
    "base": "tab:blue",
    "body": "tab:orange",
    "cop": "tab:green",
    "D": "tab:purple",
    "octagon": "tab:red",
    "H": "tab:brown",
    "other": "0.6",
}


def figure_class():
    """matplotlib's Figure class, with the Agg backend (no display)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    return Figure


def save_png(fig: Any, path: FilePath) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes(path, buf.getvalue())


def _instants(log: RunLog, count: int = 5) -> list[int]:
    """Rows at which D and D'' are drawn: around the first corner, else evenly spaced."""
    t = log.columns["t"]
    corner = first_corner(log.scenario)
    if corner is not None and corner.time < t[-1]:
        times = [corner.time + dt for dt in (-1.6, -0.6, 0.0, 0.5, 1.5)]
    else:
        moving = log.scenario.path.nominal_duration() or t[-1]
        times = list(np.linspace(0.1, 0.9, count) * min(moving, t[-1]))
    return sorted({int(np.argmin(np.abs(t - s))) for s in times if 0.0 <= s <= t[-1]})


def _draw_shapes(
    ax: Any, log: RunLog, rows: Iterable[int], label: bool = True, annotate: bool = True
) -> None:
    """D (turning with the yaw) and D'' (world axes) around the base at ``rows``, with the
    CoP (x) and the upper body (o) at those instants."""
    c = log.columns
    r = log.config.robot.support_radius
    octagon = geometry.octagon_vertices(r)
    for n, k in enumerate(rows):
        b = np.array([c["base_x"][k], c["base_y"][k]])
        tri = geometry.triangle_vertices(b, float(c["base_yaw"][k]), r)
        first = label and n == 0
        ax.fill(tri[:, 0], tri[:, 1], color=COLORS["D"], alpha=0.10, lw=0)
        ax.plot(
            *np.vstack([tri, tri[:1]]).T,
            color=COLORS["D"],
            lw=1.0,
            label="D (wheel triangle)" if first else None,
        )
        octo = np.vstack([octagon, octagon[:1]]) + b
        ax.plot(
            octo[:, 0],
            octo[:, 1],
            color=COLORS["octagon"],
            lw=1.0,
            label="D'' (CoP octagon)" if first else None,
        )
        ax.plot(c["cop_x"][k], c["cop_y"][k], "x", color=COLORS["cop"], ms=7, mew=2)
        ax.plot(c["body_x"][k], c["body_y"][k], "o", color=COLORS["body"], ms=4)
        ax.plot(b[0], b[1], ".", color=COLORS["base"], ms=6)
        if annotate:
            ax.annotate(
                f"t={c['t'][k]:.1f}s", b + np.array([2.2 * r, -2.2 * r]), fontsize=8, color="0.2"
            )


def _draw_paths(
    ax: Any,
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    legend: bool = True,
) -> None:
    c = log.columns
    wp = log.scenario.path.waypoints
    ax.plot(
        wp[:, 0], wp[:, 1], "--", color=COLORS["ref"], lw=1.2, label="reference" if legend else None
    )
    if compare is not None:
        cc = compare.columns
        ax.plot(
            cc["base_x"],
            cc["base_y"],
            color=COLORS["other"],
            lw=2.0,
            label=f"base, {compare_label}" if legend else None,
        )
    ax.plot(
        c["base_x"], c["base_y"], color=COLORS["base"], lw=1.8, label="base b" if legend else None
    )
    ax.plot(
        c["body_x"],
        c["body_y"],
        color=COLORS["body"],
        lw=1.2,
        label="upper body c" if legend else None,
    )
    ax.plot(
        c["cop_x"],
        c["cop_y"],
        color=COLORS["cop"],
        lw=0.9,
        alpha=0.9,
        label="CoP p" if legend else None,
    )


def _draw_top_view(
    ax: Any,
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    instants: bool = True,
) -> None:
    _draw_paths(ax, log, compare, compare_label)
    if instants:
        _draw_shapes(ax, log, _instants(log))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def _draw_corner_inset(ax: Any, log: RunLog, compare: RunLog | None = None) -> None:
    """A zoom on the first corner (when it is reached during the run)."""
    corner = first_corner(log.scenario)
    t = log.columns["t"]
    if corner is None or corner.time > t[-1]:
        return
    half = 0.32  # m, half width of the zoom
    c = log.columns
    base = np.array(
        [np.interp(corner.time, t, c["base_x"]), np.interp(corner.time, t, c["base_y"])]
    )
    if np.linalg.norm(base - corner.point) < 0.5 * half:  # at the corner: frame both
        inner = corner.point + half * 0.45 * (corner.outgoing - corner.incoming)
    else:  # the base cuts the corner far inside: follow the base
        inner = base
    inset = ax.inset_axes([0.09, 0.47, 0.5, 0.5])
    _draw_paths(inset, log, compare, legend=False)
    rows = sorted({int(np.argmin(np.abs(t - (corner.time + dt)))) for dt in (-0.3, 0.0, 0.3)})
    _draw_shapes(inset, log, rows[1:2], label=False, annotate=False)
    for k in rows:
        inset.plot(
            log.columns["cop_x"][k], log.columns["cop_y"][k], "x", color=COLORS["cop"], ms=7, mew=2
        )
        inset.plot(
            log.columns["body_x"][k], log.columns["body_y"][k], "o", color=COLORS["body"], ms=4
        )
        inset.annotate(
            f"{t[k]:.1f}s",
            (log.columns["body_x"][k], log.columns["body_y"][k]),
            xytext=(-22, 4),
            textcoords="offset points",
            fontsize=7,
            color=COLORS["body"],
        )
    inset.set_xlim(inner[0] - half, inner[0] + half)
    inset.set_ylim(inner[1] - half, inner[1] + half)
    inset.set_aspect("equal")
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.3)
    inset.set_title(
        f"zoom on the corner (D, D'' at t = {t[rows[len(rows) // 2]]:.1f} s)", fontsize=8
    )
    ax.indicate_inset_zoom(inset, edgecolor="0.4")


def _draw_time_plots(
    axes: list[Any],
    log: RunLog,
    compare: RunLog | None = None,
    compare_label: str = "",
    marks: Iterable[tuple[float, str]] = (),
) -> None:
    c = log.columns
    t = c["t"]
    robot = log.config.robot
    bound = geometry.octagon_half_widths(robot.support_radius)[0]
    a1, a2, a3 = axes
    a1.plot(t, c["ref_x"], "--", color="tab:blue", lw=1.0, label="ref x")
    a1.plot(t, c["ref_y"], "--", color="tab:red", lw=1.0, label="ref y")
    a1.plot(t, c["base_x"], color="tab:blue", lw=1.6, label="base x")
    a1.plot(t, c["base_y"], color="tab:red", lw=1.6, label="base y")
    if compare is not None:
        cc = compare.columns
        a1.plot(
            cc["t"],
            cc["base_x"],
            color=COLORS["other"],
            lw=1.0,
            label=f"base x, y ({compare_label})",
        )
        a1.plot(cc["t"], cc["base_y"], color=COLORS["other"], lw=1.0)
    m = log.metrics
    a1.set_ylabel("position (m)")
    a1.set_title(
        f"base vs reference: tracking RMS {fmt_m(m.tracking_rms)}, "
        f"max {fmt_m(m.max_tracking_error)}",
        fontsize=9,
    )
    rel = cop_relative(log)
    a2.plot(t, rel[:, 0], color="tab:blue", lw=1.4, label="p - b, x")
    a2.plot(t, rel[:, 1], color="tab:red", lw=1.4, label="p - b, y")
    a2.plot(
        t,
        measures(log).octagon_ratio * bound,
        color="0.35",
        lw=0.8,
        alpha=0.7,
        label="octagon ratio x 3r~ (on D'' at the dashed line)",
    )
    for s in (1, -1):
        a2.axhline(
            s * bound,
            color=COLORS["octagon"],
            ls="--",
            lw=1.0,
            label="D'' bound on x, y (3r~)" if s == 1 else None,
        )
    a2.set_ylim(*_symmetric_limits(rel, bound))
    a2.set_ylabel("CoP - base (m)")
    a2.set_title(
        f"CoP relative to the base: max octagon ratio {m.max_cop_octagon_ratio:.2f}, "
        f"min margin to D {fmt_m(m.min_support_margin)}",
        fontsize=9,
    )
    off = body_offset_in_base(log)
    kx, ky = robot.body_reach_x, robot.body_reach_y
    a3.plot(t, off[:, 0], color="tab:blue", lw=1.4, label="c - b, x")
    a3.plot(t, off[:, 1], color="tab:red", lw=1.4, label="c - b, y")
    for s in (1, -1):
        a3.axhline(
            s * kx,
            color=COLORS["H"],
            ls="--",
            lw=1.0,
            label=f"H bound x (+-{kx:g})" if s == 1 else None,
        )
        if ky != kx:
            a3.axhline(
                s * ky,
                color=COLORS["H"],
                ls=":",
                lw=1.0,
                label=f"H bound y (+-{ky:g})" if s == 1 else None,
            )
    a3.set_ylim(*_symmetric_limits(off, max(kx, ky)))
    a3.set_ylabel("c - b, base frame (m)")
    a3.set_xlabel("t (s)")
    a3.set_title(
        f"upper body relative to the base: max |c - b| {fmt_m(m.max_body_offset)}", fontsize=9
    )
    for ax in axes:
        for when, _text in marks:
            ax.axvline(when, color="0.5", ls=":", lw=1.0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    for when, text in marks:
        a3.annotate(
            text,
            (when, a3.get_ylim()[0]),
            fontsize=7,
            color="0.3",
            xytext=(3, 3),
            textcoords="offset points",
        )


def _symmetric_limits(values: np.ndarray, bound: float) -> tuple[float, float]:
    """y limits showing the bounds +-``bound`` and all the (finite) data, with a margin."""
    finite = values[np.isfinite(values)]
    top = max(bound, float(np.abs(finite).max()) if finite.size else 0.0) * 1.15
    return -top, top


def _marks(log: RunLog) -> list[tuple[float, str]]:
    marks = []
    corner = first_corner(log.scenario)
    if corner is not None and corner.time <= log.duration:
        marks.append((corner.time, "ref at corner"))
    for p in log.scenario.pushes:
        if p.start <= log.duration:
            marks.append((p.start, f"push {p.force[0]:+g},{p.force[1]:+g} N"))
    return marks


def figure_run(
    exp: Experiment,
    log: RunLog,
    path: FilePath,
    compare: RunLog | None = None,
    compare_label: str = "",
) -> None:
    """Top view and the three time plots of one run (Figs. 5-9)."""
    Figure = figure_class()
    fig = Figure(figsize=(15, 8.2), layout="constrained")
    gs = fig.add_gridspec(3, 2, width_ratios=[1.05, 1.0])
    top = fig.add_subplot(gs[:, 0])
    a1 = fig.add_subplot(gs[0, 1])
    a2 = fig.add_subplot(gs[1, 1], sharex=a1)
    a3 = fig.add_subplot(gs[2, 1], sharex=a1)
    _draw_top_view(top, log, compare, compare_label)
    if first_corner(log.scenario) is not None:
        _draw_corner_inset(top, log, compare)
        top.legend(loc="lower left", bbox_to_anchor=(0.02, 0.1), fontsize=8)
    top.set_title(
        "top view (D and D'' drawn at a few instants; x = CoP, o = upper body)", fontsize=9
    )
    _draw_time_plots([a1, a2, a3], log, compare, compare_label, _marks(log))
    fig.suptitle(f"{exp.label}. {exp.title} ({log.config.sim.kind} plant)", fontsize=12)
    save_png(fig, path)


def unavailable(ax: Any, text: str) -> None:
    ax.text(
        0.5,
        0.5,
        text,
        ha="center",
        va="center",
        wrap=True,
        fontsize=10,
        transform=ax.transAxes,
        color="tab:red",
    )
    ax.set_xticks([])
    ax.set_yticks([])


def figure_missing(exp: Experiment, reason: str, path: FilePath) -> None:
    """A placeholder saying plainly that the experiment's runs could not be made."""
    Figure = figure_class()
    fig = Figure(figsize=(10, 3), layout="constrained")
    unavailable(fig.add_subplot(1, 1, 1), reason)
    fig.suptitle(f"{exp.label}. {exp.title}: NOT RUN", fontsize=12)
    save_png(fig, path)


def figure_zeta(exp: Experiment, r: Results, path: FilePath) -> None:
    """Base motion along the reference at the start, and the two measures, against zeta_f."""
    Figure = figure_class()
    import matplotlib as mpl

    runs = sorted(sweep_logs(r, exp), key=lambda item: zeta_of(item[0]))
    fig = Figure(figsize=(14, 5.0), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    cmap = mpl.colormaps["viridis"]
    for s, lg in runs:
        z = zeta_of(s)
        c = lg.columns
        mask = c["t"] <= 1.5 + 1e-9
        a1.plot(
            c["t"][mask],
            (c["base_x"] - c["base_x"][0])[mask] * 1000,
            color=cmap(z),
            lw=1.5,
            label=f"zeta_f={z:g}",
        )
        off = np.hypot(c["body_x"] - c["base_x"], c["body_y"] - c["base_y"])
        a2.plot(c["t"], off * 1000, color=cmap(z), lw=1.5)
    a1.plot(
        runs[0][1].columns["t"][:16],
        (runs[0][1].columns["ref_x"][:16] - runs[0][1].columns["ref_x"][0]) * 1000,
        "--",
        color="0.3",
        lw=1.0,
        label="reference",
    )
    a1.axhline(0.0, color="k", lw=0.8)
    deepest = max(20.0, max(backward_excursion(lg) * 1000 for _, lg in runs))
    a1.set_ylim(-1.5 * deepest, 4.0 * deepest)
    a1.set_xlim(0.0, 1.2)
    a1.set_xlabel("t (s)")
    a1.set_ylabel("base displacement along the reference (mm)")
    a1.set_title("first 1.2 s, zoomed on the start (asked to go forward at t = 0)", fontsize=9)
    a1.legend(fontsize=7, ncol=2)
    a2.set_xlabel("t (s)")
    a2.set_ylabel("|c - b| (mm)")
    a2.set_title("upper-body offset from the base", fontsize=9)
    zs = [zeta_of(s) for s, _ in runs]
    a3.plot(
        zs,
        [backward_excursion(lg) * 1000 for _, lg in runs],
        "o-",
        color="tab:blue",
        label=f"backward excursion in the first {BACKWARD_WINDOW:g} s",
    )
    a3.plot(
        zs,
        [lg.metrics.max_body_offset * 1000 for _, lg in runs],
        "s-",
        color="tab:orange",
        label="max |c - b|",
    )
    a3.axhline(
        BACKWARD_MIN * 1000,
        color="tab:blue",
        ls=":",
        lw=0.8,
        label=f"'backwards' threshold {BACKWARD_MIN * 1000:g} mm",
    )
    a3.set_xlabel("zeta_f")
    a3.set_ylabel("mm")
    a3.set_title("per zeta_f", fontsize=9)
    a3.legend(fontsize=7)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"zeta_f sweep with alpha_3 = {LARGE_ALPHA3:g} (Sec. III; straight start of "
        "sharp_turn, kinematic plant)",
        fontsize=12,
    )
    save_png(fig, path)


def figure_alpha3(exp: Experiment, r: Results, path: FilePath) -> None:
    """The trade-off curve (tracking RMS against CoP margin) and both against alpha_3, for
    the presets' zeta_f = 0.5 and the diagnostic zeta_f = 1."""
    Figure = figure_class()
    fig = Figure(figsize=(16, 5.2), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    series = (
        (PRESET_ZETA, "tab:blue", "o", f"zeta_f = {PRESET_ZETA:g} (presets)"),
        (DIAGNOSTIC_ZETA, "tab:purple", "s", f"zeta_f = {DIAGNOSTIC_ZETA:g} (diagnostic)"),
    )
    for zeta, color, marker, name in series:
        runs = alpha3_series(r, exp, zeta)
        if not runs:
            continue
        alphas = [a for a, _ in runs]
        rms = [lg.metrics.tracking_rms * 1000 for _, lg in runs]
        margin = [lg.metrics.min_support_margin * 1000 for _, lg in runs]
        overall = [lg.metrics.max_cop_octagon_ratio for _, lg in runs]
        turn = [phase_ratios(lg).turn for _, lg in runs]
        a1.semilogx(rms, margin, marker + "-", color=color, label=name)
        side = 1 if zeta == PRESET_ZETA else -1  # the series' labels on opposite sides
        for a, x, y in zip(alphas, rms, margin, strict=True):
            a1.annotate(
                f"{a:g}",
                (x, y),
                xytext=(6 * side, -3),
                textcoords="offset points",
                fontsize=7,
                color=color,
                ha="left" if side > 0 else "right",
            )
        a2.semilogx(alphas, rms, marker + "-", color=color, label=name)
        a3.semilogx(alphas, overall, marker + "-", color=color, label=f"{name}, whole run")
        a3.semilogx(
            alphas,
            turn,
            marker + "--",
            color=color,
            mfc="none",
            label=f"{name}, within {TURN_WINDOW:g} s of the corner",
        )
    a3.set_ylim(-0.05, 1.3)
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    a1.xaxis.set_major_formatter(ScalarFormatter())
    a1.xaxis.set_minor_formatter(NullFormatter())
    a1.set_xlabel("tracking RMS (mm, log scale)")
    a1.set_ylabel("min CoP margin to D (mm)")
    a1.set_title("trade-off curve (point labels: alpha_3)", fontsize=9)
    a2.set_xlabel("alpha_3")
    a2.set_ylabel("tracking RMS (mm)")
    a2.set_title("tracking error against alpha_3", fontsize=9)
    a3.axhline(1.0, color=COLORS["octagon"], ls=":", lw=1.0)
    a3.set_xlabel("alpha_3")
    a3.set_ylabel("max CoP octagon ratio (1 = on D'')")
    a3.set_title("CoP octagon ratio against alpha_3 (whole run includes the start)", fontsize=9)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "alpha_3 trade-off on sharp_turn (weight set 1 otherwise, kinematic plant; "
        "Sec. IV, Fig. 6 text)",
        fontsize=12,
    )
    save_png(fig, path)


def figure_high_speed(exp: Experiment, r: Results, path: FilePath) -> None:
    """Top views of the high-speed runs (one per plant) and their CoP margins to D and
    octagon ratios over time."""
    Figure = figure_class()
    fig = Figure(figsize=(16, 9.5), layout="constrained")
    gs = fig.add_gridspec(2, 3, height_ratios=[1.1, 1.0])
    labels = {s.key: s.label for s in exp.runs}
    plants = [p for p, _ in HIGH_SPEED_PLANTS] + ["kinematic"]
    line = {"dynamic": "-", "realistic": "--", "kinematic": ":"}
    for i, plant in enumerate(plants):
        ax = fig.add_subplot(gs[0, i])
        k2, k1 = f"high_speed_2mass_{plant}", f"high_speed_1mass_{plant}"
        l2, l1 = r.get(k2), r.get(k1)
        if l2 is None or l1 is None:
            unavailable(ax, r.missing.get(k2) or r.missing.get(k1) or "not run")
            ax.set_title(f"{plant} plant", fontsize=9)
            continue
        _draw_top_view(ax, l2, l1, "1-mass", instants=False)
        for lg in (l2, l1):
            if lg.metrics.fell:
                k = int(np.argmax(lg.columns["fallen"] > 0))
                ax.plot(
                    lg.columns["base_x"][k],
                    lg.columns["base_y"][k],
                    "*",
                    ms=14,
                    color="tab:red",
                    label="fell here",
                )
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title(
            f"{plant} plant: 2-mass (blue) {balance_words(l2.metrics)}, min margin "
            f"{fmt_m(l2.metrics.min_support_margin)};\n1-mass (grey) "
            f"{balance_words(l1.metrics)}, min margin "
            f"{fmt_m(l1.metrics.min_support_margin)}",
            fontsize=9,
        )
    am = fig.add_subplot(gs[1, :2])
    ar = fig.add_subplot(gs[1, 2])
    for plant in plants:
        for model, color in (("2mass", "tab:blue"), ("1mass", "tab:red")):
            key = f"high_speed_{model}_{plant}"
            lg = r.get(key)
            if lg is None:
                continue
            am.plot(
                lg.columns["t"],
                measures(lg).support_margin * 1000,
                color=color,
                ls=line[plant],
                lw=1.2,
                label=labels[key],
            )
            ar.plot(
                lg.columns["t"],
                measures(lg).octagon_ratio,
                color=color,
                ls=line[plant],
                lw=1.0,
                label=labels[key],
            )
    am.axhline(0.0, color="k", lw=1.0, label="edge of D (tipping)")
    am.set_xlabel("t (s)")
    am.set_ylabel("CoP margin to D (mm)")
    am.set_title("CoP margin to the support triangle D (negative: tipping)", fontsize=9)
    ar.axhline(1.0, color=COLORS["octagon"], ls="--", lw=1.0, label="D'' boundary")
    ar.set_xlabel("t (s)")
    ar.set_ylabel("CoP octagon ratio")
    ar.set_title("CoP octagon ratio", fontsize=9)
    for ax in (am, ar):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=2 if ax is am else 1)
    fig.suptitle(
        "High speed (1.3 m/s, sharp turns): 1-mass against 2-mass model on three "
        "plants (Sec. IV text)",
        fontsize=12,
    )
    save_png(fig, path)


def figure_push(exp: Experiment, r: Results, path: FilePath) -> None:
    """Top view, tracking error, base deviation caused by the pushes and CoP margin, closed
    against open loop, with the pushes marked."""
    Figure = figure_class()
    keys = ["push_closed", "push_open", "push_closed_unpushed", "push_open_unpushed"]
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    (a0, a1), (a2, a3) = fig.subplots(2, 2)
    gone = r.gone(keys)
    if gone:
        for ax in (a0, a1, a2, a3):
            unavailable(ax, gone)
    else:
        lc, lo, uc, uo = (r.logs[k] for k in keys)
        for lg, unp, color, name in (
            (lc, uc, "tab:blue", "closed loop"),
            (lo, uo, "tab:red", "open loop"),
        ):
            t = lg.columns["t"]
            tag = " (fell)" if lg.metrics.fell else ""
            a0.plot(t, lg.columns["base_y"] * 1000, color=color, lw=1.5, label=f"base, {name}")
            a0.plot(
                t,
                lg.columns["body_y"] * 1000,
                color=color,
                lw=1.0,
                ls="--",
                label=f"upper body, {name}",
            )
            a1.plot(t, measures(lg).tracking_error * 1000, color=color, lw=1.5, label=name + tag)
            a1.plot(
                unp.columns["t"],
                measures(unp).tracking_error * 1000,
                color=color,
                lw=0.8,
                ls="--",
                label=f"{name}, no pushes",
            )
            dev = push_deviation(lg, unp)
            a2.plot(t[: len(dev)], dev * 1000, color=color, lw=1.5, label=name + tag)
            a3.plot(t, measures(lg).support_margin * 1000, color=color, lw=1.3, label=name + tag)
        a3.axhline(0.0, color="k", lw=1.0, label="edge of D (tipping)")
        a0.plot(
            lc.columns["t"], lc.columns["ref_y"] * 1000, ":", color="0.3", lw=1.0, label="reference"
        )
        a0.set_ylabel("y (mm)")
        a0.set_title("sideways positions (the reference runs along x at y = 0)", fontsize=9)
        for ax in (a0, a1, a2, a3):
            for p in lc.scenario.pushes:
                if p.start <= lc.duration:
                    ax.axvspan(p.start, p.start + p.duration, color="0.7", alpha=0.6)
                    ax.axvline(p.start + RECOVERY_TIME, color="0.5", ls=":", lw=1.0)
            ax.set_xlabel("t (s)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        for p in lc.scenario.pushes:
            if p.start <= lc.duration:
                a2.annotate(
                    f"push ({p.force[0]:+g}, {p.force[1]:+g}) N",
                    (p.start, 0),
                    xytext=(3, 3),
                    textcoords="offset points",
                    fontsize=8,
                )
        a1.set_ylabel("|b - B_ref| (mm)")
        a1.set_title("tracking error (dashed: the same run without pushes)", fontsize=9)
        a2.set_ylabel("|b - b without pushes| (mm)")
        a2.set_title(
            f"how far the pushes moved the base (dotted: {RECOVERY_TIME:g} s after each push)",
            fontsize=9,
        )
        a3.set_ylabel("CoP margin to D (mm)")
        a3.set_title("CoP margin to the support triangle D", fontsize=9)
    fig.suptitle(
        "Push recovery on the dynamic plant: closed against open loop (Sec. IV text; "
        "grey bands: pushes on the upper body)",
        fontsize=12,
    )
    save_png(fig, path)


def plot_run(exp: Experiment, r: Results, path: FilePath) -> None:
    """The figure of an experiment of one run (its first)."""
    figure_run(exp, r.logs[exp.runs[0].key], path)


def plot_open_closed(exp: Experiment, r: Results, path: FilePath) -> None:
    """The figure of an open-loop run (the experiment's first) with the closed-loop run (its
    second) drawn for comparison."""
    opened, closed = exp.runs[0].key, exp.runs[1].key
    if opened in r.logs:
        figure_run(exp, r.logs[opened], path, r.get(closed), "closed loop")
    else:
        figure_missing(exp, r.gone([opened]) or "not run", path)
