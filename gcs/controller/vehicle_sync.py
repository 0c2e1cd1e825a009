"""Keeping the controller in step with a real vehicle (pure: snapshots in, decisions out).

A MAVLink vehicle has a mind of its own: it may already be armed and flying when the
controller starts (a restart), it arms and disarms on its own schedule, and its thrust
calibration is only known roughly. Three small state machines, each driven by the node
once a tick with what the link last heard, decide what to do about it:

* :class:`Takeover`: at start, before any setpoint goes out. A vehicle found armed and
  airborne in its attitude mode is adopted (HOVER where it is) once its pose is fresh; if
  no fresh pose comes within ``pose_wait_s``, nothing is sent and a fault says so. One
  found in its autopilot's own setpoint-loss failsafe (PX4's offboard-loss Hold: the last
  controller's stream stopped) is adopted the same way and the attitude mode asked for
  again. A disarmed vehicle is released to the normal flow; one armed on the ground is
  disarmed.
* :class:`ArmedWatch`: our armed state against the vehicle's heartbeat. A mismatch that
  outlasts ``grace_s`` (an arm or disarm in flight takes an ack and a 1 Hz heartbeat) is a
  fault until it clears.
* :class:`HoverThrustLearner`: the online hover-thrust estimate
  (:mod:`gcs.core.hover_thrust`) fed with the throttle actually sent and the vertical
  acceleration measured, only while flying clear of the ground; its changes are logged.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from gcs.core import layout
from gcs.core.hover_thrust import HoverThrustConfig, HoverThrustEstimator, VerticalAcceleration

__all__ = [
    "ArmedWatch",
    "HoverThrustLearner",
    "Start",
    "Takeover",
    "VehicleSnapshot",
]

FloatArray = npt.NDArray[np.float64]
MAV_LANDED_STATE_ON_GROUND = 1
AIRBORNE_HEIGHT_M = 0.1  # without a landed state: this far above the floor counts as flying
LOG_STEP = 0.005  # a change of the learned hover throttle this large is logged
STILL_VZ = 0.3  # m/s: faster than this vertically, no sample is fused


class VehicleSnapshot(Protocol):
    """What the link last heard from the vehicle (:class:`gcs.vehicles.mavlink.VehicleState`)."""

    @property
    def heartbeat_age_s(self) -> float | None: ...
    @property
    def armed(self) -> bool | None: ...
    @property
    def in_attitude_mode(self) -> bool: ...
    @property
    def landed_state(self) -> int | None: ...
    @property
    def in_loss_failsafe(self) -> bool: ...


def landed(vehicle: VehicleSnapshot) -> bool | None:
    """The vehicle's own landed state: True on the ground, False in the air, None unknown."""
    state = vehicle.landed_state
    if state is None or state == 0:  # 0: MAV_LANDED_STATE_UNDEFINED
        return None
    return state == MAV_LANDED_STATE_ON_GROUND


class Start(enum.StrEnum):
    """What :class:`Takeover` decided this tick."""

    WAIT = "wait"  # send nothing yet
    RELEASE = "release"  # the vehicle is disarmed: normal flow, setpoints on
    ADOPT = "adopt"  # armed and flying in our mode, pose fresh: take over in HOVER
    RECLAIM = "reclaim"  # the same, but in its own setpoint-loss failsafe: also ask the mode
    DISARM = "disarm"  # armed on the ground: disarm it, then the normal flow
    FAIL = "fail"  # armed and flying, but no fresh pose in time: send nothing, fault (once)
    FOREIGN = "foreign"  # armed in another mode: someone else flies it, send nothing (once)


@dataclasses.dataclass
class Takeover:
    """The start-up decision about a vehicle that may already be flying.

    Args:
        pose_wait_s: How long an armed, airborne vehicle may go without a fresh pose
            before the takeover gives up (and raises its fault), s.
    """

    pose_wait_s: float = 2.0
    done: bool = False
    _armed_since: float | None = None
    _told: set[Start] = dataclasses.field(default_factory=set)

    def decide(
        self, now_s: float, vehicle: VehicleSnapshot, *, pose_fresh: bool, height_m: float
    ) -> Start:
        """This tick's decision.

        Args:
            now_s: Time, s (any monotonic origin).
            vehicle: What the link last heard.
            pose_fresh: Whether the pose (and the estimate built on it) is fresh.
            height_m: The estimate's height above the fence's floor, m.
        """
        if self.done:
            return Start.RELEASE
        age = vehicle.heartbeat_age_s
        if vehicle.armed is None or age is None or age > 3.0:
            return Start.WAIT  # never heard, or not lately: a flying vehicle gets no thrust 0
        if not vehicle.armed:
            self.done = True
            return Start.RELEASE
        # PX4 leaves OFFBOARD when our stream stops (COM_OF_LOSS_T, then Hold): a vehicle
        # in that failsafe was ours, and PX4 hands it back once setpoints stream again.
        reclaim = not vehicle.in_attitude_mode and vehicle.in_loss_failsafe
        if not vehicle.in_attitude_mode and not reclaim:
            return self._once(Start.FOREIGN)
        on_ground = landed(vehicle)
        flying = (not on_ground) if on_ground is not None else height_m > AIRBORNE_HEIGHT_M
        if not flying:
            self.done = True
            return Start.DISARM
        if self._armed_since is None:
            self._armed_since = now_s
        if pose_fresh and math.isfinite(height_m):
            self.done = True
            return Start.RECLAIM if reclaim else Start.ADOPT
        if now_s - self._armed_since >= self.pose_wait_s:
            return self._once(Start.FAIL)
        return Start.WAIT

    def _once(self, what: Start) -> Start:
        if what in self._told:
            return Start.WAIT
        self._told.add(what)
        return what


