"""The node's follower of a MAVLink vehicle: takeover at start, the landing's disarm, the
armed-state watch and the online hover thrust (loop thread only).

The decisions are pure (:mod:`gcs.controller.vehicle_sync`); this module applies them to
the node's flight, its faults and the vehicle link, once a tick:

* at start the link sends no setpoint until :class:`~gcs.controller.vehicle_sync.Takeover`
  has decided: a disarmed vehicle is released to the normal flow; one found armed and
  airborne in its attitude mode is adopted in HOVER at its pose (event ``adopted``), or, with
  no fresh pose, gets nothing and the fault ``adopt_failed``; one found in its autopilot's
  setpoint-loss failsafe (PX4's offboard-loss Hold) is adopted too, and the mode asked for
  again;
* once a landing has touched down, a normal disarm is asked for every second until the
  vehicle's heartbeat says disarmed (ArduPilot refuses it until its landing detector trips);
* ``armed_mismatch`` is a fault while our state and the heartbeat disagree for over 3 s;
* the hover throttle is learned in flight (``--hover-thrust learn``) and the thrust map
  follows it; each notable change is an ``info`` event ``hover_thrust`` (so it is logged).
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

from gcs.controller.flight import FlightState, VehicleReport
from gcs.controller.vehicle_sync import ArmedWatch, HoverThrustLearner, Start, Takeover, landed
from gcs.core.layout import PSI, Z

if TYPE_CHECKING:
    from gcs.controller.node import ControllerNode
    from gcs.vehicles.hardware import HardwarePlant

__all__ = ["VehicleFollower"]

# ArduPilot refuses a normal disarm until its landing detector trips, and its heartbeat
# (1 Hz) is the only confirmation: retried at 1 s, touchdown to disarmed measured 3.32 s on
# SITL, against the 3 s wanted. A refusal is answered within milliseconds, so retry often.
DISARM_RETRY_S = 0.25
FORCE_DISARM_AFTER_S = 2.0  # touched down and refused this long: force the disarm
POSE_SETTLE_TICKS = 12  # poses since the fix before the estimate's velocity is usable
HEARTBEAT_FRESH_S = 3.0


class VehicleFollower:
    """Keeps one node's flight in step with its MAVLink vehicle.

    Args:
        node: The node (its flight, faults, estimate and config).
        hardware: The live MAVLink plant.
    """

    def __init__(self, node: ControllerNode, hardware: HardwarePlant) -> None:
        self._node = node
        self._hw = hardware
        self.takeover = Takeover()
        self.watch = ArmedWatch()
        link = hardware.link
        link.setpoints_enabled = False  # nothing goes out until the takeover has looked
        self.learner: HoverThrustLearner | None = None
        if node.config.hover_thrust == "learn":
            self.learner = HoverThrustLearner(
                link.thrust_map.hover_throttle,
                dt=node.dt,
                gravity=node.controller.vehicle.gravity,
                exponent=link.thrust_map.exponent,
                velocity_cutoff_hz=node.config.mocap.cutoff_hz,
                drag_per_mass=node.controller.vehicle.Kftz / node.controller.vehicle.mass,
            )
        self._throttle_sent = 0.0
        self._next_disarm_s = 0.0
        self._down_since: float | None = None  # touched down, zero thrust, still armed
        self._poses = 0
        self._last_k = -1

    # ---- what the vehicle says ------------------------------------------------------------
    def report(self) -> VehicleReport | None:
        """The vehicle's armed flag and landed state, or None before its first heartbeat."""
        state = self._hw.link.vehicle_state()
        if state.armed is None:
            return None
        return VehicleReport(armed=state.armed, landed=landed(state))

    def vehicle_armed(self) -> bool | None:
        """The heartbeat's armed flag (None: never heard): what ``status.armed`` shows."""
        return self._hw.link.vehicle_state().armed

    # ---- per tick ---------------------------------------------------------------------------
    def pose(self, valid: bool) -> None:
        """Counts fresh poses (the takeover waits for the velocity estimate to settle)."""
        self._poses = self._poses + 1 if valid else self._poses

    def tick(self, t: float, report: VehicleReport | None) -> None:
        """After the flight's update, before the law: takeover, disarm, watch, learning."""
        now = time.monotonic()
        if not self.takeover.done:
            self._take_over(t)
        node, link = self._node, self._hw.link
        flight = node.flight
        down = (
            flight.state == FlightState.LANDING
            and flight.touched_down
            and report is not None
            and report.armed
        )
        if not down:
            self._down_since = None
        elif self._down_since is None:
            self._down_since = now
        if down and link.phase != "disarming" and now >= self._next_disarm_s:
            self._next_disarm_s = now + DISARM_RETRY_S
            # Still refused after this long on the ground at zero thrust: ArduPilot's
            # landing detector did not trip (seen on SITL after a controller restart, its
            # disarm FAILED for 40 s with the vehicle resting at 1-3 cm). A forced disarm
            # of a vehicle that is down and still is what an operator would do.
            assert self._down_since is not None
            link.request_disarm(force=now - self._down_since >= FORCE_DISARM_AFTER_S)
        state = link.vehicle_state()
        age = state.heartbeat_age_s
        ours = flight.state not in (FlightState.DISARMED, FlightState.ESTOP)
        edge = self.watch.update(
            now, ours=ours, vehicle=state.armed, fresh=age is not None and age <= HEARTBEAT_FRESH_S
        )
        if edge == "raise":
            said = "armed" if state.armed else "disarmed"
            node.faults.raise_fault(
                "armed_mismatch",
                f"the vehicle's heartbeat says {said}, the controller is in {flight.state.value}",
                data={"vehicle_armed": state.armed, "flight_state": flight.state.value},
            )
        elif edge == "clear":
            node.faults.clear(
                "armed_mismatch", event="armed_match", detail="the vehicle's armed state agrees"
            )
        self._learn(report)

    def sent(self, motors_on: bool) -> None:
        """After the setpoint went out: the throttle it carried (the learner's input)."""
        if motors_on and self._hw.link.setpoints_enabled:
            self._throttle_sent = self._hw.link.thrust_map.to_throttle(float(self._node.command[3]))
        else:
            self._throttle_sent = 0.0

    def link_event_is_expected(self, name: str) -> bool:
        """A link fault that is the normal course of a landing (not a fault)."""
        flight = self._node.flight
        return flight.state == FlightState.LANDING and name in ("disarm_failed",)

    # ---- the pieces -------------------------------------------------------------------------
    def _take_over(self, t: float) -> None:
        node, hw = self._node, self._hw
        link = hw.link
        age = node.mocap_age()
        limit = hw.stale_after_s(node.config.failsafe.mocap_hold_s)
        fresh = age is not None and age <= limit and self._poses >= POSE_SETTLE_TICKS
        height = node.flight.height(node.estimate)
        decision = self.takeover.decide(
            time.monotonic(), link.vehicle_state(), pose_fresh=fresh, height_m=height
        )
        if decision == Start.RELEASE:
            link.setpoints_enabled = True
        elif decision in (Start.ADOPT, Start.RECLAIM) and node.flight.state == FlightState.DISARMED:
            before = node.flight.state
            node.flight.adopt(t, node.estimate)
            node.law.reset()
            link.yaw_sp = float(node.estimate[PSI])
            mode = link.profile.attitude_mode_name
            if decision == Start.ADOPT:
                link.sequence.phase = "armed"  # armed in its attitude mode: watch it as ours
                found = f"found armed and flying in {mode}"
            else:
                # Hover setpoints from this tick on; PX4 takes OFFBOARD after > 1 s of them.
                link.request_mode()
                found = f"found armed and flying in its own loss failsafe; asking for {mode}"
            link.setpoints_enabled = True
            node.faults.clear("adopt_failed")
            node.event(
                "info",
                "adopted",
                detail=f"{found} at z {node.estimate[Z]:.2f} m: holding there",
                data={
                    "z": float(node.estimate[Z]),
                    "hover_throttle": self.hover_throttle(),
                    "reclaimed": decision == Start.RECLAIM,
                },
            )
            node.state_event(before)
        elif decision == Start.DISARM:
            link.setpoints_enabled = True
            link.request_disarm()
            node.event("info", "disarming", detail="found armed on the ground: disarming it")
        elif decision == Start.FAIL:
            node.faults.raise_fault(
                "adopt_failed",
                f"the vehicle is armed and flying in {link.profile.attitude_mode_name} but "
                f"there is no fresh pose: sending nothing (its own failsafe flies it)",
            )
        elif decision == Start.FOREIGN:
            node.event(
                "info",
                "vehicle_foreign_mode",
                detail="the vehicle is armed in another mode: sending nothing until it disarms",
            )

    def hover_throttle(self) -> float:
        """The hover throttle the thrust map uses now."""
        return self._hw.link.thrust_map.hover_throttle

    def _learn(self, report: VehicleReport | None) -> None:
        learner = self.learner
        if learner is None:
            return
        node = self._node
        flight = node.flight
        # A skipped tick (an overrun, a stall) breaks the throttle/acceleration pairing, and
        # a stall past GUID_TIMEOUT has the vehicle fly its own thrust: start again.
        consecutive = node.k == self._last_k + 1
        self._last_k = node.k
        flying = (
            consecutive
            and flight.motors_on
            and not flight.waiting_for_liftoff
            and node.last_pose_valid
            and node.failsafes.state.value == "nominal"
        )
        in_air = None if report is None or report.landed is None else not report.landed
        note = learner.step(
            node.estimate,
            self._throttle_sent,
            flying=flying,
            height_m=flight.height(node.estimate),
            vehicle_in_air=in_air,
        )
        link = self._hw.link
        if learner.hover_throttle != link.thrust_map.hover_throttle:
            link.thrust_map = dataclasses.replace(
                link.thrust_map, hover_throttle=learner.hover_throttle
            )
        if note is not None:
            node.event(
                "info",
                "hover_thrust",
                detail=note,
                data={
                    "hover_throttle": learner.hover_throttle,
                    "std": learner.filter.std,
                    "start": learner.filter.start,
                },
            )
