"""Presets by name: the shipped ones (read-only) and the user's (one folder).

The dashboard and the command line (``run``, ``validate``, ``presets``) share this, with the
same default folder (:data:`DEFAULT_PRESETS_DIR`, option ``--presets-dir``).

A user preset is ``<presets dir>/<name>.yaml`` in the format :mod:`pepper_mpc.config` reads
and validates. Names are a short allow-list (letters, digits, ``_ - .`` and spaces; no leading
or trailing dot, no ``..``, no separators, no NUL, at most :data:`MAX_NAME_LENGTH` characters),
so a name can never reach outside the folder. A file of the folder that is a symbolic link to a file
outside it is neither listed nor read (the page must not read, or show, files outside its
folder), and a save replaces such a link instead of writing through it. Saves follow
``files.py``'s rule (atomic for a regular file); an existing preset is replaced only when the
caller says ``overwrite=True`` (the page asks first). Uploaded files larger than
``config.MAX_PRESET_BYTES`` and empty files are refused before parsing
(``config.parse_preset_file``, the rule of ``pepper-mpc validate`` too).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from .config import (
    Config,
    dump_config,
    load_config,
    parse_preset_file,
    resolve_preset,
    save_config,
    shipped_presets,
)
from .errors import ConfigError

#: The user's presets folder unless ``--presets-dir`` says otherwise (dashboard and CLI).
DEFAULT_PRESETS_DIR = Path("~/.config/pepper-mpc/presets")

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
    if stripped.endswith("."):  # "0." would be the file "0..yaml"
        raise ConfigError("a preset name does not end with '.'", "name")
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

    def __init__(self, user_dir: str | Path = DEFAULT_PRESETS_DIR) -> None:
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
                name = validate_name(file.stem)
            except ConfigError:
                continue  # a file we would not have written: not listed
            if self._inside(file):
                out[name] = file
        return out

    def _inside(self, file: Path) -> bool:
        """Whether ``file`` (in the folder) resolves to a file in the folder (links too)."""
        folder = os.path.realpath(self.user_dir)
        return os.path.dirname(os.path.realpath(file)) == folder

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
        return load_config(self.shipped()[e.name] if e.shipped else self.user_file(e.name))

    def user_file(self, name: str) -> Path:
        """The file of an existing user preset, refused if it is a link out of the folder."""
        path = self.user_path(name)
        if path.is_symlink() and not self._inside(path):
            raise ConfigError(
                "a link to a file outside the presets folder: not read", "", f"preset {name!r}"
            )
        return path

    def resolve(self, name_or_path: str) -> tuple[Config, str]:
        """A ``--preset`` argument: a file if it has a ``/`` or ends in .yaml/.yml, else a
        shipped preset's name, else a user preset's. Returns the configuration and its name.
        """
        if "/" in name_or_path or name_or_path.endswith((".yaml", ".yml")):
            return load_config(name_or_path), Path(name_or_path).stem
        if name_or_path in self.shipped():
            return resolve_preset(name_or_path), name_or_path
        try:
            name = validate_name(name_or_path)
        except ConfigError:
            name = ""
        if name and self.user_path(name).exists():
            return load_config(self.user_file(name)), name
        known = ", ".join(self.shipped())
        mine = ", ".join(self.user()) or "none"
        raise ConfigError(
            f"no preset of that name (shipped: {known}; yours in {self.user_dir}: {mine})",
            "",
            name_or_path,
        )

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
        if (path.exists() or path.is_symlink()) and not overwrite:
            raise PresetExistsError(f"preset {name!r} exists: confirm to overwrite", "name")
        self.user_dir.mkdir(parents=True, exist_ok=True)
        if path.is_symlink() and not self._inside(path):
            path.unlink()  # never write through a link out of the folder: replace the link
        save_config(config, path, header=f"pepper-mpc preset {name!r}, saved by the dashboard")
        return path

    @staticmethod
    def parse_upload(filename: str, content: bytes) -> Config:
        """Validate an uploaded preset file; refuses files over ``MAX_PRESET_BYTES``."""
        source = f"upload {filename}" if filename else "upload"
        return parse_preset_file(content, source)

    @staticmethod
    def text(config: Config, name: str = "") -> str:
        """YAML of ``config`` for a download."""
        return dump_config(config, header=f"pepper-mpc preset {name}".strip())
