"""The ``pepper-mpc`` command line.

``run``, ``presets`` and ``validate`` live here. ``dashboard``, ``bench``, ``report`` and
``tune`` are imported only when asked for (``pepper-mpc run`` never imports the dashboard);
each such module defines ``add_arguments(parser)`` and ``run(args) -> int``.

Exit codes: 0 success (a run in which the robot fell still exits 0); 2 bad arguments or
configuration, with a one-line message on stderr naming the problem; 1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from pathlib import Path

from .errors import PepperMPCError

#: Sub-commands whose module is imported only when used.
LAZY_COMMANDS = {
    "dashboard": ("app.cli", "start the live tuning dashboard (viser, on 127.0.0.1)"),
    "bench": ("pepper_mpc.bench", "benchmark the control period against alternatives"),
    "report": ("pepper_mpc.report", "regenerate the paper's figures and a report"),
    "tune": ("pepper_mpc.tune", "the Pareto front of the weights over scenarios (Optuna)"),
}


class UsageError(Exception):
    """Bad command-line input (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one short line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value <= 24 * 3600):
        raise argparse.ArgumentTypeError(f"must be > 0 and at most a day, got {text!r}")
    return value


def _add_run(sub) -> None:
    p = sub.add_parser("run", help="run a scenario or a path headless, write CSV (and JSON)")
    p.add_argument(
        "--preset",
        required=True,
        metavar="NAME_OR_PATH",
        help="shipped preset name, or a file (has a / or ends in .yaml/.yml)",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", metavar="NAME", help="a named scenario")
    src.add_argument("--path", metavar="FILE", help="YAML/JSON with waypoints and speed")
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
    p.add_argument("--out", required=True, metavar="FILE.csv", help="CSV of one row a period")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON line")


def _cmd_run(args: argparse.Namespace) -> int:
    from . import __version__
    from .config import config_to_dict, resolve_preset, with_overrides
    from .runner import simulate
    from .scenarios import Scenario

    config = resolve_preset(args.preset)
    if args.set:
        config = with_overrides(config, args.set)
    scenario = Scenario.named(args.scenario) if args.scenario else Scenario.from_file(args.path)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UsageError(f"--out: folder {str(out.parent)!r} does not exist")
    log = simulate(config, scenario, args.duration, csv_path=out, keep=False)
    if args.json:
        record = log.metrics.as_dict()
        record.update(
            config=config_to_dict(config),
            scenario=scenario.name,
            duration=log.duration,
            seed=config.sim.seed,
            version=__version__,
        )
        print(json.dumps(record, allow_nan=False))
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from .config import load_config_text, shipped_presets

    for name, path in shipped_presets().items():
        text = path.read_text(encoding="utf-8")
        load_config_text(text, str(path))  # a shipped preset that fails is a bug: exit 1
        first = next((ln[1:].strip() for ln in text.splitlines() if ln.startswith("#")), "")
        print(f"{name:18s} {first}")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from .config import load_config

    for file in args.files:
        load_config(file)
        print(f"{file}: ok")
    return 0


def build_parser(command: str | None) -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="pepper-mpc", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pepper-mpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_run(sub)
    sub.add_parser("presets", help="list the shipped presets")
    v = sub.add_parser("validate", help="check preset files")
    v.add_argument("files", nargs="+", metavar="FILE")
    for name, (module, help_text) in LAZY_COMMANDS.items():
        p = sub.add_parser(name, help=help_text)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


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
    handlers = {"run": _cmd_run, "presets": _cmd_presets, "validate": _cmd_validate}
    try:
        if args.command in handlers:
            return handlers[args.command](args)
        return int(importlib.import_module(LAZY_COMMANDS[args.command][0]).run(args) or 0)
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
