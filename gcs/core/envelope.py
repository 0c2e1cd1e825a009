"""The flight envelope of the gains: which gain sets may fly (pure, no I/O).

On the ground any gain within :data:`gcs.core.settings.GAIN_LIMITS` is accepted. In the air
a change must also keep every axis that the flying law controls able to hold its reference.
For a sliding-mode axis q (x, y, z or ψ) with surface s = dq̃/dt + λ q̃ and the smoothed
switch sat(s) = s/(|s| + ε), the model gives ṡ = −σ sat(s) + d for a disturbance |d| ≤ D
(m/s², rad/s² for ψ). Hence:

1. **Control.** σ = 0 (or subnormal) leaves ṡ = d: nothing pulls the error back.
2. **Reaching.** s reaches the boundary layer only if σ > D; the envelope asks for
   σ ≥ ``reach_margin`` · D so that it does so with margin.
3. **Ultimate error.** Inside the layer sat(s) = d/σ balances at |s| = ε D / (σ − D), and
   q̃ = s/λ settles within ε D / (λ (σ − D)). The envelope asks for at most ``max_error``
   (m, rad for ψ). This is the bound that λ too small, σ too small or ε too large breaks.
4. **Sampling.** In the layer the switch is a linear gain σ/ε (1/s). Above a quarter of the
   loop rate the 120 Hz loop no longer resolves it, and the command chatters as in Fig 6 of
   the paper. Hence ε ≥ 4 σ / rate.

These four hold for ``smc`` and ``smc-i`` (whose integral only adds to the surface's pull).
The super-twisting (``stsmc``) and adaptive (``smc-adaptive``) laws are checked for control
only (k1, k2 or sigma_max zero or subnormal): the boundary-layer bound does not describe them.

For a PID axis (``pid``: x, y, z, ψ; a ``*-pid`` law: z and ψ), the proportional gain must be
neither zero nor subnormal. A constant D must leave an error of at most ``max_error``
(kp ≥ D / max_error), and the loop must not ring (ζ = kd / (2 √kp) ≥ ``min_damping``).

With the defaults (D = 0.3, max_error = 0.13), the default gains sit at half the error bound
(0.0625 m on x and y). In a sweep of single gains on the sim circle, the largest accepted
values kept the RMSE within 1.9× its default (docs/protocol.md, "The gains' flight envelope").
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Final

from gcs.core._validate import check_range
from gcs.core.settings import ControllerSettings

__all__ = ["GainEnvelope", "check_envelope", "envelope_violations"]

_TINY: Final = sys.float_info.min  # below it a float is subnormal (or zero)
_AXES: Final = ("x", "y", "z", "psi")


def _law_axes(controller: str) -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """(sliding-mode family, its axes, the PID axes) of a built-in law: ``pid`` flies all
    four axes with PID, a ``*-pid`` law x and y with its sliding surfaces and z and ψ with
    PID (the paper's hardware arrangement), any other all four with its surfaces."""
    if controller == "pid":
        return "", (), _AXES
    if controller.endswith("-pid"):
        return controller.removesuffix("-pid"), ("x", "y"), ("z", "psi")
    return controller, _AXES, ()


@dataclasses.dataclass(frozen=True, kw_only=True)
class GainEnvelope:
    """The in-flight limits on the gains (see the module's text for the derivation).

    Attributes:
        disturbance: D, the disturbance the loop must reject, m/s² (rad/s² for ψ).
        max_error: Largest settled error the gains may allow under D, m (rad for ψ).
        reach_margin: σ must be at least this many times D.
        min_damping: Smallest damping ratio of a PID axis.
        layer_rate_fraction: σ/ε at most this fraction of the loop rate.
    """

    disturbance: float = 0.3
    max_error: float = 0.13
    reach_margin: float = 2.0
    min_damping: float = 0.3
    layer_rate_fraction: float = 0.25

    def __post_init__(self) -> None:
        check_range("envelope", "disturbance", self.disturbance, lo=0.0, hi=10.0, lo_open=True)
        check_range("envelope", "max_error", self.max_error, lo=0.0, hi=10.0, lo_open=True)
        check_range("envelope", "reach_margin", self.reach_margin, lo=1.0, hi=100.0, lo_open=True)
        check_range("envelope", "min_damping", self.min_damping, lo=0.0, hi=2.0)
        fraction = self.layer_rate_fraction
        check_range("envelope", "layer_rate_fraction", fraction, lo=0.0, hi=1.0, lo_open=True)


def _unit(axis: str) -> tuple[str, str]:
    return ("rad", "rad/s²") if axis == "psi" else ("m", "m/s²")


def envelope_violations(
    settings: ControllerSettings,
    *,
    controller: str,
    rate_hz: float,
    envelope: GainEnvelope = GainEnvelope(),
) -> dict[str, tuple[float, str]]:
    """The envelope's conditions that ``settings`` breaks when flown by ``controller``.

    Args:
        settings: The gains to check.
        controller: The built-in law that flies (a plugin's fallback: ``smc``).
        rate_hz: The loop rate, Hz.
        envelope: The limits.

    Returns:
        By condition (``sigma_x``, ``error_x``, ``layer_x``, ``kp_z``, ``damping_z``...):
        how far it is broken (larger is worse) and one line naming the gain, the envelope
        and why. Empty: the settings fly.
    """
    out: dict[str, tuple[float, str]] = {}
    gains, pid = settings.gains, settings.pid_gains
    d, emax = envelope.disturbance, envelope.max_error
    eps = gains.epsilon
    smc_axes: tuple[str, ...]
    family, smc_axes, pid_axes = _law_axes(controller)
    if family == "stsmc":  # super-twisting: k1 and k2 act in place of sigma
        twisting, smc_axes = smc_axes, ()
        for axis in twisting:
            for k in (f"k1_{axis}", f"k2_{axis}"):
                if getattr(gains, k) < _TINY:
                    out[k] = (
                        math.inf,
                        f"{k}={getattr(gains, k):g} removes control of {axis} in flight",
                    )
    elif family == "smc-adaptive":  # sigma adapts up to sigma_max
        if gains.sigma_max < _TINY:
            out["sigma_max"] = (
                math.inf,
                f"sigma_max={gains.sigma_max:g} removes control in flight",
            )
        smc_axes = ()
    for axis in smc_axes:
        lam = getattr(gains, f"lambda_{axis}")
        sigma = getattr(gains, f"sigma_{axis}")
        err_unit, acc_unit = _unit(axis)
        name = f"sigma_{axis}"
        floor = envelope.reach_margin * d
        if sigma < _TINY:
            out[name] = (math.inf, f"{name}={sigma:g} removes control of {axis} in flight")
            continue
        if sigma < floor:
            out[name] = (
                floor / sigma,
                f"{name}={sigma:g} is below the flight envelope's {floor:g} {acc_unit} "
                f"({envelope.reach_margin:g}x the disturbance bound {d:g} {acc_unit}): "
                f"{axis} could not reach its sliding surface",
            )
            continue
        bound = eps * d / (lam * (sigma - d))
        if bound > emax:
            out[f"error_{axis}"] = (
                bound / emax,
                f"lambda_{axis}={lam:g}, {name}={sigma:g}, epsilon={eps:g} let {axis} settle "
                f"{bound:.3g} {err_unit} off (flight envelope: eps*D/(lambda*(sigma-D)) <= "
                f"{emax:g} {err_unit}, D = {d:g} {acc_unit})",
            )
        slope, most = sigma / eps, envelope.layer_rate_fraction * rate_hz
        if slope > most:
            out[f"layer_{axis}"] = (
                slope / most,
                f"epsilon={eps:g} with {name}={sigma:g} makes a switching slope of {slope:.3g} "
                f"1/s (flight envelope: sigma/epsilon <= {most:g} 1/s, a quarter of the "
                f"{rate_hz:g} Hz loop): the command would chatter",
            )
    for axis in pid_axes:
        key = "xy" if axis in ("x", "y") else axis
        if f"kp_{key}" in out:
            continue  # x and y share their gains: say it once
        kp, kd = getattr(pid, f"kp_{key}"), getattr(pid, f"kd_{key}")
        err_unit, acc_unit = _unit(axis)
        floor = d / emax
        if kp < _TINY:
            out[f"kp_{key}"] = (math.inf, f"kp_{key}={kp:g} removes control of {axis} in flight")
            continue
        if kp < floor:
            out[f"kp_{key}"] = (
                floor / kp,
                f"kp_{key}={kp:g} is below the flight envelope's {floor:.3g} 1/s² (a disturbance "
                f"of {d:g} {acc_unit} would hold {axis} {d / kp:.3g} {err_unit} off)",
            )
        zeta = kd / (2.0 * math.sqrt(kp))
        if zeta < envelope.min_damping:
            out[f"damping_{key}"] = (
                envelope.min_damping / max(zeta, _TINY),
                f"kd_{key}={kd:g} with kp_{key}={kp:g} damps {axis} at zeta {zeta:.2g} "
                f"(flight envelope: zeta = kd/(2 sqrt(kp)) >= {envelope.min_damping:g})",
            )
    return out


def check_envelope(
    old: ControllerSettings,
    new: ControllerSettings,
    *,
    controller: str,
    rate_hz: float,
    envelope: GainEnvelope = GainEnvelope(),
) -> None:
    """Refuses an in-flight change from ``old`` to ``new`` that breaks the envelope.

    A condition that ``old`` already broke may stay broken as long as the change does not
    make it worse: gains set on the ground outside the envelope can still be tuned back in.

    Raises:
        ValueError: ``gains: `` and the first condition broken, in one line.
    """
    before = envelope_violations(old, controller=controller, rate_hz=rate_hz, envelope=envelope)
    after = envelope_violations(new, controller=controller, rate_hz=rate_hz, envelope=envelope)
    for key, (how_far, why) in after.items():
        if key not in before or how_far > before[key][0]:
            raise ValueError(f"gains: {why}; refused while airborne")
