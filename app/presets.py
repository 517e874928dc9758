"""The dashboard's presets: :mod:`pepper_mpc.presets`, shared with the command line.

Kept as a module of ``app`` so that the dashboard's imports name what the page uses.
"""

from pepper_mpc.presets import (
    DEFAULT_PRESETS_DIR,
    MAX_NAME_LENGTH,
    SHIPPED_SUFFIX,
    PresetEntry,
    PresetExistsError,
    PresetStore,
    validate_name,
)

__all__ = [
    "DEFAULT_PRESETS_DIR",
    "MAX_NAME_LENGTH",
    "SHIPPED_SUFFIX",
    "PresetEntry",
    "PresetExistsError",
    "PresetStore",
    "validate_name",
]
