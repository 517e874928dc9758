"""The MuJoCo cross-check (issue 17): the paper's linear model against a multibody plant.

This module is the section's one place: :func:`experiments` returns its
:class:`~.spec.Experiment` values, appended after the report's own sections. Their numbers
come from :mod:`pepper_mpc.crosscheck` through each experiment's ``compute`` (its runs read the
MuJoCo plant's contact forces every period, which a plain run's log does not keep), so the
experiments have no plain runs. Without MuJoCo, ``compute`` returns the reason as a string,
the claims are "not checked" with it, and the figures say so.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path as FilePath

import numpy as np

from .. import crosscheck as cc
from .figures import figure_class, save_png, unavailable
from .spec import Claim, Experiment, Results

#: The contact CoP and eq 4's agree "to within a centimetre": the largest difference (m).
COP_TOLERANCE = 0.010
#: Why the sections could not be computed here, or None.
MISSING = "not run: MuJoCo is not installed (pip install 'pepper-mpc[mujoco]')"


def _available() -> bool:
    return importlib.util.find_spec("mujoco") is not None


def _guarded(compute):
    def run(quick: bool):
        return compute(quick) if _available() else MISSING

    return run


def _quick_duration(scenario: str, quick: bool) -> float | None:
    return {"sharp_turn": 5.0, "high_speed": 5.0}[scenario] if quick else None


def _cop(quick: bool) -> list[cc.CopComparison]:
    return [
        cc.cop_comparison("paper_set1", s, duration=_quick_duration(s, quick))
        for s in ("sharp_turn", "high_speed")
    ]


def _tipping(quick: bool) -> list[cc.TipThreshold]:
    if quick:
        return cc.tipping_thresholds(durations=(0.02, 0.2), resolution=2.0)
    return cc.tipping_thresholds()


def _high_speed(quick: bool) -> list[cc.RunSummary]:
    d = _quick_duration("high_speed", quick)
    return [
        cc.run_summary(preset, "high_speed", plant, duration=d)
        for plant in ("mujoco", "dynamic")
        for preset in ("paper_one_mass", "paper_set1")
    ]


def _loops(quick: bool) -> list[cc.RunSummary]:
    d = _quick_duration("sharp_turn", quick)
    return [
        cc.run_summary(preset, "sharp_turn", plant, duration=d)
        for plant in ("mujoco", "dynamic")
        for _, preset in cc.LOOP_RUNS
    ]


def experiments(quick: bool = False) -> list[Experiment]:
    """The cross-check's sections, in the order of the report."""
    return [
        Experiment(
            "mujoco_cop",
            "MuJoCo 1",
            "CoP of eq 4 on the true motion against MuJoCo's contact forces",
            "the two point masses at constant heights give the CoP (eq 4)",
            (),
            "mujoco_cop.png",
            claims_cop,
            figure_cop,
            _guarded(_cop),
        ),
        Experiment(
            "mujoco_tipping",
            "MuJoCo 2",
            "Smallest sideways push that lifts a wheel, against M g d / h",
            "a wheel lifts when the CoP leaves D; a push F at height h moves the CoP by "
            "h F / (M g)",
            (),
            "mujoco_tipping.png",
            claims_tipping,
            figure_tipping,
            _guarded(_tipping),
        ),
        Experiment(
            "mujoco_high_speed",
            "MuJoCo 3",
            "1-mass against 2-mass model at high speed on the MuJoCo plant",
            "at high speed the 1-mass model loses balance and the 2-mass model does not (Sec. IV)",
            (),
            "mujoco_high_speed.png",
            claims_high_speed,
            figure_margins,
            _guarded(_high_speed),
        ),
        Experiment(
            "mujoco_loops",
            "MuJoCo 4",
            "Closed against open loop, weight sets 1 and 2, on the MuJoCo plant (sharp_turn)",
            "closed loop corrects open loop's drift (Fig. 8); set 2 keeps the CoP nearer the "
            "centre at the cost of tracking (Fig. 6)",
            (),
            "mujoco_loops.png",
            claims_loops,
            figure_margins,
            _guarded(_loops),
        ),
    ]


# ----------------------------------------------------------------------------- claims


def _missing(exp: Experiment, r: Results, key: str, paper: str) -> Claim | None:
    got = r.computed.get(exp.key)
    if isinstance(got, str) or got is None:
        return Claim(key, exp.key, paper, None, got or "not computed")
    return None


