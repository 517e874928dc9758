"""Runs at the edges: extreme states, random retuning, long streams, a toppling push."""

from __future__ import annotations

import dataclasses

import numpy as np

import pepper_mpc as pm
from pepper_mpc.controller import FAILURE_STATUSES, Controller
from pepper_mpc.model import RobotState
from pepper_mpc.sim import make_simulator

from .helpers import rss_bytes


def laps(duration: float) -> pm.Scenario:
    square = pm.Path([[0, 0], [2, 0], [2, 2], [0, 2]], speed=0.8, closed=True)
    return pm.Scenario("laps", square, duration)


def test_random_retuning_a_thousand_times_during_a_run() -> None:
    """Weights and horizon change at random every period; the loop never stops or NaNs."""
    rng = np.random.default_rng(3)
    base = pm.with_overrides(pm.Config(), ["controller.solver=daqp"])
    scenario = pm.Scenario.named("complex")
    sim = make_simulator(base)
    sim.reset(RobotState.at_rest(scenario.path.at_distance(0.0)[0]))
    controller = Controller(base)
    statuses = []
    for k in range(1000):  # retune every period
        w = dataclasses.replace(
            base.weights,
            alpha1=float(10 ** rng.uniform(-3, 5)),
            alpha2=float(10 ** rng.uniform(-3, 5)),
            alpha3=float(10 ** rng.uniform(-3, 6)),
            alpha4=float(10 ** rng.uniform(-7, 1)),
            zeta_f=float(rng.uniform(0, 1)),
        )
        c = dataclasses.replace(base.controller, horizon=int(rng.choice([1, 2, 5, 10, 20, 40])))
        cfg = dataclasses.replace(base, weights=w, controller=c)
        previous, controller = controller, Controller(cfg)
        controller.continue_from(previous)  # the run goes on: same plant
        t = k * 0.1
        window = scenario.path.window(t % scenario.duration, cfg.controller.horizon, 0.1)
        plan = controller.step(sim.measure(), window)
        assert np.isfinite(plan.command.base_jerk).all() and np.isfinite(plan.x).all()
        statuses.append(plan.status)
        sim.step(plan.command)
        truth = sim.truth()
        assert np.isfinite(truth.base).all() and np.isfinite(truth.cop).all()
    assert statuses.count("solved") > 900
    assert set(statuses) <= {"solved", *FAILURE_STATUSES}


def test_extreme_initial_states_recover() -> None:
    """CoP outside D'', body outside H, base above its limit: counted fallbacks, then normal."""
    cfg = pm.resolve_preset("paper_set1")
    run = pm.runner.Run(cfg, pm.Scenario.named("sharp_turn"), duration=5.0)
    base = np.zeros((3, 2))
    base[1] = [-3.0, 2.0]  # 3.6 m/s, limit 1.4
    base[2] = [8.0, -8.0]  # CoP far outside D''
    body = base.copy()
    body[0] = [-0.3, 0.4]  # far outside H (0.1 m)
    run.simulator.reset(RobotState(base=base, body=body))
    rows = list(run.rows())
    status = [r[18] for r in rows]
    assert status[0] == "fallback"
    assert all(s == "solved" for s in status[-20:])  # back to normal once the state allows
    metrics = run.metrics.result()
    assert metrics.qp_failures == sum(s in FAILURE_STATUSES for s in status)
    numbers = np.array([[v for v in r if not isinstance(v, str)] for r in rows], dtype=float)
    assert np.isfinite(numbers).all()


def test_hundred_thousand_periods_stream_with_bounded_memory(tmp_path) -> None:
    cfg = pm.with_overrides(pm.Config(), ["controller.solver=daqp"])
    samples: dict[int, int] = {}

    def progress(done: int, total: int) -> None:
        if done in (10_000, 100_000):
            samples[done] = rss_bytes()

    out = tmp_path / "long.csv"
    log = pm.simulate(cfg, laps(9_999.9), csv_path=out, keep=False, progress=progress)
    assert log.metrics.periods == 100_000
    assert log.metrics.qp_failures == 0
    growth = samples[100_000] - samples[10_000]
    assert growth < 5 * 1024 * 1024, f"memory grew by {growth / 1e6:.1f} MB"
    with open(out) as f:
        assert sum(1 for _ in f) == 100_001


def test_a_push_that_topples_the_robot_does_not_stop_the_loop(tmp_path) -> None:
    """A 400 N shove for 0.4 s tips the dynamic robot over; the run goes on to the end."""
    cfg = pm.with_overrides(pm.resolve_preset("paper_set1"), ["sim.kind=dynamic"])
    path = pm.Path([[0, 0], [3, 0]], speed=0.5)
    scenario = pm.Scenario("shove", path, 6.0, (pm.Push(1.0, 0.4, (0.0, 400.0)),))
    log = pm.simulate(cfg, scenario, csv_path=tmp_path / "shove.csv")
    c = log.columns
    assert log.metrics.fell and log.metrics.periods == 61
    fallen = c["fallen"].astype(bool)
    first = int(np.argmax(fallen))
    assert fallen[first:].all()  # stays fallen
    assert c["tilt"].max() > 0.5
    numbers = np.column_stack([c[k] for k in pm.CSV_COLUMNS if k != "qp_status"])
    assert np.isfinite(numbers).all()
    assert set(c["qp_status"]) <= {"solved", *FAILURE_STATUSES}
