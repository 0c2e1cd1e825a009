"""What one SET_ATTITUDE_TARGET carries: the thrust calibration, the command signs, the target.

The frame conversions themselves are pure core math (:mod:`gcs.core.frames`); this module
adds what belongs to a vehicle: its thrust curve (:class:`ThrustMap`), its roll and pitch
command frame (:class:`AttitudeSigns`) and the clamps applied at the wire
(:func:`attitude_target`).
"""

from __future__ import annotations

import dataclasses
import math

from gcs.core._validate import check_range
from gcs.core.frames import Quat, euler_enu_to_ned, euler_to_quat, wrap_angle

__all__ = ["YAW_LEAD_MAX", "AttitudeSigns", "ThrustMap", "attitude_target", "yaw_setpoint"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class AttitudeSigns:
    """Per-vehicle signs of the roll and pitch commands (docs/paper.md, erratum 2).

    The controller works in the physical frame (a positive φd rolls toward −y). An
    autopilot whose command frame is mirrored gets the sign flipped here, at its boundary,
    never in the controller.

    Attributes:
        roll: +1 (normal) or −1 (mirrored roll command).
        pitch: +1 (normal) or −1 (mirrored pitch command).
    """

    roll: int = 1
    pitch: int = 1

    def __post_init__(self) -> None:
        for name in ("roll", "pitch"):
            if getattr(self, name) not in (1, -1):
                raise ValueError(
                    f"attitude sign {name} must be 1 or -1, got {getattr(self, name)!r}"
                )

    @classmethod
    def named(cls, name: str) -> AttitudeSigns:
        """``normal`` or ``mirrored`` (both roll and pitch flipped, as the paper's autopilot)."""
        if name == "normal":
            return cls()
        if name == "mirrored":
            return cls(roll=-1, pitch=-1)
        raise ValueError(f"attitude sign must be normal or mirrored, got {name!r}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ThrustMap:
    """Newtons to the autopilot's normalised thrust, 0…1, through a per-vehicle calibration.

    The model is u1 / (m·g) = (throttle / hover_throttle) ** exponent: exponent 1 is the
    linear map most autopilots apply after their own thrust linearisation, 2 is the raw
    rotor law (thrust ∝ speed², speed ∝ throttle).

    Attributes:
        weight: m·g, N (the thrust that holds a hover).
        hover_throttle: The normalised thrust that holds m·g, (0, 1).
        exponent: Curve exponent, [0.5, 3].
        throttle_min: Lowest throttle sent while flying, [0, 1].
        throttle_max: Highest throttle sent, [0, 1].
    """

    weight: float = 0.5 * 9.8
    hover_throttle: float = 0.5
    exponent: float = 1.0
    throttle_min: float = 0.0
    throttle_max: float = 1.0

    def __post_init__(self) -> None:
        check_range("thrust", "weight", self.weight, lo=0.0, hi=1000.0, lo_open=True, unit="N")
        check_range("thrust", "hover_throttle", self.hover_throttle, lo=0.05, hi=0.95, unit="")
        check_range("thrust", "exponent", self.exponent, lo=0.5, hi=3.0, unit="")
        check_range("thrust", "throttle_min", self.throttle_min, lo=0.0, hi=1.0, unit="")
        check_range("thrust", "throttle_max", self.throttle_max, lo=0.0, hi=1.0, unit="")
        if self.throttle_min >= self.throttle_max:
            raise ValueError(
                f"thrust throttle_min {self.throttle_min:g} must be below "
                f"throttle_max {self.throttle_max:g}"
            )

    def to_throttle(self, thrust: float) -> float:
        """Thrust u1 (N) to normalised throttle, clamped; a non-finite thrust gives hover."""
        if not math.isfinite(thrust):
            thrust = self.weight
        ratio = max(thrust, 0.0) / self.weight
        throttle = self.hover_throttle * float(ratio ** (1.0 / self.exponent))
        return float(min(max(throttle, self.throttle_min), self.throttle_max))

    def to_newtons(self, throttle: float) -> float:
        """Normalised throttle to thrust u1, N (the inverse, for emulators and logs)."""
        if not math.isfinite(throttle):
            return 0.0
        throttle = min(max(throttle, 0.0), 1.0)
        return self.weight * float((throttle / self.hover_throttle) ** self.exponent)


def attitude_target(
    phi_d: float,
    theta_d: float,
    yaw_sp: float,
    thrust: float,
    *,
    thrust_map: ThrustMap,
    signs: AttitudeSigns,
    tilt_max: float,
) -> tuple[Quat, float, bool]:
    """What one SET_ATTITUDE_TARGET carries, from the controller's command.

    Args:
        phi_d: Desired roll φd (ENU/FLU, physical frame), rad.
        theta_d: Desired pitch θd, rad.
        yaw_sp: Yaw setpoint ψ (ENU), rad.
        thrust: u1, N.
        thrust_map: The vehicle's thrust calibration.
        signs: The autopilot's roll and pitch command signs.
        tilt_max: Largest |φd| and |θd| sent, rad.

    Returns:
        The NED/FRD quaternion (w, x, y, z), the normalised thrust, and whether anything had
        to be replaced or clamped (a non-finite input, or a tilt beyond ``tilt_max``).
    """
    fixed = False
    values = []
    for v in (phi_d, theta_d, yaw_sp):
        if not math.isfinite(v):
            fixed = True
            v = 0.0
        values.append(v)
    phi, theta, psi = values
    if abs(phi) > tilt_max or abs(theta) > tilt_max:
        fixed = True
        phi = min(max(phi, -tilt_max), tilt_max)
        theta = min(max(theta, -tilt_max), tilt_max)
    if not math.isfinite(thrust):
        fixed = True
    roll, pitch, yaw = euler_enu_to_ned(signs.roll * phi, signs.pitch * theta, psi)
    q = euler_to_quat(roll, pitch, yaw)
    return q, thrust_map.to_throttle(thrust), fixed


YAW_LEAD_MAX = 0.35  # rad: how far the yaw setpoint may run ahead of the measured yaw


def yaw_setpoint(
    yaw_sp: float, rate: float, dt: float, psi: float, *, lead_max: float = YAW_LEAD_MAX
) -> float:
    """The next yaw setpoint: the controller's yaw-rate command integrated, but never more
    than ``lead_max`` (rad) from the measured yaw ``psi``.

    The paper's autopilot takes a yaw rate; PX4 and ArduPilot take a yaw angle, so the rate
    is integrated here. Unbounded, that integral winds up while the autopilot's yaw loop
    lags (PX4 SIH, a 90 degree turn at the circle's start: the yaw then swung +-0.8 rad for
    the whole circle, and the roll and pitch commands with it). The bound caps the
    autopilot's yaw rate at its yaw gain times ``lead_max`` (PX4's MC_YAW_P 2.8: ~1 rad/s).

    Args:
        yaw_sp: The last yaw setpoint, rad (ENU).
        rate: The yaw-rate command, rad/s (a non-finite one holds the setpoint).
        dt: The tick, s.
        psi: The measured yaw, rad (ENU); non-finite: no bound.
        lead_max: Largest |setpoint - psi|, rad.
    """
    nxt = yaw_sp + rate * dt if math.isfinite(rate) else yaw_sp
    if not math.isfinite(psi):
        return wrap_angle(nxt)
    lead = min(max(wrap_angle(nxt - psi), -lead_max), lead_max)
    return wrap_angle(psi + lead)
