"""Gains and controller options from ``NAME=VALUE`` pairs and TOML text.

One namespace serves ``--set``, ``--gains FILE.toml`` and (later) the Zenoh ``gains``
command: the sliding-mode gains by their paper names, the PID gains, and the options of
:class:`gcs.core.smc.SmcOptions`. Changes are applied together or not at all.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from gcs.core.pid import PID_GAIN_NAMES, PidGains
from gcs.core.smc import GAIN_NAMES, SlidingModeGains, SmcOptions

__all__ = ["ControllerSettings", "parse_assignments", "settings_from_toml"]

OPTION_NAMES = tuple(f.name for f in dataclasses.fields(SmcOptions))
ALL_NAMES = GAIN_NAMES + PID_GAIN_NAMES + OPTION_NAMES


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerSettings:
    """Gains and options of a controller, each validated by its own dataclass."""

    gains: SlidingModeGains = dataclasses.field(default_factory=SlidingModeGains)
    pid_gains: PidGains = dataclasses.field(default_factory=PidGains)
    options: SmcOptions = dataclasses.field(default_factory=SmcOptions)

    def apply(self, changes: Mapping[str, Any]) -> ControllerSettings:
        """Returns new settings with every change applied, or raises ``ValueError``
        naming the first bad one (and changes nothing)."""
        unknown = [n for n in changes if n not in ALL_NAMES]
        if unknown:
            raise ValueError(f"setting {unknown[0]!r} is unknown; allowed: {', '.join(ALL_NAMES)}")
        g = {k: v for k, v in changes.items() if k in GAIN_NAMES}
        p = {k: v for k, v in changes.items() if k in PID_GAIN_NAMES}
        o = {k: v for k, v in changes.items() if k in OPTION_NAMES}
        return ControllerSettings(
            gains=self.gains.replace(g) if g else self.gains,
            pid_gains=self.pid_gains.replace(p) if p else self.pid_gains,
            options=dataclasses.replace(self.options, **o) if o else self.options,
        )


def _parse_value(name: str, text: str) -> Any:
    if name == "xy_drag":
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
