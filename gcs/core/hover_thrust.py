"""Online hover-thrust estimation: a one-state Kalman filter on the hover throttle.

The same filter as PX4's hover thrust estimator (``mc_hover_thrust_estimator``): the
state is the normalised throttle F that holds m·g, modelled as a slow random walk, and
each tick's vertical acceleration measures it through the force balance

    z̈ = g · (c · (T / F)^e − 1),    c = cos φ · cos θ,

where T is the throttle sent, e the thrust curve's exponent (1 for the linear map most
autopilots apply) and z points up. The measurement is non-linear in F, so the update
linearises it (an extended Kalman filter of one state):

    H = ∂z̈/∂F = −e · g · c · (T/F)^e / F,   S = H²·P + R,   K = P·H / S.

As PX4's does, it gates each innovation at ``gate`` standard deviations, learns the
measurement noise R from the residuals, and, when the innovations stay one-sided while
gated out (the truth moved, for example a payload was picked up), inflates P so that it
relearns. The estimate is clamped to [lo, hi] and to ``max_change`` of where it started,
so a bad stretch of data can never ask for a throttle far from the one the operator gave.

On the ground, the vertical acceleration is zero whatever the throttle below hover, so it
says only that the throttle sent does not lift the vehicle: F ≥ T·c^(1/e).
:meth:`HoverThrustEstimator.fuse_on_ground` applies that one-sided bound, which lets a
vehicle whose given hover throttle is too low still leave the ground.

:class:`VerticalAcceleration` gives the acceleration from the estimator's vertical
velocity (a difference, low-passed) and passes the throttle through the same filters, so
that the two stay matched in time.

Pure: no I/O, no clock; every call takes its ``dt``.
"""

from __future__ import annotations

import dataclasses
import math

from gcs.core._validate import check_range

