"""System identification in the paper's model structure (eqs 12 and 13), from flown data.

Pure math on arrays: a caller (``gcs identify``) reads a flight log and hands over, per
tick, the measured pose and the command sent.

Attitude (eq 13 form, per axis): an output-error least-squares fit. For each candidate
delay d (whole ticks) the continuous model φ̈ = −2ζωn φ̇ − ωn² φ + Kωn² φd(t − dT) is
discretised exactly under the zero-order hold of the command, simulated from the
measured start over the whole record, and (ωn, ζ, K) minimise the squared difference
to the measured angle (``scipy.optimize.least_squares``, started from an ARX fit). The
delay with the least residual wins, and is then refined to a fraction of a tick (a fourth
parameter: the command of tick k acts that fraction of a tick late, discretised exactly
by the modified z-transform), since over a real link the command lands at some phase of
the vehicle's own tick and a whole-tick model would put the rest into ωn and ζ.
Simulating, rather than regressing on measured past angles (ARX), keeps mocap noise out
of the regressors, where it would bias the damping. In closed loop the command depends
on past noise only, so the fit stays consistent.

The residual is high-passed (second-order Butterworth at ``HIGHPASS_HZ``, below the
manoeuvre's lowest sweep, 0.5 Hz) before it is squared: a real autopilot holds its own
attitude estimate, not the mocap's, and that estimate's slow drift (PX4 SIH: a roll offset
wandering 0.01–0.05 rad over a flight) is not the response to the command. Unfiltered,
the fit bent the model to explain the drift (PX4 SIH: DC gain 0.29, damping 0.25, R²
0.56); high-passed, the same log gives DC gain 0.84, damping 0.81, R² 0.95, and the
coefficients hold still as the corner moves from 0.2 to 0.5 Hz. The filter is linear and
time-invariant, so it commutes with the model: it weights frequencies, it does not bias
the fit. ``r2`` is then the R² of the high-passed angle.

Translation (eq 12 form, per axis): ẍ = G·k·(thrust direction)x − D·ẋ + B with
k = u1/(m g), by linear least squares on Savitzky–Golay derivatives of the measured
position (the same filter on both sides keeps the relation linear and unbiased).

Thrust map (MAVLink vehicles, when the log gives the normalised thrust T sent): the
vertical row of eq 11 with the autopilot's thrust curve, z̈ = g·CφCθ·(T/F)^E − Dz·ż − g
(thrust u1 = m g·(T/F)^E, the form of :class:`gcs.vehicles.calibration.ThrustMap`), for
the hover throttle F, the exponent E and the drag Dz, by nonlinear least squares on the
same Savitzky–Golay derivatives of the measured height (the drive term through the same
filter). The mass drops out: only g enters.

Confidence intervals are 95 % (±1.96 σ) from the Jacobian at the optimum with the
residual variance; for translation the variance is inflated by the filter length, since
smoothed residuals are correlated. Both assume the model structure is right.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from gcs.core.vehicle_model import (
    MAX_DELAY_TICKS,
    AttitudeAxis,
    ThrustCurve,
    TranslationAxis,
    VehicleModel,
)

__all__ = [
    "HIGHPASS_HZ",
    "AxisFit",
    "FlightData",
    "Identification",
    "fit_attitude",
    "fit_thrust_map",
    "fit_translation",
    "identify",
    "predict_attitude",
    "simulate_attitude",
]

FloatArray = npt.NDArray[np.float64]
Z95: Final = 1.959964
SAVGOL_WINDOW: Final = 31  # ticks: 0.26 s at 120 Hz, short beside the 0.5 Hz sweeps
MIN_TICKS: Final = 240  # two seconds at 120 Hz: less holds too little of a response
_BOUNDS: Final = (200.0, 10.0, 5.0)  # largest wn (rad/s), zeta, dc_gain the fit returns
HIGHPASS_HZ: Final = 0.3  # Hz: the attitude residual's high-pass corner (0: none)


@dataclasses.dataclass(frozen=True)
class FlightData:
    """What identification reads of a flight, one row per tick.

    Attributes:
        dt: Tick, s.
        pose: Measured pose x, y, z (m), φ, θ, ψ (rad), shape (N, 6).
        valid: Whether each pose was measured (False: a dropout), shape (N,).
        command: Command sent at each tick: φd, θd (rad), yaw rate, u1 (N), u4, (N, 5).
        hover_thrust: m g of the vehicle, N (k = u1 / (m g) in eq 12).
        throttle: Normalised thrust sent at each tick, 0…1, shape (N,), for a MAVLink
            vehicle (its thrust map is then fitted); None for the sim plant.
        gravity: g, m/s².
    """

    dt: float
    pose: FloatArray
    valid: npt.NDArray[np.bool_]
    command: FloatArray
    hover_thrust: float
    throttle: FloatArray | None = None
    gravity: float = 9.8

    def __post_init__(self) -> None:
        n = self.pose.shape[0]
        if self.pose.shape != (n, 6) or self.command.shape[0] != n or self.valid.shape != (n,):
            raise ValueError("flight data: pose (N, 6), valid (N,) and command (N, 5) must agree")
        if n < MIN_TICKS:
            raise ValueError(
                f"flight data: need at least {MIN_TICKS} ticks ({MIN_TICKS * self.dt:.1f} s) "
                f"of flight, got {n}"
            )
        if int(np.count_nonzero(self.valid)) < MIN_TICKS:
            raise ValueError("flight data: too few valid mocap samples")
        if self.throttle is not None and self.throttle.shape != (n,):
            raise ValueError("flight data: throttle must be (N,), one per tick")


@dataclasses.dataclass(frozen=True)
class AxisFit:
    """One axis' fitted coefficients.

    Attributes:
        values: Coefficient by name.
        ci95: Half-width of each coefficient's 95 % confidence interval (same units).
        r2: Coefficient of determination of the fit on its own data.
        samples: Samples fitted.
    """

    values: dict[str, float]
    ci95: dict[str, float]
    r2: float
    samples: int


@dataclasses.dataclass(frozen=True)
class Identification:
    """The fitted model and each axis' statistics."""

    model: VehicleModel
    roll: AxisFit
    pitch: AxisFit
    x: AxisFit
    y: AxisFit
    thrust_map: AxisFit | None = None
    """hover_throttle, exponent, drag (1/s) and weight_n; None without a throttle."""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: ``attitude.roll`` → wn, zeta, dc_gain, delay_ticks, r2, ci95 …;
        ``thrust_map`` → hover_throttle, exponent, drag, weight_n … (or None)."""

        def axis(fit: AxisFit) -> dict[str, Any]:
            return {**fit.values, "r2": fit.r2, "ci95": fit.ci95, "samples": fit.samples}

        return {
            "attitude": {"roll": axis(self.roll), "pitch": axis(self.pitch)},
            "translation": {"x": axis(self.x), "y": axis(self.y)},
            "thrust_map": None if self.thrust_map is None else axis(self.thrust_map),
        }


def _discrete(
    axis: AttitudeAxis, dt: float, lag: float = 0.0
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Exact zero-order-hold discretisation of one eq 13 axis with a command late by
    ``lag`` of a tick (0 ≤ lag < 1) beyond its whole ticks: (Ad 2×2, B0, B1), the state
    x[k+1] = Ad x[k] + B0 u[k] + B1 u[k−1] (the modified z-transform)."""
    from scipy import linalg  # SciPy loads when a fit runs, not with the core

    damping, stiffness, gain = axis.eq13
    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 0] = -stiffness
    m[1, 1] = -damping
    m[1, 2] = gain
    whole = linalg.expm(m * dt)
    if lag <= 0.0:
        return whole[:2, :2], whole[:2, 2], np.zeros(2)
    late = linalg.expm(m * (1.0 - lag) * dt)  # u[k] acts over the tick's last (1 − lag)
    early = linalg.expm(m * lag * dt)  # u[k − 1] over its first lag, then propagates
    return whole[:2, :2], late[:2, 2], late[:2, :2] @ early[:2, 2]


