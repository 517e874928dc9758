"""The pepper-mpc command line.

``run``, ``presets`` and ``validate`` live here. ``dashboard``, ``bench``, ``report`` and
``tune`` are imported only when asked for (``pepper-mpc run`` never imports the dashboard);
each such module defines ``add_arguments(parser)`` and ``run(args) -> int``.

Exit codes: 0 success (a run in which the robot fell still exits 0; a reader that closed
the pipe early, as ``| head`` does, is not an error either); 2 bad arguments, configuration
or files, with a short message on stderr naming the problem; 1 internal error.
Settings that have no effect in the chosen configuration are warned about on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import re
import sys
import textwrap
from pathlib import Path

from .errors import OutputError, PepperMPCError

#: Sub-commands whose module is imported only when used.
LAZY_COMMANDS = {
    "dashboard": ("app.cli", "start the live tuning dashboard (viser, on 127.0.0.1)"),
    "bench": ("pepper_mpc.bench", "benchmark the control period against alternatives"),
    "report": ("pepper_mpc.report", "regenerate the paper's figures and a report"),
    "tune": ("pepper_mpc.tune", "the Pareto front of the weights over scenarios (Optuna)"),
}

DESCRIPTION = "Linear MPC of Pepper's wheeled locomotion (Lafaye, Gouaillier, Wieber 2014)."
EPILOG = (
    "exit codes: 0 success; 2 bad arguments, configuration or files (one message on "
    "stderr); 1 internal error. 'pepper-mpc COMMAND --help' describes each command."
)
#: Width of the ``presets`` listing (characters).
LIST_WIDTH = 100


class UsageError(Exception):
    """Bad command-line input (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one short line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text[:40]!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= 24 * 3600):
        raise argparse.ArgumentTypeError(f"must be > 0 and at most a day, got {text[:40]!r}")
    return value


def _add_presets_dir(p: argparse.ArgumentParser) -> None:
    from .presets import DEFAULT_PRESETS_DIR

    p.add_argument(
        "--presets-dir",
        default=str(DEFAULT_PRESETS_DIR),
        metavar="DIR",
        help=f"folder of your presets, as the dashboard's (default {DEFAULT_PRESETS_DIR})",
    )


