"""The claims: each experiment's statements of the paper, checked on its runs' numbers.

One function per experiment, ``claims_<experiment>(exp, results) -> list[Claim]`` (the
experiment carries it, see ``experiments.py``), in the order of the report. A claim whose
runs are missing is "not checked" and says which runs and why; nothing is put in their
place. The thresholds that decide the verdicts are named here and printed next to them.

The module is longer than most of the package's: the nine functions share their
thresholds and wording helpers, and reading them in the report's order is the point.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..runner import RunLog
from .analysis import (
    BACKWARD_WINDOW,
    TURN_WINDOW,
    backward_excursion,
    curves,
    first_corner,
    jerk_rms,
    measures,
    phase_ratios,
    push_deviation,
    push_reaction,
    turn_behaviour,
)
from .spec import Claim, Experiment, Results, RunSpec

#: alpha_3 of the zeta_f sweep: set 2's "huge" value (paper, Fig. 6).
LARGE_ALPHA3 = 5e4
#: zeta_f of the paper's weight sets in the presets (the paper gives no value).
PRESET_ZETA = 0.5
#: zeta_f of the diagnostic alpha_3 sweep (pure CoP centring), next to the presets' 0.5.
DIAGNOSTIC_ZETA = 1.0

# Thresholds of the verdicts (each is printed next to the verdict it decides).
#: |c - b| (m) below which the upper body counts as "straight above the base".
STRAIGHT_BODY = 1e-3
#: Backward excursion (m) above which the base counts as "first moving backwards".
BACKWARD_MIN = 5e-3
#: Octagon ratio above which the CoP counts as "about to reach its constraint" in a curve.
NEAR_BOUND_RATIO = 0.8
#: The 1-mass model "tracks adequately": RMS error at most this factor times the 2-mass one.
ADEQUATE_TRACKING = 1.5
#: Numerical slack on the hard D'' constraint (ratio), solver tolerance.
RATIO_TOLERANCE = 1e-6
#: Octagon-ratio tolerance when checking that a sweep is monotone.
MONOTONE_TOLERANCE = 1e-3
#: Time (s) after a push starts at which recovery is measured.
RECOVERY_TIME = 2.0
#: Base deviation (m) caused by a push above which the controller counts as reacting.
REACTION_MIN = 1e-3
#: A push is recovered when its base deviation falls below this fraction of its peak.
RECOVERY_FRACTION = 0.5


def fmt_m(value: float) -> str:
    """A length in m with a sensible unit."""
    if abs(value) < 0.01:
        return f"{value * 1000:.2f} mm"
    return f"{value:.3f} m"


def _not_checked(key: str, exp: str, paper: str, reason: str) -> Claim:
    return Claim(key, exp, paper, None, reason)


def claims_fig5(exp: Experiment, r: Results) -> list[Claim]:
    """Fig. 5: anticipation of the corner, lean inside the turn, CoP inside D''."""
    out = []
    gone = r.gone(["fig5"])
    paper_a = "the base starts turning before the corner"
    paper_b = "the upper body leans toward the inside of the turn"
    paper_c = "the CoP stays inside D''"
    if gone:
        return [
            _not_checked(k, exp.key, p, gone)
            for k, p in (
                ("fig5.anticipation", paper_a),
                ("fig5.lean_inside", paper_b),
                ("fig5.cop_inside", paper_c),
            )
        ]
    log = r.logs["fig5"]
    corner = first_corner(log.scenario)
    assert corner is not None  # sharp_turn has a corner
    tb = turn_behaviour(log, corner)
    out.append(
        Claim(
            "fig5.anticipation",
            exp.key,
            paper_a,
            tb.base_inside_at_corner > 0.0,
            f"when the reference reaches the corner (t = {corner.time:.2f} s) the base is "
            f"{fmt_m(tb.base_inside_at_corner)} toward the inside of the turn from the incoming "
            "line (positive = it has already started turning).",
        )
    )
    words = "inside" if tb.lean_inside > 0 else "outside"
    out.append(
        Claim(
            "fig5.lean_inside",
            exp.key,
            paper_b,
            tb.lean_inside > 0.0,
            f"in the second before the corner the largest lateral body offset is "
            f"{fmt_m(abs(tb.lean_inside))} toward the {words} of the turn (t = "
            f"{tb.lean_time:.1f} s); the largest outward lean in that second is "
            f"{fmt_m(tb.max_outward_lean)}.",
        )
    )
    m = log.metrics
    ph = phase_ratios(log)
    out.append(
        Claim(
            "fig5.cop_inside",
            exp.key,
            paper_c,
            m.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max CoP octagon ratio {m.max_cop_octagon_ratio:.3f} (1 = on D'') at t = "
            f"{ph.overall_time:.1f} s, {ph.turn:.3f} within {TURN_WINDOW:g} s of the corner; "
            f"minimum margin to D {fmt_m(m.min_support_margin)}.",
        )
    )
    return out


def claims_fig6(exp: Experiment, r: Results) -> list[Claim]:
    """Fig. 6 against Fig. 5: CoP nearer the centre, larger tracking error."""
    paper = "set 2 keeps the CoP closer to the centre than set 1, with a larger tracking error"
    gone = r.gone(["fig5", "fig6"])
    if gone:
        return [_not_checked("fig6.cop_vs_tracking", exp.key, paper, gone)]
    m1, m2 = r.logs["fig5"].metrics, r.logs["fig6"].metrics
    p1, p2 = phase_ratios(r.logs["fig5"]), phase_ratios(r.logs["fig6"])
    holds = (
        m2.max_cop_octagon_ratio < m1.max_cop_octagon_ratio
        and p2.turn < p1.turn
        and m2.tracking_rms > m1.tracking_rms
    )
    return [
        Claim(
            "fig6.cop_vs_tracking",
            exp.key,
            paper,
            holds,
            f"max CoP octagon ratio {m2.max_cop_octagon_ratio:.3f} (set 2) against "
            f"{m1.max_cop_octagon_ratio:.3f} (set 1) over the run, {p2.turn:.3f} against "
            f"{p1.turn:.3f} around the corner; tracking RMS {fmt_m(m2.tracking_rms)} "
            f"against {fmt_m(m1.tracking_rms)} (max {fmt_m(m2.max_tracking_error)} against "
            f"{fmt_m(m1.max_tracking_error)}).",
        )
    ]


def claims_fig7(exp: Experiment, r: Results) -> list[Claim]:
    """Fig. 7 against Fig. 5: the 1-mass CoP nearer the boundary, tracking kept."""
    paper_a = "the 1-mass model's CoP goes closer to the boundary than the 2-mass model's"
    paper_b = "the 1-mass model still tracks the reference"
    paper_c = "on a plant identical to its model the 1-mass CoP stays inside D'' (hard rows)"
    gone = r.gone(["fig5", "fig7"])
    if gone:
        return [
            _not_checked(k, exp.key, p, gone)
            for k, p in (
                ("fig7.cop_closer", paper_a),
                ("fig7.tracks", paper_b),
                ("fig7.cop_inside", paper_c),
            )
        ]
    m2, m1 = r.logs["fig5"].metrics, r.logs["fig7"].metrics
    p2, p1 = phase_ratios(r.logs["fig5"]), phase_ratios(r.logs["fig7"])
    return [
        Claim(
            "fig7.cop_closer",
            exp.key,
            paper_a,
            p1.turn > p2.turn
            and m1.max_cop_octagon_ratio > m2.max_cop_octagon_ratio
            and m1.min_support_margin < m2.min_support_margin,
            f"around the corner the max CoP octagon ratio is {p1.turn:.3f} (1-mass) against "
            f"{p2.turn:.3f} (2-mass), over the run {m1.max_cop_octagon_ratio:.3f} against "
            f"{m2.max_cop_octagon_ratio:.3f}; minimum margin to D "
            f"{fmt_m(m1.min_support_margin)} against {fmt_m(m2.min_support_margin)}; the "
            f"1-mass body stays within {fmt_m(m1.max_body_offset)} of the base.",
        ),
        Claim(
            "fig7.tracks",
            exp.key,
            paper_b,
            m1.tracking_rms <= ADEQUATE_TRACKING * m2.tracking_rms,
            f"tracking RMS {fmt_m(m1.tracking_rms)} against {fmt_m(m2.tracking_rms)} for "
            f"the 2-mass model (adequate: at most {ADEQUATE_TRACKING:g} times).",
        ),
        Claim(
            "fig7.cop_inside",
            exp.key,
            paper_c,
            m1.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max ratio {m1.max_cop_octagon_ratio:.6f} on the kinematic plant.",
        ),
    ]


def claims_fig8(exp: Experiment, r: Results) -> list[Claim]:
    """Fig. 8: open against closed loop on the dynamic plant (drift, smoothness)."""
    paper_a = "open loop drifts from the reference (more than closed loop on the same plant)"
    paper_b = "open loop is slightly less smooth (on the robot; may not reproduce here)"
    gone = r.gone(["fig8_open", "fig8_closed"])
    if gone:
        return [
            _not_checked("fig8.drift", exp.key, paper_a, gone),
            _not_checked("fig8.smoothness", exp.key, paper_b, gone),
        ]
    lo, lc = r.logs["fig8_open"], r.logs["fig8_closed"]
    end_o, end_c = float(measures(lo).tracking_error[-1]), float(measures(lc).tracking_error[-1])
    jo, jc = jerk_rms(lo), jerk_rms(lc)
    return [
        Claim(
            "fig8.drift",
            exp.key,
            paper_a,
            lo.metrics.tracking_rms > lc.metrics.tracking_rms and end_o > end_c,
            f"tracking RMS {fmt_m(lo.metrics.tracking_rms)} open against "
            f"{fmt_m(lc.metrics.tracking_rms)} closed; error at the end of the run "
            f"{fmt_m(end_o)} against {fmt_m(end_c)}; open loop {balance_words(lo.metrics)}, "
            f"closed loop {balance_words(lc.metrics)}.",
        ),
        Claim(
            "fig8.smoothness",
            exp.key,
            paper_b,
            jo > jc,
            f"RMS base jerk {jo:.3f} m/s^3 open against {jc:.3f} m/s^3 closed (closed loop "
            "feeds back the simulator's sensor noise).",
        ),
    ]


def claims_fig9(exp: Experiment, r: Results) -> list[Claim]:
    """Fig. 9: lean inside every curve, CoP near its bound in each, CoP inside D''."""
    paper_a = "the upper body leans inside every curve"
    paper_b = f"the CoP comes close to its bound in each turn (ratio >= {NEAR_BOUND_RATIO:g})"
    paper_c = "the CoP stays inside D''"
    gone = r.gone(["fig9"])
    if gone:
        return [
            _not_checked(k, exp.key, p, gone)
            for k, p in (
                ("fig9.lean_inside", paper_a),
                ("fig9.cop_near_bound", paper_b),
                ("fig9.cop_inside", paper_c),
            )
        ]
    log = r.logs["fig9"]
    found = curves(log)
    inside = [cv for cv in found if cv.lean_inside > 0.0]
    near = [cv for cv in found if cv.max_ratio >= NEAR_BOUND_RATIO]
    T = log.config.controller.period
    leans = ", ".join(f"{cv.lean_inside * 1000:+.1f}" for cv in found)
    ratios = ", ".join(f"{cv.max_ratio:.2f}" for cv in found)
    times = ", ".join(f"{cv.start * T:.1f}-{cv.stop * T:.1f}" for cv in found)
    m = log.metrics
    return [
        Claim(
            "fig9.lean_inside",
            exp.key,
            paper_a,
            bool(found) and len(inside) == len(found),
            f"{len(inside)} of {len(found)} curves (t = {times} s) have the body leaning "
            f"inside; signed leans (mm, + = inside): {leans or 'none'}.",
        ),
        Claim(
            "fig9.cop_near_bound",
            exp.key,
            paper_b,
            bool(found) and len(near) == len(found),
            f"{len(near)} of {len(found)} curves reach a CoP ratio of {NEAR_BOUND_RATIO:g}; "
            f"per-curve maxima: {ratios or 'none'}.",
        ),
        Claim(
            "fig9.cop_inside",
            exp.key,
            paper_c,
            m.max_cop_octagon_ratio <= 1.0 + RATIO_TOLERANCE,
            f"max ratio {m.max_cop_octagon_ratio:.6f}, min margin to D "
            f"{fmt_m(m.min_support_margin)}.",
        ),
    ]


def sweep_logs(r: Results, exp: Experiment) -> list[tuple[RunSpec, RunLog]]:
    """(spec, log) of the experiment's runs that were made, in its order."""
    return [(s, r.logs[s.key]) for s in exp.runs if s.key in r.logs]


