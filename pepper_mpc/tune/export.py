"""A study's files: trials.csv, pareto.csv, pareto.png, presets/, paths/, report.md.

The front is computed here from the stored values (not by Optuna): the complete, feasible
trials that no other such trial dominates (as good on every objective, better on one).
Every front point becomes a complete preset whose header says its trial, its values and the
``pepper-mpc run`` commands that reproduce them; a ``--path`` source is exported into
``paths/`` from the text stored in the study, so those commands work on any machine.
"""

from __future__ import annotations

import csv
import io
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from optuna.trial import FrozenTrial, TrialState

from ..config import dump_config, load_config_text
from ..files import write_bytes, write_text
from .spec import Objective, Source, TuneSpec


@dataclass(frozen=True)
class FrontPoint:
    trial: int
    params: dict[str, float]
    values: tuple[float, ...]
    preset: Path


def is_feasible(trial: FrozenTrial) -> bool:
    """Complete, and every constraint <= 0 (no fall, no QP failure)."""
    return trial.state == TrialState.COMPLETE and all(v <= 0.0 for v in trial.constraints.values())


def dominates(a: tuple[float, ...], b: tuple[float, ...], objectives: tuple[Objective, ...]):
    """``a`` is at least as good as ``b`` on every objective and better on one."""
    better = False
    for x, y, o in zip(a, b, objectives, strict=True):
        if o.maximize:
            x, y = -x, -y
        if x > y:
            return False
        better = better or x < y
    return better


def non_dominated(values: list[tuple[float, ...]], objectives: tuple[Objective, ...]) -> list[int]:
    """Indices of the points that no other point dominates (equal points: all kept)."""
    return [i for i, v in enumerate(values) if not any(dominates(u, v, objectives) for u in values)]


def front(trials: list[FrozenTrial], objectives: tuple[Objective, ...]) -> list[FrozenTrial]:
    """The non-dominated feasible trials, by trial number (ties: all kept)."""
    pool = [t for t in trials if is_feasible(t)]
    keep = non_dominated([tuple(t.values) for t in pool], objectives)
    return sorted((pool[i] for i in keep), key=lambda t: t.number)


def path_file(src: Source) -> str:
    return f"paths/{src.label}{src.suffix}"


def run_command(preset: str, src: Source, out: Path) -> str:
    """The ``pepper-mpc run`` command giving one source's run (paths relative to ``out``)."""
    args = ["pepper-mpc", "run", "--preset", preset, *src.run_args(path_file(src))]
    return shlex.join(args + ["--out", f"run_{src.label}.csv", "--json"])


def _fmt(v: float) -> str:
    return repr(float(v))


def export(
    study_name: str,
    spec: TuneSpec,
    trials: list[FrozenTrial],
    out: Path,
    base: dict[str, Any] | None,
    importances: dict[str, dict[str, float] | str],
    command: str,
    storage: str,
) -> list[FrontPoint]:
    """Write every file into ``out``; returns the front with its preset files."""
    out.mkdir(parents=True, exist_ok=True)
    for src in spec.sources:
        if src.kind == "path":
            (out / "paths").mkdir(exist_ok=True)
            write_text(out / path_file(src), src.text)
    best = front(trials, spec.objectives)
    write_text(out / "trials.csv", trials_csv(spec, trials))
    points = write_presets(study_name, spec, best, out)
    write_text(out / "pareto.csv", pareto_csv(spec, points))
    picture = write_picture(spec, trials, best, base, out / "pareto.png")
    write_text(
        out / "report.md",
        report_md(study_name, spec, trials, points, base, importances, command, storage, picture),
    )
    return points


