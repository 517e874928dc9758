"""Generated configuration: presets and --set values, valid and not.

Every generated input is either accepted, and then a controller is built and runs a few
periods on the kinematic plant, or refused with the library's own ConfigError naming the
key (or the file, for whole-file problems). No other exception escapes; nothing hangs.
"""

from __future__ import annotations

import dataclasses
import random
import time
from typing import Literal, get_args, get_origin, get_type_hints

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pepper_mpc as pm
from pepper_mpc.config import SECTIONS, ConfigError
from pepper_mpc.runner import Run

KNOWN = {name: [f.name for f in dataclasses.fields(cls)] for name, cls in SECTIONS.items()}
DOTTED = [f"{s}.{k}" for s, keys in KNOWN.items() for k in keys]

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-5, max_value=5),
    st.floats(min_value=1e-6, max_value=2.0),
    st.integers(min_value=-3, max_value=250),
    st.booleans(),
    st.none(),
    st.sampled_from(
        [
            "5e4",
            "1e-5",
            "abc",
            "",
            "nan",
            "-inf",
            "0x10",
            "1_000",
            "two_mass",
            "one_mass",
            "open",
            "closed",
            "daqp",
            "piqp",
            "dynamic",
            "kinematic",
            "follow_path",
            "fixed",
            "20",
            "0.1",
        ]
    ),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def valid_values(cls, name: str):
    """Values the field accepts: drawn from its type and range metadata."""
    fld = {f.name: f for f in dataclasses.fields(cls)}[name]
    hint = get_type_hints(cls)[name]
    if get_origin(hint) is Literal:
        return st.sampled_from(get_args(hint))
    meta = fld.metadata
    lo, hi = meta.get("lo"), meta.get("hi")
    if hint is int:
        if name == "horizon":  # the cap is expensive: mostly small horizons, sometimes 200
            return st.one_of(st.integers(1, 30), st.sampled_from([1, 2, 200]))
        return st.integers(int(lo), int(hi))
    top = hi if hi is not None else 1e3
    floats = st.floats(min_value=lo, max_value=top, exclude_min=bool(meta.get("lo_open")))
    return st.one_of(floats, floats.map(lambda v: f"{v:e}"))  # also as '5e4'-like strings


@st.composite
def section_values(draw):
    """A preset document: mostly valid keys and values, with rarer mistakes of every kind."""
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))  # uniform odds (hypothesis' are not)

    def chance(p: float) -> bool:
        return rnd.random() < p

    doc: dict = {}
    for name, cls in SECTIONS.items():
        if not chance(0.5):
            continue
        if chance(0.05):
            doc[name] = draw(scalars)  # a section that is not a mapping
            continue
        body = {}
        for f in dataclasses.fields(cls):
            if chance(0.3):
                body[f.name] = draw(scalars if chance(0.1) else valid_values(cls, f.name))
        if chance(0.05):
            body[draw(st.sampled_from(["bogus", "alpha5", "Alpha1", ""]))] = draw(scalars)
        doc[name] = body
    if chance(0.05):
        doc[draw(st.sampled_from(["extra", "weight", "1"]))] = {"a": 1}
    if chance(0.15):
        doc["path"] = draw(
            st.one_of(
                st.fixed_dictionaries(
                    {
                        "waypoints": st.lists(
                            st.lists(
                                st.floats(min_value=-10, max_value=10), min_size=1, max_size=3
                            ),
                            max_size=5,
                        ),
                        "speed": st.one_of(st.floats(0, 2), scalars),
                    }
                ),
                scalars,
            )
        )
    return doc


raw_texts = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200),
    st.sampled_from(
        [
            "!!python/object/apply:os.system ['echo pwned']",
            "weights: !!python/object/new:dict {}",
            "robot: &a [*a]",
            "weights: {alpha1: [",
            "---\n---\n",
            "\t\tbad indent: [",
            "controller:\n  horizon: 1e400",
        ]
    ),
)


def run_briefly(config: pm.Config) -> None:
    """Build the controller and run three periods on the kinematic plant."""
    cfg = dataclasses.replace(config, sim=dataclasses.replace(config.sim, kind="kinematic"))
    run = Run(cfg, pm.Scenario.named("sharp_turn"), duration=2 * cfg.controller.period)
    for row in run.rows():
        numbers = [v for v in row if not isinstance(v, str)]
        assert np.isfinite(np.array(numbers, dtype=float)).all()


def check_document(data) -> None:
    try:
        text = yaml.safe_dump(data)
    except yaml.YAMLError:
        return
    start = time.perf_counter()
    try:
        config = pm.load_config_text(text, "generated.yaml")
    except ConfigError as exc:
        assert "generated.yaml" in str(exc)
        if isinstance(data, dict) and data:
            assert exc.key, f"no key named for {data!r}: {exc}"
            assert exc.key.split(".")[0].split("[")[0] in data
        return
    run_briefly(config)
    assert time.perf_counter() - start < 60


SETTINGS = settings(
    max_examples=400, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)


@SETTINGS
@given(section_values())
def test_generated_presets_are_accepted_or_refused_by_key(data) -> None:
    check_document(data)


@settings(
    max_examples=300, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@given(raw_texts)
def test_generated_files_are_refused_cleanly(raw) -> None:
    try:
        config = pm.load_config_text(raw, "junk.yaml")
    except ConfigError as exc:
        assert "junk.yaml" in str(exc)
        return
    run_briefly(config)


@settings(
    max_examples=400, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.sampled_from(DOTTED), st.text(max_size=12)),
            st.one_of(
                scalars.map(lambda v: yaml.safe_dump(v).strip().removesuffix("...").strip()),
                st.text(max_size=10),
            ),
        ),
        min_size=1,
        max_size=4,
    )
)
def test_generated_set_values_are_accepted_or_refused_by_key(pairs) -> None:
    assignments = [f"{k}={v}" for k, v in pairs]
    try:
        config = pm.with_overrides(pm.resolve_preset("default"), assignments)
    except ConfigError as exc:
        assert "--set" in str(exc)
        return
    run_briefly(config)


def test_horizon_at_the_cap_runs() -> None:
    config = pm.with_overrides(pm.Config(), ["controller.horizon=200"])
    problem = pm.Controller(config).problem
    assert (problem.size, problem.rows) == (800, 2000)  # 4N variables, 10N rows
    run_briefly(config)
