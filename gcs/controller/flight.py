"""The flight state machine and the reference it flies (pure: no I/O, no clock).

``DISARMED → ARMED → TAKEOFF → HOVER ⇄ TRACKING → LANDING → DISARMED``, and ``ESTOP`` from
anywhere. Every change of reference is a smooth leg (:class:`Transition`) from the
reference being flown, so no command ever asks for a jump: starting a trajectory first
flies an approach leg to its start point *and speed*; holding, or reaching a trajectory's
end, flies a stop leg to rest.

A real vehicle is not the sim plant, and three rules make the machine follow it
(:class:`VehicleReport`, passed to :meth:`Flight.update`):

* **A takeoff that knows the vehicle.** An autopilot spools its motors up before it flies
  (ArduPilot: its 2 s arming delay, then ``MOT_SPOOL_TIME``), so a climb reference that
  started at the command would run away from a vehicle still on the ground. With
  ``wait_for_liftoff`` the reference first asks for ``LIFTOFF_PULL_M`` above the ground,
  rising slowly from there, and the climb leg starts, from the vehicle's own height and
  climb rate, once the vehicle says it is in the air (its landed state), or has risen
  ``LIFTOFF_RISE_M``, or after ``LIFTOFF_TIMEOUT_S``.
* **Armed means the vehicle is armed.** After touchdown the motors go to zero thrust (which
  ArduPilot's landing detector and PX4's auto-disarm both need), and LANDING ends in
  DISARMED only when the vehicle's heartbeat says disarmed.
* **Adopt, never drop.** :meth:`Flight.adopt` takes over a vehicle found armed and flying:
  HOVER at the pose it has, after a stop leg from the speed it has.

**Height above the ground, not above an origin.** A vehicle's own estimator puts its origin
where it settled at boot (PX4 SIH: the ground at z = -0.55 m on one boot, -0.16 m on the
next), and a mocap frame's origin need not be on the floor. So nothing here takes z = 0 of
the pose's frame for the ground. "On the ground" is the vehicle's own landed state
(EXTENDED_SYS_STATE), or, without one, within 0.2 m of the configured floor
(:attr:`FlightLimits.floor_z`). The ground's height (:attr:`Flight.ground_z`) is recorded at
arming; the takeoff height and the fence's z limits are heights above it, and the landing
descends to it. x and y stay in the pose's frame.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np
import numpy.typing as npt

from gcs.core import layout
from gcs.core._validate import check_range
from gcs.core.trajectories import Trajectory, Transition, check_feasibility

__all__ = ["Flight", "FlightLimits", "FlightState", "Refused", "VehicleReport", "is_closed"]

FloatArray = npt.NDArray[np.float64]
LIFTOFF_PULL_M = 0.05  # what the reference asks above the ground while the vehicle spools
LIFTOFF_PULL_SPEED = 0.1  # and how fast that rises (mean, m/s) until it has left the ground
LIFTOFF_RISE_M = 0.02  # a rise that counts as having left the ground, m
LIFTOFF_CLIMB_MS = 0.1  # or a climb rate, m/s
LIFTOFF_TIMEOUT_S = 4.0  # the climb starts anyway (ArduPilot spools in ~2.5 s from arming)
TOUCHDOWN_S = 0.5  # low and still this long: touched down
UNSEEN_GROUND_TOL_M = 0.15  # "low" when the ground was assumed, not seen at arming
RESTING_GAP_M = 0.15  # that far above the landing's reference and still: resting on it


class FlightState(enum.StrEnum):
    """Where the vehicle is in its flight."""

    DISARMED = "DISARMED"
    ARMED = "ARMED"
    TAKEOFF = "TAKEOFF"
    HOVER = "HOVER"
    TRACKING = "TRACKING"
    LANDING = "LANDING"
    ESTOP = "ESTOP"


class Refused(ValueError):
    """A command that does not fit the flight state or the limits (one-line reason)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleReport:
    """What a real vehicle says about itself (its heartbeat and landed state).

    Attributes:
        armed: Its heartbeat's armed flag.
        landed: Its own landed state: True on the ground, False in the air (for
            ArduPilot this is also "spooled up"), None when it does not say.
    """

    armed: bool
    landed: bool | None = None


