"""The Optuna side: storage, study, samplers, trials in this process or in worker processes.

The study keeps the :class:`~.spec.TuneSpec` in its user attributes (key :data:`SPEC_KEY`),
so every worker (on this machine or another) and every later export reads the same settings,
and a resumed study with other settings is refused before any trial runs. Each trial stores
its runs' metrics (user attribute ``metrics``) and two Optuna constraints, ``fell`` and
``qp_failures`` (feasible when both are <= 0), which the samplers read.

Workers are processes, not threads (the runs are CPU-bound): each opens the storage itself and
runs its share of the trials; the parent only draws the progress bar from their reports.
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import signal
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from ..errors import ConfigError
from .spec import Evaluation, TuneSpec, evaluate, load_scenarios

SPEC_KEY = "pepper_mpc_tune"
BASE_KEY = "pepper_mpc_tune_base"
SAMPLERS = ("nsga2", "tpe")


def quiet_optuna() -> None:
    """Optuna's log lines and its experimental/deprecation warnings off stderr: the progress
    bar is ours, and a failed trial's error is stored with it and printed on one line."""
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def open_storage(url: str) -> optuna.storages.BaseStorage:
    """An Optuna RDB storage (SQLite, PostgreSQL, MySQL...); a bad URL, a missing driver or an
    unreachable server is a :class:`ConfigError` naming ``--storage`` (one line)."""
    kwargs: dict[str, Any] = {}
    if url.startswith("sqlite"):
        # Several processes write one file: wait for the lock instead of failing at once.
        kwargs = {"connect_args": {"timeout": 120}}
    else:
        kwargs = {"pool_pre_ping": True}
    attempts = 8
    for attempt in range(attempts):
        try:
            return optuna.storages.RDBStorage(url, engine_kwargs=kwargs)
        except Exception as exc:  # noqa: BLE001 - SQLAlchemy, drivers and sockets raise anything
            # Processes creating one fresh database at once race on its tables: the loser
            # sees the winner's tables or rows, or its lock; it tries again.
            text = str(exc)
            racing = type(exc).__name__ == "IntegrityError" or any(
                words in text for words in ("locked", "already exists")
            )
            if racing and attempt + 1 < attempts:
                time.sleep(0.2 * (attempt + 1))
                continue
            text = text.strip().splitlines()[0] if text.strip() else ""
            raise ConfigError(
                f"cannot open {safe_url(url)!r}: {type(exc).__name__}: {text[:200]}",
                "",
                "--storage",
            ) from None
    raise AssertionError("unreachable")


def safe_url(url: str) -> str:
    """The storage URL with its password hidden (it goes into files and the JSON line)."""
    try:
        from sqlalchemy.engine import make_url

        return make_url(url).render_as_string(hide_password=True)
    except Exception:  # noqa: BLE001 - an unparsable URL is shown as given, it has no password
        return url


def find_study(storage: optuna.storages.BaseStorage, name: str) -> optuna.Study | None:
    try:
        storage.get_study_id_from_name(name)
    except KeyError:
        return None
    return optuna.load_study(study_name=name, storage=storage)


def check_spec(study: optuna.Study, spec: TuneSpec) -> None:
    """Refuse (exit 2) a study that was made with other settings."""
    stored = study.user_attrs.get(SPEC_KEY)
    if stored is None:
        raise ConfigError(
            "exists but was not made by pepper-mpc tune (no settings stored)", "", "--study"
        )
    mine = spec.to_dict()
    for part in ("objectives", "params", "sources", "config"):
        if stored[part] != mine[part]:
            what = {
                "objectives": "--objectives",
                "params": "--params or --range",
                "sources": "--scenario/--path or --duration (or a path file's text)",
                "config": "--preset or --set",
            }[part]
            raise ConfigError(
                f"study {study.study_name!r} was made with other {what}: give the same ones, "
                "or --study NEW_NAME for a new study",
                "",
                "--study",
            )


def create_study(storage, name: str, spec: TuneSpec, base: Evaluation | None) -> optuna.Study:
    """Create (or join, if another process just made it) the study and store the spec (and
    the starting preset's values, when given); the starting parameters, when inside their
    ranges, are enqueued as the first trial."""
    directions = ["maximize" if o.maximize else "minimize" for o in spec.objectives]
    study = optuna.create_study(
        storage=storage, study_name=name, directions=directions, load_if_exists=True
    )
    if SPEC_KEY not in study.user_attrs:
        study.set_user_attr(SPEC_KEY, spec.to_dict())
        if base is not None:
            study.set_user_attr(BASE_KEY, _evaluation_dict(base))
        start = spec.base_values()
        if all(p.low <= start[p.key] <= p.high for p in spec.params):
            # The starting weights are the first trial: the front is never worse than them.
            study.enqueue_trial(start, skip_if_exists=True)
    check_spec(study, spec)
    return study


def _evaluation_dict(ev: Evaluation) -> dict[str, Any]:
    return {"values": list(ev.values), "feasible": ev.feasible}