def zeta_of(spec: RunSpec) -> float:
    """zeta_f of a run, read from its configuration."""
    return spec.config.weights.zeta_f


def claims_zeta(exp: Experiment, r: Results) -> list[Claim]:
    """The zeta_f sweep: straight body at 0, backward start near 1."""
    paper_a = "zeta_f = 0 with a large alpha_3 keeps the upper body straight above the base"
    paper_b = "zeta_f near 1: the base first moves backwards when asked to go forward"
    runs = sweep_logs(r, exp)
    if len(runs) < len(exp.runs):
        reason = r.gone([s.key for s in exp.runs]) or "runs missing"
        return [
            _not_checked("zeta.straight_body", exp.key, paper_a, reason),
            _not_checked("zeta.backwards", exp.key, paper_b, reason),
        ]
    runs.sort(key=lambda item: zeta_of(item[0]))
    (s0, l0), (s1, l1) = runs[0], runs[-1]
    z1 = zeta_of(s1)
    backs = ", ".join(f"{zeta_of(s):g}: {backward_excursion(lg) * 1000:.1f}" for s, lg in runs)
    off0 = l0.metrics.max_body_offset
    back1, back0 = backward_excursion(l1), backward_excursion(l0)
    return [
        Claim(
            "zeta.straight_body",
            exp.key,
            paper_a,
            zeta_of(s0) == 0.0 and off0 < STRAIGHT_BODY,
            f"max |c - b| {fmt_m(off0)} at zeta_f = 0 (straight: below "
            f"{fmt_m(STRAIGHT_BODY)}), against {fmt_m(l1.metrics.max_body_offset)} at "
            f"zeta_f = {z1:g}.",
        ),
        Claim(
            "zeta.backwards",
            exp.key,
            paper_b,
            back1 > BACKWARD_MIN and back1 > back0,
            f"backward excursion of the base in the first {BACKWARD_WINDOW:g} s: "
            f"{fmt_m(back1)} at zeta_f = {z1:g}, {fmt_m(back0)} at 0 (counts from "
            f"{fmt_m(BACKWARD_MIN)}); per zeta_f (mm): {backs}.",
        ),
    ]


