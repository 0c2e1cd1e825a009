"""The node's commands: a queue from the requesters' threads to the loop, and one table entry
per command.

Threads. :meth:`CommandQueue.submit` runs on the requester's thread (a Zenoh query thread,
the port's worker, or a test's). It decodes the request, runs the command's ``prepare`` step
there when it has one (building and checking a trajectory or a plugin takes milliseconds),
queues it, and waits for the loop's verdict. :meth:`CommandQueue.apply_pending` runs on the
loop thread at a tick boundary and calls each command's ``apply`` step, which takes effect
whole or not at all.

To add a command: write its ``_apply_NAME`` (and ``_prepare_NAME`` if it has work to do
off the loop) and add one :class:`Command` to :data:`COMMANDS`, under the name its request
type has in :data:`gcs.bus.messages.REQUEST_TYPES`.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.bus.messages import (
    BadRequest,
    CommandRequest,
    ControllerRequest,
    GainsRequest,
    Payload,
    PlantOptionsRequest,
    PlantRequest,
    SimpleRequest,
    StartRequest,
    TakeoffRequest,
    TrajectoryInfo,
    TrajectoryRequest,
    decode_request,
    encode_reply,
)
from gcs.controller.flight import AIRBORNE, FlightState, Refused
from gcs.controller.gains import apply_gain_request
from gcs.core.controller import CONTROLLER_KINDS, Controller
from gcs.core.envelope import check_envelope
from gcs.core.trajectories import Trajectory, WaypointSpline

if TYPE_CHECKING:
    from gcs.controller.node import ControllerNode
    from gcs.vehicles.hardware import HardwarePlant

__all__ = ["COMMANDS", "Command", "CommandQueue"]

_log = logging.getLogger(__name__)
REPLY_TIMEOUT_S = 2.0
PLUGIN_BUILD_BUDGET_S = 1.0  # a plugin's constructor, for the controller/plant_options commands
MAX_WAYPOINTS = 500  # a spline through them builds and checks in a few milliseconds

Result = dict[str, Any]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Command:
    """One command: what its request decodes to and the steps that carry it out.

    Attributes:
        request: The request struct it takes (checked once, before ``apply``).
        apply: Carries it out on the loop thread at a tick boundary, from the request and
            what ``prepare`` returned; returns the reply's data (its ``detail`` becomes the
            event's). Raises :class:`~gcs.controller.flight.Refused` or ``ValueError``
            (one line) to refuse, changing nothing.
        prepare: Work done first on the requester's thread (pure: it changes nothing), or
            None. A command with one is answered on the port's worker, never on the Zenoh
            thread that would hold up the queries behind it.
        plugin: Whether ``prepare`` runs a plugin's constructor, whose time is budgeted.
        asked: What a refusal's event says was asked (None: nothing).
    """

    request: type[CommandRequest]
    apply: Callable[[ControllerNode, Any, Any], Result]
    prepare: Callable[[ControllerNode, Any], Any] | None = None
    plugin: bool = False
    asked: Callable[[Any], dict[str, Any]] | None = None


@dataclasses.dataclass
class _Pending:
    name: str
    command: Command
    request: CommandRequest
    reply: Future[Result]
    prepared: Any = None  # what the command's prepare step returned


class CommandQueue:
    """Hands decoded commands from the requesters' threads to the loop.

    Args:
        node: The node the commands act on.
        commands: The command table (default :data:`COMMANDS`).
    """

    def __init__(self, node: ControllerNode, commands: Mapping[str, Command] | None = None):
        self._node = node
        self._commands = COMMANDS if commands is None else commands
        self._inbox: collections.deque[_Pending] = collections.deque()

    def is_prepared(self, name: str) -> bool:
        """Whether command ``name`` does work off the loop first (see :class:`Command`)."""
        command = self._commands.get(name)
        return command is not None and command.prepare is not None

    def submit(self, name: str, payload: Payload) -> bytes:
        """Decodes a command, has the loop apply it at the next tick, returns the reply.

        Called on a Zenoh thread (or a test's); blocks only that thread.
        """
        node = self._node
        try:
            request = decode_request(name, payload)
            command = self._commands.get(name)
            if command is None or not isinstance(request, command.request):
                raise BadRequest(f"unknown command {name!r}")
        except (BadRequest, ValueError) as exc:
            error = str(exc).splitlines()[0]
            node.event("command", name, ok=False, detail=error)
            return encode_reply(ok=False, error=error)
        refused = node.safety.duplicate_refusal(name)
        if refused is not None:
            node.event("command", name, ok=False, detail=refused, requester=request.requester)
            return encode_reply(ok=False, error=refused)
        prepared: Any = None
        if command.prepare is not None:
            started = time.monotonic()
            try:
                prepared = command.prepare(node, request)
                took = time.monotonic() - started
                # A student's constructor ran: past the budget its requester may have
                # given up, and a command must not take effect after a failed reply.
                if command.plugin and took > PLUGIN_BUILD_BUDGET_S:
                    raise ValueError(
                        f"{name}: the plugin took {took:.1f} s to build (at most "
                        f"{PLUGIN_BUILD_BUDGET_S:g} s); nothing changed"
                    )
            except (Refused, ValueError) as exc:
                error = str(exc).splitlines()[0]
                node.event("command", name, ok=False, detail=error, requester=request.requester)
                return encode_reply(ok=False, error=error)
        pending = _Pending(name, command, request, Future(), prepared)
        self._inbox.append(pending)
        node.loop.wake()
        try:
            result = pending.reply.result(timeout=REPLY_TIMEOUT_S)
        except FutureTimeout:
            # Withdrawn, so it can never take effect after its requester was told it failed.
            if pending.reply.cancel():
                return encode_reply(ok=False, error=f"{name}: the controller loop did not answer")
            try:
                result = pending.reply.result(timeout=REPLY_TIMEOUT_S)
            except FutureTimeout:
                return encode_reply(ok=False, error=f"{name}: the controller loop did not answer")
        return encode_reply(**result)

    def apply(self, name: str, request: CommandRequest, prepared: Any = None) -> Result:
        """Carries out command ``name`` now, with no reply and no event (loop thread, or
        before the loop runs: scenarios and tests).

        Raises:
            Refused: The state machine refuses it, one line.
            ValueError: A bad value, one line.
        """
        command = self._commands[name]
        if not isinstance(request, command.request):
            raise ValueError(f"{name}: takes a {command.request.__name__}")
        return command.apply(self._node, request, prepared)

    def apply_pending(self) -> None:
        """Applies every queued command, in order (loop thread, at a tick boundary)."""
        node = self._node
        while self._inbox:
            pending = self._inbox.popleft()
            if not pending.reply.set_running_or_notify_cancel():
                continue  # its requester gave up waiting
            requester = pending.request.requester
            try:
                data = pending.command.apply(node, pending.request, pending.prepared)
            except (Refused, ValueError) as exc:
                error = str(exc).splitlines()[0]
                asked = pending.command.asked
                node.event(
                    "command",
                    pending.name,
                    ok=False,
                    detail=error,
                    requester=requester,
                    data=None if asked is None else asked(pending.request),
                )
                pending.reply.set_result({"ok": False, "error": error})
                continue
            except Exception as exc:  # a bug must not hang the reply or skip the tick
                _log.exception("command %s raised", pending.name)
                error = f"{pending.name}: internal error ({type(exc).__name__}); nothing changed"
                node.faults.raise_fault("command_error", error)
                pending.reply.set_result({"ok": False, "error": error})
                continue
            node.mark_status_dirty()
            detail = data.pop("detail", "accepted")
            node.event("command", pending.name, detail=detail, requester=requester, data=dict(data))
            pending.reply.set_result({"ok": True, **data})


# ---- the flight's commands -------------------------------------------------------------
def _flight_command(
    act: Callable[[ControllerNode, HardwarePlant | None], None],
) -> Callable[[ControllerNode, Any, Any], Result]:
    """An apply step that moves the flight state machine and reports where it went."""

    def apply(node: ControllerNode, request: Any, prepared: Any) -> Result:
        before = node.flight.state
        act(node, node.hardware)
        if node.flight.state != before:
            node.state_event(before)
        return {"flight_state": node.flight.state.value}

    return apply


def _arm(node: ControllerNode, hw: HardwarePlant | None) -> None:
    if "log_failed" in node.faults and not node.config.allow_no_log:
        raise Refused(
            "arm: the flight log cannot be written (log_failed); fix it and restart, or "
            "start the controller with --allow-no-log"
        )
    on_ground = None
    if hw is not None:
        node.check_hardware_arm(hw)
        follower = node.follower
        if follower is not None:
            if not follower.takeover.done:
                raise Refused(
                    "arm: the vehicle is armed and not ours to arm (another mode flies it, or "
                    "there is no fresh pose to take it over with)"
                )
            report = follower.report()
            on_ground = None if report is None else report.landed
            if on_ground is None and node.flight.limits.floor_z is None:
                # Its frame's z = 0 need not be the ground (PX4 sets its origin at boot).
                raise Refused(
                    "arm: the vehicle has not reported its landed state (EXTENDED_SYS_STATE, "
                    "asked for at 2 Hz); wait for it, or give the floor's height with --floor-z"
                )
    node.flight.arm(node.t, node.estimate, on_ground=on_ground)
    node.law.reset()  # no integrator carries over from the last flight
    if hw is not None:
        hw.link.request_arm()


def _disarm(node: ControllerNode, hw: HardwarePlant | None) -> None:
    node.flight.disarm(node.t)
    if hw is not None:
        hw.link.request_disarm()


def _land(node: ControllerNode, hw: HardwarePlant | None) -> None:
    node.flight.land(node.t)


def _hold(node: ControllerNode, hw: HardwarePlant | None) -> None:
    node.flight.hold(node.t)


def _apply_start(node: ControllerNode, request: StartRequest, prepared: None) -> Result:
    before = node.flight.state
    node.flight.start(node.t, repeat=request.repeat)
    node.rmse.reset()
    if node.flight.state != before:
        node.state_event(before)
    return {"flight_state": node.flight.state.value, "repeat": request.repeat}


def _resume(node: ControllerNode, hw: HardwarePlant | None) -> None:
    node.flight.resume(node.t)  # the RMSE goes on: the same run, interrupted


def _estop(node: ControllerNode, hw: HardwarePlant | None) -> None:
    node.flight.estop(node.t)
    if hw is not None:
        hw.link.request_disarm(force=True)


def _apply_takeoff(node: ControllerNode, request: TakeoffRequest, prepared: None) -> Result:
    hw = node.hardware
    if hw is not None and not hw.link.ready:
        raise Refused(
            f"takeoff: the vehicle is not armed in {hw.link.profile.attitude_mode_name} "
            f"yet (arming: {hw.link.phase})"
        )
    before = node.flight.state
    node.flight.takeoff(
        node.t, node.estimate, height=request.height, wait_for_liftoff=hw is not None
    )
    if node.flight.state != before:
        node.state_event(before)
    return {"flight_state": node.flight.state.value}


def _apply_reset(node: ControllerNode, request: SimpleRequest, prepared: None) -> Result:
    node.flight.reset_done(node.estimate)  # refuses unless DISARMED or ESTOP
    if node.hardware is not None:
        return {"detail": "estop cleared (the MAVLink vehicle stays where it is)"}
    node.reset_sim_vehicle()
    return {"detail": "sim vehicle back on the ground"}


# ---- gains -----------------------------------------------------------------------------
def _apply_gains(node: ControllerNode, request: GainsRequest, prepared: None) -> Result:
    changes = request.gains
    old = node.settings
    new = apply_gain_request(old, changes)
    airborne = node.flight.state in AIRBORNE
    envelope = node.gain_envelope()
    if airborne and envelope is not None:  # the built-in law flies (or is a plugin's fallback)
        rate = node.config.rate_hz
        check_envelope(old, new, controller=node.controller.name, rate_hz=rate, envelope=envelope)
    ramp = node.config.gain_ramp_s if airborne else 0.0
    node.settings = new
    node.ramps[0].retarget(new.gains.to_array(), node.t, ramp)
    node.ramps[1].retarget(new.pid_gains.to_array(), node.t, ramp)
    node.gains_rev += 1
    before = old.all_gains()
    node.refresh_config()
    return {
        "gains_rev": node.gains_rev,
        "ramp_s": ramp,
        "old": {k: before[k] for k in changes},
        "new": {k: float(v) for k, v in changes.items()},
    }


def _asked_gains(request: GainsRequest) -> dict[str, Any]:
    return {"new": dict(request.gains)}  # a refused gain change still says what was asked


# ---- trajectory ------------------------------------------------------------------------
def _prepare_trajectory(
    node: ControllerNode, request: TrajectoryRequest
) -> tuple[Trajectory, TrajectoryInfo]:
    """Builds the requested trajectory and checks it against the limits (pure work,
    safe on any thread)."""
    traj: Trajectory  # the bus already checked that exactly one of the two is given
    if request.name is not None:
        traj = node.make_trajectory(request.name, **request.params)
        name, params = request.name, dict(request.params)
    else:
        if request.waypoints is None:  # decode_request refuses this; for the type checker
            raise ValueError("trajectory: give exactly one of name or waypoints")
        wps = request.waypoints
        if not 2 <= len(wps) <= MAX_WAYPOINTS:
            raise ValueError(
                f"trajectory: waypoints must number 2 to {MAX_WAYPOINTS}, got {len(wps)}"
            )
        longest = node.flight.limits.max_duration_s
        if not wps[-1].t <= longest:  # before any work: a long spline is costly to build
            raise ValueError(
                f"trajectory: the last waypoint's t must be at most {longest:g} s, "
                f"got {wps[-1].t:g}"
            )
        yaws: list[float] = []
        for w in wps:
            yaws.append(w.yaw if w.yaw is not None else (yaws[-1] if yaws else 0.0))
        traj = WaypointSpline(
            np.array([[w.x, w.y, w.z] for w in wps]),
            np.array([w.t for w in wps]),
            np.array(yaws),
        )
        name, params = "waypoints", {"count": len(wps)}
    node.flight.check_trajectory(traj)
    info = TrajectoryInfo(name=name, params=params, duration=traj.duration, progress=0.0)
    return traj, info


def _apply_trajectory(
    node: ControllerNode, request: TrajectoryRequest, prepared: tuple[Trajectory, TrajectoryInfo]
) -> Result:
    traj, info = prepared
    node.flight.set_trajectory(traj, checked=True)
    node.controller.new_reference()  # smc-i's ∫q̃ belongs to the old reference
    node.trajectory_info = info
    return {"duration": traj.duration}


# ---- controller ------------------------------------------------------------------------
def _prepare_controller(
    node: ControllerNode, request: ControllerRequest
) -> tuple[str, Controller | None]:
    """Checks the choice and builds a plugin controller (safe on any thread)."""
    name, names = request.name, node.controller_names()
    if name not in names:
        raise ValueError(f"controller: name must be one of {', '.join(names)}, got {name!r}")
    if name in CONTROLLER_KINDS:
        if request.params:
            raise ValueError(f"controller: {name} takes no params (tune it with the gains command)")
        return name, None
    assert node.make_law is not None  # a catalog entry comes with its factory
    return name, node.make_law(name, dict(request.params), node.controller)


def _apply_controller(
    node: ControllerNode, request: ControllerRequest, prepared: tuple[str, Controller | None]
) -> Result:
    name, law = prepared
    if node.flight.state != FlightState.DISARMED:
        raise Refused(f"controller: switch only while DISARMED, now {node.flight.state.value}")
    before = node.law.name
    if law is None:
        node.controller.select(name)
        node.law = node.controller
    else:
        node.controller.select("smc")  # a plugin's fallback is the paper's SMC
        node.law = law
    node.law.reset()
    node.refresh_config()
    return {"controller": name, "detail": f"{before} -> {name}"}


# ---- plant and plant options -----------------------------------------------------------
def _apply_plant(node: ControllerNode, request: PlantRequest, prepared: None) -> Result:
    return node.switch_plant(request.plant)


def _prepare_plant_options(node: ControllerNode, request: PlantOptionsRequest) -> list[Any]:
    """Checks and builds the plant plugins asked for (safe on any thread)."""
    names = [str(e["name"]) for e in node.plant_catalog]
    built = []
    for option in request.options:
        if option.name not in names:
            have = ", ".join(names) or "none loaded"
            raise ValueError(f"plant_options: name must be one of {have}, got {option.name!r}")
        assert node.make_plant_option is not None  # a catalog comes with its factory
        built.append(node.make_plant_option(option.name, dict(option.params)))
    return built


def _apply_plant_options(
    node: ControllerNode, request: PlantOptionsRequest, built: list[Any]
) -> Result:
    if node.hardware is not None and built:
        raise Refused("plant_options: the sim plant only (the MAVLink vehicle flies in real air)")
    before = [o.plugin for _, o in node.plant_options]
    node.plant_options = [(node.t, option) for option in built]
    names = [o.plugin for o in built]
    node.refresh_config()
    detail = f"{', '.join(before) or 'none'} -> {', '.join(names) or 'none'}"
    return {"plant_options": names, "detail": detail}


COMMANDS: Mapping[str, Command] = {
    "arm": Command(request=SimpleRequest, apply=_flight_command(_arm)),
    "disarm": Command(request=SimpleRequest, apply=_flight_command(_disarm)),
    "takeoff": Command(request=TakeoffRequest, apply=_apply_takeoff),
    "land": Command(request=SimpleRequest, apply=_flight_command(_land)),
    "hold": Command(request=SimpleRequest, apply=_flight_command(_hold)),
    "start": Command(request=StartRequest, apply=_apply_start),
    "resume": Command(request=SimpleRequest, apply=_flight_command(_resume)),
    "estop": Command(request=SimpleRequest, apply=_flight_command(_estop)),
    "reset": Command(request=SimpleRequest, apply=_apply_reset),
    "gains": Command(request=GainsRequest, apply=_apply_gains, asked=_asked_gains),
    "trajectory": Command(
        request=TrajectoryRequest, prepare=_prepare_trajectory, apply=_apply_trajectory
    ),
    "plant": Command(request=PlantRequest, apply=_apply_plant),
    "controller": Command(
        request=ControllerRequest,
        prepare=_prepare_controller,
        apply=_apply_controller,
        plugin=True,
    ),
    "plant_options": Command(
        request=PlantOptionsRequest,
        prepare=_prepare_plant_options,
        apply=_apply_plant_options,
        plugin=True,
    ),
}
"""Every command the node answers, by its name on the bus (``gcs/ID/cmd/NAME``)."""
