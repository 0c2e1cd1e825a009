"""Gains and controller options from ``NAME=VALUE`` pairs and TOML text.

One namespace serves ``--set``, ``--gains FILE.toml`` and (later) the Zenoh ``gains``
command: the sliding-mode gains by their paper names, the PID gains, and the options of
:class:`gcs.core.smc.SmcOptions`. Changes are applied together or not at all. The settings
themselves live in the core (:mod:`gcs.core.settings`); this module parses text into them.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from typing import Any

from gcs.core.settings import ALL_NAMES as ALL_NAMES
from gcs.core.settings import OPTION_NAMES as OPTION_NAMES
from gcs.core.settings import ControllerSettings as ControllerSettings

__all__ = ["ControllerSettings", "parse_assignments", "settings_from_toml"]


def _parse_value(name: str, text: str) -> Any:
    if name in ("xy_drag", "autopilot_compensation"):
        return text
    if name == "z_drag":
        lowered = text.strip().lower()
        if lowered in ("true", "1", "yes", "on"):
            return True
        if lowered in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"setting z_drag must be true or false, got {text!r}")
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"setting {name} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"setting {name} must be finite, got {text!r}")
    return value


def parse_assignments(pairs: Iterable[str]) -> dict[str, Any]:
    """Parses ``NAME=VALUE`` strings (``--set``) into typed values by name."""
    out: dict[str, Any] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--set takes NAME=VALUE, got {pair!r}")
        if name not in ALL_NAMES:
            raise ValueError(f"setting {name!r} is unknown; allowed: {', '.join(ALL_NAMES)}")
        out[name] = _parse_value(name, text)
    return out


def settings_from_toml(text: str, *, base: ControllerSettings | None = None) -> ControllerSettings:
    """Reads gains and options from TOML: flat ``name = value`` pairs, or under the tables
    ``[gains]``, ``[pid_gains]`` and ``[options]``."""
    try:
        doc = tomllib.loads(text)
    except RecursionError:
        raise ValueError("gains file: TOML nests too deep") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"gains file: not valid TOML ({exc})") from None
    flat: dict[str, Any] = {}
    for key, value in doc.items():
        if key in ("gains", "pid_gains", "options") and isinstance(value, dict):
            flat.update(value)
        else:
            flat[key] = value
    return (base or ControllerSettings()).apply(flat)
