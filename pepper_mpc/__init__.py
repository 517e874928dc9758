"""pepper-mpc: the linear MPC of Pepper's wheeled locomotion (Lafaye, Gouaillier, Wieber,
Humanoids 2014), its simulators, a headless runner and the command line.

Quick use::

    import pepper_mpc as pm
    log = pm.simulate(pm.resolve_preset("paper_set1"), pm.Scenario.named("sharp_turn"))
    print(log.metrics.tracking_rms)

The package is a map of the paper: ``model`` (eqs 1-6), ``prediction`` (eqs 7-12), ``qp``
(eqs 13-44), ``solvers``, ``controller``, ``reference``, ``sim``, ``runner``, ``metrics``.
"""

from importlib import metadata as _metadata

from .config import (
    Config,
    dump_config,
    load_config,
    load_config_text,
    resolve_preset,
    save_config,
    shipped_presets,
    with_overrides,
)
from .controller import Controller, Plan
from .errors import ConfigError, PepperMPCError, SolverUnavailableError
from .model import Command, RobotState
from .reference import Path
from .runner import CSV_COLUMNS, RunLog, simulate
from .scenarios import Scenario
from .sim import Push

try:  # one version: the package metadata, written from pyproject.toml at install
    __version__ = _metadata.version("pepper-mpc")
except _metadata.PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"

__all__ = [
    "CSV_COLUMNS",
    "Command",
    "Config",
    "ConfigError",
    "Controller",
    "Path",
    "PepperMPCError",
    "Plan",
    "Push",
    "RobotState",
    "RunLog",
    "Scenario",
    "SolverUnavailableError",
    "dump_config",
    "load_config",
    "load_config_text",
    "resolve_preset",
    "save_config",
    "shipped_presets",
    "simulate",
    "with_overrides",
    "__version__",
]
