"""``pepper-mpc report``: the paper's Figs. 5-9 and the experiments it describes in words.

``pepper-mpc report --out DIR [--quick]`` runs every experiment headless and writes into DIR:

* ``report.md``: the metrics table (one row per run), each figure, and under each figure one
  or two sentences *computed from the numbers* saying whether it shows what the paper
  reports (``Claim``); nothing in the verdicts is hard-coded;
* ``fig5.png`` ... ``fig9.png`` (Section IV's figures) and ``zeta_sweep.png``,
  ``alpha3_tradeoff.png``, ``high_speed.png``, ``push.png`` (the worded experiments);
* ``metrics.json``: every run's metrics and every claim, for scripts and tests;
* ``runs/<run>.csv``: every run's log (the ``pepper-mpc run`` CSV columns).

The package, top-down:

* ``spec.py``: the vocabulary (:class:`Setting`, :class:`RunSpec`, :class:`Experiment`,
  :class:`Claim`, :class:`Results`);
* ``experiments.py``: the experiments, each with its runs, claims and figure function;
* ``running.py``: the runs (through :func:`pepper_mpc.runner.simulate`) and the progress bar;
* ``analysis.py``: the measures the claims and figures read from the runs' rows;
* ``claims.py``: the verdicts; ``figures.py``: the figures (matplotlib, imported only when
  figures are drawn); ``markdown.py``: the table, ``report.md`` and ``metrics.json``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from dataclasses import dataclass
from pathlib import Path as FilePath

from ..errors import PepperMPCError
from ..files import write_text
from .analysis import backward_excursion, curves, first_corner, measures, turn_behaviour
from .claims import LARGE_ALPHA3, NEAR_BOUND_RATIO
from .experiments import ALPHA3_POINTS_QUICK, QUICK_DURATIONS, experiments
from .figures import figure_missing
from .markdown import metrics_record, render_markdown, table_rows
from .running import Progress, plant_unavailable, run_experiments
from .spec import Claim, Experiment, Results, RunSpec, Setting


def all_claims(exps: list[Experiment], r: Results) -> list[Claim]:
    """Every claim of the report, in the order of its experiments."""
    return [claim for exp in exps for claim in exp.claims(r)]


def draw_figures(exps: list[Experiment], r: Results, out: FilePath) -> dict[str, str]:
    """Every experiment's figure into ``out``; returns ``experiment key -> file name``."""
    made = {}
    for exp in exps:
        target = out / exp.figure
        keys = [s.key for s in exp.runs]
        if keys and not any(k in r.logs for k in keys):
            figure_missing(exp, r.gone(keys) or "not run", target)
        else:
            exp.plot(exp, r, target)
        made[exp.key] = exp.figure
    return made


@dataclass
class Report:
    """What :func:`make_report` wrote: the folder, the files, the runs and the claims."""

    out: FilePath
    files: list[FilePath]
    results: Results
    claims: list[Claim]
    experiments: list[Experiment]


def make_report(
    out: str | FilePath, quick: bool = False, progress: bool = True, keep_csv: bool = True
) -> Report:
    """Run every experiment and write the report into ``out`` (created if needed).

    Returns:
        The :class:`Report` (files written, logs, claims).
    """
    folder = FilePath(out)
    if folder.exists() and not folder.is_dir():
        raise PepperMPCError(f"--out: {str(folder)!r} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    runs_dir = folder / "runs"
    if keep_csv:
        runs_dir.mkdir(exist_ok=True)
    exps = experiments(quick)
    results = run_experiments(exps, progress, runs_dir if keep_csv else None, quick)
    claims = all_claims(exps, results)
    figures = draw_figures(exps, results, folder)
    files = [folder / name for name in figures.values()]
    write_text(folder / "report.md", render_markdown(exps, results, claims, quick))
    write_text(
        folder / "metrics.json",
        json.dumps(metrics_record(exps, results, claims, quick), indent=1, allow_nan=False) + "\n",
    )
    files += [folder / "report.md", folder / "metrics.json"]
    if keep_csv:
        files += [runs_dir / f"{key}.csv" for key in results.logs]
    return Report(folder, files, results, claims, exps)


# ----------------------------------------------------------------------------- CLI


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``pepper-mpc report`` options."""
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for report.md, the PNG figures, metrics.json, runs/",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="shorter runs and 3-point sweeps (for tests and a first look)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-csv", action="store_true", help="do not write runs/*.csv")


def run(args: argparse.Namespace) -> int:
    """Make the report; print where it is and the claims' tally. Exit 0 (2 without
    matplotlib, checked before any run)."""
    if importlib.util.find_spec("matplotlib") is None:
        print(
            "pepper-mpc: error: the report's figures need matplotlib: "
            "pip install 'pepper-mpc[report]'",
            file=sys.stderr,
        )
        return 2
    report = make_report(
        args.out, quick=args.quick, progress=not args.no_progress, keep_csv=not args.no_csv
    )
    tally = {True: 0, False: 0, None: 0}
    for cl in report.claims:
        tally[cl.holds] += 1
    print(
        f"{report.out / 'report.md'}: {tally[True]} claims reproduced, {tally[False]} not "
        f"reproduced, {tally[None]} not checked; {len(report.results.logs)} runs, "
        f"{len(report.results.missing)} not run"
    )
    return 0


__all__ = [
    "ALPHA3_POINTS_QUICK",
    "LARGE_ALPHA3",
    "NEAR_BOUND_RATIO",
    "QUICK_DURATIONS",
    "Claim",
    "Experiment",
    "Progress",
    "Report",
    "Results",
    "RunSpec",
    "Setting",
    "add_arguments",
    "all_claims",
    "backward_excursion",
    "curves",
    "draw_figures",
    "experiments",
    "figure_missing",
    "first_corner",
    "make_report",
    "measures",
    "plant_unavailable",
    "run",
    "run_experiments",
    "table_rows",
    "turn_behaviour",
]