def claims_cop(exp: Experiment, r: Results) -> list[Claim]:
    key = "mujoco.cop_eq4"
    paper = (
        f"eq 4 on the true motion gives the contact CoP within {COP_TOLERANCE * 1e3:.0f} mm "
        "while every wheel is down"
    )
    missing = _missing(exp, r, key, paper)
    if missing:
        return [missing]
    rows: list[cc.CopComparison] = r.computed[exp.key]
    words = "; ".join(
        f"{c.scenario}: with every wheel down RMS {c.down_rms:.2f} mm, max {c.down_max:.2f} mm "
        f"at {c.down_at:.1f} s "
        f"({c.lifted_periods} periods with a wheel up excluded: there eq 4 leaves D, the contact "
        f"CoP cannot; all periods RMS {c.rms:.2f} mm, max {c.max:.2f} mm at {c.at:.1f} s) "
        f"(b'' {c.base_acc_at_max:.2f} m/s^2, o'' {c.lean_acc_at_max:.2f} m/s^2 at the first: "
        f"the upper body turning as it leans, I_c o'' / (L M g) = "
        f"{c.spin_estimate_at_max:.2f} mm); "
        f"the lean's arc and vertical accelerations account for {c.heights_rms:.2f} mm RMS, "
        f"the bodies' rotational inertia for {c.inertia_rms:.2f} mm RMS, Newton-Euler with "
        f"both leaves {c.residual_max:.3f} mm"
        for c in rows
    )
    holds = all(c.down_max <= COP_TOLERANCE * 1e3 for c in rows)
    return [Claim(key, exp.key, paper, holds, words + ".")]


def claims_tipping(exp: Experiment, r: Results) -> list[Claim]:
    key = "mujoco.tipping_threshold"
    paper = "no push below the model's M g d / h lifts a wheel (expected of eq 4, not stated)"
    missing = _missing(exp, r, key, paper)
    if missing:
        return [missing]
    rows: list[cc.TipThreshold] = r.computed[exp.key]
    model = rows[0].model
    lowest = min(t.mujoco for t in rows if not math.isnan(t.mujoco))
    words = "; ".join(
        f"{t.duration:g} s: {t.mujoco:.1f} N (dynamic plant {t.dynamic:.1f} N)" for t in rows
    )
    return [
        Claim(
            key,
            exp.key,
            paper,
            lowest >= model,
            f"model {model:.1f} N; MuJoCo's lifting force by push duration: {words}. Long "
            f"pushes lift a wheel {100 * (1 - lowest / model):.0f} % below the model: the hip "
            "servo's spring and damper pass a transient force larger than the push to the "
            f"base (a step load on a damped servo overshoots: {model / rows[0].servo_model:.2f} "
            f"x, so {rows[0].servo_model:.1f} N by hand); pushes shorter than the servo's "
            "response need more, their impulse is spent moving the body.",
        )
    ]


def _summary_words(s: cc.RunSummary) -> str:
    lift = (
        f"a wheel lifted in {s.lifted_periods} periods from {s.first_lift:.1f} s"
        if s.lifted_periods
        else "no wheel lifted"
    )
    return (
        f"{s.preset} on {s.plant}: tracking RMS {s.tracking_rms:.3f} m, min margin to D "
        f"{s.min_margin * 1e3:+.1f} mm, {lift}, max tilt {s.max_tilt:.3f} rad, "
        f"{'fell' if s.fell else 'did not fall'}"
    )


def claims_high_speed(exp: Experiment, r: Results) -> list[Claim]:
    key = "mujoco.high_speed"
    paper = "the 1-mass model loses balance at high speed and the 2-mass model does not"
    missing = _missing(exp, r, key, paper)
    if missing:
        return [missing]
    runs = {(s.plant, s.preset): s for s in r.computed[exp.key]}
    one, two = runs[("mujoco", "paper_one_mass")], runs[("mujoco", "paper_set1")]
    holds = (one.fell or one.lifted_periods > 0) and not (two.fell or two.lifted_periods > 0)
    words = "; ".join(_summary_words(s) for s in r.computed[exp.key])
    return [Claim(key, exp.key, paper, holds, words + ".")]


def claims_loops(exp: Experiment, r: Results) -> list[Claim]:
    keys = ("mujoco.closed_beats_open", "mujoco.set2_centres_cop")
    papers = (
        "closed loop tracks better than open loop (Fig. 8)",
        "weight set 2 keeps the CoP nearer the centre than set 1, at the cost of tracking",
    )
    missing = _missing(exp, r, keys[0], papers[0])
    if missing:
        return [missing, Claim(keys[1], exp.key, papers[1], None, missing.evidence)]
    runs = {(s.plant, s.preset): s for s in r.computed[exp.key]}
    out = []
    closed, opened = runs[("mujoco", "paper_set1")], runs[("mujoco", "paper_open_loop")]
    dyn_c, dyn_o = runs[("dynamic", "paper_set1")], runs[("dynamic", "paper_open_loop")]
    out.append(
        Claim(
            keys[0],
            exp.key,
            papers[0],
            closed.tracking_rms < opened.tracking_rms,
            f"tracking RMS closed / open: MuJoCo {closed.tracking_rms:.3f} / "
            f"{opened.tracking_rms:.3f} m, dynamic plant {dyn_c.tracking_rms:.3f} / "
            f"{dyn_o.tracking_rms:.3f} m. MuJoCo's wheels lose nothing at constant speed (no "
            "rolling resistance, no slip below the friction limit), so open loop does not "
            "drift there; the dynamic plant's wheel_tracking_error and slip are what "
            "closed loop corrects.",
        )
    )
    one, two = runs[("mujoco", "paper_set1")], runs[("mujoco", "paper_set2")]
    out.append(
        Claim(
            keys[1],
            exp.key,
            papers[1],
            two.max_cop_ratio < one.max_cop_ratio and two.tracking_rms > one.tracking_rms,
            f"MuJoCo, set 1 / set 2: max CoP/D'' {one.max_cop_ratio:.3f} / "
            f"{two.max_cop_ratio:.3f}, tracking RMS {one.tracking_rms:.3f} / "
            f"{two.tracking_rms:.3f} m.",
        )
    )
    return out


