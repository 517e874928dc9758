"""The feedback experiment (issue 12): open loop against closed loop's feedback designs on
one path across wheel lags, on the dynamic plant.

The paper's Section IV: closed loop corrects the drift that open loop suffers (Fig. 8). A
wheel velocity loop that lags makes that harder; this section runs the same controller on
``sharp_turn`` for each wheel lag of :data:`LAGS` in open loop and in each closed-loop
variant of :data:`VARIANTS` (issue 12's feedback designs), and checks, per variant, that
closed loop tracks better than open loop at every lag, and that it does not pay for it in
balance.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path as FilePath

from ..config import SimConfig
from .analysis import measures
from .claims import fmt_m
from .figures import COLORS, figure_class, save_png, unavailable
from .spec import Claim, Experiment, Results, RunSpec, Setting

#: Wheel lags (s, ``sim.wheel_lag``) of the grid (full, quick).
LAGS = (0.0, 0.01, 0.02, 0.05, 0.1)
LAGS_QUICK = (0.0, 0.05, 0.1)
#: The lag (s) whose paths the figure's top view shows.
LAG_SHOWN = 0.05
#: Closed loop "keeps its balance": its smallest CoP margin to D is at most this much (m)
#: smaller than open loop's at the same lag, and it does not fall (issue 12's criterion).
MARGIN_SLACK = 5e-3


@dataclass(frozen=True)
class Variant:
    """One controller of the grid: what it changes from ``paper_set1`` on the dynamic plant.

    Attributes:
        key: stable id (run and claim keys).
        label: legend label.
        settings: the settings of this controller.
        color: matplotlib colour.
    """

    key: str
    label: str
    settings: tuple[Setting, ...]
    color: str


#: Open loop, the reference of every comparison (first), then the closed-loop variants, the
#: default (position feedback) first. The feed-forward's constants are the default plant's
#: (``SimConfig``'s wheel lag and shortfall), not each run's: the grid's other lags test it
#: against a plant it was not tuned for.
OPEN = Variant("open", "open loop", (Setting("controller.loop", "open"),), "tab:red")
POSITION = Setting("controller.feedback", "position")
VARIANTS = (
    OPEN,
    Variant("position", "closed loop, position feedback", (POSITION,), "tab:blue"),
    Variant(
        "full",
        "closed loop, full feedback (measured state)",
        (Setting("controller.feedback", "full"),),
        "tab:orange",
    ),
    Variant(
        "position_ff",
        "closed loop, position feedback + wheel feed-forward",
        (
            POSITION,
            Setting("controller.wheel_lag_compensation", SimConfig().wheel_lag),
            Setting("controller.wheel_gain_compensation", SimConfig().wheel_tracking_error),
        ),
        "tab:green",
    ),
)


@dataclass(frozen=True)
class LagGrid:
    """The runs of the experiment: every variant at every lag."""

    variants: tuple[Variant, ...]
    lags: tuple[float, ...]
    duration: float | None

    def key(self, variant: Variant, lag: float) -> str:
        return f"feedback_{variant.key}_lag{lag * 1000:03.0f}ms"

    def runs(self) -> tuple[RunSpec, ...]:
        return tuple(
            RunSpec(
                self.key(v, lag),
                f"{v.label}, wheel lag {lag:g} s",
                "paper_set1",
                "sharp_turn",
                (Setting("sim.kind", "dynamic"), Setting("sim.wheel_lag", lag), *v.settings),
                self.duration,
            )
            for v in self.variants
            for lag in self.lags
        )


def experiment(quick: bool = False) -> Experiment:
    """The section, with its runs, claims and figure."""
    grid = LagGrid(VARIANTS, LAGS_QUICK if quick else LAGS, 6.0 if quick else None)
    return Experiment(
        "feedback",
        "Feedback",
        "open loop against closed loop's feedback designs across wheel lags (dynamic plant, "
        "sharp_turn)",
        "closed loop corrects the drift that open loop suffers (Sec. IV, Fig. 8)",
        grid.runs(),
        "feedback.png",
        functools.partial(claims_feedback, grid),
        functools.partial(figure_feedback, grid),
    )


def claims_feedback(grid: LagGrid, exp: Experiment, r: Results) -> list[Claim]:
    """Per closed-loop variant: better tracking than open loop at every lag, and no worse
    balance (never falls, CoP margin to D within :data:`MARGIN_SLACK` of open loop's)."""
    out = []
    for v in (v for v in grid.variants if v is not OPEN):
        keys = [grid.key(w, lag) for w in (OPEN, v) for lag in grid.lags]
        gone = r.gone(keys)
        paper_track = f"{v.label} tracks better than open loop at every wheel lag"
        paper_balance = (
            f"expected of feedback, not stated by the paper: {v.label} never falls and keeps "
            f"its CoP margin to D within {fmt_m(MARGIN_SLACK)} of open loop's at every lag"
        )
        if gone:
            out.append(Claim(f"feedback.{v.key}_beats_open", exp.key, paper_track, None, gone))
            out.append(Claim(f"feedback.{v.key}_balance", exp.key, paper_balance, None, gone))
            continue
        rows = [
            (lag, r.logs[grid.key(v, lag)].metrics, r.logs[grid.key(OPEN, lag)].metrics)
            for lag in grid.lags
        ]
        lost = [lag for lag, m, o in rows if not m.tracking_rms < o.tracking_rms]
        words = "; ".join(
            f"{lag:g} s: {m.tracking_rms:.3f} m / {o.tracking_rms:.3f} m" for lag, m, o in rows
        )
        out.append(
            Claim(
                f"feedback.{v.key}_beats_open",
                exp.key,
                paper_track,
                not lost,
                f"tracking RMS closed / open by wheel lag: {words}"
                + (f"; open loop wins at {', '.join(f'{x:g} s' for x in lost)}." if lost else "."),
            )
        )
        holds = all(
            not m.fell and m.min_support_margin >= o.min_support_margin - MARGIN_SLACK
            for _, m, o in rows
        )
        words = "; ".join(
            f"{lag:g} s: {fmt_m(m.min_support_margin)} / {fmt_m(o.min_support_margin)}"
            + (" (closed loop fell)" if m.fell else "")
            for lag, m, o in rows
        )
        out.append(
            Claim(
                f"feedback.{v.key}_balance",
                exp.key,
                paper_balance,
                holds,
                f"smallest CoP margin to D, closed / open, by wheel lag: {words}.",
            )
        )
    return out


def figure_feedback(grid: LagGrid, exp: Experiment, r: Results, path: FilePath) -> None:
    """Tracking RMS and smallest CoP margin against the wheel lag for every variant, and the
    base paths at :data:`LAG_SHOWN`."""
    Figure = figure_class()
    fig = Figure(figsize=(16, 5.2), layout="constrained")
    a1, a2, a3 = fig.subplots(1, 3)
    for v in grid.variants:
        made = [lag for lag in grid.lags if grid.key(v, lag) in r.logs]
        logs = [r.logs[grid.key(v, lag)] for lag in made]
        a1.plot(
            made,
            [lg.metrics.tracking_rms * 1000 for lg in logs],
            "o-",
            color=v.color,
            label=v.label,
        )
        a2.plot(
            made,
            [lg.metrics.min_support_margin * 1000 for lg in logs],
            "o-",
            color=v.color,
            label=v.label,
        )
        for lag, lg in zip(made, logs, strict=True):
            if lg.metrics.fell:
                a2.plot(lag, lg.metrics.min_support_margin * 1000, "*", ms=14, color="tab:red")
    a2.axhline(0.0, color="k", lw=1.0, label="edge of D (tipping)")
    shown = [v for v in grid.variants if grid.key(v, LAG_SHOWN) in r.logs]
    if shown:
        first = r.logs[grid.key(shown[0], LAG_SHOWN)]
        wp = first.scenario.path.waypoints
        a3.plot(wp[:, 0], wp[:, 1], "--", color=COLORS["ref"], lw=1.2, label="reference")
        for v in shown:
            lg = r.logs[grid.key(v, LAG_SHOWN)]
            err = measures(lg).tracking_error
            a3.plot(
                lg.columns["base_x"],
                lg.columns["base_y"],
                color=v.color,
                lw=1.6,
                label=f"{v.label} (end error {fmt_m(float(err[-1]))})",
            )
        a3.set_aspect("equal", adjustable="datalim")
    else:
        unavailable(a3, f"no run at wheel lag {LAG_SHOWN:g} s")
    a1.set_xlabel("wheel lag sim.wheel_lag (s)")
    a1.set_yscale("log")
    a1.set_ylabel("tracking RMS (mm, log scale)")
    a1.set_title("tracking error against wheel lag", fontsize=9)
    a2.set_xlabel("wheel lag sim.wheel_lag (s)")
    a2.set_ylabel("min CoP margin to D (mm)")
    a2.set_title("smallest CoP margin to D against wheel lag (star: fell)", fontsize=9)
    a3.set_xlabel("x (m)")
    a3.set_ylabel("y (m)")
    a3.set_title(f"base paths at wheel lag {LAG_SHOWN:g} s", fontsize=9)
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "Feedback on the dynamic plant: open loop against closed loop's feedback designs "
        "across wheel lags (paper_set1, sharp_turn)",
        fontsize=12,
    )
    save_png(fig, path)