def simulate_attitude(
    axis: AttitudeAxis,
    command: FloatArray,
    dt: float,
    *,
    start: tuple[float, float],
    lag: float = 0.0,
) -> FloatArray:
    """The angle of one eq 13 axis under ``command`` (rad, held per tick), from the state
    ``start`` = (angle, rate); before the record the delayed command is 0 (level).
    ``lag`` (ticks, [0, 1)) delays the command by that fraction of a tick more."""
    from scipy import signal

    n = command.shape[0]
    d = axis.delay_ticks
    u = np.zeros(n)
    u[d:] = command[: n - d] if d else command
    ad, b0, b1 = _discrete(axis, dt, lag)
    tr = ad[0, 0] + ad[1, 1]
    det = ad[0, 0] * ad[1, 1] - ad[0, 1] * ad[1, 0]

    def taps(bd: FloatArray) -> tuple[float, float]:
        return float(bd[0]), float(ad[0, 1] * bd[1] - ad[1, 1] * bd[0])

    (p1, p2), (q1, q2) = taps(b0), taps(b1)
    b = np.array([0.0, p1, p2 + q1, q2])
    a = np.array([1.0, -tr, det])
    forced = signal.lfilter(b, a, u)
    x0 = np.array(start)
    y0 = x0[0]
    y1 = (ad @ x0)[0]
    free = np.empty(n)
    free[0] = y0
    if n > 1:
        free[1] = y1
    if n > 2:
        zi = signal.lfiltic([1.0], a, [y1, y0])
        free[2:] = signal.lfilter([1.0], a, np.zeros(n - 2), zi=zi)[0]
    out: FloatArray = forced + free
    return out


