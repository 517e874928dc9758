"""``pepper-mpc tune``: the Pareto front of the weights over scenarios and paths (Optuna).

Each trial runs one configuration on every ``--scenario``/``--path``; an objective's value is
its worst case over those runs (robust tuning). A run that fell or had QP failures makes the
trial infeasible (never on the front); a trial that raises is recorded as failed and the study
goes on. The study lives in an Optuna storage (default the SQLite file ``DIR/study.db``), so a
second command on the same storage and study adds trials to it, from this machine or others.

Modules: :mod:`.spec` (settings and one trial's evaluation, no Optuna), :mod:`.study`
(storage, samplers, worker processes, progress), :mod:`.export` (the files). Optuna is the
optional extra ``[tune]``: without it the command refuses at once with the install hint.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import signal
import sys
import time
from pathlib import Path

from ..errors import ConfigError
from .spec import (
    DEFAULT_OBJECTIVES,
    DEFAULT_PARAMS,
    OBJECTIVE_KEYS,
    TIMING_KEYS,
    WEIGHT_RANGE,
)

INSTALL_HINT = "pepper-mpc tune needs Optuna: pip install 'pepper-mpc[tune]'"


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _jobs(text: str) -> int:
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``pepper-mpc tune`` options (the interface other tools rely on)."""
    from ..cli import _duration

    parser.description = (
        "Search the weights (or any numeric keys) for the Pareto front of the objectives. "
        "With several --scenario/--path, a trial's value for an objective is its WORST CASE "
        "over them (largest of a minimised one, smallest of a maximised one). A trial whose "
        "run fell or had QP failures is infeasible and never on the front."
    )
    parser.add_argument("--preset", required=True, metavar="NAME_OR_PATH", help="starting preset")
    parser.add_argument(
        "--scenario",
        dest="sources",
        action="append",
        type=lambda s: ("scenario", s),
        metavar="S",
        help="a named scenario (repeatable, with --path too)",
    )
    parser.add_argument(
        "--path",
        dest="sources",
        action="append",
        type=lambda s: ("path", s),
        metavar="FILE",
        help="a path file as for pepper-mpc run (repeatable); its text is stored in the study",
    )
    parser.add_argument(
        "--trials", required=True, type=_count, metavar="N", help="trials to add (0: only export)"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="folder of every file written")
    parser.add_argument(
        "--objectives",
        default=DEFAULT_OBJECTIVES,
        metavar="K[:max],...",
        help=f"metric keys of pepper-mpc run --json, minimised; KEY:max maximises (default "
        f"{DEFAULT_OBJECTIVES}; known: {', '.join(OBJECTIVE_KEYS)}; {', '.join(TIMING_KEYS)} are "
        "wall-clock times, which a rerun does not reproduce)",
    )
    parser.add_argument(
        "--params",
        default=DEFAULT_PARAMS,
        metavar="KEY,...",
        help=f"numeric configuration keys searched (default {DEFAULT_PARAMS}); weights alpha_i "
        f"on a log scale in [{WEIGHT_RANGE[0]:g}, {WEIGHT_RANGE[1]:g}] by default, others "
        "linearly over their valid range",
    )
    parser.add_argument(
        "--range",
        dest="ranges",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="narrow a parameter's range (repeatable)",
    )
    parser.add_argument(
        "--set",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override a key of the starting preset, as for pepper-mpc run",
    )
    parser.add_argument(
        "--duration",
        type=_duration,
        metavar="S",
        help="seconds of every run (default: each scenario's, or path length / speed + 3 s)",
    )
    parser.add_argument(
        "--storage",
        metavar="URL",
        help="Optuna storage URL (default sqlite:///DIR/study.db; e.g. postgresql://u:p@host/db "
        "for workers on several machines)",
    )
    parser.add_argument(
        "--study", metavar="NAME", help="study name (default from the preset and the runs)"
    )
    parser.add_argument(
        "--jobs", type=_jobs, default=1, metavar="K", help="worker processes on this machine"
    )
    parser.add_argument(
        "--seed", type=_count, metavar="S", help="sampler seed (a one-job study is reproducible)"
    )
    parser.add_argument("--sampler", choices=("nsga2", "tpe"), default="nsga2")
    parser.add_argument("--json", action="store_true", help="print a summary as one JSON line")


def default_study_name(preset: str, labels: list[str]) -> str:
    stem = Path(preset).stem if "/" in preset or preset.endswith((".yaml", ".yml")) else preset
    return f"{stem}-{'+'.join(labels)}"