def _add_run(sub) -> None:
    from .scenarios import SCENARIOS

    p = sub.add_parser("run", help="run a scenario or a path headless, write CSV (and JSON)")
    p.add_argument(
        "--preset",
        required=True,
        metavar="NAME_OR_PATH",
        help="a shipped preset's name, one of yours (saved by the dashboard in --presets-dir),"
        " or a file (has a / or ends in .yaml/.yml)",
    )
    _add_presets_dir(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", metavar="NAME", help=f"a named scenario: {', '.join(SCENARIOS)}")
    src.add_argument(
        "--path",
        metavar="FILE",
        help="YAML/JSON with waypoints, speed and optionally closed, duration, pushes",
    )
    p.add_argument(
        "--duration",
        type=_duration,
        metavar="S",
        help="seconds (default: the scenario's, or path length / speed + 3 s)",
    )
    p.add_argument(
        "--set",
        action="extend",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override a key by its dotted YAML path, e.g. weights.alpha3=5e4",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.csv",
        help="CSV of one row a period; '-' for standard output; a link is written through "
        "(a regular file atomically), a FIFO or device streamed into",
    )
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON line")


def setting_warnings(config, scenario, overrides: list[str]) -> list[str]:
    """Settings of this run that have no effect, or that defeat it, in words.

    Args:
        config: the run's configuration.
        scenario: the run's scenario (named or from ``--path``).
        overrides: the ``--set KEY=VALUE`` strings given (only these are checked for keys
            without effect: a preset may carry keys for another plant on purpose).
    """
    out = []
    kinematic = config.sim.kind == "kinematic"
    if scenario.pushes and kinematic:
        out.append(
            f"the scenario's {len(scenario.pushes)} push(es) have no effect on the kinematic "
            "plant (it does exactly what it is told and cannot be pushed): add "
            "--set sim.kind=dynamic"
        )
    limit = config.limits.base_velocity
    if scenario.path.speed > limit:
        out.append(
            f"the path's speed {scenario.path.speed:g} m/s is above the base's velocity limit "
            f"(limits.base_velocity = {limit:g} m/s): the robot falls ever further behind"
        )
    if config.path is not None:
        out.append(
            "the preset's path: section is not used by run (it is the dashboard's path): "
            "give --path FILE with its waypoints and speed instead"
        )
    for text in overrides:
        key = text.split("=", 1)[0].strip()
        if kinematic and key.startswith("sim.") and key not in ("sim.kind", "sim.seed"):
            out.append(f"--set {key} has no effect on the kinematic plant (sim.kind=dynamic)")
        elif kinematic and key == "sim.seed":
            out.append("--set sim.seed has no effect on the kinematic plant (it draws nothing)")
        elif config.sim.kind != "mujoco" and key.startswith("mujoco."):
            out.append(f"--set {key} has no effect unless sim.kind=mujoco")
        elif config.controller.yaw == "fixed" and key.startswith("limits.yaw_"):
            out.append(f"--set {key} has no effect with controller.yaw=fixed")
        elif config.controller.model == "one_mass" and key.startswith("robot.body_reach_"):
            out.append(f"--set {key} has no effect on the 1-mass model (no body rows)")
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    from . import __version__
    from .config import config_to_dict, with_overrides
    from .files import resolve_output
    from .presets import PresetStore
    from .runner import simulate
    from .scenarios import Scenario

    config, _name = PresetStore(args.presets_dir).resolve(args.preset)
    if args.set:
        config = with_overrides(config, args.set)
    scenario = Scenario.named(args.scenario) if args.scenario else Scenario.from_file(args.path)
    if args.out == "-" and args.json:
        raise UsageError("--json prints to standard output, which --out - already writes to")
    try:
        resolve_output(args.out)  # a folder, or a missing one, is refused before running
    except OutputError as exc:
        raise UsageError(f"--out {exc}") from None
    for warning in setting_warnings(config, scenario, args.set):
        print(f"pepper-mpc: warning: {warning}", file=sys.stderr)
    from .sparse import resolved_formulation

    log = simulate(config, scenario, args.duration, csv_path=args.out, keep=False)
    if args.json:
        record = log.metrics.as_dict()
        record.update(
            config=config_to_dict(config),
            formulation=resolved_formulation(config),  # the QP form auto picked (sparse.py)
            scenario=scenario.name,
            duration=log.duration,
            seed=config.sim.seed,
            version=__version__,
        )
        print(json.dumps(record, allow_nan=False))
    return 0


def first_sentence(text: str) -> str:
    """The first sentence of a preset's header comment, whole (never cut mid-sentence).

    A sentence ends at a full stop followed by a capital letter or by the end; ``Fig. 7``
    or ``1e-5). zeta_f`` do not end one.
    """
    flat = " ".join(text.split())
    match = re.search(r"\.(?=\s+[A-Z])", flat)
    return flat[: match.end()] if match else flat


def _header(path: Path) -> str:
    """The first comment paragraph of a preset file (read as a preset is, bounded)."""
    from .config import MAX_PRESET_BYTES
    from .files import read_regular_file

    lines = []
    text = read_regular_file(path, MAX_PRESET_BYTES).decode("utf-8", "replace")
    for line in text.splitlines():
        if not line.startswith("#") or not line[1:].strip():
            break
        lines.append(line[1:].strip())
    return " ".join(lines)


def _print_listing(name: str, description: str) -> None:
    text = textwrap.fill(
        description or "(no description)",
        width=LIST_WIDTH,
        initial_indent=f"  {name:18s} ",
        subsequent_indent=" " * 21,
    )
    print(text)


def _cmd_presets(args: argparse.Namespace) -> int:
    from .config import load_config
    from .presets import PresetStore

    store = PresetStore(args.presets_dir)
    print("shipped presets (read-only):")
    for name, path in store.shipped().items():
        load_config(path)  # a shipped preset that fails is a bug: exit 1
        _print_listing(name, first_sentence(_header(path)))
    mine = store.user()
    print(f"your presets ({store.user_dir}):" + ("" if mine else " none"))
    for name, path in mine.items():
        try:
            load_config(path)
            description = first_sentence(_header(path))
        except PepperMPCError as exc:
            description = f"(refused: {exc})"
        _print_listing(name, description)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .presets import PresetStore

    store = PresetStore(args.presets_dir)
    presets = args.presets or list(store.user())
    if not presets:
        print(f"no presets in {store.user_dir} (give files or names to check)")
    for preset in presets:  # the first refused one exits 2 with all of its problems
        store.resolve(preset)
        print(f"{preset}: ok")
    return 0


def build_parser(command: str | None) -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="pepper-mpc", description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"pepper-mpc {__version__}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", title="commands", parser_class=_Parser
    )
    _add_run(sub)
    p = sub.add_parser("presets", help="list the shipped presets and yours")
    _add_presets_dir(p)
    v = sub.add_parser("validate", help="check presets: every problem of each (default: yours)")
    v.add_argument(
        "presets",
        nargs="*",
        metavar="FILE_OR_NAME",
        help="preset files, or names of presets (shipped or yours); none: all of yours",
    )
    _add_presets_dir(v)
    for name, (module, help_text) in LAZY_COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


def _quiet_stdout() -> None:
    """After a closed pipe: point standard output at /dev/null, so that the interpreter's
    last flush at exit does not complain about it again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    try:
        parser = build_parser(command)
    except ImportError as exc:
        print(f"pepper-mpc: {command} is not available: {exc}", file=sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.command is None:  # `pepper-mpc` alone: what it can do, then a usage error
        parser.print_help(sys.stderr)
        return 2
    handlers = {"run": _cmd_run, "presets": _cmd_presets, "validate": _cmd_validate}
    try:
        if args.command in handlers:
            code = handlers[args.command](args)
        else:
            code = int(importlib.import_module(LAZY_COMMANDS[args.command][0]).run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below
        return code
    except BrokenPipeError:  # the reader left (`| head`): not an error for a command line
        _quiet_stdout()
        return 0
    except (PepperMPCError, UsageError) as exc:
        print(f"pepper-mpc: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        name = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"pepper-mpc: error: cannot access{name}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pepper-mpc: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the contract: internal errors exit 1
        print(f"pepper-mpc: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