#: The plants of the high-speed experiment: key suffix and words.
HIGH_SPEED_PLANTS = (
    ("dynamic", "the dynamic plant (default sim values)"),
    ("realistic", "the realistic plant (configs/realistic.yaml)"),
)


def balance_words(m: Any) -> str:
    if m.fell:
        return "fell"
    return "tipped without falling" if m.min_support_margin < 0 else "kept all wheels down"


def claims_high_speed(exp: Experiment, r: Results) -> list[Claim]:
    """High speed: 1-mass against 2-mass on each dynamic plant and on the kinematic one."""
    paper_a = "at high speed the 1-mass model loses balance, the 2-mass model keeps it"
    paper_b = (
        "on a plant identical to the model both keep the CoP inside D'' (1-mass: hard constraints)"
    )
    out = []
    for plant, words in HIGH_SPEED_PLANTS:
        keys = [f"high_speed_2mass_{plant}", f"high_speed_1mass_{plant}"]
        gone = r.gone(keys)
        key = f"high_speed.{plant}"
        if gone:
            out.append(_not_checked(key, exp.key, f"{paper_a} ({plant} plant)", gone))
            continue
        m2, m1 = (r.logs[k].metrics for k in keys)
        holds = m1.fell and not m2.fell
        weaker = "smaller" if m1.min_support_margin < m2.min_support_margin else "not smaller"
        out.append(
            Claim(
                key,
                exp.key,
                f"{paper_a} ({plant} plant)",
                holds,
                f"on {words} the 1-mass robot {balance_words(m1)} and the 2-mass robot "
                f"{balance_words(m2)}; minimum margin to D {fmt_m(m1.min_support_margin)} "
                f"(1-mass, {weaker}) against {fmt_m(m2.min_support_margin)} (2-mass); QP "
                f"failures {m1.qp_failures} and {m2.qp_failures}.",
            )
        )
    keys = ["high_speed_2mass_kinematic", "high_speed_1mass_kinematic"]
    gone = r.gone(keys)
    if gone:
        out.append(_not_checked("high_speed.kinematic", exp.key, paper_b, gone))
    else:
        m2, m1 = (r.logs[k].metrics for k in keys)
        out.append(
            Claim(
                "high_speed.kinematic",
                exp.key,
                paper_b,
                max(m1.max_cop_octagon_ratio, m2.max_cop_octagon_ratio) <= 1.0 + RATIO_TOLERANCE
                and not (m1.fell or m2.fell),
                f"max CoP octagon ratio {m1.max_cop_octagon_ratio:.3f} (1-mass) and "
                f"{m2.max_cop_octagon_ratio:.3f} (2-mass); tracking RMS {fmt_m(m1.tracking_rms)} "
                f"and {fmt_m(m2.tracking_rms)}; QP failures {m1.qp_failures} and "
                f"{m2.qp_failures}.",
            )
        )
    return out