__all__ = ["HoverThrustConfig", "HoverThrustEstimator", "VerticalAcceleration"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class HoverThrustConfig:
    """Tuning of the hover-thrust filter (PX4's ``HTE_*`` parameters, in our units).

    Attributes:
        initial_std: Standard deviation of the given hover throttle, throttle units
            (PX4 ``HTE_HT_ERR_INIT``: 0.1).
        process_std: Random-walk rate of the true hover throttle, throttle/√s (battery
            sag, payload).
        accel_std: Starting standard deviation of the acceleration noise, m/s^2; it is
            then learned from the residuals within [accel_std_min, accel_std_max].
        accel_std_min: Smallest learned acceleration noise, m/s^2.
        accel_std_max: Largest learned acceleration noise, m/s^2.
        noise_time_constant_s: Time constant of that learning, s.
        gate: Innovation gate, standard deviations (PX4 ``HTE_ACC_GATE``: 3).
        lo: Lowest estimate, throttle.
        hi: Highest estimate, throttle.
        max_change: Largest departure from the starting hover throttle, as a fraction
            of it (0.3: ±30 %).
        max_tilt_rad: Above this tilt no sample is fused (cos φ cos θ gets small and the
            model's drag-free balance poor), rad.
        valid_std: The estimate counts as converged below this standard deviation.
    """

    initial_std: float = 0.1
    process_std: float = 0.005
    accel_std: float = 1.0
    accel_std_min: float = 0.1
    accel_std_max: float = 20.0
    noise_time_constant_s: float = 2.0
    gate: float = 3.0
    lo: float = 0.05
    hi: float = 0.95
    max_change: float = 0.3
    max_tilt_rad: float = 0.6
    valid_std: float = 0.01

    def __post_init__(self) -> None:
        check_range("hover thrust", "initial_std", self.initial_std, lo=1e-4, hi=1.0)
        check_range("hover thrust", "process_std", self.process_std, lo=0.0, hi=1.0)
        check_range("hover thrust", "accel_std_min", self.accel_std_min, lo=1e-3, hi=100.0)
        check_range(
            "hover thrust", "accel_std_max", self.accel_std_max, lo=self.accel_std_min, hi=100.0
        )
        check_range(
            "hover thrust",
            "accel_std",
            self.accel_std,
            lo=self.accel_std_min,
            hi=self.accel_std_max,
            unit="m/s^2",
        )
        check_range(
            "hover thrust", "noise_time_constant_s", self.noise_time_constant_s, lo=0.01, hi=600.0
        )
        check_range("hover thrust", "gate", self.gate, lo=1.0, hi=100.0)
        check_range("hover thrust", "lo", self.lo, lo=0.01, hi=0.99)
        check_range("hover thrust", "hi", self.hi, lo=self.lo, hi=0.99, lo_open=True)
        check_range("hover thrust", "max_change", self.max_change, lo=0.0, hi=1.0)
        check_range("hover thrust", "max_tilt_rad", self.max_tilt_rad, lo=0.05, hi=1.2)
        check_range("hover thrust", "valid_std", self.valid_std, lo=1e-5, hi=1.0)


class HoverThrustEstimator:
    """The hover throttle of one vehicle, learned in flight.

    Args:
        hover_throttle: The starting estimate (the operator's ``--hover-throttle``).
        gravity: g, m/s^2.
        exponent: The thrust curve's exponent e.
        config: Tuning.
    """

    def __init__(
        self,
        hover_throttle: float,
        *,
        gravity: float = 9.8,
        exponent: float = 1.0,
        config: HoverThrustConfig | None = None,
    ) -> None:
        self.config = config or HoverThrustConfig()
        check_range("hover thrust", "gravity", gravity, lo=0.0, hi=100.0, lo_open=True)
        check_range("hover thrust", "exponent", exponent, lo=0.5, hi=3.0)
        self.gravity = float(gravity)
        self.exponent = float(exponent)
        self.reset(hover_throttle)

    def reset(self, hover_throttle: float) -> None:
        """Starts again from ``hover_throttle`` with the initial uncertainty."""
        c = self.config
        check_range("hover thrust", "hover_throttle", hover_throttle, lo=c.lo, hi=c.hi)
        self.start = float(hover_throttle)
        self._lo = max(c.lo, self.start * (1.0 - c.max_change))
        self._hi = min(c.hi, self.start * (1.0 + c.max_change))
        self.hover_throttle = self.start
        self.variance = c.initial_std**2
        self.accel_variance = c.accel_std**2
        self.innovation = 0.0
        self.test_ratio = 0.0
        self._ratio_lpf = 0.0
        self._residual_lpf = 0.0
        self.fused = 0
        self.rejected = 0

    # ---- what it knows ----------------------------------------------------------------
    @property
    def std(self) -> float:
        """Standard deviation of the estimate, throttle units."""
        return math.sqrt(self.variance)

    @property
    def valid(self) -> bool:
        """Whether the estimate has converged (its standard deviation is small)."""
        return self.fused > 0 and self.std < self.config.valid_std

    @property
    def bounds(self) -> tuple[float, float]:
        """The interval the estimate is kept in, throttle units."""
        return (self._lo, self._hi)

    def predicted_accel(self, throttle: float, tilt: float) -> float:
        """z̈ (m/s^2, up) that ``throttle`` gives at tilt factor ``tilt`` = cos φ cos θ."""
        ratio = max(throttle, 0.0) / self.hover_throttle
        return self.gravity * (tilt * float(ratio**self.exponent) - 1.0)

    # ---- the filter ----------------------------------------------------------------------
    def predict(self, dt: float) -> None:
        """Time update over ``dt`` (s): the hover throttle may have drifted."""
        if math.isfinite(dt) and dt > 0.0:
            self.variance = min(self.variance + self.config.process_std**2 * dt, 1.0)

    def _usable(self, throttle: float, tilt: float) -> bool:
        c = self.config
        return (
            math.isfinite(throttle)
            and math.isfinite(tilt)
            and 0.01 < throttle < 1.0
            and math.cos(c.max_tilt_rad) <= tilt <= 1.0
        )

    def fuse(self, accel_z: float, throttle: float, tilt: float, dt: float) -> bool:
        """Measurement update from one airborne sample; returns whether it was fused.

        Args:
            accel_z: Vertical acceleration, m/s^2, z up.
            throttle: Normalised throttle sent (matched in time with ``accel_z``).
            tilt: cos φ · cos θ at the same time.
            dt: Time since the last sample, s (the noise learning's step).
        """
        if not (math.isfinite(accel_z) and self._usable(throttle, tilt)):
            return False
        if not (math.isfinite(dt) and dt > 0.0):
            return False
        c = self.config
        g, e, f = self.gravity, self.exponent, self.hover_throttle
        ratio_e = (throttle / f) ** e
        h = -e * g * tilt * ratio_e / f
        innov = accel_z - g * (tilt * ratio_e - 1.0)
        s = h * h * self.variance + self.accel_variance
        test = innov * innov / (c.gate * c.gate * s)
        self.innovation, self.test_ratio = innov, test
        alpha = dt / (1.0 + dt)  # 1 s low-pass of the signed test ratio
        self._ratio_lpf += alpha * (math.copysign(test, innov) - self._ratio_lpf)
        if test > 1.0:
            self.rejected += 1
            if abs(self._ratio_lpf) > 0.2:
                # One-sided for a second: the truth moved, so trust the data again.
                self.variance = min(self.variance + 100.0 * c.process_std**2 * dt, 1.0)
            self._learn_noise(innov, h, dt)
            return False
        k = self.variance * h / s
        self.hover_throttle = min(max(f + k * innov, self._lo), self._hi)
        self.variance = max((1.0 - k * h) * self.variance, 1e-12)
        residual = accel_z - self.predicted_accel(throttle, tilt)
        self._learn_noise(residual, h, dt)
        self.fused += 1
        return True

    def fuse_on_ground(self, throttle: float, tilt: float) -> bool:
        """Update from a sample on the ground, where the throttle sent does not lift the
        vehicle: raises the estimate towards T·c^(1/e) if it is below it, else keeps it.
        Returns whether it changed anything."""
        if not self._usable(throttle, tilt):
            return False
        floor = throttle * tilt ** (1.0 / self.exponent)
        if floor <= self.hover_throttle:
            return False
        g, e, f = self.gravity, self.exponent, self.hover_throttle
        ratio_e = (throttle / f) ** e
        h = -e * g * tilt * ratio_e / f
        innov = 0.0 - g * (tilt * ratio_e - 1.0)  # it should accelerate; it does not
        s = h * h * self.variance + self.accel_variance
        k = self.variance * h / s
        self.hover_throttle = min(max(f + k * innov, self._lo), min(floor, self._hi))
        self.variance = max((1.0 - k * h) * self.variance, 1e-12)
        self.fused += 1
        return True

    def _learn_noise(self, residual: float, h: float, dt: float) -> None:
        c = self.config
        alpha = dt / (c.noise_time_constant_s + dt)
        unbiased = residual - self._residual_lpf
        self._residual_lpf += alpha * (residual - self._residual_lpf)
        target = unbiased * unbiased + h * h * self.variance
        var = (1.0 - alpha) * self.accel_variance + alpha * target
        self.accel_variance = min(max(var, c.accel_std_min**2), c.accel_std_max**2)


class VerticalAcceleration:
    """Vertical acceleration from a vertical-velocity stream, with the throttle matched.

    The acceleration is the velocity's difference through a first-order low-pass at
    ``cutoff_hz``. The throttle passes through the same low-pass, and also through one at
    ``velocity_cutoff_hz`` (the velocity estimator's own), so that both carry the same lag.

    Args:
        dt: Sample period, s.
        cutoff_hz: Low-pass of the acceleration (and of the throttle), Hz.
        velocity_cutoff_hz: The velocity estimator's low-pass, Hz (0: none).
    """

    def __init__(self, *, dt: float, cutoff_hz: float = 2.0, velocity_cutoff_hz: float = 10.0):
        check_range("vertical accel", "dt", dt, lo=0.0, hi=1.0, lo_open=True, unit="s")
        check_range(
            "vertical accel", "cutoff_hz", cutoff_hz, lo=0.0, hi=1000.0, lo_open=True, unit="Hz"
        )
        check_range("vertical accel", "velocity_cutoff_hz", velocity_cutoff_hz, lo=0.0, hi=1000.0)
        self.dt = float(dt)
        self._a = _alpha(dt, cutoff_hz)
        self._a_vel = 1.0 if velocity_cutoff_hz == 0.0 else _alpha(dt, velocity_cutoff_hz)
        self.reset()

    def reset(self) -> None:
        """Forgets the history (the next sample starts the filters)."""
        self._vz: float | None = None
        self.accel = 0.0
        self.throttle = 0.0
        self._thr_vel = 0.0

    def update(self, vz: float, throttle: float) -> tuple[float, float] | None:
        """Takes this tick's vertical velocity (m/s, up) and the throttle that acted over
        it; returns (acceleration m/s^2, matched throttle), or None while starting."""
        if not (math.isfinite(vz) and math.isfinite(throttle)):
            return None
        if self._vz is None:
            self._vz = vz
            self.accel = 0.0
            self.throttle = self._thr_vel = throttle
            return None
        raw = (vz - self._vz) / self.dt
        self._vz = vz
        self.accel += self._a * (raw - self.accel)
        self._thr_vel += self._a_vel * (throttle - self._thr_vel)
        self.throttle += self._a * (self._thr_vel - self.throttle)
        return self.accel, self.throttle


def _alpha(dt: float, cutoff_hz: float) -> float:
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))
