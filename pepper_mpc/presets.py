"""Presets of the dashboard: the shipped ones (read-only) and the user's (one folder).

A user preset is ``<presets dir>/<name>.yaml`` in the format :mod:`pepper_mpc.config` reads
and validates. Names are a short allow-list (letters, digits, ``_ - .`` and spaces; no leading
dot, no ``..``, no separators, no NUL, at most :data:`MAX_NAME_LENGTH` characters), so a name
can never reach outside the folder. Saves are atomic (``config.save_config``); an existing
preset is replaced only when the caller says ``overwrite=True`` (the page asks first).
Uploaded files larger than ``config.MAX_PRESET_BYTES`` are refused before parsing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from pepper_mpc.config import (
    MAX_PRESET_BYTES,
    Config,
    dump_config,
    load_config,
    load_config_text,
    save_config,
    shipped_presets,
)
from pepper_mpc.errors import ConfigError

#: Longest preset name accepted (characters).
MAX_NAME_LENGTH = 64
_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_. -]*$")
#: Suffix that marks a shipped preset in the page's dropdown.
SHIPPED_SUFFIX = " (shipped)"


class PresetExistsError(ConfigError):
    """A save would replace an existing user preset without ``overwrite=True``."""


def validate_name(name: str) -> str:
    """Return ``name`` stripped if it is a safe preset name, else raise :class:`ConfigError`."""
    if not isinstance(name, str):
        raise ConfigError("a preset name must be text", "name")
    if "\x00" in name:
        raise ConfigError("a preset name may not contain NUL", "name")
    stripped = name.strip()
    if not stripped:
        raise ConfigError("a preset name may not be empty", "name")
    if len(stripped) > MAX_NAME_LENGTH:
        raise ConfigError(f"a preset name has at most {MAX_NAME_LENGTH} characters", "name")
    if "/" in stripped or "\\" in stripped or ".." in stripped:
        raise ConfigError("a preset name may not contain '/', '\\' or '..'", "name")
    if stripped.lower().endswith((".yaml", ".yml")):
        stripped = stripped.rsplit(".", 1)[0]
    if not _NAME_RE.fullmatch(stripped):  # "$" alone lets a trailing "\n" in
        raise ConfigError(
            "a preset name uses letters, digits, '_', '-', '.' and spaces, "
            "and does not start with '.', '-' or a space",
            "name",
        )
    return stripped


@dataclass(frozen=True)
class PresetEntry:
    """One preset in the dropdown: ``label`` shown, ``name`` on disk, shipped or not."""

    label: str
    name: str
    shipped: bool


class PresetStore:
    """The shipped presets and the user folder.

    Args:
        user_dir: folder of the user's presets; created at the first save.
    """

    def __init__(self, user_dir: str | Path) -> None:
        self.user_dir = Path(user_dir).expanduser()

    # ----------------------------------------------------------------- listing

    def shipped(self) -> dict[str, Path]:
        return shipped_presets()

    def user(self) -> dict[str, Path]:
        """User presets with a valid name, sorted by name."""
        if not self.user_dir.is_dir():
            return {}
        out = {}
        for file in sorted(self.user_dir.glob("*.yaml")):
            try:
                out[validate_name(file.stem)] = file
            except ConfigError:
                continue  # a file we would not have written: not listed
        return out

    def entries(self) -> list[PresetEntry]:
        """Shipped presets first, then the user's."""
        out = [PresetEntry(name + SHIPPED_SUFFIX, name, True) for name in self.shipped()]
        out += [PresetEntry(name, name, False) for name in self.user()]
        return out

    def entry(self, label: str) -> PresetEntry:
        for e in self.entries():
            if e.label == label:
                return e
        raise ConfigError(f"no preset {label!r}", "preset")

    # ----------------------------------------------------------------- load / save

    def user_path(self, name: str) -> Path:
        """File of the user preset ``name`` (validated; always inside the folder)."""
        path = self.user_dir / f"{validate_name(name)}.yaml"
        if path.parent.resolve() != self.user_dir.resolve():
            raise ConfigError("a preset name may not leave the presets folder", "name")
        return path

    def load(self, label: str) -> Config:
        """The preset shown as ``label`` in the dropdown (shipped or user)."""
        e = self.entry(label)
        return load_config(self.shipped()[e.name] if e.shipped else self.user_path(e.name))

    def save(self, name: str, config: Config, overwrite: bool = False) -> Path:
        """Write ``config`` as the user preset ``name`` (atomically) and return its file.

        Raises:
            ConfigError: bad name, or the name of a shipped preset (read-only).
            PresetExistsError: the preset exists and ``overwrite`` is False.
        """
        name = validate_name(name)
        if name in self.shipped():
            raise ConfigError(
                f"{name!r} is a shipped preset (read-only): choose another name", "name"
            )
        path = self.user_path(name)
        if path.exists() and not overwrite:
            raise PresetExistsError(f"preset {name!r} exists: confirm to overwrite", "name")
        self.user_dir.mkdir(parents=True, exist_ok=True)
        save_config(config, path, header=f"pepper-mpc preset {name!r}, saved by the dashboard")
        return path

    @staticmethod
    def parse_upload(filename: str, content: bytes) -> Config:
        """Validate an uploaded preset file; refuses files over ``MAX_PRESET_BYTES``."""
        source = f"upload {filename}" if filename else "upload"
        if len(content) > MAX_PRESET_BYTES:
            raise ConfigError(f"file larger than {MAX_PRESET_BYTES} bytes", "", source)
        if not content.strip():
            raise ConfigError("the file is empty", "", source)
        return load_config_text(content, source)

    @staticmethod
    def text(config: Config, name: str = "") -> str:
        """YAML of ``config`` for a download."""
        return dump_config(config, header=f"pepper-mpc preset {name}".strip())