AIRBORNE = frozenset(
    {FlightState.TAKEOFF, FlightState.HOVER, FlightState.TRACKING, FlightState.LANDING}
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class FlightLimits:
    """Controller-side limits; the browser and scripts are never trusted for these.

    Attributes:
        fence_min: Lower corner of the flight volume (geofence), m: x and y in the pose's
            frame, z above the ground (0: the floor is the ground).
        fence_max: Upper corner, m (likewise).
        takeoff_speed: Mean climb speed of a take-off, m/s.
        landing_speed: Mean descent speed of a landing, m/s.
        approach_speed: Mean speed of the leg to a trajectory's start, m/s.
        brake_accel: Deceleration of a stop leg, m/s^2.
        max_speed: Fastest reference accepted, m/s.
        max_accel: Largest reference acceleration accepted, m/s^2.
        tilt_max_deg: Largest tilt a reference may imply, degrees.
        min_leg_s: Shortest take-off, approach, stop or landing leg, s.
        landed_height: Below this height (m) and nearly still, a landing is done.
        max_duration_s: Longest trajectory accepted, s (checking one costs time and memory
            in proportion to its length).
        floor_z: Height of the floor in the pose's frame, m, when it is known beforehand
            (a mocap frame whose origin is not on the floor); None: not known, so a vehicle
            must report its landed state to arm. The fence's z limits, the takeoff height
            and the landing are heights above the ground recorded at arming, which starts
            as this floor (0 when None: the sim's ground).
    """

    fence_min: tuple[float, float, float] = (-3.0, -3.0, 0.0)
    fence_max: tuple[float, float, float] = (3.0, 3.0, 3.0)
    takeoff_speed: float = 0.75
    landing_speed: float = 0.4
    approach_speed: float = 0.5
    brake_accel: float = 1.0
    max_speed: float = 2.0
    max_accel: float = 4.0
    tilt_max_deg: float = 30.0
    min_leg_s: float = 1.0
    landed_height: float = 0.03
    max_duration_s: float = 1800.0
    floor_z: float | None = None

    def __post_init__(self) -> None:
        if self.floor_z is not None:
            check_range("limit", "floor_z", self.floor_z, lo=-1000.0, hi=1000.0, unit="m")
        for axis, lo, hi in zip("xyz", self.fence_min, self.fence_max, strict=True):
            check_range("fence", f"{axis} min", lo, lo=-1000.0, hi=1000.0, unit="m")
            check_range("fence", f"{axis} max", hi, lo=-1000.0, hi=1000.0, unit="m")
            if hi - lo < 0.5:
                raise ValueError(f"fence {axis} must span at least 0.5 m, got {lo:g} to {hi:g}")
        for name in ("takeoff_speed", "landing_speed", "approach_speed", "brake_accel"):
            check_range("limit", name, getattr(self, name), lo=0.05, hi=5.0)
        check_range("limit", "max_speed", self.max_speed, lo=0.1, hi=20.0, unit="m/s")
        check_range("limit", "max_accel", self.max_accel, lo=0.1, hi=30.0, unit="m/s^2")
        check_range("limit", "tilt_max_deg", self.tilt_max_deg, lo=1.0, hi=80.0)
        check_range("limit", "min_leg_s", self.min_leg_s, lo=0.1, hi=60.0, unit="s")
        check_range("limit", "max_duration_s", self.max_duration_s, lo=1.0, hi=86400.0, unit="s")

    def inside(self, points: FloatArray, *, ground_z: float = 0.0) -> int | None:
        """Index of the first point (rows of x, y, z) outside the fence, or None.

        Args:
            points: Rows of x, y, z in the pose's frame, m.
            ground_z: Height of the ground in that frame, m (the fence's z is above it).
        """
        up = np.array([0.0, 0.0, ground_z])
        lo = np.asarray(self.fence_min, dtype=float) + up
        hi = np.asarray(self.fence_max, dtype=float) + up
        bad = np.flatnonzero(np.any((points < lo - 1e-9) | (points > hi + 1e-9), axis=1))
        return int(bad[0]) if bad.size else None


@dataclasses.dataclass
class _Leg:
    t0: float
    traj: Trajectory
    kind: str  # "leg" (take-off, approach, stop, landing) or "trajectory"


def is_closed(traj: Trajectory, *, tol: float = 1e-6) -> bool:
    """Whether ``traj`` ends at its start position, velocity and acceleration (so it can be
    flown again at once without a jump in the reference).

    Args:
        traj: The trajectory.
        tol: Largest difference allowed, in SI units (m, m/s, m/s²).
    """
    rows = traj.sample(np.array([0.0, traj.duration]))
    return bool(np.all(np.abs(rows[1] - rows[0]) <= tol * np.maximum(1.0, np.abs(rows[0]))))


def _rest(position: FloatArray, yaw: float) -> FloatArray:
    row = np.zeros(layout.REF_SIZE)
    row[0:3] = position
    row[layout.REF_PSI] = yaw
    return row


class Flight:
    """The state machine of one vehicle and the reference it is flying.

    Every method takes the controller time ``t`` (s) and, where it matters, the current
    state estimate; none reads a clock, so a flight replays exactly in simulation.
    """

    def __init__(self, limits: FlightLimits | None = None) -> None:
        self.limits = limits or FlightLimits()
        self.state = FlightState.DISARMED
        self.trajectory: Trajectory | None = None
        self.needs_reset = False
        self._legs: list[_Leg] = []
        self._rest_row = _rest(np.zeros(3), 0.0)
        self._landed_since: float | None = None
        self.ground_z = 0.0
        """Height of the ground in the pose's frame, m: recorded at arming (a frame whose
        origin is not on the floor), the configured floor until then."""
        self.fence_lo: tuple[float, float, float] = self.limits.fence_min
        """The fence's lower corner in the pose's frame, m (its z above the ground)."""
        self.fence_hi: tuple[float, float, float] = self.limits.fence_max
        """The fence's upper corner in the pose's frame, m."""
        self._set_ground(self.floor)
        self.ground_seen = self.limits.floor_z is not None
        """The ground's height was seen at arming or configured (not assumed after an adopt)."""
        self.touched_down = False
        """LANDING on a real vehicle: down, motors at zero thrust, waiting for its disarm."""
        self._liftoff: tuple[float, float] | None = None  # (height, since) while spooling
        self.repeat = False
        """TRACKING a periodic trajectory again and again until Hold or Land."""
        self.laps_flown = 0
        """Whole repetitions of the trajectory flown since ``start`` (with ``repeat``)."""
        self.resume_at: float | None = None
        """Where :meth:`resume` would continue, s into the trajectory (None: nothing to
        resume; set by a Hold while tracking)."""

    @property
    def floor(self) -> float:
        """The configured floor's height in the pose's frame, m (0 when none is)."""
        return 0.0 if self.limits.floor_z is None else self.limits.floor_z

    def _set_ground(self, z: float) -> None:
        self.ground_z = float(z)
        lo, hi = self.limits.fence_min, self.limits.fence_max
        self.fence_lo = (float(lo[0]), float(lo[1]), float(lo[2]) + self.ground_z)
        self.fence_hi = (float(hi[0]), float(hi[1]), float(hi[2]) + self.ground_z)

    def height(self, estimate: FloatArray) -> float:
        """The estimate's height above the ground, m."""
        return float(estimate[layout.Z]) - self.ground_z

    # ---- the reference -------------------------------------------------------------
    def _leg_at(self, t: float) -> _Leg | None:
        for leg in reversed(self._legs):
            if t >= leg.t0:
                return leg
        return self._legs[0] if self._legs else None

    def reference(self, t: float) -> FloatArray:
        """The reference row (layout REF) at time ``t``."""
        leg = self._leg_at(t)
        if leg is None:
            return self._rest_row.copy()
        row: FloatArray = leg.traj.sample(np.array([t - leg.t0]))[0]
        return row

    @property
    def motors_on(self) -> bool:
        """Whether the controller's command goes to the vehicle (off: zero thrust)."""
        return self.state in AIRBORNE and not self.touched_down

    @property
    def waiting_for_liftoff(self) -> bool:
        """TAKEOFF, but the vehicle has not left the ground yet (spooling up)."""
        return self._liftoff is not None

    def trajectory_progress(self, t: float) -> float:
        """Fraction of the loaded trajectory flown, [0, 1] (0 when not tracking it)."""
        for leg in self._legs:
            if leg.kind == "trajectory":
                return float(min(max((t - leg.t0) / leg.traj.duration, 0.0), 1.0))
        if self.state == FlightState.HOVER and self.resume_at is not None and self.trajectory:
            return float(min(self.resume_at / self.trajectory.duration, 1.0))
        return 0.0

    def _set_legs(self, *legs: _Leg) -> None:
        self._legs = list(legs)

    def _stop_leg(self, t: float, row: FloatArray) -> _Leg:
        """From ``row`` (possibly moving) to rest along its velocity, inside the fence."""
        v = row[layout.REF_VEL]
        speed = float(np.linalg.norm(v))
        duration = max(self.limits.min_leg_s, 2.0 * speed / self.limits.brake_accel)
        target = row[layout.REF_POS] + v * duration / 2.0
        target = np.clip(target, self.fence_lo, self.fence_hi)
        return _Leg(t, Transition(row, _rest(target, row[layout.REF_PSI]), duration), "leg")

    # ---- commands ------------------------------------------------------------------
    def _require(self, command: str, *allowed: FlightState) -> None:
        if self.state not in allowed:
            names = ", ".join(s.value for s in allowed)
            raise Refused(f"{command}: not allowed in {self.state.value} (allowed in {names})")

    def arm(self, t: float, estimate: FloatArray, *, on_ground: bool | None = None) -> None:
        """DISARMED → ARMED, on the ground, whose height is recorded here.

        Args:
            t: Controller time, s.
            estimate: The state estimate.
            on_ground: The vehicle's own landed state, when it reports one; without it the
                vehicle must be within 0.2 m of the configured floor (the caller refuses a
                real vehicle that reports none when no floor is configured).
        """
        self._require("arm", FlightState.DISARMED)
        if self.needs_reset:
            raise Refused("arm: the sim vehicle needs a reset after an estop")
        if on_ground is False:
            raise Refused("arm: the vehicle says it is in the air")
        height = estimate[layout.Z] - self.floor
        if on_ground is None and abs(height) > 0.2:
            raise Refused(
                f"arm: vehicle must be on the ground, it is {height:.2f} m from the floor "
                f"(z {self.floor:g} m) and reports no landed state"
            )
        if not math.isfinite(float(estimate[layout.Z])):
            raise Refused("arm: no finite pose of the vehicle")
        self._set_ground(float(estimate[layout.Z]))
        self.ground_seen = True
        self._rest_row = _rest(estimate[0:3], estimate[layout.PSI])
        self._set_legs()
        self.touched_down = False
        self.state = FlightState.ARMED

    def adopt(self, t: float, estimate: FloatArray) -> None:
        """DISARMED → HOVER: takes over a vehicle found armed and flying, holding where it
        is after a stop leg from its current speed (no jump in position or speed)."""
        self._require("adopt", FlightState.DISARMED)
        if not np.all(np.isfinite(estimate)):
            raise Refused("adopt: no finite pose of the vehicle")
        row = _rest(estimate[0:3], estimate[layout.PSI])
        row[layout.REF_VEL] = estimate[layout.VX : layout.VZ + 1]
        # Not seen: the configured floor, or else the frame's z = 0 (both autopilots put
        # their origin near where they booted, the ground give or take their drift).
        self._set_ground(self.floor)
        self.ground_seen = self.limits.floor_z is not None
        self.touched_down = False
        self._liftoff = None
        self._set_legs(self._stop_leg(t, row))
        self.state = FlightState.HOVER

    def disarm(self, t: float) -> None:
        """ARMED or ESTOP → DISARMED (motors stay off); also LANDING once touched down."""
        if self.state in AIRBORNE and not self.touched_down:
            raise Refused(f"disarm: vehicle is flying ({self.state.value}); land first or estop")
        if not self.touched_down:
            self._require("disarm", FlightState.ARMED, FlightState.ESTOP, FlightState.DISARMED)
        self.state = FlightState.DISARMED
        self.touched_down = False
        self._liftoff = None
        self._set_legs()

    def takeoff(
        self, t: float, estimate: FloatArray, *, height: float, wait_for_liftoff: bool = False
    ) -> None:
        """ARMED → TAKEOFF: climbs straight up to ``height`` (m), then HOVER.

        Args:
            t: Controller time, s.
            estimate: The state estimate.
            height: Where to climb to, m above the ground (recorded at arming).
            wait_for_liftoff: The vehicle spools up first (a real autopilot): start the
                climb once it has left the ground (see the module's notes).
        """
        self._require("takeoff", FlightState.ARMED)
        lo, hi = self.limits.fence_min[2] + 0.2, self.limits.fence_max[2]
        if not math.isfinite(height) or not lo <= height <= hi:
            raise Refused(
                f"takeoff: height must be in [{lo:g}, {hi:g}] m above the ground, got {height:g}"
            )
        height = self.ground_z + height  # in the pose's frame from here on
        if not wait_for_liftoff:
            self._climb(t, estimate, height, climbing=False)
            self.state = FlightState.TAKEOFF
            return
        pull = _rest(estimate[0:3], estimate[layout.PSI])
        pull[2] = max(estimate[layout.Z], self.ground_z) + LIFTOFF_PULL_M
        # A slow rise, not a fixed target: its speed asks for λz·v of extra thrust, which
        # lifts a vehicle whose given hover throttle is low (σz alone cannot: 10 % is
        # about 1 m/s^2). The climb leg restarts from the vehicle once it is up.
        top = pull.copy()
        top[2] = min(pull[2] + LIFTOFF_PULL_SPEED * LIFTOFF_TIMEOUT_S, height)
        self._set_legs(_Leg(t, Transition(pull, top, LIFTOFF_TIMEOUT_S), "leg"))
        self._liftoff = (height, t)
        self.state = FlightState.TAKEOFF

    def _climb(self, t: float, estimate: FloatArray, height: float, *, climbing: bool) -> None:
        start = _rest(estimate[0:3], estimate[layout.PSI])
        start[2] = max(start[2], self.fence_lo[2])
        if climbing:  # from the height and climb rate it has (below the target)
            start[2] = min(start[2], height)
            start[layout.REF_VEL.start + 2] = min(max(float(estimate[layout.VZ]), 0.0), 1.0)
        end = _rest(start[0:3], start[layout.REF_PSI])
        end[2] = height
        duration = max(
            self.limits.min_leg_s, 1.875 * (height - start[2]) / self.limits.takeoff_speed
        )
        self._set_legs(_Leg(t, Transition(start, end, duration), "leg"))

    def hold(self, t: float) -> None:
        """TAKEOFF, TRACKING, LANDING or HOVER → HOVER: stop smoothly where the reference is."""
        self._require(
            "hold",
            FlightState.TAKEOFF,
            FlightState.HOVER,
            FlightState.TRACKING,
            FlightState.LANDING,
        )
        self._liftoff = None
        if self.state == FlightState.TRACKING:
            self.resume_at = self._elapsed(t)
        self._set_legs(self._stop_leg(t, self.reference(t)))
        self.state = FlightState.HOVER

    def _elapsed(self, t: float) -> float | None:
        """Seconds into the trajectory at ``t`` (0 on the approach leg; None after it)."""
        if self.trajectory is None:
            return None
        for leg in self._legs:
            if leg.kind == "trajectory":
                elapsed = t - leg.t0
                return elapsed if elapsed < leg.traj.duration else None
        return 0.0

    def land(self, t: float) -> None:
        """TAKEOFF, HOVER or TRACKING → LANDING: stop, then descend at the landing speed."""
        self._require("land", FlightState.TAKEOFF, FlightState.HOVER, FlightState.TRACKING)
        self._liftoff = None
        self.resume_at = None
        stop = self._stop_leg(t, self.reference(t))
        top = stop.traj.sample(np.array([stop.traj.duration]))[0]
        ground = top.copy()
        ground[2] = self.ground_z - 0.05  # press onto the ground, then disarm
        duration = max(
            self.limits.min_leg_s, 1.875 * (top[2] - self.ground_z) / self.limits.landing_speed
        )
        t1 = t + stop.traj.duration
        self._set_legs(stop, _Leg(t1, Transition(top, ground, duration), "leg"))
        self.state = FlightState.LANDING
        self._landed_since = None

    def estop(self, t: float) -> None:
        """Any state → ESTOP: motors off at once."""
        self.state = FlightState.ESTOP
        self.resume_at = None
        self.needs_reset = True
        self.touched_down = False
        self._liftoff = None
        self._set_legs()

    def reset_done(self, estimate: FloatArray) -> None:
        """The sim vehicle was put back on the ground: arming is allowed again."""
        self._require("reset", FlightState.DISARMED, FlightState.ESTOP)
        self.needs_reset = False
        self._rest_row = _rest(estimate[0:3], estimate[layout.PSI])

    def check_trajectory(self, traj: Trajectory) -> None:
        """Refuses a trajectory that leaves the fence or exceeds a speed, acceleration or
        tilt limit, naming where."""
        lim = self.limits
        if not traj.duration <= lim.max_duration_s:
            raise Refused(
                f"trajectory: duration must be at most {lim.max_duration_s:g} s, "
                f"got {traj.duration:g} s"
            )
        # A bounded number of samples (≥ 20 per second), so any accepted length is cheap.
        per_second = min(200.0, max(20.0, 100_000.0 / traj.duration))
        violations = check_feasibility(
            traj,
            v_max=lim.max_speed,
            a_max=lim.max_accel,
            tilt_max_rad=math.radians(lim.tilt_max_deg),
            samples_per_second=per_second,
        )
        if violations:
            raise Refused(f"trajectory: {violations[0].message}")
        t = np.linspace(0.0, traj.duration, max(2, int(traj.duration * 20) + 1))
        rows = traj.sample(t)
        bad = lim.inside(rows[:, 0:3], ground_z=self.ground_z)
        if bad is not None:
            p = rows[bad, 0:3]
            raise Refused(
                f"trajectory: leaves the fence at t={t[bad]:.2f} s, ({p[0]:.2f}, {p[1]:.2f}, "
                f"{p[2]:.2f}) m; fence {self.fence_lo} to {self.fence_hi} m"
            )

    def set_trajectory(self, traj: Trajectory, *, checked: bool = False) -> None:
        """Loads the trajectory that ``start`` will fly (``checked``: the caller already
        ran :meth:`check_trajectory`)."""
        if self.state == FlightState.TRACKING:
            raise Refused("trajectory: cannot replace the trajectory while TRACKING; hold first")
        if not checked:
            self.check_trajectory(traj)
        self.trajectory = traj
        self.resume_at = None

    def start(self, t: float, *, repeat: bool = False) -> None:
        """HOVER → TRACKING: an approach leg to the trajectory's start state, then it.

        Args:
            t: Controller time, s.
            repeat: Fly the trajectory again each time it ends, until Hold or Land; only a
                closed trajectory (it ends where, and as fast as, it starts).
        """
        self._require("start", FlightState.HOVER)
        if self.trajectory is None:
            raise Refused("start: no trajectory loaded")
        if repeat and not is_closed(self.trajectory):
            raise Refused(
                "start: repeat needs a closed trajectory (one that ends at its start point "
                "and speed: a circle, a figure eight, a closed waypoint loop)"
            )
        self._approach_then(t, 0.0, "start")
        self.repeat = repeat
        self.laps_flown = 0
        self.resume_at = None

    def resume(self, t: float) -> None:
        """HOVER → TRACKING from where the last Hold stopped the trajectory: an approach
        leg to the trajectory's state at that moment, then the rest of it."""
        self._require("resume", FlightState.HOVER)
        if self.trajectory is None or self.resume_at is None:
            raise Refused("resume: nothing to resume (a Hold while tracking sets it); use start")
        self._approach_then(t, self.resume_at, "resume")
        self.resume_at = None

    def _approach_then(self, t: float, elapsed: float, command: str) -> None:
        """An approach leg from the reference now to the trajectory's state ``elapsed`` s
        in, then the trajectory from there; TRACKING."""
        assert self.trajectory is not None
        now = self.reference(t)
        first = self.trajectory.sample(np.array([elapsed]))[0]
        distance = float(np.linalg.norm(first[0:3] - now[0:3]))
        speed = float(np.linalg.norm(first[layout.REF_VEL]))
        duration = max(
            self.limits.min_leg_s,
            1.875 * distance / self.limits.approach_speed,
            2.0 * speed / self.limits.brake_accel,
        )
        lim = self.limits
        for _ in range(8):  # lengthen the leg until it is gentle enough
            leg = Transition(now, first, duration)
            if not check_feasibility(
                leg,
                v_max=lim.max_speed,
                a_max=lim.max_accel,
                tilt_max_rad=math.radians(lim.tilt_max_deg),
            ):
                break
            duration *= 1.5
        else:
            raise Refused(f"{command}: no feasible approach to the trajectory")
        path = leg.sample(np.linspace(0.0, duration, 50))[:, 0:3]
        if lim.inside(path, ground_z=self.ground_z) is not None:
            raise Refused(f"{command}: the approach to the trajectory leaves the fence")
        self._set_legs(
            _Leg(t, leg, "leg"), _Leg(t + duration - elapsed, self.trajectory, "trajectory")
        )
        self.state = FlightState.TRACKING

    def begin_scenario(self, t: float, traj: Trajectory) -> None:
        """Starts TRACKING ``traj`` at once, from its own initial state (the vehicle is
        placed there): the ``gcs sim`` scenarios, flown by the controller process."""
        self.trajectory = traj
        self.repeat = False
        self.resume_at = None
        self._set_legs(_Leg(t, traj, "trajectory"))
        self.state = FlightState.TRACKING

    # ---- per tick ------------------------------------------------------------------
    def update(
        self, t: float, estimate: FloatArray, *, vehicle: VehicleReport | None = None
    ) -> FlightState | None:
        """Advances time-driven transitions; returns the new state when one happened.

        Args:
            t: Controller time, s.
            estimate: The state estimate.
            vehicle: What a real vehicle reports (None: the sim plant, which does what it
                is told at once).
        """
        if self.state == FlightState.TAKEOFF and self._liftoff is not None:
            height, since = self._liftoff
            risen = estimate[layout.Z] - self.ground_z >= LIFTOFF_RISE_M
            climbing = estimate[layout.VZ] >= LIFTOFF_CLIMB_MS
            in_air = vehicle is not None and vehicle.landed is False
            if in_air or risen or climbing or t - since >= LIFTOFF_TIMEOUT_S:
                self._liftoff = None
                self._climb(t, estimate, height, climbing=True)
        elif self.state == FlightState.TAKEOFF:
            leg = self._legs[-1]
            target = leg.traj.sample(np.array([leg.traj.duration]))[0]
            if t >= leg.t0 + leg.traj.duration and abs(estimate[2] - target[2]) < 0.1:
                self.state = FlightState.HOVER
                return self.state
        elif self.state == FlightState.TRACKING:
            leg = self._legs[-1]
            if leg.kind == "trajectory" and t >= leg.t0 + leg.traj.duration:
                t_end = leg.t0 + leg.traj.duration
                if self.repeat:
                    # Closed: its end is its start, so the next repetition joins smoothly.
                    self.laps_flown += 1
                    self._set_legs(_Leg(t_end, leg.traj, "trajectory"))
                    return None
                end = leg.traj.sample(np.array([leg.traj.duration]))[0]
                self._set_legs(*self._legs, self._stop_leg(t_end, end))
                self.state = FlightState.HOVER
                return self.state
        elif self.state == FlightState.LANDING:
            if vehicle is not None and not vehicle.armed and self.touched_down:
                return self._landed(estimate)  # its heartbeat confirms the disarm
            still = abs(estimate[layout.VZ]) < 0.1
            # An adopted vehicle's ground is assumed (z = 0 of the frame) and an EKF's ground
            # sits a few cm off its origin (seen on ArduPilot SITL): a vehicle resting 4 cm
            # above the assumed ground must still count as down, or its autopilot never
            # sees the low thrust its landing detector needs (stuck in LANDING for 40 s).
            tolerance = self.limits.landed_height if self.ground_seen else UNSEEN_GROUND_TOL_M
            low = estimate[2] < self.ground_z + tolerance
            if not self.ground_seen:
                # The assumed ground may be far below the real one (PX4 SIH after a
                # restart: the ground at z 0.5 m of its frame). A vehicle that stays still
                # well above a reference sinking below it rests on something: down. Seen:
                # sitting there at 70 % of hover thrust for 40 s, its landed state never
                # tripping, while its estimate drifted up 1.4 m.
                low = low or estimate[2] - self.reference(t)[2] > RESTING_GAP_M
            if (low and still) or (vehicle is not None and vehicle.landed is True):
                if self._landed_since is None:
                    self._landed_since = t
                elif t - self._landed_since >= TOUCHDOWN_S:
                    if vehicle is None:
                        return self._landed(estimate)
                    self.touched_down = True  # zero thrust until the vehicle disarms
            elif not self.touched_down:
                self._landed_since = None
        if self.state in (FlightState.DISARMED, FlightState.ARMED):
            self._rest_row = _rest(estimate[0:3], estimate[layout.PSI])
        return None

    def _landed(self, estimate: FloatArray) -> FlightState:
        self.state = FlightState.DISARMED
        self.touched_down = False
        self._rest_row = _rest(estimate[0:3], estimate[layout.PSI])
        self._set_legs()
        return self.state
