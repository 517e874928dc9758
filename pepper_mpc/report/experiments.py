"""The report's experiments (Section IV of Lafaye et al. 2014), in the order of the report.

Each :class:`~.spec.Experiment` names its runs (preset, scenario and the typed
:class:`~.spec.Setting` values it changes), its claims function (``claims.py``) and its
figure function (``figures.py``):

* Fig. 5: ``paper_set1`` on ``sharp_turn``; Fig. 6: ``paper_set2``; Fig. 7:
  ``paper_one_mass``; Fig. 8: ``paper_open_loop`` (open loop on the dynamic plant, next to
  the same controller in closed loop on the same plant); Fig. 9: ``paper_set1`` on
  ``complex``;
* the ``zeta_f`` sweep from 0 to 1 with ``alpha_3 = 5e4`` (set 2's value) on the straight
  start of ``sharp_turn``;
* ``high_speed``: 1-mass against 2-mass, on the dynamic plant and on the kinematic one;
* ``push``: closed against open loop on the dynamic plant;
* the trade-off: tracking error against CoP octagon ratio as ``alpha_3`` sweeps decades.

``quick`` shortens the runs (:data:`QUICK_DURATIONS`) and the sweeps (three points each) so
that the whole report takes seconds; the claims are the same.
"""

from __future__ import annotations

from . import claims, crosscheck, feedback, figures
from .claims import DIAGNOSTIC_ZETA, LARGE_ALPHA3
from .spec import Experiment, RunSpec, Setting

#: Run durations (s) under ``quick``, by scenario; long enough for every claim's window.
QUICK_DURATIONS = {"sharp_turn": 6.0, "complex": 9.0, "high_speed": 5.0, "push": 8.0}
#: zeta_f values of the sweep (full, quick).
ZETA_POINTS = tuple(round(0.1 * i, 1) for i in range(11))
ZETA_POINTS_QUICK = (0.0, 0.5, 1.0)
#: Duration (s) of the zeta_f runs: the straight start of sharp_turn (its corner is at 3.3 s).
ZETA_DURATION = 3.0
#: alpha_3 values of the trade-off sweep (decades; full, quick).
ALPHA3_POINTS = (1e-2, 1e-1, 1.0, 1e1, 1e2, 1e3, 1e4, 1e5)
ALPHA3_POINTS_QUICK = (1.0, 1e2, 1e4)

#: The closed-loop paper presets run on the dynamic plant instead of the kinematic one.
DYNAMIC = (Setting("sim.kind", "dynamic"),)


def _quick_duration(scenario: str, quick: bool) -> float | None:
    return QUICK_DURATIONS[scenario] if quick else None