def make_sampler(kind: str, seed: int | None) -> optuna.samplers.BaseSampler:
    """NSGA-II (default) or multi-objective TPE; both read the trials' constraints."""
    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    return optuna.samplers.NSGAIISampler(seed=seed)


def worker_seed(seed: int | None, existing: int, worker: int) -> int | None:
    """A worker's sampler seed: ``seed`` for the first worker of a new study; shifted by the
    trials already stored (a resumed study does not repeat its first draws) and by the worker."""
    if seed is None:
        return None
    return (seed + existing + 1_000_003 * worker) % 2**32


def objective_function(spec: TuneSpec):
    """The objective Optuna calls: suggest, run every source, store metrics and constraints."""
    scenarios = load_scenarios(spec.sources)

    def objective(trial: optuna.Trial) -> tuple[float, ...]:
        values: dict[str, float] = {}
        for p in spec.params:
            if p.integer:
                values[p.key] = trial.suggest_int(p.key, int(p.low), int(p.high), log=p.log)
            else:
                values[p.key] = trial.suggest_float(p.key, p.low, p.high, log=p.log)
        try:
            ev = evaluate(spec, spec.trial_config(values), scenarios)
        except Exception as exc:
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}"[:500])
            raise
        trial.set_user_attr("metrics", ev.metrics)
        trial.set_constraint("fell", 1.0 if ev.fell else 0.0)
        trial.set_constraint("qp_failures", float(ev.qp_failures))
        return ev.values

    return objective


@dataclass(frozen=True)
class Report:
    """What a worker tells the parent about a finished trial (small and picklable)."""

    number: int
    state: str
    values: tuple[float, ...] | None
    feasible: bool
    params: dict[str, float]
    error: str = ""


def report_of(trial: FrozenTrial) -> Report:
    feasible = trial.state == TrialState.COMPLETE and all(
        v <= 0.0 for v in trial.constraints.values()
    )
    values = tuple(trial.values) if trial.values is not None else None
    error = str(trial.user_attrs.get("error", ""))
    return Report(trial.number, trial.state.name, values, feasible, dict(trial.params), error)


def run_trials(
    storage_url: str,
    name: str,
    spec: TuneSpec,
    trials: int,
    sampler: str,
    seed: int | None,
    on_report,
    worker: int = 0,
    should_stop=None,
) -> None:
    """Run ``trials`` trials in this process; a raising trial is recorded FAIL and the study
    goes on. ``should_stop()``, asked after each trial, ends the study early (the trial that
    was running is finished and kept)."""
    quiet_optuna()
    storage = open_storage(storage_url)
    existing = len(storage.get_all_trials(storage.get_study_id_from_name(name), deepcopy=False))
    study = optuna.load_study(
        study_name=name,
        storage=storage,
        sampler=make_sampler(sampler, worker_seed(seed, existing, worker)),
    )

    def after_trial(study: optuna.Study, trial: FrozenTrial) -> None:
        on_report(report_of(trial))
        if should_stop is not None and should_stop():
            study.stop()

    study.optimize(
        objective_function(spec), n_trials=trials, catch=(Exception,), callbacks=[after_trial]
    )


def graceful_sigint(stream=None):
    """A SIGINT handler for the process that runs trials itself: the first Ctrl-C asks to
    stop after the running trial (returns the flag to poll), a second one interrupts."""
    stream = stream or sys.stderr
    flag = threading.Event()

    def handler(signum, frame) -> None:
        if flag.is_set():
            raise KeyboardInterrupt
        flag.set()
        stream.write("\ntune: stopping after the running trial(s) (Ctrl-C again: now)\n")
        stream.flush()

    return flag, handler


def _worker_main(storage_url, name, spec_dict, trials, sampler, seed, worker, reports, stop):
    # The parent owns Ctrl-C: it sets ``stop`` and each worker ends after its running trial
    # (a KeyboardInterrupt in the middle of a database write would leave a broken session).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # see _start_deaf_to_ctrl_c
    run_trials(
        storage_url,
        name,
        TuneSpec.from_dict(spec_dict),
        trials,
        sampler,
        seed,
        reports.put,
        worker,
        should_stop=stop.is_set,
    )


def _waiting_trials(storage_url: str, name: str) -> int:
    """How many enqueued (WAITING) trials the study has."""
    storage = open_storage(storage_url)
    study_id = storage.get_study_id_from_name(name)
    waiting = (optuna.trial.TrialState.WAITING,)
    return len(storage.get_all_trials(study_id, deepcopy=False, states=waiting))


def _start_deaf_to_ctrl_c(procs) -> None:
    """Start the workers so that a Ctrl-C while they still import prints no traceback (the
    parent alone handles Ctrl-C): SIG_IGN (main thread) or a blocked SIGINT (any other
    thread: ``signal.signal`` works only in the main one) survives the spawn's exec, and
    Python keeps an inherited SIG_IGN; ``_worker_main`` ignores it and unblocks it."""
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            for p in procs:
                p.start()
        finally:
            signal.signal(signal.SIGINT, previous)
        return
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        for p in procs:
            p.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


