"""The vehicle's health from what its autopilot says, reduced to what an operator reads.

Pure functions of the message fields (hand-checkable in tests), and one small state
machine (:class:`EstimatorWatch`) that turns a change of the estimator's level into an event.

The estimator. ArduPilot sends EKF_STATUS_REPORT: a bitmap of the EKF's good outputs
(``EKF_ATTITUDE`` = 1 … ``EKF_UNINITIALIZED`` = 1024, ``EKF_GPS_GLITCHING`` = 32768) and
four "variances" that are in fact the square roots of the innovation test ratios, so 1.0
is where measurements start being rejected; Copter's EKF failsafe (``FS_EKF_THRESH``,
0.8) acts when two of the velocity, position and compass ones pass 0.8. PX4 sends
ESTIMATOR_STATUS: EKF2's solution-status bitmap (``ESTIMATOR_ATTITUDE`` = 1 …
``ESTIMATOR_GPS_GLITCH`` = 1024, ``ESTIMATOR_ACCEL_ERROR`` = 2048) and the innovation test
ratios themselves, which the MAVLink spec reads as: below 0.5 normal, above 1.0 a
measurement rejected. Both reduce to ``ok``, ``degraded`` (worth a look, flyable) or
``bad`` (no arming), with a one-line reason that names the flag or the field.

A mocap lab flies without GPS: an estimator with attitude and height but no horizontal
position (neither ``*_POS_HORIZ_REL`` nor ``_ABS``; ArduPilot then also sets
``EKF_CONST_POS_MODE``) is ``ok`` for the attitude setpoints the controller sends, unless
the controller takes the vehicle's own pose as its mocap (``needs_position``). PX4 sets
``ESTIMATOR_CONST_POS_MODE`` also while at rest with a good position: that flag alone
means nothing here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

from gcs.vehicles._events import LinkEvent

__all__ = [
    "DEGRADED_RATIO",
    "ESTIMATOR_STALE_S",
    "REJECTED_RATIO",
    "EstimatorHealth",
    "EstimatorWatch",
    "HealthLevel",
    "VehicleHealth",
    "ekf_status_health",
    "estimator_status_health",
    "gps_fix_name",
    "rc_state",
    "rssi_pct",
    "severity_name",
    "stale_estimator",
    "vehicle_health",
    "vision_state",
]

HealthLevel = Literal["ok", "degraded", "bad"]

# EKF_STATUS_FLAGS (ArduPilot) and ESTIMATOR_STATUS_FLAGS (PX4): the same low bits.
ATTITUDE = 1
VELOCITY_HORIZ = 2
VELOCITY_VERT = 4
POS_HORIZ_REL = 8
POS_HORIZ_ABS = 16
POS_VERT_ABS = 32
CONST_POS_MODE = 128
EKF_UNINITIALIZED = 1024
EKF_GPS_GLITCHING = 32768
ESTIMATOR_GPS_GLITCH = 1024
ESTIMATOR_ACCEL_ERROR = 2048

DEGRADED_RATIO = 0.5  # innovation test ratio (PX4) or its root (ArduPilot): worth a look
REJECTED_RATIO = 1.0  # at and above: the filter rejects that sensor's measurements
AP_FS_EKF_THRESH = 0.8  # ArduCopter's FS_EKF_THRESH default: two above it is its failsafe

# MAV_SYS_STATUS_SENSOR bits (SYS_STATUS onboard_control_sensors_*).
SENSOR_VISION_POSITION = 128
SENSOR_RC_RECEIVER = 65536

_SEVERITIES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
_FIXES = ("no GPS", "no fix", "2D", "3D", "DGPS", "RTK float", "RTK fixed", "static", "PPP")


@dataclasses.dataclass(frozen=True)
class EstimatorHealth:
    """The autopilot's estimator, reduced.

    Attributes:
        level: ``ok``, ``degraded`` or ``bad`` (bad: no arming).
        reason: One line naming the flag or field behind the level ("" when all is well).
        flags: The bitmap as sent.
    """

    level: HealthLevel
    reason: str
    flags: int


def _flag_problems(
    flags: int, prefix: str, *, needs_position: bool
) -> tuple[list[str], list[str], list[str]]:
    """Bad, degraded and informational lines from the flags both firmwares share."""
    bad: list[str] = []
    degraded: list[str] = []
    notes: list[str] = []
    if not flags & ATTITUDE:
        bad.append(f"{prefix}_ATTITUDE not set (no attitude estimate)")
    if not flags & VELOCITY_VERT:
        degraded.append(f"{prefix}_VELOCITY_VERT not set (no vertical velocity)")
    if not flags & POS_VERT_ABS:
        degraded.append(f"{prefix}_POS_VERT_ABS not set (no height)")
    # Not CONST_POS_MODE alone: PX4 (1.15+) sets it also while the vehicle is at rest,
    # with a good GPS position (flags 1023 from SIH on the ground, measured).
    if not flags & (POS_HORIZ_REL | POS_HORIZ_ABS):
        what = (
            f"{prefix}_CONST_POS_MODE (no horizontal position aiding)"
            if flags & CONST_POS_MODE
            else f"{prefix}_POS_HORIZ_REL and _ABS not set (no horizontal position)"
        )
        if needs_position:
            bad.append(f"{what}, and its pose is the mocap")
        else:
            notes.append(f"{what}: attitude flight only")
    return bad, degraded, notes


def _ratio_problems(ratios: dict[str, float], *, what: str) -> tuple[list[str], list[str]]:
    bad: list[str] = []
    degraded: list[str] = []
    for name, value in ratios.items():
        if math.isnan(value):  # not reported
            continue
        if value >= REJECTED_RATIO:
            bad.append(f"{name} {value:.2f} >= {REJECTED_RATIO:g} ({what} rejected)")
        elif value >= DEGRADED_RATIO:
            degraded.append(f"{name} {value:.2f} >= {DEGRADED_RATIO:g}")
    return bad, degraded


MAX_REASON_CHARS = 200  # the status message's strings stay short


def _reduce(flags: int, bad: list[str], degraded: list[str], notes: list[str]) -> EstimatorHealth:
    level: HealthLevel = "bad" if bad else ("degraded" if degraded else "ok")
    reason = "; ".join(bad or degraded or notes)
    if len(reason) > MAX_REASON_CHARS:
        reason = reason[: MAX_REASON_CHARS - 1] + "…"
    return EstimatorHealth(level, reason, flags)


def ekf_status_health(
    flags: int,
    velocity_variance: float,
    pos_horiz_variance: float,
    pos_vert_variance: float,
    compass_variance: float,
    *,
    needs_position: bool = False,
) -> EstimatorHealth:
    """ArduPilot's EKF_STATUS_REPORT, reduced.

    Bad: ``EKF_UNINITIALIZED``, no ``EKF_ATTITUDE``, a flags word of 0 (no EKF runs), a
    variance at or above 1.0, or two of velocity, horizontal position and compass above
    0.8 (Copter's own EKF failsafe). Degraded: ``EKF_GPS_GLITCHING``, no vertical velocity
    or height, a variance at or above 0.5.

    Args:
        flags: EKF_STATUS_FLAGS bitmap.
        velocity_variance: Velocity test ratio's root (1.0: rejected).
        pos_horiz_variance: Horizontal position's.
        pos_vert_variance: Height's.
        compass_variance: Compass's (largest axis).
        needs_position: The controller flies on the vehicle's own pose.
    """
    if flags == 0:
        return EstimatorHealth("bad", "EKF flags 0 (no EKF running)", flags)
    bad, degraded, notes = _flag_problems(flags, "EKF", needs_position=needs_position)
    if flags & EKF_UNINITIALIZED:
        bad.insert(0, "EKF_UNINITIALIZED (the EKF has not started)")
    if flags & EKF_GPS_GLITCHING:
        degraded.append("EKF_GPS_GLITCHING (GPS disagrees with the EKF)")
    ratios = {
        "velocity_variance": float(velocity_variance),
        "pos_horiz_variance": float(pos_horiz_variance),
        "pos_vert_variance": float(pos_vert_variance),
        "compass_variance": float(compass_variance),
    }
    r_bad, r_degraded = _ratio_problems(ratios, what="measurements")
    over = [
        n
        for n in ("velocity_variance", "pos_horiz_variance", "compass_variance")
        if not math.isnan(ratios[n]) and AP_FS_EKF_THRESH < ratios[n] < REJECTED_RATIO
    ]
    if len(over) >= 2:
        r_bad.append(f"{' and '.join(over)} above {AP_FS_EKF_THRESH:g} (Copter's EKF failsafe)")
        r_degraded = [line for line in r_degraded if line.split()[0] not in over]
    return _reduce(flags, bad + r_bad, degraded + r_degraded, notes)


def estimator_status_health(
    flags: int,
    vel_ratio: float,
    pos_horiz_ratio: float,
    pos_vert_ratio: float,
    mag_ratio: float,
    *,
    needs_position: bool = False,
) -> EstimatorHealth:
    """PX4's ESTIMATOR_STATUS, reduced.

    Bad: no ``ESTIMATOR_ATTITUDE``, ``ESTIMATOR_ACCEL_ERROR``, a test ratio at or above 1.0.
    Degraded: ``ESTIMATOR_GPS_GLITCH``, no vertical velocity or height, a ratio at or
    above 0.5.

    Args:
        flags: ESTIMATOR_STATUS_FLAGS bitmap (EKF2's solution status).
        vel_ratio: Velocity innovation test ratio (1.0: rejected).
        pos_horiz_ratio: Horizontal position's.
        pos_vert_ratio: Vertical position's.
        mag_ratio: Magnetometer's (heading).
        needs_position: The controller flies on the vehicle's own pose.
    """
    bad, degraded, notes = _flag_problems(flags, "ESTIMATOR", needs_position=needs_position)
    if flags & ESTIMATOR_ACCEL_ERROR:
        bad.append("ESTIMATOR_ACCEL_ERROR (accelerometer data inconsistent)")
    if flags & ESTIMATOR_GPS_GLITCH:
        degraded.append("ESTIMATOR_GPS_GLITCH (GPS disagrees with the EKF)")
    ratios = {
        "vel_ratio": float(vel_ratio),
        "pos_horiz_ratio": float(pos_horiz_ratio),
        "pos_vert_ratio": float(pos_vert_ratio),
        "mag_ratio": float(mag_ratio),
    }
    r_bad, r_degraded = _ratio_problems(ratios, what="measurements")
    return _reduce(flags, bad + r_bad, degraded + r_degraded, notes)


ESTIMATOR_STALE_S = 5.0  # asked for at 2 Hz: ten reports missed is a stream that stopped


def stale_estimator(
    health: EstimatorHealth | None, age_s: float, *, message: str
) -> EstimatorHealth | None:
    """The last reduction, aged: a report older than :data:`ESTIMATOR_STALE_S` is no
    longer ``ok`` but ``degraded`` (nothing says the estimator is still good); a ``bad``
    one stays bad.

    Args:
        health: The last reduction, or None.
        age_s: Seconds since that report arrived.
        message: The report's message name, for the reason.
    """
    if health is None or age_s <= ESTIMATOR_STALE_S or health.level == "bad":
        return health
    return EstimatorHealth(
        "degraded",
        f"no {message} for over {ESTIMATOR_STALE_S:g} s (the last said {health.level})",
        health.flags,
    )


class EstimatorWatch:
    """The estimator's level over time: an event on each change.

    A change to ``bad`` raises the fault ``estimator_bad``; leaving ``bad`` clears it; any
    other change is the info event ``estimator``.
    """

    def __init__(self) -> None:
        self.health: EstimatorHealth | None = None

    def update(self, health: EstimatorHealth | None) -> list[LinkEvent]:
        """Takes the latest reduction (None: none yet); returns the events of a change."""
        if health is None:
            return []
        before = self.health
        self.health = health
        if before is not None and (before.level, before.reason) == (health.level, health.reason):
            return []
        was_bad = before is not None and before.level == "bad"
        if health.level == "bad" and not was_bad:
            return [_estimator_event("fault", "estimator_bad", health)]
        if health.level != "bad" and was_bad:
            return [
                _estimator_event("clear", "estimator_bad", health),
                _estimator_event("info", "estimator", health),
            ]
        return [_estimator_event("info", "estimator", health)]

    def arm_refusal(self) -> str | None:
        """Why the estimator forbids arming, in one line, or None."""
        h = self.health
        if h is None or h.level != "bad":
            return None
        return f"arm: the autopilot's estimator is bad: {h.reason}"


def _estimator_event(kind: Any, name: str, health: EstimatorHealth) -> LinkEvent:
    detail = f"estimator {health.level}" + (f": {health.reason}" if health.reason else "")
    return LinkEvent(
        kind, name, detail, {"level": health.level, "reason": health.reason, "flags": health.flags}
    )


def rc_state(present: int, enabled: int, health: int) -> str | None:
    """The RC receiver from SYS_STATUS's sensor bits: ``ok``, ``lost`` or None (none fitted,
    or not reported)."""
    if not present & SENSOR_RC_RECEIVER:
        return None
    if not enabled & SENSOR_RC_RECEIVER:
        return None
    return "ok" if health & SENSOR_RC_RECEIVER else "lost"


def vision_state(present: int, enabled: int, health: int) -> str | None:
    """External vision (mocap fed to the autopilot) from SYS_STATUS's sensor bits:
    ``fused``, ``unhealthy`` or None (not used)."""
    if not (present & SENSOR_VISION_POSITION and enabled & SENSOR_VISION_POSITION):
        return None
    return "fused" if health & SENSOR_VISION_POSITION else "unhealthy"


def rssi_pct(rssi: int, *, full: int = 254) -> int | None:
    """RC_CHANNELS ``rssi`` as a percentage, or None (unknown: 255, or above ``full``).

    MAVLink's scale is 0-254, which ArduPilot sends; PX4 sends its receiver's percentage
    (0-100) as it is (``full=100``).
    """
    if not 0 <= rssi <= full:
        return None
    return round(100 * rssi / full)


def gps_fix_name(fix_type: int) -> str:
    """GPS_RAW_INT ``fix_type`` (GPS_FIX_TYPE) by name."""
    return _FIXES[fix_type] if 0 <= fix_type < len(_FIXES) else f"fix type {fix_type}"


def severity_name(severity: int) -> str:
    """STATUSTEXT ``severity`` (MAV_SEVERITY, 0 emergency … 7 debug) by name."""
    return _SEVERITIES[severity] if 0 <= severity < len(_SEVERITIES) else str(severity)


BATTERY_STATUS_FRESH_NS = 5_000_000_000  # older than this, SYS_STATUS's figures are used


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleHealth:
    """What the vehicle says of its health, for the status message (None: not reported).

    Attributes:
        battery_current_a: The pack's current, A (BATTERY_STATUS, else SYS_STATUS).
        battery_remaining_pct: Its charge left as the autopilot estimates it, %.
        estimator: The estimator's level: ``ok``, ``degraded`` or ``bad``.
        estimator_reason: The flag or field behind that level, one line.
        rc: The RC receiver (SYS_STATUS): ``ok`` or ``lost``.
        rc_rssi_pct: RC_CHANNELS signal strength, %.
        gps_fix: GPS_RAW_INT's fix type by name (``no GPS``, ``3D``, ``RTK fixed`` …).
        gps_satellites: Satellites it sees.
        vision: External vision (SYS_STATUS): ``fused`` or ``unhealthy``.
    """

    battery_current_a: float | None = None
    battery_remaining_pct: int | None = None
    estimator: HealthLevel | None = None
    estimator_reason: str = ""
    rc: str | None = None
    rc_rssi_pct: int | None = None
    gps_fix: str | None = None
    gps_satellites: int | None = None
    vision: str | None = None


def vehicle_health(
    *,
    now_ns: int,
    sys_status: dict[str, int],
    battery_status: dict[str, int],
    estimator: EstimatorHealth | None,
    rc_rssi: int | None,
    gps: tuple[int, int] | None,
    rssi_full: int = 254,
) -> VehicleHealth:
    """The health snapshot from the last messages (the fields of ``VehicleView``)."""
    fresh = bool(battery_status) and now_ns - battery_status["ns"] < BATTERY_STATUS_FRESH_NS
    current_ca, remaining = -1, -1
    if fresh:
        current_ca, remaining = battery_status["current_ca"], battery_status["remaining"]
    if current_ca < 0:
        current_ca = sys_status.get("current_ca", -1)
    if remaining < 0:
        remaining = sys_status.get("remaining", -1)
    bits = [sys_status.get(k, 0) for k in ("present", "enabled", "health")]
    return VehicleHealth(
        battery_current_a=None if current_ca < 0 else current_ca / 100.0,
        battery_remaining_pct=None if not 0 <= remaining <= 100 else remaining,
        estimator=None if estimator is None else estimator.level,
        estimator_reason="" if estimator is None else estimator.reason,
        rc=rc_state(*bits),
        rc_rssi_pct=None if rc_rssi is None else rssi_pct(rc_rssi, full=rssi_full),
        gps_fix=None if gps is None else gps_fix_name(gps[0]),
        gps_satellites=None if gps is None or gps[1] == 255 else gps[1],
        vision=vision_state(*bits),
    )