# ----------------------------------------------------------------------------- figures


def _placeholder(exp: Experiment, r: Results, path: FilePath) -> bool:
    got = r.computed.get(exp.key)
    if isinstance(got, str) or got is None:
        Figure = figure_class()
        fig = Figure(figsize=(10, 3), layout="constrained")
        unavailable(fig.add_subplot(1, 1, 1), got or "not computed")
        fig.suptitle(f"{exp.label}. {exp.title}: NOT RUN", fontsize=12)
        save_png(fig, path)
        return True
    return False


def figure_cop(exp: Experiment, r: Results, path: FilePath) -> None:
    """Per run: |eq 4 - contact CoP| over time, and its two parts."""
    if _placeholder(exp, r, path):
        return
    rows: list[cc.CopComparison] = r.computed[exp.key]
    Figure = figure_class()
    fig = Figure(figsize=(14, 4.6), layout="constrained")
    for ax, c in zip(fig.subplots(1, len(rows)), rows, strict=True):
        mm = 1e3
        ax.plot(c.t, mm * np.linalg.norm(c.eq4 - c.contact, axis=1), label="|eq 4 - contact|")
        ax.plot(
            c.t,
            mm * np.linalg.norm(c.eq4 - c.heights, axis=1),
            label="arc + vertical accelerations",
        )
        ax.plot(c.t, mm * np.linalg.norm(c.heights - c.full, axis=1), label="rotational inertia")
        ax.plot(c.t, mm * np.linalg.norm(c.full - c.contact, axis=1), ":", label="residual")
        ax.axvline(c.at, color="0.6", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("CoP difference (mm)")
        ax.set_title(f"{c.preset} on {c.scenario}: RMS {c.rms:.2f} mm, max {c.max:.2f} mm")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{exp.label}. {exp.title}", fontsize=12)
    save_png(fig, path)


def figure_tipping(exp: Experiment, r: Results, path: FilePath) -> None:
    """Lifting force against push duration: MuJoCo, the dynamic plant and the model."""
    if _placeholder(exp, r, path):
        return
    rows: list[cc.TipThreshold] = r.computed[exp.key]
    Figure = figure_class()
    fig = Figure(figsize=(8, 4.6), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    durations = [t.duration for t in rows]
    ax.semilogx(durations, [t.mujoco for t in rows], "o-", label="MuJoCo")
    ax.semilogx(durations, [t.dynamic for t in rows], "s--", label="dynamic plant")
    ax.axhline(rows[0].model, color="k", lw=1.0, label=f"model M g d / h = {rows[0].model:.1f} N")
    ax.axhline(
        rows[0].servo_model,
        color="k",
        lw=1.0,
        ls=":",
        label=f"model / hip servo overshoot = {rows[0].servo_model:.1f} N",
    )
    ax.set_xlabel("push duration (s)")
    ax.set_ylabel("smallest force lifting a wheel (N)")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend()
    fig.suptitle(f"{exp.label}. {exp.title}", fontsize=12)
    save_png(fig, path)


def figure_margins(exp: Experiment, r: Results, path: FilePath) -> None:
    """The contact CoP's margin to D over time for each run (lifted periods marked)."""
    if _placeholder(exp, r, path):
        return
    runs: list[cc.RunSummary] = r.computed[exp.key]
    Figure = figure_class()
    fig = Figure(figsize=(14, 4.6), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    for ax, plant in zip(axes, ("mujoco", "dynamic"), strict=True):
        for s in (s for s in runs if s.plant == plant):
            (line,) = ax.plot(s.t, 1e3 * s.margin, label=f"{s.preset} (RMS {s.tracking_rms:.3f} m)")
            if s.lifted.any():
                ax.plot(s.t[s.lifted], 1e3 * s.margin[s.lifted], "x", color=line.get_color())
        ax.axhline(0.0, color="k", lw=1.0)
        ax.set_title(f"{plant} plant (x: a wheel lifted)")
        ax.set_xlabel("t (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("CoP margin to D (mm)")
    fig.suptitle(f"{exp.label}. {exp.title}", fontsize=12)
    save_png(fig, path)
