"""The hover throttle of a MAVLink vehicle, estimated from a flight log of a hover.

A still hover with any working ``--hover-throttle`` F₀ settles where the vehicle's real
thrust holds it up: the z loop raises or lowers u1 until the throttle actually sent,
``ThrustMap(F₀).to_throttle(u1)``, is the one that holds m·g (corrected for tilt and the
residual vertical acceleration). Those throttles, with the estimated attitude and the
derivative of the estimated vertical speed, go to
:func:`gcs.vehicles.calibration.estimate_hover_throttle`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Final

import numpy as np

from gcs.core.params import VehicleParams
from gcs.logs._reader import FlightLog, LogError
from gcs.vehicles.calibration import ThrustMap, estimate_hover_throttle

__all__ = ["HoverFit", "calibrate_hover", "format_hover_fit"]

SETTLE_S: Final = 1.0
"""Samples this soon after entering HOVER are the climb's transient and are left out, s."""
STILL_SPEED: Final = 0.05
"""A sample counts as still when the reference speed is below this, m/s."""
_SMOOTH_S: Final = 0.25  # moving average on z̈: the velocity estimate's noise, differenced


@dataclasses.dataclass(frozen=True)
class HoverFit:
    """What :func:`calibrate_hover` found.

    Attributes:
        hover_throttle: The estimate: normalised thrust that holds m·g.
        spread: Interquartile range of the per-sample estimates.
        samples: Samples used.
        hover_s: Seconds of still HOVER they came from.
        flown_with: The ``--hover-throttle`` the log was flown with.
        height_error_mm: Mean z error over those samples, mm (a wrong F shows here).
    """

    hover_throttle: float
    spread: float
    samples: int
    hover_s: float
    flown_with: float
    height_error_mm: float


def _thrust_map(config: dict[str, Any]) -> ThrustMap:
    plant = config.get("plant")
    if not isinstance(plant, dict) or plant.get("kind") != "mavlink":
        kind = plant.get("kind", "?") if isinstance(plant, dict) else "?"
        raise LogError(
            f"plant: this log flew the {kind} plant; hover calibration needs a flight on a "
            "MAVLink vehicle (--plant mavlink)"
        )
    link = plant.get("mavlink") or {}
    try:
        # Logs from before weight_n was recorded: the controller always flew Table I's m·g.
        return ThrustMap(
            weight=float(plant.get("weight_n", VehicleParams().hover_thrust)),
            hover_throttle=float(link["hover_throttle"]),
            exponent=float(link.get("thrust_exponent", 1.0)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise LogError(f"config: the log's thrust calibration is unreadable ({exc})") from None


def calibrate_hover(log: FlightLog, *, settle_s: float = SETTLE_S) -> HoverFit:
    """Estimates the hover throttle from the still HOVER samples of a flight log.

    Args:
        log: A flight file recorded with ``--plant mavlink``.
        settle_s: Samples this soon after entering HOVER are left out, s.

    Raises:
        LogError: The log flew the sim plant, its configuration is unreadable, or it
            holds too little still hover (at least 10 samples).
    """
    thrust = _thrust_map(log.config)
    tel = log.telemetry()
    t = np.array([m.t for m in tel], dtype=np.float64)
    keep = np.zeros(len(tel), dtype=bool)
    entered: float | None = None
    for i, m in enumerate(tel):
        if m.flight_state != "HOVER":
            entered = None
            continue
        if entered is None:
            entered = m.t
        speed = math.hypot(*m.ref.vel)
        keep[i] = m.t - entered >= settle_s and speed < STILL_SPEED
    if int(keep.sum()) < 10:
        raise LogError(
            f"{log.path.name}: {int(keep.sum())} samples of still HOVER (after {settle_s:g} s "
            "settling); calibration needs a hover of a few seconds"
        )
    vz = np.array([m.state.vel[2] for m in tel], dtype=np.float64)
    accel_z = np.gradient(vz, t) if len(t) > 1 else np.zeros_like(vz)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0 / 120.0
    width = max(1, round(_SMOOTH_S / dt))
    accel_z = np.convolve(accel_z, np.ones(width) / width, mode="same")
    throttle = np.array([thrust.to_throttle(m.cmd.thrust_n) for m in tel])
    phi = np.array([m.state.rpy[0] for m in tel])
    theta = np.array([m.state.rpy[1] for m in tel])
    try:
        fit = estimate_hover_throttle(
            throttle[keep],
            accel_z[keep],
            phi[keep],
            theta[keep],
            gravity=float(log.config["plant"].get("gravity", 9.8)),
            exponent=thrust.exponent,
        )
    except ValueError as exc:
        raise LogError(f"{log.path.name}: {exc}") from None
    err_z = np.array([m.state.pos[2] - m.ref.pos[2] for m in tel])[keep]
    return HoverFit(
        hover_throttle=fit.hover_throttle,
        spread=fit.spread,
        samples=fit.samples,
        hover_s=fit.samples * dt,
        flown_with=thrust.hover_throttle,
        height_error_mm=float(err_z.mean() * 1e3),
    )


def format_hover_fit(fit: HoverFit) -> str:
    """The result for a person, with the flag to fly with."""
    return (
        f"hover throttle {fit.hover_throttle:.3f} (interquartile spread {fit.spread:.3f}, "
        f"{fit.samples} samples, {fit.hover_s:.1f} s of still hover)\n"
        f"flown with --hover-throttle {fit.flown_with:.3f}; mean height error "
        f"{fit.height_error_mm:+.1f} mm\n"
        f"fly with: --hover-throttle {fit.hover_throttle:.3f}"
    )
