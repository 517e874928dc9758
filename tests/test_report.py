"""``pepper-mpc report``: the quick report writes every file it promises, and every claim it
makes is checked again here on the runs' own rows, computed without the report's helpers.

The quick report runs once per session (about 10 s). Each claim test re-runs its experiment
with ``pepper_mpc.simulate`` (same preset, scenario and duration as the report), computes
the claim's condition by hand and asserts (a) the report's verdict equals it and (b) for
the claims that hold in this implementation and are part of the paper's Section IV, that
they hold, so a regression in the controller fails here.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

import pepper_mpc as pm
from pepper_mpc import cli, report
from pepper_mpc.report import feedback
from pepper_mpc.sim import SIMULATORS

QUICK = report.QUICK_DURATIONS
R_TILDE_ROWS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])


@functools.cache
def run(
    preset: str,
    scenario: str,
    *overrides: str,
    duration: float | None = None,
    no_pushes: bool = False,
) -> pm.RunLog:
    cfg = pm.resolve_preset(preset)
    if overrides:
        cfg = pm.with_overrides(cfg, list(overrides))
    sc = pm.Scenario.named(scenario)
    if no_pushes:
        sc = dataclasses.replace(sc, pushes=())
    return pm.simulate(cfg, sc, duration)


def ratio_by_hand(log: pm.RunLog) -> np.ndarray:
    """Octagon ratio per row from eqs 28-31 written out: |x|/3r~, |y|/3r~, |x+-y|/4r~."""
    c = log.columns
    rel = np.stack([c["cop_x"] - c["base_x"], c["cop_y"] - c["base_y"]], axis=1)
    rt = log.config.robot.support_radius / math.sqrt(10.0)
    rows = np.abs(rel @ R_TILDE_ROWS.T) / np.array([3 * rt, 3 * rt, 4 * rt, 4 * rt])
    return rows.max(axis=1)


def error_by_hand(log: pm.RunLog) -> np.ndarray:
    c = log.columns
    return np.hypot(c["base_x"] - c["ref_x"], c["base_y"] - c["ref_y"])


# sharp_turn: 2 m along +x then left (+y) at 0.6 m/s: the reference reaches the corner at
T_CORNER = 2.0 / 0.6  # s


# ----------------------------------------------------------------------------- the report


@pytest.fixture(scope="module")
def quick(tmp_path_factory) -> tuple[Path, dict, str]:
    out = tmp_path_factory.mktemp("report")
    assert cli.main(["report", "--out", str(out), "--quick", "--no-progress"]) == 0
    record = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    text = (out / "report.md").read_text(encoding="utf-8")
    return out, record, text


def verdict(record: dict, key: str) -> bool | None:
    found = [c for c in record["claims"] if c["key"] == key]
    assert len(found) == 1, key
    return found[0]["holds"]


def test_quick_report_writes_every_file_it_promises(quick) -> None:
    out, record, text = quick
    names = set(record["figures"].values())
    assert names == {
        "fig5.png",
        "fig6.png",
        "fig7.png",
        "fig8.png",
        "fig9.png",
        "zeta_sweep.png",
        "alpha3_tradeoff.png",
        "high_speed.png",
        "push.png",
        "feedback.png",
        "mujoco_cop.png",  # the MuJoCo sections: their figure, or one saying they were not run
        "mujoco_tipping.png",
        "mujoco_high_speed.png",
        "mujoco_loops.png",
    }
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    embedded = set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text))
    assert embedded == names  # report.md shows every figure, and only those
    for key, entry in record["runs"].items():
        csv = out / "runs" / f"{key}.csv"
        if "metrics" in entry:
            header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
            assert tuple(header[: len(pm.CSV_COLUMNS)]) == pm.CSV_COLUMNS
        else:
            assert not csv.exists() and entry["missing"]
    for label in ("Fig. 5", "Fig. 6", "Fig. 7", "Fig. 8", "Fig. 9"):
        assert f"## {label}:" in text


def test_table_has_one_row_per_run_with_the_metrics(quick) -> None:
    _, record, text = quick
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert len(rows) == len(record["runs"])
    log = run("paper_set1", "sharp_turn", duration=QUICK["sharp_turn"])
    m = log.metrics
    expected = (
        f"| Fig. 5 | 2-mass, set 1 | paper_set1 | kinematic | {m.tracking_rms:.4f} | "
        f"{m.max_tracking_error:.4f} | {m.max_cop_octagon_ratio:.3f} | "
        f"{m.min_support_margin:.4f} | {m.max_body_offset:.4f} | 0 | no |"
    )
    assert expected in rows
    # The metrics agree with a computation from the rows (1e-9 m: the same floats).
    assert m.tracking_rms == pytest.approx(np.sqrt(np.mean(error_by_hand(log) ** 2)), abs=1e-9)
    assert m.max_cop_octagon_ratio == pytest.approx(ratio_by_hand(log).max(), abs=1e-9)


def test_every_claim_is_in_the_text_with_its_verdict(quick) -> None:
    _, record, text = quick
    words = {True: "Reproduced", False: "Not reproduced", None: "Not checked"}
    assert len(record["claims"]) >= 20
    for c in record["claims"]:
        assert f"**{words[c['holds']]}** ({c['paper']}): {c['evidence']}" in text
        mark = {True: "yes", False: "NO", None: "n/a"}[c["holds"]]
        assert f"- [{mark}] {c['key']}: " in text
    # Every claim is checked, but those of a plant that is not installed here (MuJoCo is an
    # optional extra): those say "not checked" and why.
    absent = {"mujoco"} - set(SIMULATORS)
    for c in record["claims"]:
        optional = any(c["experiment"].startswith(f"{kind}_") for kind in absent)
        assert (c["holds"] is None) is optional, c["key"]


# ----------------------------------------------------------------------------- Figs. 5-7


def test_fig5_base_turns_early_and_body_leans_inside_before_the_corner(quick) -> None:
    log = run("paper_set1", "sharp_turn", duration=QUICK["sharp_turn"])
    c = log.columns
    t = c["t"]
    # The turn is to the left: inside is +y. Base displacement toward +y at the corner time.
    inside_at_corner = float(np.interp(T_CORNER, t, c["base_y"]))
    assert inside_at_corner > 0.01  # m: it has started turning before the corner
    before = (t >= T_CORNER - 1.0) & (t <= T_CORNER)
    lean_y = (c["body_y"] - c["base_y"])[before]
    strongest = lean_y[np.argmax(np.abs(lean_y))]
    assert strongest > 0.02  # m, toward the inside (left) of the turn
    assert verdict(quick[1], "fig5.anticipation") is True
    assert verdict(quick[1], "fig5.lean_inside") is True


def test_cop_stays_within_the_octagon_on_the_kinematic_plant(quick) -> None:
    tol = 1e-6  # solver tolerance on the rows, as a ratio
    kinematic = [k for k, e in quick[1]["runs"].items() if e["plant"] == "kinematic"]
    assert len(kinematic) >= 15
    for key in kinematic:
        assert quick[1]["runs"][key]["metrics"]["max_cop_octagon_ratio"] <= 1.0 + tol, key
    for preset in ("paper_set1", "paper_one_mass"):
        assert (
            ratio_by_hand(run(preset, "sharp_turn", duration=QUICK["sharp_turn"])).max()
            <= 1.0 + tol
        )
    for key in ("fig5.cop_inside", "fig7.cop_inside", "fig9.cop_inside"):
        assert verdict(quick[1], key) is True


def test_fig6_set2_cop_nearer_centre_and_larger_tracking_error(quick) -> None:
    s1 = run("paper_set1", "sharp_turn", duration=QUICK["sharp_turn"])
    s2 = run("paper_set2", "sharp_turn", duration=QUICK["sharp_turn"])
    assert ratio_by_hand(s2).max() < ratio_by_hand(s1).max()
    near = np.abs(s1.columns["t"] - T_CORNER) <= 1.5
    assert ratio_by_hand(s2)[near].max() < ratio_by_hand(s1)[near].max()
    assert np.sqrt(np.mean(error_by_hand(s2) ** 2)) > np.sqrt(np.mean(error_by_hand(s1) ** 2))
    assert verdict(quick[1], "fig6.cop_vs_tracking") is True


def test_fig7_one_mass_cop_closer_to_boundary_than_two_mass(quick) -> None:
    two = run("paper_set1", "sharp_turn", duration=QUICK["sharp_turn"])
    one = run("paper_one_mass", "sharp_turn", duration=QUICK["sharp_turn"])
    near = np.abs(two.columns["t"] - T_CORNER) <= 1.5
    assert ratio_by_hand(one)[near].max() > ratio_by_hand(two)[near].max() + 0.2
    assert one.metrics.min_support_margin < two.metrics.min_support_margin
    c = one.columns
    assert np.abs(c["body_x"] - c["base_x"]).max() < 1e-9  # the body does not help
    assert one.metrics.tracking_rms <= 1.5 * two.metrics.tracking_rms  # still tracks
    assert verdict(quick[1], "fig7.cop_closer") is True
    assert verdict(quick[1], "fig7.tracks") is True


# ----------------------------------------------------------------------------- Fig. 9


def _curves_by_hand(log: pm.RunLog) -> list[tuple[float, float]]:
    """(lean inside, max ratio) per curve: rows where the reference heading turns faster
    than 0.3 rad/s (0.5 s moving average) for at least 0.5 s, plus the 0.5 s before."""
    moving = np.hypot(log.columns["ref_vx"], log.columns["ref_vy"]) > 0
    c = {k: v[moving] for k, v in log.columns.items()}  # the reference's motion only
    heading = np.unwrap(np.arctan2(c["ref_vy"], c["ref_vx"]))
    rate = np.convolve(np.gradient(heading) / 0.1, np.ones(5) / 5, mode="same")
    ratio = ratio_by_hand(log)[moving]
    out = []
    sign = np.sign(rate) * (np.abs(rate) > 0.3)
    k = 0
    while k < len(sign):
        j = k
        while j < len(sign) and sign[j] == sign[k]:
            j += 1
        if sign[k] != 0 and j - k >= 5:
            lo = max(0, k - 5)
            u = np.stack([c["ref_vx"], c["ref_vy"]], 1)[lo:j]
            u = u / np.linalg.norm(u, axis=1)[:, None]
            off = np.stack([c["body_x"] - c["base_x"], c["body_y"] - c["base_y"]], 1)[lo:j]
            lean = (u[:, 0] * off[:, 1] - u[:, 1] * off[:, 0]) * sign[k]
            out.append((float(lean[np.argmax(np.abs(lean))]), float(ratio[lo:j].max())))
        k = j
    return out


def test_fig9_body_leans_inside_every_curve_and_cop_near_bound_verdict(quick) -> None:
    log = run("paper_set1", "complex", duration=QUICK["complex"])
    found = _curves_by_hand(log)
    assert len(found) >= 3
    assert all(lean > 0.01 for lean, _ in found)  # m, inside, in every curve
    assert verdict(quick[1], "fig9.lean_inside") is True
    near = all(ratio >= report.NEAR_BOUND_RATIO for _, ratio in found)
    assert verdict(quick[1], "fig9.cop_near_bound") is bool(near)  # reported as measured


# ----------------------------------------------------------------------------- sweeps


def test_zeta_zero_keeps_body_straight_and_zeta_one_starts_backwards(quick) -> None:
    a3 = f"weights.alpha3={report.LARGE_ALPHA3:g}"
    z0 = run("paper_set1", "sharp_turn", a3, "weights.zeta_f=0", duration=2.0)
    z1 = run("paper_set1", "sharp_turn", a3, "weights.zeta_f=1", duration=2.0)
    off0 = np.hypot(
        z0.columns["body_x"] - z0.columns["base_x"], z0.columns["body_y"] - z0.columns["base_y"]
    )
    assert off0.max() < 1e-3  # m: straight above the base (set 1 leans 43 mm)
    first = z1.columns["t"] <= 1.0
    assert z1.columns["base_x"][first].min() < -0.005  # m backwards (reference: +x)
    assert z0.columns["base_x"][first].min() > -1e-6
    assert z1.columns["base_x"][-1] > 0.1  # and then forward
    assert verdict(quick[1], "zeta.straight_body") is True
    assert verdict(quick[1], "zeta.backwards") is True


def test_alpha3_tradeoff_verdicts_match_the_runs(quick) -> None:
    rms, margin = [], []
    for a in report.ALPHA3_POINTS_QUICK:
        log = run("paper_set1", "sharp_turn", f"weights.alpha3={a:g}", duration=QUICK["sharp_turn"])
        rms.append(np.sqrt(np.mean(error_by_hand(log) ** 2)))
        margin.append(log.metrics.min_support_margin)
    assert rms[-1] > rms[0] and margin[-1] > margin[0]  # the ends of the trade-off
    assert verdict(quick[1], "alpha3.ends") is True
    monotone = bool(np.all(np.diff(rms) >= -1e-4) and np.all(np.diff(margin) >= -1e-4))
    assert verdict(quick[1], "alpha3.monotone") is bool(monotone)


# ----------------------------------------------------------------------------- dynamic plant


def test_fig8_open_loop_drift_verdict_matches_the_runs(quick) -> None:
    d = QUICK["sharp_turn"]
    op = run("paper_open_loop", "sharp_turn", duration=d)
    cl = run("paper_set1", "sharp_turn", "sim.kind=dynamic", duration=d)
    eo, ec = error_by_hand(op), error_by_hand(cl)
    drift = np.sqrt(np.mean(eo**2)) > np.sqrt(np.mean(ec**2)) and eo[-1] > ec[-1]
    assert verdict(quick[1], "fig8.drift") is bool(drift)
    jo, jc = (
        np.sqrt(
            np.mean(
                np.sum(
                    (
                        np.diff(np.stack([lg.columns["base_ax"], lg.columns["base_ay"]], 1), axis=0)
                        / 0.1
                    )
                    ** 2,
                    axis=1,
                )
            )
        )
        for lg in (op, cl)
    )
    assert verdict(quick[1], "fig8.smoothness") is bool(jo > jc)


def test_high_speed_verdicts_match_the_runs(quick) -> None:
    d = QUICK["high_speed"]
    fell = lambda lg: bool(lg.columns["fallen"].max() > 0)  # noqa: E731
    two = run("paper_set1", "high_speed", "sim.kind=dynamic", duration=d)
    one = run("paper_one_mass", "high_speed", "sim.kind=dynamic", duration=d)
    assert verdict(quick[1], "high_speed.dynamic") is (fell(one) and not fell(two))
    two = run("realistic", "high_speed", duration=d)
    one = run("realistic", "high_speed", "controller.model=one_mass", duration=d)
    assert one.config.sim.kind == "dynamic" and one.config.controller.model == "one_mass"
    assert verdict(quick[1], "high_speed.realistic") is (fell(one) and not fell(two))
    for preset in ("paper_set1", "paper_one_mass"):
        kin = run(preset, "high_speed", duration=d)
        assert ratio_by_hand(kin).max() <= 1.0 + 1e-6 and not fell(kin)
    assert verdict(quick[1], "high_speed.kinematic") is True


def test_push_closed_loop_reacts_and_recovers_open_loop_does_not(quick) -> None:
    d = QUICK["push"]
    logs = {
        name: run(preset, "push", *ov, duration=d, no_pushes=nop)
        for name, preset, ov, nop in (
            ("closed", "paper_set1", ("sim.kind=dynamic",), False),
            ("closed_u", "paper_set1", ("sim.kind=dynamic",), True),
            ("open", "paper_open_loop", (), False),
            ("open_u", "paper_open_loop", (), True),
        )
    }
    pos = {k: np.stack([lg.columns["base_x"], lg.columns["base_y"]], 1) for k, lg in logs.items()}
    closed_dev = pos["closed"] - pos["closed_u"]
    passive = pos["open"] - pos["open_u"]  # open loop: same commands with or without push
    reaction = np.linalg.norm(closed_dev - passive, axis=1)
    assert verdict(quick[1], "push.reaction") is bool(reaction.max() > 1e-3)
    t = logs["closed"].columns["t"]
    dev = np.linalg.norm(closed_dev, axis=1)
    recovered = all(
        np.interp(p.start + 2.0, t, dev) < 0.5 * dev[(t >= p.start) & (t <= p.start + 2.0)].max()
        for p in logs["closed"].scenario.pushes
        if p.start + 2.0 <= t[-1]
    )
    assert verdict(quick[1], "push.recovery") is bool(recovered)
    balance = (
        logs["closed"].metrics.min_support_margin >= logs["open"].metrics.min_support_margin
        and logs["closed"].columns["tilt"].max() <= logs["open"].columns["tilt"].max()
    )
    assert verdict(quick[1], "push.balance") is bool(balance)


# ----------------------------------------------------------------------------- plumbing


def test_report_refuses_an_out_path_that_is_a_file(tmp_path, capsys) -> None:
    target = tmp_path / "file"
    target.write_text("x", encoding="utf-8")
    assert cli.main(["report", "--out", str(target), "--quick", "--no-progress"]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_feedback_verdicts_match_the_runs(quick) -> None:
    runs = quick[1]["runs"]
    lags = feedback.LAGS_QUICK

    def metrics(variant: str, lag: float) -> dict:
        return runs[f"feedback_{variant}_lag{lag * 1000:03.0f}ms"]["metrics"]

    for v in feedback.VARIANTS[1:]:
        pairs = [(metrics(v.key, lag), metrics("open", lag)) for lag in lags]
        wins = all(c["tracking_rms"] < o["tracking_rms"] for c, o in pairs)
        assert verdict(quick[1], f"feedback.{v.key}_beats_open") is wins
        balanced = all(
            not c["fell"] and c["min_support_margin"] >= o["min_support_margin"] - 5e-3
            for c, o in pairs
        )
        assert verdict(quick[1], f"feedback.{v.key}_balance") is balanced
    # The grid is the plant's wheel lag on the dynamic plant, open loop as the preset says.
    spec = quick[1]["runs"][f"feedback_open_lag{lags[-1] * 1000:03.0f}ms"]
    assert spec["plant"] == "dynamic" and f"sim.wheel_lag={lags[-1]:g}" in spec["overrides"]
    assert "controller.loop=open" in spec["overrides"]


def test_feedback_variants_are_the_library_grids() -> None:
    """The report's typed variants give the configurations of pepper_mpc.feedback's."""
    from pepper_mpc import feedback as library

    base = pm.resolve_preset("paper_set1")
    for v in feedback.VARIANTS:
        spec = feedback.LagGrid((v,), (0.02,), None).runs()[0]
        assert spec.config == library.variant_config(base, v.key, 0.02), v.key