def command_line(args: argparse.Namespace, study: str, storage: str) -> str:
    """The ``pepper-mpc tune`` command that adds trials to this study (and re-exports)."""
    parts = ["pepper-mpc", "tune", "--preset", args.preset]
    for kind, value in args.sources:
        parts += [f"--{kind}", value]
    parts += ["--trials", str(args.trials), "--out", args.out]
    parts += ["--objectives", args.objectives, "--params", args.params]
    for r in args.ranges:
        parts += ["--range", r]
    if args.set:
        parts += ["--set", *args.set]
    if args.duration is not None:
        parts += ["--duration", repr(args.duration)]
    parts += ["--storage", storage, "--study", study, "--jobs", str(args.jobs)]
    if args.seed is not None:
        parts += ["--seed", str(args.seed)]
    return shlex.join(parts + ["--sampler", args.sampler])


def run(args: argparse.Namespace) -> int:
    """Check everything (exit 2 before any trial), run the trials, export, summarise."""
    if importlib.util.find_spec("optuna") is None:
        print(f"pepper-mpc: error: {INSTALL_HINT}", file=sys.stderr)
        return 2
    from ..config import resolve_preset, with_overrides
    from . import export as ex
    from . import study as st
    from .spec import (
        TuneSpec,
        evaluate,
        load_scenarios,
        parse_objectives,
        parse_params,
        parse_sources,
    )

    started = time.perf_counter()
    st.quiet_optuna()
    if not args.sources:
        raise ConfigError("give at least one --scenario or --path", "", "tune")
    config = resolve_preset(args.preset)
    if args.set:
        config = with_overrides(config, args.set)
    spec = TuneSpec(
        config=config,
        sources=parse_sources(args.sources, args.duration),
        objectives=parse_objectives(args.objectives),
        params=parse_params(args.params, args.ranges, config),
    )
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("exists and is not a folder", "", "--out")
    out.mkdir(parents=True, exist_ok=True)
    url = args.storage or f"sqlite:///{(out / 'study.db').resolve()}"
    storage = st.open_storage(url)
    name = args.study or default_study_name(args.preset, [s.label for s in spec.sources])
    study = st.find_study(storage, name)
    if study is not None:
        st.check_spec(study, spec)
    elif args.trials == 0:
        raise ConfigError(
            f"no study {name!r} in {st.safe_url(url)}: nothing to export", "", "--trials 0"
        )
    else:
        base = evaluate(spec, config, load_scenarios(spec.sources))
        study = st.create_study(storage, name, spec, base)

    interrupted = False
    if args.trials > 0:
        progress = st.Progress(args.trials, spec)
        try:
            if args.jobs == 1:
                flag, handler = st.graceful_sigint()
                previous = signal.signal(signal.SIGINT, handler)
                try:
                    st.run_trials(url, name, spec, args.trials, args.sampler, args.seed,
                                  progress, should_stop=flag.is_set)  # fmt: skip
                finally:
                    signal.signal(signal.SIGINT, previous)
                interrupted = flag.is_set()
            else:
                st.run_workers(
                    url, name, spec, args.trials, args.jobs, args.sampler, args.seed, progress
                )
        except KeyboardInterrupt:
            interrupted = True
        finally:
            progress.close()

    trials = study.get_trials(deepcopy=False)
    shown = st.safe_url(url)
    points = ex.export(
        name,
        spec,
        trials,
        out,
        study.user_attrs.get(st.BASE_KEY),
        st.importances(study, spec),
        command_line(args, name, shown),
        shown,
    )
    counts = ex.count_trials(trials)
    if interrupted:
        print(
            f"pepper-mpc: interrupted: {len(trials)} trials kept, files in {out}", file=sys.stderr
        )
        return 130
    summary = {
        "study": name,
        "storage": shown,
        "trials": {k: counts[k] for k in ("complete", "failed", "infeasible")},
        "pareto": [
            {
                "trial": p.trial,
                "params": p.params,
                "values": dict(zip([o.label for o in spec.objectives], p.values, strict=True)),
                "preset": str(out / p.preset),
            }
            for p in points
        ],
        "seconds": round(time.perf_counter() - started, 3),
    }
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(
            f"study {name!r}: {counts['complete']} complete ({counts['infeasible']} infeasible), "
            f"{counts['failed']} failed; front of {len(points)} in {out / 'pareto.csv'}, "
            f"presets in {out / 'presets'}, report {out / 'report.md'}"
        )
    return 0