def claims_push(exp: Experiment, r: Results) -> list[Claim]:
    """Pushes: closed-loop reaction and recovery, and tipping, against open loop."""
    paper_a = "closed loop reacts to a push; open loop does not react"
    paper_b = "after reacting, closed loop returns to its unpushed motion"
    paper_c = (
        "expected of feedback, not stated by the paper: closed loop tips no more than "
        "open loop under the same pushes"
    )
    keys = ["push_closed", "push_open", "push_closed_unpushed", "push_open_unpushed"]
    gone = r.gone(keys)
    if gone:
        return [
            _not_checked("push.reaction", exp.key, paper_a, gone),
            _not_checked("push.recovery", exp.key, paper_b, gone),
            _not_checked("push.balance", exp.key, paper_c, gone),
        ]
    lc, lo, uc, uo = (r.logs[k] for k in keys)
    dc, do = push_deviation(lc, uc), push_deviation(lo, uo)
    t = lc.columns["t"][: len(dc)]
    pushes = [p for p in lc.scenario.pushes if p.start + RECOVERY_TIME <= t[-1] + 1e-9]
    if not pushes:
        reason = "no push ends inside the run"
        return [
            _not_checked("push.reaction", exp.key, paper_a, reason),
            _not_checked("push.recovery", exp.key, paper_b, reason),
            _not_checked("push.balance", exp.key, paper_c, reason),
        ]
    fell = f"closed loop {balance_words(lc.metrics)}, open loop {balance_words(lo.metrics)}"
    n = min(len(dc), len(do))
    active = push_reaction(lc, uc, lo, uo)
    parts, recovered = [], True
    for p in pushes:
        window = (t >= p.start) & (t <= p.start + RECOVERY_TIME + 1e-9)
        peak = float(dc[window].max())
        after = float(np.interp(p.start + RECOVERY_TIME, t, dc))
        recovered = recovered and after < RECOVERY_FRACTION * peak
        parts.append(
            f"push at {p.start:g} s: peak {fmt_m(peak)}, {fmt_m(after)} {RECOVERY_TIME:g} s later"
        )
    tilt_c, tilt_o = (float(np.max(lg.columns["tilt"])) for lg in (lc, lo))
    mc, mo = lc.metrics.min_support_margin, lo.metrics.min_support_margin
    return [
        Claim(
            "push.reaction",
            exp.key,
            paper_a,
            float(active.max()) > REACTION_MIN,
            f"the pushes move the base by up to {fmt_m(float(dc.max()))} in closed loop "
            f"and {fmt_m(float(do[:n].max()))} in open loop (each against the same run "
            "without pushes). Open-loop commands never depend on the measurements (the "
            "controller plans from its own prediction), so its deviation is the plant's "
            "passive response; the closed loop's own reaction, the difference of the two, "
            f"reaches {fmt_m(float(active.max()))} (reacting: more than "
            f"{fmt_m(REACTION_MIN)}); {fell}.",
        ),
        Claim(
            "push.recovery",
            exp.key,
            paper_b,
            recovered,
            "closed-loop base deviation caused by each push: "
            + "; ".join(parts)
            + f" (recovered: below {RECOVERY_FRACTION:g} x the peak).",
        ),
        Claim(
            "push.balance",
            exp.key,
            paper_c,
            mc >= mo and tilt_c <= tilt_o,
            f"min CoP margin to D {fmt_m(mc)} closed against {fmt_m(mo)} open (negative: "
            f"the robot tips onto two wheels); max tilt {math.degrees(tilt_c):.2f} deg "
            f"against {math.degrees(tilt_o):.2f} deg; {fell}.",
        ),
    ]


