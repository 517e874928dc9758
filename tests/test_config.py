"""Typed configuration: defaults, presets, round trips, refusals naming the key and file."""

from __future__ import annotations

import dataclasses

import pytest

from pepper_mpc.config import (
    MAX_HORIZON,
    Config,
    config_from_dict,
    default_config,
    dump_config,
    load_config,
    load_config_text,
    resolve_preset,
    save_config,
    shipped_presets,
    with_overrides,
)
from pepper_mpc.errors import ConfigError


def test_default_preset_equals_dataclass_defaults() -> None:
    assert default_config() == Config()


def test_shipped_presets_load_and_carry_the_paper_values() -> None:
    names = set(shipped_presets())
    assert {"default", "paper_set1", "paper_set2", "paper_one_mass", "paper_open_loop"} <= names
    s1, s2 = resolve_preset("paper_set1"), resolve_preset("paper_set2")
    assert (s1.weights.alpha1, s1.weights.alpha2, s1.weights.alpha3, s1.weights.alpha4) == (
        10.0,
        10.0,
        1.0,
        1e-5,
    )
    assert s2.weights.alpha3 == 5e4 and s2.weights.alpha1 == 10.0
    assert resolve_preset("paper_one_mass").controller.model == "one_mass"
    assert resolve_preset("paper_open_loop").controller.loop == "open"
    for name, path in shipped_presets().items():
        text = path.read_text()
        assert text.lstrip().startswith("#"), f"{name} has no comment saying what it is"


def test_every_preset_round_trips_and_dumps_deterministically(tmp_path) -> None:
    for name in shipped_presets():
        cfg = resolve_preset(name)
        text = dump_config(cfg)
        assert load_config_text(text) == cfg
        assert dump_config(load_config_text(text)) == text
        save_config(cfg, tmp_path / f"{name}.yaml", header=f"copy of {name}")
        assert load_config(tmp_path / f"{name}.yaml") == cfg


def test_round_trip_with_a_path_and_odd_floats() -> None:
    from pepper_mpc.config import PathConfig

    cfg = dataclasses.replace(
        Config(),
        path=PathConfig(
            waypoints=((0.1, -2.0), (1e-7, 3.3333333333333335)), speed=0.7, closed=True
        ),
    )
    cfg = with_overrides(cfg, ["weights.alpha4=1.2345678901234567e-9", "robot.body_mass=13"])
    assert load_config_text(dump_config(cfg)) == cfg


def test_omitted_keys_take_the_default_preset() -> None:
    cfg = load_config_text("weights:\n  alpha3: 2.0\n")
    assert cfg.weights.alpha3 == 2.0
    assert cfg.weights.alpha1 == default_config().weights.alpha1
    assert cfg.robot == default_config().robot
    assert load_config_text("") == default_config()


@pytest.mark.parametrize(
    "text",
    [
        "weights: {alpha3: 5e4}",
        "weights: {alpha3: '5e4'}",
        "weights: {alpha3: 50000}",
        "weights: {alpha3: 5.0e+4}",
    ],
)
def test_numbers_like_5e4_are_floats(text: str) -> None:
    value = load_config_text(text).weights.alpha3
    assert value == 50000.0 and isinstance(value, float)


@pytest.mark.parametrize(
    "text,key,fragment",
    [
        ("weights: {alpha3: true}", "weights.alpha3", "boolean"),
        ("weights: {alpha3: abc}", "weights.alpha3", "expected a number"),
        ("weights: {alpha3: .nan}", "weights.alpha3", "finite"),
        ("weights: {alpha3: .inf}", "weights.alpha3", "finite"),
        ("weights: {alpha3: -1}", "weights.alpha3", ">= 0"),
        ("weights: {alpha4: 0}", "weights.alpha4", "> 0"),
        ("weights: {zeta_f: 1.5}", "weights.zeta_f", "<= 1"),
        ("weights: {alpha5: 1}", "weights.alpha5", "unknown key"),
        ("robot: {base_mass: 0}", "robot.base_mass", "> 0"),
        ("robot: {body_mass: -3}", "robot.body_mass", "> 0"),
        ("controller: {period: 0}", "controller.period", ">= 0.001"),
        ("controller: {horizon: 0}", "controller.horizon", ">= 1"),
        (f"controller: {{horizon: {MAX_HORIZON + 1}}}", "controller.horizon", "<= 200"),
        ("controller: {horizon: 2.5}", "controller.horizon", "integer"),
        ("controller: {model: three_mass}", "controller.model", "one of"),
        ("controller: {solver: 1}", "controller.solver", "one of"),
        ("sim: {kind: real}", "sim.kind", "one of"),
        ("robots: {}", "robots", "unknown section"),
        ("weights: 3", "weights", "mapping"),
        ("path: {waypoints: [[0, 0], [1]], speed: 1}", "path.waypoints", "pair"),
        ("path: {waypoints: [[0, 0]]}", "path.speed", "missing"),
    ],
)
def test_bad_values_are_refused_naming_the_key_and_file(tmp_path, text, key, fragment) -> None:
    file = tmp_path / "bad.yaml"
    file.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(file)
    assert info.value.key == key
    assert fragment in str(info.value)
    assert str(file) in str(info.value)


@pytest.mark.parametrize(
    "text",
    [
        "!!python/object/apply:os.system ['echo hacked']",
        "weights: !!python/object:dataclasses.Field {}",
        "weights: {alpha1: [unclosed",
        "\x00\x01\x02",
        "- a\n- b",
    ],
)
def test_malformed_or_dangerous_yaml_is_refused(text: str) -> None:
    with pytest.raises(ConfigError):
        load_config_text(text, "x.yaml")


def test_binary_junk_is_refused() -> None:
    with pytest.raises(ConfigError, match="UTF-8|malformed"):
        load_config_text(b"\xff\xfe\x00garbage", "junk.yaml")


def test_set_overrides_are_validated_like_files() -> None:
    cfg = with_overrides(
        default_config(),
        ["weights.alpha3=5e4", "controller.model=one_mass", "sim.seed=7", "limits.base_velocity=1"],
    )
    assert cfg.weights.alpha3 == 5e4 and cfg.controller.model == "one_mass"
    assert cfg.sim.seed == 7 and cfg.limits.base_velocity == 1.0
    for bad, key in [
        ("weights.alpha3=x", "weights.alpha3"),
        ("nope=1", "nope"),
        ("weights.alpha9=1", "weights.alpha9"),
        ("weights.alpha3=", "weights.alpha3"),
        ("controller.horizon=0", "controller.horizon"),
    ]:
        with pytest.raises(ConfigError) as info:
            with_overrides(default_config(), [bad])
        assert info.value.key == key
        assert "--set" in str(info.value)


def test_config_from_dict_builds_new_objects() -> None:
    base = default_config()
    changed = config_from_dict({"weights": {"alpha1": 3}}, base=base)
    assert base.weights.alpha1 == 10.0 and changed.weights.alpha1 == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        changed.weights.alpha1 = 1.0  # type: ignore[misc]


def test_unknown_preset_name_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="paper_set1"):
        resolve_preset("nope")
