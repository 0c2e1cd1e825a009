"""Thrust calibration: the hover throttle estimated from a hover (pure math).

In a hover the vertical force balance is u1·cosφ·cosθ = m·(g + z̈) (drag is negligible
when still), so each sample of the throttle actually sent, with the attitude and vertical
acceleration measured at the same time, gives one estimate of the throttle that would hold
m·g: F = throttle / (u1 / m·g)^(1/exponent), u1/(m·g) = (1 + z̈/g) / (cosφ·cosθ). The
median over a still hover is robust to the odd gust or mocap glitch.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt

from gcs.vehicles._frames import ThrustMap

__all__ = ["HoverCalibration", "ThrustMap", "estimate_hover_throttle"]

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class HoverCalibration:
    """The result.

    Attributes:
        hover_throttle: The estimate (median), normalised thrust that holds m·g.
        spread: Interquartile range of the per-sample estimates (a noisy hover shows here).
        samples: Samples used (those with a sane throttle and tilt).
    """

    hover_throttle: float
    spread: float
    samples: int


def estimate_hover_throttle(
    throttle: npt.ArrayLike,
    accel_z: npt.ArrayLike,
    phi: npt.ArrayLike,
    theta: npt.ArrayLike,
    *,
    gravity: float = 9.8,
    exponent: float = 1.0,
) -> HoverCalibration:
    """Estimates the hover throttle from a hover.

    Args:
        throttle: Normalised thrust sent, one per sample, 0…1.
        accel_z: Vertical acceleration at each sample, m/s^2 (z up; for example the
            second difference of the mocap height, low-passed).
        phi: Roll at each sample, rad.
        theta: Pitch at each sample, rad.
        gravity: g, m/s^2.
        exponent: The thrust curve's exponent (:class:`ThrustMap`).

    Raises:
        ValueError: Fewer than 10 usable samples.
    """
    thr = np.asarray(throttle, dtype=np.float64)
    az = np.asarray(accel_z, dtype=np.float64)
    tilt = np.cos(np.asarray(phi, dtype=np.float64)) * np.cos(np.asarray(theta, dtype=np.float64))
    ratio = (1.0 + az / gravity) / np.where(tilt > 0.5, tilt, np.nan)
    ok = np.isfinite(thr) & np.isfinite(ratio) & (thr > 0.02) & (thr < 0.98) & (ratio > 0.2)
    if int(ok.sum()) < 10:
        raise ValueError(
            f"hover calibration needs at least 10 samples of a still, level hover, "
            f"got {int(ok.sum())}"
        )
    each = thr[ok] / ratio[ok] ** (1.0 / exponent)
    q1, median, q3 = np.percentile(each, [25, 50, 75])
    return HoverCalibration(float(median), float(q3 - q1), int(ok.sum()))