def _monotone(values: list[float], increasing: bool, tol: float) -> bool:
    steps = np.diff(values)
    return bool(np.all(steps >= -tol) if increasing else np.all(steps <= tol))


def alpha3_series(r: Results, exp: Experiment, zeta: float) -> list[tuple[float, RunLog]]:
    """(alpha_3, log) of the trade-off sweep at ``zeta``, by increasing alpha_3."""
    runs = [(s.config.weights.alpha3, lg) for s, lg in sweep_logs(r, exp) if zeta_of(s) == zeta]
    return sorted(runs, key=lambda item: item[0])


def claims_alpha3(exp: Experiment, r: Results) -> list[Claim]:
    """The alpha_3 trade-off: its two ends, and whether it is monotone in between."""
    paper_a = (
        "from the smallest to the largest alpha_3 the CoP margin grows and the tracking error grows"
    )
    paper_b = (
        "the compromise follows alpha_3 straightforwardly: tracking error and CoP "
        "margin both grow monotonically over the decades"
    )
    runs = alpha3_series(r, exp, PRESET_ZETA)
    if len(runs) < 2:
        reason = r.gone([s.key for s in exp.runs]) or "runs missing"
        return [
            _not_checked("alpha3.ends", exp.key, paper_a, reason),
            _not_checked("alpha3.monotone", exp.key, paper_b, reason),
        ]
    rms = [lg.metrics.tracking_rms for _, lg in runs]
    margin = [lg.metrics.min_support_margin for _, lg in runs]
    turn = [phase_ratios(lg).turn for _, lg in runs]
    table = ", ".join(
        f"{a:g}: {lg.metrics.tracking_rms * 1000:.0f} mm / "
        f"{lg.metrics.min_support_margin * 1000:.1f} mm"
        for a, lg in runs
    )
    ends = rms[-1] > rms[0] and margin[-1] > margin[0]
    rms_up = _monotone(rms, True, 1e-4)  # 0.1 mm
    margin_up = _monotone(margin, True, 1e-4)
    where = []
    if not rms_up:
        where.append("the tracking RMS is not monotone")
    if not margin_up:
        drops = [
            f"{runs[i][0]:g} -> {runs[i + 1][0]:g}"
            for i in range(len(runs) - 1)
            if margin[i + 1] < margin[i] - 1e-4
        ]
        where.append(f"the CoP margin shrinks from alpha_3 = {', '.join(drops)}")
    diag = alpha3_series(r, exp, DIAGNOSTIC_ZETA)
    diag_text = ""
    if diag:
        dturn = [phase_ratios(lg).turn for _, lg in diag]
        shape = "monotone" if _monotone(dturn, False, MONOTONE_TOLERANCE) else "not monotone"
        diag_text = (
            f" With zeta_f = {DIAGNOSTIC_ZETA:g} (CoP centring only) the max ratio "
            "around the corner is " + ", ".join(f"{x:.2f}" for x in dturn) + f" ({shape})."
        )
    return [
        Claim(
            "alpha3.ends",
            exp.key,
            paper_a,
            ends,
            f"alpha_3 = {runs[0][0]:g}: tracking RMS {fmt_m(rms[0])}, min margin to D "
            f"{fmt_m(margin[0])}; alpha_3 = {runs[-1][0]:g}: {fmt_m(rms[-1])}, "
            f"{fmt_m(margin[-1])}.",
        ),
        Claim(
            "alpha3.monotone",
            exp.key,
            paper_b,
            rms_up and margin_up,
            f"alpha_3: tracking RMS / min margin to D = {table}"
            + (f" ({'; '.join(where)})" if where else "")
            + ". Max CoP ratio around the corner (zeta_f = 0.5): "
            + ", ".join(f"{x:.2f}" for x in turn)
            + "."
            + diag_text,
        ),
    ]