@dataclasses.dataclass
class ArmedWatch:
    """Our armed state against the vehicle's heartbeat.

    Args:
        grace_s: How long the two may differ before it is a fault, s (an arm or a disarm
            takes its COMMAND_ACK and then up to one 1 Hz heartbeat to show).
    """

    grace_s: float = 3.0
    active: bool = False
    _since: float | None = None

    def update(
        self, now_s: float, *, ours: bool, vehicle: bool | None, fresh: bool
    ) -> Literal["raise", "clear"] | None:
        """Returns ``raise`` or ``clear`` on the edges of the mismatch fault.

        Args:
            now_s: Time, s.
            ours: Whether our flight state counts as armed.
            vehicle: The heartbeat's armed flag (None: never heard).
            fresh: Whether that heartbeat is recent (a lost link is its own fault).
        """
        differ = fresh and vehicle is not None and vehicle != ours
        if not differ:
            self._since = None
            if self.active:
                self.active = False
                return "clear"
            return None
        if self._since is None:
            self._since = now_s
        if not self.active and now_s - self._since >= self.grace_s:
            self.active = True
            return "raise"
        return None


class HoverThrustLearner:
    """The online hover-throttle estimate as the node runs it.

    Args:
        hover_throttle: The starting value (``--hover-throttle``).
        dt: Tick, s.
        gravity: g, m/s^2.
        exponent: The thrust map's exponent.
        velocity_cutoff_hz: The velocity estimator's low-pass, Hz.
        drag_per_mass: Vertical drag over mass, Kftz/m, 1/s: the measured acceleration
            is corrected by it, so a climb does not read as a heavier vehicle.
        config: The filter's tuning.
    """

    def __init__(
        self,
        hover_throttle: float,
        *,
        dt: float,
        gravity: float,
        exponent: float = 1.0,
        velocity_cutoff_hz: float = 10.0,
        drag_per_mass: float = 0.0,
        config: HoverThrustConfig | None = None,
    ) -> None:
        self.filter = HoverThrustEstimator(
            hover_throttle, gravity=gravity, exponent=exponent, config=config
        )
        self.accel = VerticalAcceleration(dt=dt, velocity_cutoff_hz=velocity_cutoff_hz)
        self.dt = dt
        self.drag_per_mass = drag_per_mass
        self._logged = hover_throttle
        self._converged_told = False

    @property
    def hover_throttle(self) -> float:
        """The current estimate, throttle."""
        return self.filter.hover_throttle

    def restart(self, hover_throttle: float) -> None:
        """Starts again from ``hover_throttle`` (a takeover at the thrust the vehicle flies)."""
        lo, hi = self.filter.config.lo, self.filter.config.hi
        value = min(max(hover_throttle, lo), hi)
        self.filter.reset(value)
        self.accel.reset()
        self._logged = value
        self._converged_told = False

    def step(
        self,
        estimate: FloatArray,
        throttle: float,
        *,
        flying: bool,
        height_m: float,
        vehicle_in_air: bool | None,
    ) -> str | None:
        """One tick: ``throttle`` is what was sent last tick (it acted until this pose).

        Args:
            estimate: The state estimate (layout STATE).
            throttle: Normalised throttle sent, 0…1.
            flying: Whether the motors are ours and the vehicle should be flying.
            height_m: Height above the ground, m.
            vehicle_in_air: The vehicle's own landed state, inverted (None: unknown); kept
                for the log, not fused: on the ground it cannot be trusted (see below).

        Returns:
            A one-line note worth logging (converged, or moved by ``LOG_STEP``), or None.
        """
        if not flying:
            self.accel.reset()
            return None
        tilt = math.cos(estimate[layout.PHI]) * math.cos(estimate[layout.THETA])
        pair = self.accel.update(float(estimate[layout.VZ]), throttle)
        self.filter.predict(self.dt)
        if height_m < 0.02:
            # Touching the ground says nothing we can trust: a vehicle still spooling up
            # passes no thrust on, whatever its landed state says, and fusing the bound
            # there ran the estimate up to its limit on the emulator (the throttle sent
            # grows while the vehicle waits, and the estimate chased it).
            self.accel.reset()
        elif pair is not None and height_m > 0.05 and abs(estimate[layout.VZ]) < STILL_VZ:
            # Near still only: in a climb the thrust-to-acceleration lag and the rotors'
            # inflow (not modelled beyond Kftz·ż) bias it: +5 % in a 1 m/s climb, measured.
            accel = pair[0] + self.drag_per_mass * float(estimate[layout.VZ])
            self.filter.fuse(accel, pair[1], tilt, self.dt)
        return self._note()

    def _note(self) -> str | None:
        f = self.filter
        if f.valid and not self._converged_told:
            self._converged_told = True
            self._logged = f.hover_throttle
            return f"hover throttle {f.hover_throttle:.4f} (±{f.std:.4f}), learned in flight"
        if abs(f.hover_throttle - self._logged) >= LOG_STEP:
            self._logged = f.hover_throttle
            return f"hover throttle now {f.hover_throttle:.4f} (±{f.std:.4f})"
        return None