def trials_csv(spec: TuneSpec, trials: list[FrozenTrial]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    per_run = [f"{s.label}.{o.key}" for s in spec.sources for o in spec.objectives]
    w.writerow(
        ["number", "state", "feasible"]
        + [p.key for p in spec.params]
        + [o.label for o in spec.objectives]
        + per_run
        + ["fell", "qp_failures", "seconds", "error"]
    )
    for t in sorted(trials, key=lambda t: t.number):
        metrics = t.user_attrs.get("metrics", {})
        runs = [
            metrics.get(s.label, {}).get(o.key, "") for s in spec.sources for o in spec.objectives
        ]
        values = [_fmt(v) for v in t.values] if t.values else [""] * len(spec.objectives)
        seconds = (
            f"{(t.datetime_complete - t.datetime_start).total_seconds():.3f}"
            if t.datetime_complete and t.datetime_start
            else ""
        )
        w.writerow(
            [t.number, t.state.name, int(is_feasible(t))]
            + [_fmt(t.params[p.key]) if p.key in t.params else "" for p in spec.params]
            + values
            + [_fmt(v) if v != "" else "" for v in runs]
            + [
                _fmt(t.constraints.get("fell", "")) if "fell" in t.constraints else "",
                _fmt(t.constraints["qp_failures"]) if "qp_failures" in t.constraints else "",
                seconds,
                t.user_attrs.get("error", ""),
            ]
        )
    return buf.getvalue()


def write_presets(
    study_name: str, spec: TuneSpec, best: list[FrozenTrial], out: Path
) -> list[FrontPoint]:
    """``presets/pareto_NNN.yaml`` for the front (stale ones from an earlier export removed)."""
    folder = out / "presets"
    folder.mkdir(exist_ok=True)
    names = {f"pareto_{t.number:03d}.yaml" for t in best}
    for old in folder.glob("pareto_*.yaml"):
        if old.name not in names:
            old.unlink()
    points = []
    for t in best:
        params = {p.key: t.params[p.key] for p in spec.params}
        config = spec.trial_config(params)
        rel = f"presets/pareto_{t.number:03d}.yaml"
        values = ", ".join(
            f"{o.label} = {_fmt(v)}" for o, v in zip(spec.objectives, t.values, strict=True)
        )
        header = "\n".join(
            [
                f"pepper-mpc tune: trial {t.number} of study {study_name!r}, on its Pareto front.",
                f"Values (worst case over {', '.join(s.label for s in spec.sources)}): {values}",
                "Reproduce them (from the tune folder; worst case over these runs):",
                *(f"  {run_command(rel, s, out)}" for s in spec.sources),
            ]
        )
        text = dump_config(config, header)
        if load_config_text(text, rel) != config:  # the contract of dump_config; a bug if not
            raise RuntimeError(f"{rel}: the preset does not read back as the trial's config")
        write_text(out / rel, text)
        points.append(FrontPoint(t.number, params, tuple(t.values), Path(rel)))
    return points


def pareto_csv(spec: TuneSpec, points: list[FrontPoint]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["trial"] + [p.key for p in spec.params] + [o.label for o in spec.objectives] + ["preset"]
    )
    for pt in points:
        w.writerow(
            [pt.trial]
            + [_fmt(pt.params[p.key]) for p in spec.params]
            + [_fmt(v) for v in pt.values]
            + [str(pt.preset)]
        )
    return buf.getvalue()


def write_picture(
    spec: TuneSpec,
    trials: list[FrozenTrial],
    best: list[FrozenTrial],
    base: dict[str, Any] | None,
    file: Path,
) -> str:
    """pareto.png: every pair of objectives (the first pairs, at most 3), feasible trials
    grey, infeasible red, the front blue, the starting preset a black star. Returns "" or why
    no picture was made."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return "no picture: matplotlib is not installed (pip install 'pepper-mpc[report]')"
    objs = spec.objectives
    pairs = [(i, j) for i in range(len(objs)) for j in range(i + 1, len(objs))][:3] or [(0, 0)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.2 * len(pairs), 4.2), squeeze=False)
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    ok = [t for t in done if is_feasible(t)]
    bad = [t for t in done if not is_feasible(t)]
    for ax, (i, j) in zip(axes[0], pairs, strict=True):

        def xy(group, i=i, j=j):
            if i == j:  # one objective: value against trial number
                return [t.number for t in group], [t.values[i] for t in group]
            return [t.values[i] for t in group], [t.values[j] for t in group]

        ax.scatter(*xy(ok), s=12, c="0.6", label=f"feasible ({len(ok)})")
        if bad:
            ax.scatter(*xy(bad), s=14, c="tab:red", marker="x", label=f"infeasible ({len(bad)})")
        line = sorted(best, key=lambda t: t.values[i])
        ax.plot(*xy(line), "o-", c="tab:blue", ms=5, label=f"front ({len(best)})")
        if base is not None and i != j:
            bv = base["values"]
            ax.plot(bv[i], bv[j], "k*", ms=14, label="starting preset")
        ax.set_xlabel("trial" if i == j else objs[i].label)
        ax.set_ylabel(objs[j].label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"worst case over {', '.join(s.label for s in spec.sources)}", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes(file, buf.getvalue())
    return ""


def report_md(
    study_name: str,
    spec: TuneSpec,
    trials: list[FrozenTrial],
    points: list[FrontPoint],
    base: dict[str, Any] | None,
    importances: dict[str, dict[str, float] | str],
    command: str,
    storage: str,
    picture: str,
) -> str:
    counts = count_trials(trials)
    objs = spec.objectives
    lines = [
        f"# Tuning study `{study_name}`",
        "",
        f"Storage `{storage}`. Trials: {counts['complete']} complete (of which "
        f"{counts['infeasible']} infeasible: the robot fell or a QP failed), {counts['failed']} "
        f"failed, {counts['other']} running or interrupted.",
        "",
        "Runs (each objective is the worst case over them):",
        "",
        *(
            f"- `{s.label}`: {'scenario ' + s.name if s.kind == 'scenario' else path_file(s)}, "
            f"{s.duration:g} s"
            for s in spec.sources
        ),
        "",
        "Parameters: "
        + ", ".join(
            f"`{p.key}` in [{p.low:g}, {p.high:g}]{' (log)' if p.log else ''}" for p in spec.params
        )
        + ".",
        "",
        picture or "![The front](pareto.png)",
        "",
        f"## The front ({len(points)} points)",
        "",
        "| trial | "
        + " | ".join([p.key for p in spec.params] + [o.label for o in objs])
        + " | preset |",
        "|" + "---|" * (2 + len(spec.params) + len(objs)),
    ]
    if base is not None:
        bp = spec.base_values()
        lines.append(
            "| start | "
            + " | ".join(
                [f"{bp[p.key]:.4g}" for p in spec.params] + [f"{v:.4g}" for v in base["values"]]
            )
            + " | (the starting preset"
            + ("" if base["feasible"] else ", infeasible")
            + ") |"
        )
    for pt in points:
        lines.append(
            f"| {pt.trial} | "
            + " | ".join(
                [f"{pt.params[p.key]:.4g}" for p in spec.params] + [f"{v:.4g}" for v in pt.values]
            )
            + f" | [{pt.preset}]({pt.preset}) |"
        )
    lines += ["", "## Parameter importances (Optuna)", ""]
    for label, imp in importances.items():
        if isinstance(imp, str):
            lines.append(f"- `{label}`: {imp}")
        else:
            lines.append(f"- `{label}`: " + ", ".join(f"`{k}` {v:.2f}" for k, v in imp.items()))
    lines += [
        "",
        "## Reproduce",
        "",
        "The study (running it again on the same storage adds trials to it; `--trials 0` only "
        "exports):",
        "",
        "```",
        command,
        "```",
        "",
    ]
    if points:
        lines += [
            "A front point's values, from this folder (each value is the worst over the runs):",
            "",
            "```",
            *(run_command(str(points[0].preset), s, Path(".")) for s in spec.sources),
            "```",
            "",
        ]
    return "\n".join(lines)


def count_trials(trials: list[FrozenTrial]) -> dict[str, int]:
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    return {
        "complete": len(complete),
        "failed": sum(t.state == TrialState.FAIL for t in trials),
        "infeasible": sum(not is_feasible(t) for t in complete),
        "other": sum(t.state not in (TrialState.COMPLETE, TrialState.FAIL) for t in trials),
    }