def _highpass(highpass_hz: float, dt: float) -> Any:
    """The residual's filter: a function of an array (identity for a corner of 0)."""
    if not highpass_hz > 0.0:
        return lambda r: r
    if not highpass_hz < 0.25 / dt:
        raise ValueError(f"highpass must be in [0, {0.25 / dt:g}) Hz, got {highpass_hz:g}")
    from scipy import signal

    sos = signal.butter(2, highpass_hz, "highpass", fs=1.0 / dt, output="sos")
    return lambda r: signal.sosfilt(sos, r)


def _r2(measured: FloatArray, predicted: FloatArray) -> float:
    resid = measured - predicted
    total = float(np.sum((measured - measured.mean()) ** 2))
    return 1.0 - float(np.sum(resid**2)) / total if total > 0.0 else 0.0


def _arx_guess(y: FloatArray, u: FloatArray, dt: float, d: int) -> tuple[float, float, float]:
    """(ωn, ζ, K) from an ARX(2, 2) regression; the paper's roll values if it fails."""
    k = np.arange(max(2, d + 2), y.size - 1)
    x = np.column_stack((y[k], y[k - 1], u[k - d], u[k - 1 - d]))
    coef, *_ = np.linalg.lstsq(x, y[k + 1], rcond=None)
    a1, a2, b1, b2 = (float(c) for c in coef)
    fallback = (20.0, 1.0, 0.7)
    poles = np.roots([1.0, -a1, -a2]).astype(complex)
    if np.any(np.abs(poles) >= 1.0) or np.any(np.abs(poles) < 1e-6):
        return fallback
    s = np.log(poles) / dt
    wn2 = float(np.real(s[0] * s[1]))
    if wn2 <= 0.0:
        return fallback
    wn = math.sqrt(wn2)
    zeta = float(-np.real(s[0] + s[1])) / (2.0 * wn)
    gain = (b1 + b2) / (1.0 - a1 - a2)
    if not (0.0 < zeta < 10.0 and 0.0 < gain < 5.0 and wn < 200.0):
        return fallback
    return wn, zeta, gain


