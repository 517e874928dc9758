"""Presets of the dashboard (app/presets.py): names, atomic saves, overwrite, uploads."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from app.backend import DASHBOARD_PATH, Session
from app.presets import (
    MAX_NAME_LENGTH,
    SHIPPED_SUFFIX,
    PresetExistsError,
    PresetStore,
    validate_name,
)
from pepper_mpc.config import (
    MAX_PRESET_BYTES,
    PathConfig,
    default_config,
    dump_config,
    load_config,
    shipped_presets,
)
from pepper_mpc.errors import ConfigError


@pytest.fixture
def store(tmp_path: Path) -> PresetStore:
    return PresetStore(tmp_path / "presets")


@pytest.mark.parametrize(
    "name",
    [
        "",
        "   ",
        "..",
        "../x",
        "a/b",
        "/etc/passwd",
        "a\\b",
        "x\x00y",
        ".hidden",
        "-x",
        "a" * (MAX_NAME_LENGTH + 1),
        "C:x",
        "a..b",
        "semi;colon",
        "0.",  # would be the file "0..yaml" (found by hypothesis in test_app_stress)
        "x..yaml",
    ],
)
def test_bad_names_are_refused(name: str) -> None:
    with pytest.raises(ConfigError):
        validate_name(name)


@pytest.mark.parametrize(
    "name,clean", [("mine", "mine"), (" set 2 ", "set 2"), ("a.b_c-d", "a.b_c-d"), ("x.yaml", "x")]
)
def test_good_names(name: str, clean: str) -> None:
    assert validate_name(name) == clean


def test_save_and_load_round_trip_with_path(store: PresetStore) -> None:
    path = PathConfig(waypoints=((0.0, 0.0), (1.0, 0.5), (2.0, -0.25)), speed=0.7, closed=True)
    config = dataclasses.replace(default_config(), path=path)
    config = dataclasses.replace(config, weights=dataclasses.replace(config.weights, alpha3=123.0))
    file = store.save("mine", config)
    assert file == store.user_dir / "mine.yaml"
    assert load_config(file) == config  # the library validates what was written
    assert store.load("mine") == config
    labels = [e.label for e in store.entries()]
    assert "mine" in labels and "default" + SHIPPED_SUFFIX in labels
    assert not list(store.user_dir.glob("*.tmp"))  # no temporary file left behind


def test_overwrite_needs_confirmation(store: PresetStore) -> None:
    config = default_config()
    store.save("mine", config)
    before = (store.user_dir / "mine.yaml").read_bytes()
    changed = dataclasses.replace(config, weights=dataclasses.replace(config.weights, alpha1=2.0))
    with pytest.raises(PresetExistsError):
        store.save("mine", changed)
    assert (store.user_dir / "mine.yaml").read_bytes() == before
    store.save("mine", changed, overwrite=True)
    assert store.load("mine").weights.alpha1 == 2.0


def test_shipped_presets_are_read_only(store: PresetStore) -> None:
    for name in shipped_presets():
        with pytest.raises(ConfigError, match="shipped"):
            store.save(name, default_config())
    assert store.load("paper_set2" + SHIPPED_SUFFIX).weights.alpha3 == 5e4


def test_uploads(store: PresetStore) -> None:
    good = dump_config(default_config()).encode()
    assert store.parse_upload("x.yaml", good) == default_config()
    with pytest.raises(ConfigError, match="larger"):
        store.parse_upload("big.yaml", b"#" * (MAX_PRESET_BYTES + 1))
    with pytest.raises(ConfigError, match="weights.alpha4"):
        store.parse_upload("bad.yaml", b"weights: {alpha4: 0}\n")
    with pytest.raises(ConfigError, match="malformed"):
        store.parse_upload("bad.yaml", b"weights: [\n")
    with pytest.raises(ConfigError, match="empty"):
        store.parse_upload("empty.yaml", b"  \n")


def test_bad_user_file_is_listed_but_refused(store: PresetStore) -> None:
    store.user_dir.mkdir(parents=True)
    (store.user_dir / "broken.yaml").write_text("weights: {alpha1: -1}\n")
    (store.user_dir / ".hidden.yaml").write_text("{}\n")
    assert [e.name for e in store.entries() if not e.shipped] == ["broken"]
    with pytest.raises(ConfigError, match="weights.alpha1"):
        store.load("broken")


def test_session_preset_keeps_its_drawn_path(store: PresetStore) -> None:
    """A drawn path saved with a preset comes back when the preset is loaded."""
    session = Session(dataclasses.replace(default_config(), path=DASHBOARD_PATH), playing=False)
    session.set_path([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], closed=False)
    session.step_once()
    store.save("drawn", session.desired_config())
    session.set_path([[0.0, 0.0], [5.0, 0.0]])
    session.step_once()
    session.set_config(store.load("drawn"), preset="drawn")
    session.step_once()
    assert session.config.path.waypoints == ((0.0, 0.0), (1.0, 1.0), (2.0, 0.0))
