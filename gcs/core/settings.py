"""A controller's tunable settings and the ranges the bus accepts for its gains (pure).

:class:`ControllerSettings` bundles the sliding-mode gains, the PID gains and the SMC
options, each validated by its own dataclass. :data:`GAIN_LIMITS` is the one table of gain
ranges: the controller checks every ``gains`` command against it with :func:`check_gain`,
publishes it in its config (``gain_limits``), and the UI draws its sliders from it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Final

from gcs.core.pid import PID_GAIN_NAMES, PidGains
from gcs.core.smc import ALL_GAIN_NAMES, LAW_GAIN_LIMITS, SlidingModeGains, SmcOptions

__all__ = [
    "ALL_NAMES",
    "GAIN_LIMITS",
    "OPTION_NAMES",
    "ControllerSettings",
    "check_gain",
]

OPTION_NAMES: Final = tuple(f.name for f in dataclasses.fields(SmcOptions))
ALL_NAMES: Final = ALL_GAIN_NAMES + PID_GAIN_NAMES + OPTION_NAMES

# Tighter than the gain dataclasses' own sanity checks: a gain outside them is a typo or a
# thought experiment, not a tuning step. λ in 1/s; σ in the units of eqs 15-18 (m/s² for
# x, y, z; rad/s² for ψ); ε dimensionless; the PID gains in their own units (pid.py).
GAIN_LIMITS: Final[Mapping[str, tuple[float, float]]] = {
    "lambda_x": (0.1, 20.0),
    "lambda_y": (0.1, 20.0),
    "lambda_z": (0.1, 40.0),
    "lambda_psi": (0.1, 20.0),
    "sigma_x": (0.0, 10.0),
    "sigma_y": (0.0, 10.0),
    "sigma_z": (0.0, 10.0),
    "sigma_psi": (0.0, 10.0),
    "epsilon": (1e-4, 5.0),
    **LAW_GAIN_LIMITS,  # smc-i, stsmc, smc-adaptive
    **{name: (0.0, 100.0) for name in PID_GAIN_NAMES},
}


def check_gain(
    name: str,
    value: object,
    *,
    who: str = "gains",
    limits: Mapping[str, tuple[float, float]] = GAIN_LIMITS,
) -> float:
    """Returns ``value`` as a float if ``name`` is a gain and ``value`` a number in its range.

    Args:
        name: The gain's name on the bus (``lambda_x``, ``kp_z``, ...).
        value: What was asked for.
        who: The first word of the error (the command or the field that asked).
        limits: The ranges to check against (default :data:`GAIN_LIMITS`).

    Raises:
        ValueError: One line naming the gain and its allowed range.
    """
    if name in OPTION_NAMES:
        raise ValueError(f"{who}: {name} is a controller option, not a gain")
    if name not in limits:
        allowed = ", ".join(n for n in ALL_GAIN_NAMES + PID_GAIN_NAMES if n in limits)
        raise ValueError(f"{who}: unknown gain {name!r}; allowed: {allowed}")
    lo, hi = limits[name]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{who}: {name} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    # NaN fails both comparisons; an int too large for a float is out of range anyway.
    if not lo <= value <= hi:
        raise ValueError(f"{who}: {name} must be in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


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
        g = {k: v for k, v in changes.items() if k in ALL_GAIN_NAMES}
        p = {k: v for k, v in changes.items() if k in PID_GAIN_NAMES}
        o = {k: v for k, v in changes.items() if k in OPTION_NAMES}
        return ControllerSettings(
            gains=self.gains.replace(g) if g else self.gains,
            pid_gains=self.pid_gains.replace(p) if p else self.pid_gains,
            options=dataclasses.replace(self.options, **o) if o else self.options,
        )

    def all_gains(self) -> dict[str, float]:
        """Every gain by its bus name: the sliding-mode ones, then the PID ones."""
        return {**self.gains.as_dict(), **self.pid_gains.as_dict()}