def _start(y: FloatArray, dt: float) -> tuple[float, float]:
    head = y[:5]
    rate = float(np.polyfit(np.arange(head.size) * dt, head, 1)[0]) if head.size > 1 else 0.0
    return float(y[0]), rate


def _bounded_axis(wn_zeta_gain: FloatArray, delay_ticks: int) -> AttitudeAxis | None:
    """The axis of an optimiser's (ωn rad/s, ζ, K), each held under its bound, or None
    where the axis refuses them (the residual then says "far off")."""
    wn, zeta, gain = wn_zeta_gain
    try:
        return AttitudeAxis(
            wn=float(min(wn, _BOUNDS[0])),
            zeta=float(min(zeta, _BOUNDS[1])),
            dc_gain=float(min(gain, _BOUNDS[2])),
            delay_ticks=delay_ticks,
        )
    except ValueError:
        return None


def fit_attitude(
    angle: FloatArray,
    command: FloatArray,
    dt: float,
    *,
    valid: npt.NDArray[np.bool_] | None = None,
    max_delay: int = 12,
    highpass_hz: float = HIGHPASS_HZ,
    fractional_delay: bool = True,
) -> tuple[AttitudeAxis, AxisFit]:
    """Fits one eq 13 axis to a measured angle and its command (rad, one per tick).

    Args:
        angle: Measured angle, rad.
        command: Commanded angle sent at each tick, rad.
        dt: Tick, s.
        valid: Which angles were measured (dropouts are left out of the residual).
        max_delay: Largest delay tried, ticks.
        highpass_hz: Corner of the residual's high-pass, Hz (0: none; see the module).
        fractional_delay: Refine the whole-tick delay to a fraction of a tick (False:
            whole ticks only, as before; ``gcs bench identify`` compares the two).

    Returns:
        The axis and its statistics (values wn, zeta, dc_gain, delay_ticks).
    """
    from scipy import optimize

    y = np.asarray(angle, dtype=np.float64)
    u = np.asarray(command, dtype=np.float64)
    mask = np.ones(y.size, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    max_delay = min(max_delay, MAX_DELAY_TICKS)
    hp = _highpass(highpass_hz, dt)
    start = _start(y, dt)
    best: tuple[float, int, Any] | None = None
    for d in range(max_delay + 1):
        guess = np.log(np.array(_arx_guess(y, u, dt, d)))

        def resid(p: FloatArray, d: int = d) -> FloatArray:
            axis = _bounded_axis(np.exp(np.clip(p, -20.0, 5.0)), d)
            if axis is None:
                return np.full(int(mask.sum()), 1e3)
            r: FloatArray = hp(simulate_attitude(axis, u, dt, start=start) - y)[mask]
            return r

        if best is not None:  # the neighbour delay's optimum may be the better start
            warm = best[2].x
            if float(np.sum(resid(warm) ** 2)) < float(np.sum(resid(guess) ** 2)):
                guess = warm
        sol = optimize.least_squares(resid, guess, method="lm", x_scale=1.0)
        cost = float(sol.cost)
        if best is None or cost < best[0]:
            best = (cost, d, sol)
    assert best is not None
    cost, d, sol = best
    # The whole-tick delay found, refined to a fraction of a tick: over a real link the
    # command lands at some phase of the vehicle's own tick (and its pose comes back late
    # by a part of one). A whole-tick model absorbs the rest into ωn and ζ (the emulator
    # over UDP: ωn 10 % and ζ 9 % high at 1 tick, within 1 % at 0.6).
    n = int(mask.sum())

    def resid4(p: FloatArray) -> FloatArray:
        total = float(np.clip(p[3], 0.0, max_delay + 0.999))
        whole = math.floor(total)
        axis = _bounded_axis(np.exp(p[:3]), whole)
        if axis is None:
            return np.full(n, 1e3)
        sim = simulate_attitude(axis, u, dt, start=start, lag=total - whole)
        r: FloatArray = hp(sim - y)[mask]
        return r

    fine = None
    hi = max_delay + 0.999
    for d0 in (d, d - 0.5, d + 0.5) if fractional_delay else ():
        if not 0.0 <= d0 <= hi:
            continue
        lo4 = np.array([-20.0, -20.0, -20.0, 0.0])
        hi4 = np.array([*np.log(_BOUNDS), hi])
        s4 = optimize.least_squares(
            resid4,
            np.clip(np.array([*sol.x, d0]), lo4 + 1e-9, hi4 - 1e-9),
            bounds=(lo4, hi4),
            x_scale=1.0,
        )
        if fine is None or s4.cost < fine.cost:
            fine = s4
    if fine is None:  # whole ticks only: the integer search's optimum, its delay held
        fine = optimize.OptimizeResult(
            x=np.array([*sol.x, float(d)]),
            cost=sol.cost,
            jac=np.column_stack((sol.jac, np.zeros(sol.jac.shape[0]))),
        )
    # Clipped as the residual clipped them: an optimum past a bound sits on it.
    wn, zeta, gain = (float(min(v, b)) for v, b in zip(np.exp(fine.x[:3]), _BOUNDS, strict=True))
    total = float(fine.x[3])
    d = min(round(total), max_delay)
    axis = AttitudeAxis(wn=wn, zeta=zeta, dc_gain=gain, delay_ticks=d)
    sigma2 = 2.0 * float(fine.cost) / max(n - 4, 1)
    jac = fine.jac if fractional_delay else fine.jac[:, :3]
    try:
        cov = sigma2 * np.linalg.inv(jac.T @ jac)
        half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        half = np.full(jac.shape[1], math.inf)
    if not fractional_delay:
        half = np.append(half, 0.0)
    # Log parameters: a small interval in log p is p·(that) in p.
    ci = {"wn": wn * half[0], "zeta": zeta * half[1], "dc_gain": gain * half[2]}
    whole = math.floor(min(total, hi))
    fitted = dataclasses.replace(axis, delay_ticks=whole)
    r2 = _r2(
        hp(y)[mask], hp(simulate_attitude(fitted, u, dt, start=start, lag=total - whole))[mask]
    )
    values = {"wn": wn, "zeta": zeta, "dc_gain": gain, "delay_ticks": d, "delay_fit_ticks": total}
    ci95 = {**ci, "delay_ticks": 0.0, "delay_fit_ticks": float(half[3])}
    return axis, AxisFit(values=values, ci95=ci95, r2=r2, samples=n)


def predict_attitude(
    axis: AttitudeAxis,
    angle: FloatArray,
    command: FloatArray,
    dt: float,
    *,
    valid: npt.NDArray[np.bool_] | None = None,
    highpass_hz: float = HIGHPASS_HZ,
) -> float:
    """R² of ``axis`` simulated under another flight's commands against its angles (both
    high-passed at ``highpass_hz``, as the fit)."""
    y = np.asarray(angle, dtype=np.float64)
    mask = np.ones(y.size, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    pred = simulate_attitude(axis, np.asarray(command, dtype=np.float64), dt, start=_start(y, dt))
    hp = _highpass(highpass_hz, dt)
    return _r2(hp(y)[mask], hp(pred)[mask])


def _fill_dropouts(values: FloatArray, valid: npt.NDArray[np.bool_]) -> FloatArray:
    if bool(np.all(valid)):
        return values
    idx = np.arange(values.shape[0])
    out = values.copy()
    for j in range(values.shape[1]):
        out[:, j] = np.interp(idx, idx[valid], values[valid, j])
    return out


def fit_translation(data: FlightData) -> tuple[TranslationAxis, TranslationAxis, AxisFit, AxisFit]:
    """Fits eq 12's x and y rows; returns the two axes and their statistics."""
    from scipy import signal

    pose = _fill_dropouts(data.pose, data.valid)
    dt = data.dt
    window = min(SAVGOL_WINDOW, (pose.shape[0] // 2) * 2 - 1)
    phi, theta, psi = pose[:, 3], pose[:, 4], pose[:, 5]
    k = data.command[:, 3] / data.hover_thrust
    cph, sph, sth = np.cos(phi), np.sin(phi), np.sin(theta)
    cps, sps = np.cos(psi), np.sin(psi)
    directions = (cph * sth * cps + sph * sps, cph * sth * sps - sph * cps)
    axes: list[TranslationAxis] = []
    fits: list[AxisFit] = []
    edge = window  # the filter's ends are one-sided: leave them out
    for j, direction in enumerate(directions):
        v = signal.savgol_filter(pose[:, j], window, 3, deriv=1, delta=dt)
        a = signal.savgol_filter(pose[:, j], window, 3, deriv=2, delta=dt)
        drive = signal.savgol_filter(k * direction, window, 3)
        x = np.column_stack((drive, -v, np.ones_like(v)))[edge:-edge]
        target = a[edge:-edge]
        coef, *_ = np.linalg.lstsq(x, target, rcond=None)
        resid = target - x @ coef
        n = target.size
        sigma2 = float(resid @ resid) / max(n - 3, 1) * window  # correlated residuals
        try:
            half = Z95 * np.sqrt(np.clip(np.diag(sigma2 * np.linalg.inv(x.T @ x)), 0.0, None))
        except np.linalg.LinAlgError:
            half = np.full(3, math.inf)
        gain, drag, bias = (float(c) for c in coef)
        names = ("gain", "drag", "bias")
        axes.append(
            TranslationAxis(
                gain=min(max(gain, 1e-6), 100.0), drag=min(max(drag, 0.0), 50.0), bias=bias
            )
        )
        fits.append(
            AxisFit(
                values=dict(zip(names, (gain, drag, bias), strict=True)),
                ci95=dict(zip(names, (float(h) for h in half), strict=True)),
                r2=_r2(target, x @ coef),
                samples=n,
            )
        )
    return axes[0], axes[1], fits[0], fits[1]


def fit_thrust_map(data: FlightData, *, exponent: float | None = 1.0) -> AxisFit:
    """Fits the vertical row with the thrust curve (see the module) to a flight whose
    ``throttle`` is known; values hover_throttle, exponent, drag (1/s) and weight_n (N,
    not fitted: the thrust is weight_n·(T/hover_throttle)^exponent).

    Args:
        data: The flight.
        exponent: The curve's exponent, held fixed (default 1: the autopilot linearises
            its thrust); None fits it too. A flight near hover spans too little throttle
            for it: the ident manoeuvre on the emulator (throttle 0.42–0.49, true 1) gave
            0.57–0.77 ± 0.13, while F held to 0.1 %.

    Raises:
        ValueError: The data has no throttle, or it never moves off one value.
    """
    from scipy import optimize, signal

    if data.throttle is None:
        raise ValueError("thrust map: the flight data has no throttle (a MAVLink log has)")
    pose = _fill_dropouts(data.pose, data.valid)
    dt, g = data.dt, data.gravity
    window = min(SAVGOL_WINDOW, (pose.shape[0] // 2) * 2 - 1)
    thr = np.clip(np.asarray(data.throttle, dtype=np.float64), 1e-4, 1.0)
    if float(np.ptp(thr)) < 1e-6:
        raise ValueError("thrust map: the throttle never moved; fit needs a varying thrust")
    tilt = np.cos(pose[:, 3]) * np.cos(pose[:, 4])
    v = signal.savgol_filter(pose[:, 2], window, 3, deriv=1, delta=dt)
    a = signal.savgol_filter(pose[:, 2], window, 3, deriv=2, delta=dt)
    edge = window
    target = (a + g)[edge:-edge]
    vz = v[edge:-edge]

    fixed = exponent is not None

    def model(p: FloatArray) -> FloatArray:
        f, d = math.exp(p[0]), p[-1]
        e = exponent if exponent is not None else p[1]
        drive = signal.savgol_filter(g * tilt * (thr / f) ** e, window, 3)[edge:-edge]
        out: FloatArray = drive - d * vz
        return out

    def resid(p: FloatArray) -> FloatArray:
        r: FloatArray = model(p) - target
        return r

    # Start: a linear fit of the thrust ratio against the throttle (E = 1).
    ratio = (target + 0.0) / np.maximum(g * tilt[edge:-edge], 1e-3)
    slope, intercept = np.polyfit(thr[edge:-edge], ratio, 1)
    f0 = float(np.clip((1.0 - intercept) / slope if slope > 0 else np.median(thr), 0.05, 0.95))
    lo, hi = [math.log(0.01), 0.2, 0.0], [0.0, 5.0, 50.0]
    start = [math.log(f0), 1.0, 0.5]
    if fixed:
        lo, hi, start = lo[::2], hi[::2], start[::2]
    sol = optimize.least_squares(resid, np.array(start), bounds=(lo, hi))
    f, d = math.exp(float(sol.x[0])), float(sol.x[-1])
    e = float(exponent) if exponent is not None else float(sol.x[1])
    n = target.size
    k = sol.x.size
    sigma2 = 2.0 * float(sol.cost) / max(n - k, 1) * window  # correlated residuals
    try:
        half = Z95 * np.sqrt(np.clip(np.diag(sigma2 * np.linalg.inv(sol.jac.T @ sol.jac)), 0, None))
    except np.linalg.LinAlgError:
        half = np.full(k, math.inf)
    if fixed:
        half = np.array([half[0], 0.0, half[1]])
    return AxisFit(
        values={"hover_throttle": f, "exponent": e, "drag": d, "weight_n": data.hover_thrust},
        ci95={
            "hover_throttle": f * float(half[0]),
            "exponent": float(half[1]),
            "drag": float(half[2]),
            "weight_n": 0.0,
        },
        r2=_r2(target, model(sol.x)),
        samples=n,
    )


def identify(
    data: FlightData,
    *,
    max_delay: int = 12,
    highpass_hz: float = HIGHPASS_HZ,
    thrust_exponent: float | None = 1.0,
    fractional_delay: bool = True,
) -> Identification:
    """Fits the whole model (eq 13 roll and pitch, eq 12 x and y, and the thrust map when
    the data has the throttle: ``thrust_exponent`` as :func:`fit_thrust_map`'s) to one
    flight."""
    roll, roll_fit = fit_attitude(
        data.pose[:, 3],
        data.command[:, 0],
        data.dt,
        valid=data.valid,
        max_delay=max_delay,
        highpass_hz=highpass_hz,
        fractional_delay=fractional_delay,
    )
    pitch, pitch_fit = fit_attitude(
        data.pose[:, 4],
        data.command[:, 1],
        data.dt,
        valid=data.valid,
        max_delay=max_delay,
        highpass_hz=highpass_hz,
        fractional_delay=fractional_delay,
    )
    x, y, x_fit, y_fit = fit_translation(data)
    thrust = fit_thrust_map(data, exponent=thrust_exponent) if data.throttle is not None else None
    curve = None
    if thrust is not None:
        t = thrust.values
        curve = ThrustCurve(
            hover_throttle=min(max(t["hover_throttle"], 0.05), 0.95),
            exponent=min(max(t["exponent"], 0.5), 3.0),
        )
    model = VehicleModel(roll=roll, pitch=pitch, x=x, y=y, thrust=curve)
    return Identification(
        model=model, roll=roll_fit, pitch=pitch_fit, x=x_fit, y=y_fit, thrust_map=thrust
    )