def experiments(quick: bool = False) -> list[Experiment]:
    """The report's experiments, in the order of the report."""
    sharp = _quick_duration("sharp_turn", quick)
    fast = _quick_duration("high_speed", quick)
    pushed = _quick_duration("push", quick)
    zetas = ZETA_POINTS_QUICK if quick else ZETA_POINTS
    alphas = ALPHA3_POINTS_QUICK if quick else ALPHA3_POINTS
    zeta_duration = 2.0 if quick else ZETA_DURATION
    return [
        Experiment(
            "fig5",
            "Fig. 5",
            "Closed loop, 2-mass model, weight set 1, sharp 90-degree turn",
            "the base starts turning before the corner, the upper body leans toward the inside "
            "of the turn, the CoP stays inside D'', safely away from its boundary",
            (RunSpec("fig5", "2-mass, set 1", "paper_set1", "sharp_turn", duration=sharp),),
            "fig5.png",
            claims.claims_fig5,
            figures.plot_run,
        ),
        Experiment(
            "fig6",
            "Fig. 6",
            "Closed loop, 2-mass model, weight set 2 (alpha_3 = 5e4)",
            "the CoP is kept even closer to the centre, at the expense of a larger tracking error",
            (RunSpec("fig6", "2-mass, set 2", "paper_set2", "sharp_turn", duration=sharp),),
            "fig6.png",
            claims.claims_fig6,
            figures.plot_run,
        ),
        Experiment(
            "fig7",
            "Fig. 7",
            "Closed loop, 1-mass model, weight set 1",
            "the base still tracks the reference but the upper body no longer helps, so the "
            "CoP goes closer to the boundary of the support polygon",
            (RunSpec("fig7", "1-mass, set 1", "paper_one_mass", "sharp_turn", duration=sharp),),
            "fig7.png",
            claims.claims_fig7,
            figures.plot_run,
        ),
        Experiment(
            "fig8",
            "Fig. 8",
            "Open loop, 2-mass model, weight set 1, on the dynamic simulator",
            "without feedback the robot is still driven correctly but drifts from the "
            "reference; its motion is slightly less smooth (on the robot)",
            (
                RunSpec(
                    "fig8_open",
                    "open loop (dynamic plant)",
                    "paper_open_loop",
                    "sharp_turn",
                    duration=sharp,
                ),
                RunSpec(
                    "fig8_closed",
                    "closed loop (dynamic plant)",
                    "paper_set1",
                    "sharp_turn",
                    DYNAMIC,
                    duration=sharp,
                ),
            ),
            "fig8.png",
            claims.claims_fig8,
            figures.plot_open_closed,
        ),
        Experiment(
            "fig9",
            "Fig. 9",
            "Closed loop, 2-mass model, weight set 1, a more complex path",
            "the upper body leans inside every curve and the CoP comes close to its bound in "
            "each turn",
            (
                RunSpec(
                    "fig9",
                    "2-mass, set 1",
                    "paper_set1",
                    "complex",
                    duration=_quick_duration("complex", quick),
                ),
            ),
            "fig9.png",
            claims.claims_fig9,
            figures.plot_run,
        ),
        Experiment(
            "zeta_sweep",
            "zeta_f sweep",
            f"zeta_f from 0 to 1 with a large alpha_3 (= {LARGE_ALPHA3:g}), straight start "
            "of sharp_turn",
            "zeta_f = 0 keeps the upper body straight above the base; zeta_f near 1 behaves "
            "like an inverted pendulum: asked to go forward, the base first moves backwards",
            tuple(
                RunSpec(
                    f"zeta_{z:.2f}",
                    f"zeta_f = {z:g}",
                    "paper_set1",
                    "sharp_turn",
                    (Setting("weights.alpha3", LARGE_ALPHA3), Setting("weights.zeta_f", z)),
                    duration=zeta_duration,
                )
                for z in zetas
            ),
            "zeta_sweep.png",
            claims.claims_zeta,
            figures.figure_zeta,
        ),
        Experiment(
            "high_speed",
            "High speed",
            "1-mass against 2-mass at 1.3 m/s with sharp turns",
            "at high speed the 1-mass model quickly loses balance (on the real robot) while "
            "the 2-mass model keeps it",
            (
                RunSpec(
                    "high_speed_2mass_dynamic",
                    "2-mass, dynamic plant",
                    "paper_set1",
                    "high_speed",
                    DYNAMIC,
                    fast,
                ),
                RunSpec(
                    "high_speed_1mass_dynamic",
                    "1-mass, dynamic plant",
                    "paper_one_mass",
                    "high_speed",
                    DYNAMIC,
                    fast,
                ),
                RunSpec(
                    "high_speed_2mass_realistic",
                    "2-mass, realistic plant",
                    "realistic",
                    "high_speed",
                    (),
                    fast,
                ),
                RunSpec(
                    "high_speed_1mass_realistic",
                    "1-mass, realistic plant",
                    "realistic",
                    "high_speed",
                    (Setting("controller.model", "one_mass"),),
                    fast,
                ),
                RunSpec(
                    "high_speed_2mass_kinematic",
                    "2-mass, kinematic plant",
                    "paper_set1",
                    "high_speed",
                    (),
                    fast,
                ),
                RunSpec(
                    "high_speed_1mass_kinematic",
                    "1-mass, kinematic plant",
                    "paper_one_mass",
                    "high_speed",
                    (),
                    fast,
                ),
            ),
            "high_speed.png",
            claims.claims_high_speed,
            figures.figure_high_speed,
        ),
        Experiment(
            "push",
            "Push recovery",
            "pushes on the dynamic plant, closed against open loop",
            "closed loop reacts to perturbations; open loop does not react",
            (
                RunSpec(
                    "push_closed",
                    "closed loop (dynamic plant)",
                    "paper_set1",
                    "push",
                    DYNAMIC,
                    pushed,
                ),
                RunSpec(
                    "push_open",
                    "open loop (dynamic plant)",
                    "paper_open_loop",
                    "push",
                    (),
                    pushed,
                ),
                RunSpec(
                    "push_closed_unpushed",
                    "closed loop, no pushes",
                    "paper_set1",
                    "push",
                    DYNAMIC,
                    pushed,
                    no_pushes=True,
                ),
                RunSpec(
                    "push_open_unpushed",
                    "open loop, no pushes",
                    "paper_open_loop",
                    "push",
                    (),
                    pushed,
                    no_pushes=True,
                ),
            ),
            "push.png",
            claims.claims_push,
            figures.figure_push,
        ),
        Experiment(
            "alpha3_sweep",
            "alpha_3 trade-off",
            "tracking error against CoP margin as alpha_3 sweeps decades (set 1 otherwise, "
            "sharp_turn)",
            "a larger alpha_3 keeps the CoP closer to the centre at the cost of tracking "
            "error: the compromise follows the weights in a straightforward way",
            tuple(
                RunSpec(
                    f"alpha3_{a:.0e}",
                    f"alpha_3 = {a:g}",
                    "paper_set1",
                    "sharp_turn",
                    (Setting("weights.alpha3", a),),
                    duration=sharp,
                )
                for a in alphas
            )
            + tuple(
                RunSpec(
                    f"alpha3_{a:.0e}_zeta1",
                    f"alpha_3 = {a:g}, zeta_f = {DIAGNOSTIC_ZETA:g}",
                    "paper_set1",
                    "sharp_turn",
                    (Setting("weights.alpha3", a), Setting("weights.zeta_f", DIAGNOSTIC_ZETA)),
                    duration=sharp,
                )
                for a in alphas
            ),
            "alpha3_tradeoff.png",
            claims.claims_alpha3,
            figures.figure_alpha3,
        ),
        feedback.experiment(quick),
        *crosscheck.experiments(quick),
    ]
