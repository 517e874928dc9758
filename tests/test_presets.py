"""pepper_mpc/presets.py: user presets by name, links out of the folder, failed saves."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from pepper_mpc import files
from pepper_mpc.config import default_config, dump_config, with_overrides
from pepper_mpc.errors import ConfigError, PepperMPCError
from pepper_mpc.presets import PresetStore


def test_resolve_finds_shipped_then_yours_then_files(tmp_path: Path) -> None:
    store = PresetStore(tmp_path / "mine")
    tuned = with_overrides(default_config(), ["weights.alpha3=3"])
    store.save("tuned", tuned)
    assert store.resolve("tuned") == (tuned, "tuned")
    assert store.resolve("paper_set1")[1] == "paper_set1"
    (tmp_path / "f.yaml").write_text(dump_config(tuned))
    assert store.resolve(str(tmp_path / "f.yaml")) == (tuned, "f")
    with pytest.raises(ConfigError, match="no preset of that name"):
        store.resolve("nothing")


def test_a_link_out_of_the_folder_is_neither_listed_nor_read(tmp_path: Path) -> None:
    store = PresetStore(tmp_path / "mine")
    store.user_dir.mkdir()
    outside = tmp_path / "outside.yaml"
    outside.write_text("weights: {alpha3: 9}\n")
    (store.user_dir / "leak.yaml").symlink_to(outside)
    (store.user_dir / "fine.yaml").write_text("weights: {alpha3: 2}\n")
    (store.user_dir / "alias.yaml").symlink_to(store.user_dir / "fine.yaml")  # inside: fine
    assert sorted(store.user()) == ["alias", "fine"]
    with pytest.raises(ConfigError, match="outside the presets folder"):
        store.resolve("leak")
    assert store.resolve("alias")[0].weights.alpha3 == 2


def test_a_save_on_a_full_disk_leaves_no_temporary_and_says_why(tmp_path, monkeypatch) -> None:
    store = PresetStore(tmp_path / "mine")
    store.save("kept", default_config())
    before = (store.user_dir / "kept.yaml").read_bytes()

    def full(fd: int, data) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(files.os, "write", full)
    with pytest.raises(PepperMPCError) as info:  # the page shows what a PepperMPCError says
        store.save("kept", with_overrides(default_config(), ["weights.alpha3=4"]), overwrite=True)
    monkeypatch.undo()
    message = str(info.value)
    assert "No space left on device" in message and "kept.yaml" in message
    assert "None" not in message
    assert sorted(p.name for p in store.user_dir.iterdir()) == ["kept.yaml"]
    assert (store.user_dir / "kept.yaml").read_bytes() == before