def run_workers(
    storage_url: str,
    name: str,
    spec: TuneSpec,
    trials: int,
    jobs: int,
    sampler: str,
    seed: int | None,
    on_report,
    stop: threading.Event | None = None,
) -> None:
    """Run ``trials`` trials in ``jobs`` worker processes (shares as even as possible).

    ``stop`` (set from another thread, e.g. the dashboard's Stop) and Ctrl-C end the study
    after each worker's running trial (finished and kept); a second Ctrl-C terminates them.

    Raises:
        KeyboardInterrupt: Ctrl-C, after the workers ended.
        RuntimeError: a worker died with an error (its message went to stderr).
    """
    if jobs > 1 and trials > 0 and _waiting_trials(storage_url, name):
        # The enqueued starting trial (create_study) runs here, before the workers: two
        # workers could both take it from SQLite (no row locks) and run it twice.
        run_trials(storage_url, name, spec, 1, sampler, seed, on_report)
        trials -= 1
    ctx = mp.get_context("spawn")  # no inherited database connections or threads
    reports = ctx.Queue()
    stopping = ctx.Event()
    shares = [trials // jobs + (i < trials % jobs) for i in range(jobs)]
    procs = [
        ctx.Process(
            target=_worker_main,
            args=(storage_url, name, spec.to_dict(), n, sampler, seed, i, reports, stopping),
            daemon=True,
        )
        for i, n in enumerate(shares)
        if n > 0
    ]
    _start_deaf_to_ctrl_c(procs)
    interrupted = False
    while True:
        try:
            _drain(procs, reports, on_report, stop, stopping)
            break
        except KeyboardInterrupt:
            if interrupted:  # the second Ctrl-C
                for p in procs:
                    p.terminate()
                raise
            interrupted = True
            stopping.set()
            sys.stderr.write("\ntune: stopping after the running trials (Ctrl-C again: now)\n")
    for p in procs:
        p.join()
    if interrupted:
        raise KeyboardInterrupt
    bad = [p.exitcode for p in procs if p.exitcode not in (0, None)]
    if bad and not stopping.is_set():
        raise RuntimeError(f"{len(bad)} of {len(procs)} workers failed (exit codes {bad})")


def _drain(procs, reports, on_report, stop, stopping) -> None:
    """Pass the workers' reports on until every worker has ended."""
    while any(p.is_alive() for p in procs) or not reports.empty():
        if stop is not None and stop.is_set():
            stopping.set()
        try:
            on_report(reports.get(timeout=0.2))
        except queue.Empty:
            pass


class Progress:
    """``tune: 12/50 trials [####------] 1 failed, 2 infeasible; best tracking_rms 0.04 ...``
    on stderr: redrawn in place on a terminal, a line every 10 % otherwise."""

    def __init__(self, total: int, spec: TuneSpec, stream=None) -> None:
        self.total = total
        self.spec = spec
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = self.failed = self.infeasible = 0
        self.best: list[float | None] = [None] * len(spec.objectives)
        self._last_decile = -1

    def __call__(self, report: Report) -> None:
        self.done += 1
        if report.state != "COMPLETE":
            self.failed += 1
            if report.error:
                self.stream.write(
                    ("\r\x1b[K" if self.tty else "")
                    + f"tune: trial {report.number} failed: {report.error}\n"
                )
        elif not report.feasible:
            self.infeasible += 1
        elif report.values is not None:
            for i, (o, v) in enumerate(zip(self.spec.objectives, report.values, strict=True)):
                b = self.best[i]
                if b is None or (v > b if o.maximize else v < b):
                    self.best[i] = v
        self.draw()

    def line(self) -> str:
        width = 20
        filled = width * self.done // max(1, self.total)
        bar = "#" * filled + "-" * (width - filled)
        best = " ".join(
            f"{o.label} {b:.4g}"
            for o, b in zip(self.spec.objectives, self.best, strict=True)
            if b is not None
        )
        return (
            f"tune: {self.done}/{self.total} trials [{bar}] {self.failed} failed, "
            f"{self.infeasible} infeasible" + (f"; best {best}" if best else "")
        )

    def draw(self) -> None:
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            decile = 10 * self.done // max(1, self.total)
            if decile == self._last_decile and self.done < self.total:
                return
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and 0 < self.done < self.total:
            self.stream.write("\n")
            self.stream.flush()


def importances(study: optuna.Study, spec: TuneSpec) -> dict[str, dict[str, float] | str]:
    """Optuna's parameter importances for each objective over the complete trials (or why
    they could not be computed)."""
    out: dict[str, dict[str, float] | str] = {}
    done = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    for i, o in enumerate(spec.objectives):
        if len(done) < 2:
            out[o.label] = "not computed: fewer than 2 complete trials"
            continue
        sign = -1.0 if o.maximize else 1.0  # the evaluator ranks by low target values
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(
                    study, target=lambda t, i=i, sign=sign: sign * t.values[i]
                )
            out[o.label] = {k: float(v) for k, v in imp.items()}
        except Exception as exc:  # noqa: BLE001 - the report says why instead of failing
            out[o.label] = f"not computed: {type(exc).__name__}: {exc}"
    return out
