"""The message schemas of the bus: one ``msgspec`` struct per payload (private module).

``gcs.bus.messages`` re-exports every public name; import them from there. Decoding a
struct checks every field's type and, except for :class:`Config`, refuses unknown fields.
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from typing import Any, Final, Literal

import msgspec

__all__ = [
    "MAX_PLANT_OPTIONS",
    "REQUEST_TYPES",
    "SCHEMA",
    "BadMessage",
    "BadRequest",
    "CmdMsg",
    "CommandRequest",
    "Config",
    "ControllerInfo",
    "ControllerRequest",
    "Event",
    "EventKind",
    "GainsRequest",
    "Heartbeat",
    "LoopMsg",
    "OperatorConfig",
    "PlantOptionMsg",
    "PlantOptionsRequest",
    "PlantRequest",
    "Pose",
    "RefMsg",
    "ReplayRequest",
    "Reply",
    "RmseMsg",
    "SimpleRequest",
    "StartRequest",
    "StateMsg",
    "Status",
    "TakeoffRequest",
    "Telemetry",
    "TrajectoryInfo",
    "TrajectoryRequest",
    "WaypointMsg",
]

SCHEMA: Final = 1
"""Version of these schemas; a decoder refuses any other."""

MAX_PLANT_OPTIONS: Final = 8
"""Most plant plugins one ``plant_options`` request may switch on."""


class BadMessage(ValueError):
    """A payload that does not match its schema; the message is one line naming the field."""


class BadRequest(BadMessage):
    """A command request that cannot be decoded, e.g. ``takeoff: height must be finite``."""


Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]
EventKind = Literal["state", "command", "fault", "info"]


# --------------------------------------------------------------------------- telemetry


class StateMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Estimated state of the vehicle.

    Attributes:
        pos: x, y, z, m (world, z up).
        vel: vx, vy, vz, m/s.
        rpy: Roll φ, pitch θ, yaw ψ, rad (ZYX Euler angles).
    """

    pos: Vec3
    vel: Vec3
    rpy: Vec3


class RefMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Reference (trajectory sample) the controller tracks at this tick.

    Attributes:
        pos: x_d, y_d, z_d, m.
        vel: Desired velocity, m/s.
        acc: Desired acceleration, m/s^2.
        yaw: ψ_d, rad.
    """

    pos: Vec3
    vel: Vec3
    acc: Vec3
    yaw: float


class CmdMsg(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """Command sent to the attitude autopilot at this tick.

    Attributes:
        roll: φ_d, rad.
        pitch: θ_d, rad.
        yaw_rate: ψ̇_d, rad/s.
        thrust_n: Collective thrust u1, N.
    """

    roll: float
    pitch: float
    yaw_rate: float
    thrust_n: float


class Telemetry(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """One control tick, published on ``gcs/ID/telemetry`` every tick (120 Hz).

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        seq: Tick counter, +1 per tick (a gap means lost samples).
        t: Controller clock, s.
        stamp_ns: Wall clock of the controller at this tick, ns since the Unix epoch.
        state: Estimated state.
        ref: Reference.
        s: Sliding variables s_x, s_y, s_z, s_ψ (paper eq 14), in m/s (rad/s for ψ).
        cmd: Command to the autopilot.
        flight_state: The flight state machine's state, e.g. ``"tracking"``.
        gains_rev: Revision of the gains in use (+1 on each accepted change).
    """

    schema: int = SCHEMA
    vehicle: str
    seq: int
    t: float
    stamp_ns: int
    state: StateMsg
    ref: RefMsg
    s: Vec4
    cmd: CmdMsg
    flight_state: str
    gains_rev: int


# --------------------------------------------------------------------------- status


class TrajectoryInfo(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """The trajectory loaded in the controller.

    Attributes:
        name: Generator name (``"circle"`` …) or ``"waypoints"``.
        params: The generator's parameters as given (SI units).
        duration: Length of the trajectory, s.
        progress: Fraction flown, 0 to 1 (0 until ``start``; of this repetition with
            ``repeat``; where a Hold stopped it while ``resume_at_s`` is set).
        repeat: Whether it is flown again each time it ends, until Hold or Land.
        laps_flown: Whole repetitions flown since ``start`` (with ``repeat``).
        resume_at_s: Where ``resume`` would continue, s into the trajectory (None: a Hold
            while tracking sets it; start, land, a new trajectory or E-STOP clear it).
    """

    name: str
    params: dict[str, Any] = {}
    duration: float
    progress: float = 0.0
    repeat: bool = False
    laps_flown: int = 0
    resume_at_s: float | None = None


class LoopMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Health of the fixed-rate loop.

    Attributes:
        rate_hz: Measured tick rate, Hz.
        jitter_p99_ms: 99th percentile of |tick start − schedule|, ms.
        overruns: Ticks that ran past their deadline since start.
    """

    rate_hz: float
    jitter_p99_ms: float
    overruns: int


class RmseMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Tracking RMSE of position against the reference, per axis, mm."""

    x: float
    y: float
    z: float


class Status(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Slow-changing state, on ``gcs/ID/status`` at >= 2 Hz and immediately on change.

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        stamp_ns: Wall clock of the controller, ns since the Unix epoch.
        t: Controller clock, s.
        armed: Whether the vehicle is armed.
        flight_state: The flight state machine's state.
        plant: ``"sim"`` or ``"mavlink"`` (or a plugin's plant); ``"replay"`` when
            ``gcs replay`` plays back a recorded flight.
        controller: ``"smc"``, ``"smc-pid"``, ``"pid"`` …
        gains: Gains in use by name (the paper's names, e.g. ``lambda_x``).
        gains_rev: Revision of ``gains``.
        trajectory: The loaded trajectory, or None.
        loop: Loop health.
        link_age_s: Age of the last message from the vehicle, s (None: no link yet).
        mocap_age_s: Age of the last mocap pose, s (None: none yet).
        operator_age_s: Age of the last operator heartbeat, s (None: none yet).
        faults: Active faults, e.g. ``["mocap_timeout"]``.
        rmse_mm: Tracking RMSE per axis, mm.
        plant_options: The plant plugins pushing the sim vehicle, by name.
        link_counts: The MAVLink link's counters (empty for the sim plant): messages
            ``received``, ``unread`` and ``unread_TYPE`` (types it does not read),
            ``foreign_system`` and ``foreign_sysid_N``, ``foreign_address``, ``bad_data``,
            ``bad_signature``, ``rx_dropped``, ``send_errors``, ``link_errors``,
            ``sent_attitude_targets``.
        battery_v: The vehicle's pack voltage (SYS_STATUS), V (None: the sim plant, or
            not reported).
        battery_cell_v: The same a cell (``--battery-cells``), V.
        battery_current_a: The pack's current (BATTERY_STATUS, else SYS_STATUS), A.
        battery_remaining_pct: The charge left as the autopilot estimates it, %.
        estimator: The autopilot's estimator (ArduPilot EKF_STATUS_REPORT, PX4
            ESTIMATOR_STATUS): ``"ok"``, ``"degraded"`` or ``"bad"`` (no arming).
        estimator_reason: The flag or field behind that level, one line.
        rc: The RC receiver (SYS_STATUS): ``"ok"`` or ``"lost"`` (None: none fitted).
        rc_rssi_pct: RC signal strength (RC_CHANNELS), %.
        gps_fix: GPS_RAW_INT's fix (``"no GPS"``, ``"no fix"``, ``"3D"``, ``"RTK fixed"`` …).
        gps_satellites: Satellites the GPS sees.
        vision: External vision, i.e. mocap fed to the autopilot (SYS_STATUS):
            ``"fused"`` or ``"unhealthy"`` (None: not used, or not reported).

        Each health field is None for the sim plant and when the vehicle does not send it.
    """

    schema: int = SCHEMA
    vehicle: str
    stamp_ns: int
    t: float
    armed: bool
    flight_state: str
    plant: str
    controller: str
    gains: dict[str, float]
    gains_rev: int
    trajectory: TrajectoryInfo | None = None
    loop: LoopMsg
    link_age_s: float | None = None
    mocap_age_s: float | None = None
    operator_age_s: float | None = None
    faults: list[str] = []
    rmse_mm: RmseMsg
    plant_options: list[str] = []
    link_counts: dict[str, int] = {}
    battery_v: float | None = None
    battery_cell_v: float | None = None
    battery_current_a: float | None = None
    battery_remaining_pct: int | None = None
    estimator: str | None = None
    estimator_reason: str = ""
    rc: str | None = None
    rc_rssi_pct: int | None = None
    gps_fix: str | None = None
    gps_satellites: int | None = None
    vision: str | None = None


class Event(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Something that happened, on ``gcs/ID/events``.

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        stamp_ns: Wall clock of the controller, ns since the Unix epoch.
        t: Controller clock, s.
        kind: ``"state"`` (flight state change), ``"command"`` (a command's outcome),
            ``"fault"`` or ``"info"``.
        name: What, e.g. the new state, the command's name or the fault's name.
        ok: False for a refused command or a raised fault.
        detail: One line for a person.
        requester: Who asked, for command events.
        data: Machine-readable details.
    """

    schema: int = SCHEMA
    vehicle: str
    stamp_ns: int
    t: float
    kind: EventKind
    name: str
    ok: bool = True
    detail: str = ""
    requester: str | None = None
    data: dict[str, Any] = {}


class Heartbeat(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """An operator's heartbeat, put on ``gcs/ID/operator/heartbeat`` (e.g. at 5 Hz).

    Attributes:
        schema: :data:`SCHEMA`.
        operator: Who is watching, e.g. ``"ui@laptop"``.
        stamp_ns: Wall clock of the operator, ns since the Unix epoch.
    """

    schema: int = SCHEMA
    operator: str
    stamp_ns: int


class Pose(msgspec.Struct, kw_only=True, frozen=True, gc=False, forbid_unknown_fields=True):
    """A motion-capture pose, put on ``gcs/ID/mocap`` by an external mocap bridge.

    Attributes:
        schema: :data:`SCHEMA`.
        stamp_ns: Time of the measurement (wall clock), ns since the Unix epoch.
        pos: x, y, z, m (world, z up).
        quat: Attitude quaternion w, x, y, z (body to world).
        source: The bridge's id, e.g. ``"vicon-1"``: the controller's gate trusts one
            (the first it accepts, unless configured) and refuses the others.
        valid: False when the mocap lost the body in this frame (occluded, out of view):
            ``pos`` and ``quat`` then mean nothing, and the controller counts a missing
            sample, never a pose. A bridge sends this rather than the last pose it saw.
    """

    schema: int = SCHEMA
    stamp_ns: int
    pos: Vec3
    quat: Vec4
    source: str | None = None
    valid: bool = True


# --------------------------------------------------------------------------- requests


class CommandRequest(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Base of the command requests (the payload of a query on ``gcs/ID/cmd/NAME``).

    Attributes:
        schema: :data:`SCHEMA`; may be left out.
        requester: Who asks, echoed in the command's event (e.g. ``"script@lab-pc"``).
    """

    schema: int = SCHEMA
    requester: str | None = None


class SimpleRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Request of the commands without arguments: arm, disarm, land, hold, resume, estop,
    reset."""


class StartRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Fly the loaded trajectory from its start.

    Attributes:
        repeat: Fly it again each time it ends, until Hold or Land (a closed trajectory
            only: one that ends at its start point and speed).
    """

    repeat: bool = False


class GainsRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Change some gains; the rest keep their values. The change ramps in (see protocol).

    Attributes:
        gains: New values by name, e.g. ``{"lambda_x": 3.0}``.
    """

    gains: dict[str, float]


class WaypointMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """A waypoint of a custom trajectory.

    Attributes:
        t: Time from the trajectory's start, s.
        x: m.
        y: m.
        z: m.
        yaw: ψ, rad; None keeps the yaw of the previous waypoint.
    """

    t: float
    x: float
    y: float
    z: float
    yaw: float | None = None


class TrajectoryRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Load a trajectory: a generator by name, or waypoints (exactly one of the two).

    Attributes:
        name: Generator name: hover, step, circle, helix, figure8, fig7 (or a plugin's).
        params: The generator's keyword parameters, SI units (or options of the waypoint
            spline).
        waypoints: Waypoints in time order.
    """

    name: str | None = None
    params: dict[str, Any] = {}
    waypoints: list[WaypointMsg] | None = None


class TakeoffRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Take off and hover.

    Attributes:
        height: Hover height, m: the z of the hover point (the ground is z = 0).
    """

    height: float = 1.0


class PlantRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Switch the plant (only while disarmed).

    Attributes:
        plant: ``"sim"`` or ``"mavlink"`` (or a plugin's plant).
    """

    plant: str


class ControllerRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Choose the controller that flies (only while disarmed).

    Attributes:
        name: ``smc``, ``smc-pid``, ``pid`` or a controller plugin's name (the config's
            ``controllers`` lists them).
        params: A plugin's parameters by name (built-ins take none: tune them with
            ``gains``).
    """

    name: str
    params: dict[str, Any] = {}


class PlantOptionMsg(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """One plant plugin to switch on.

    Attributes:
        name: The plant plugin's name (the config's ``plant_options`` lists them).
        params: Its parameters by name; its clock starts when it is switched on.
    """

    name: str
    params: dict[str, Any] = {}


class PlantOptionsRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Replace the plant plugins pushing the sim vehicle (any state; sim plant only).

    Attributes:
        options: The plugins to fly with from now on, at most 8 (empty: none).
    """

    options: list[PlantOptionMsg] = []


ReplayAction = Literal["pause", "resume", "seek", "speed", "info"]


class ReplayRequest(CommandRequest, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """Control a replay (a query on ``gcs/ID/replay``, answered by ``gcs replay``).

    Attributes:
        action: ``pause``, ``resume``, ``seek`` (to ``t``), ``speed`` (to ``speed``) or
            ``info`` (change nothing, report).
        t: For ``seek``: the recorded controller clock to go to, s (clamped to the file).
        speed: For ``speed``: playback speed, 0.05 to 50 (1 is real time).
    """

    action: ReplayAction = "info"
    t: float | None = None
    speed: float | None = None


REQUEST_TYPES: Final[Mapping[str, type[CommandRequest]]] = types.MappingProxyType(
    {
        "gains": GainsRequest,
        "trajectory": TrajectoryRequest,
        "arm": SimpleRequest,
        "disarm": SimpleRequest,
        "takeoff": TakeoffRequest,
        "land": SimpleRequest,
        "hold": SimpleRequest,
        "start": StartRequest,
        "resume": SimpleRequest,
        "estop": SimpleRequest,
        "plant": PlantRequest,
        "reset": SimpleRequest,
        "controller": ControllerRequest,
        "plant_options": PlantOptionsRequest,
    }
)
"""Request struct of each command name (read-only; same names as ``keys.COMMAND_NAMES``)."""


class Reply(msgspec.Struct, kw_only=True, frozen=True):
    """A command's reply, decoded. On the wire it is flat: ``{"ok": true, ...data}``.

    Attributes:
        ok: Whether the command was accepted.
        error: Why not, one line (only when ``ok`` is false).
        data: The other fields of the reply.
    """

    ok: bool
    error: str | None = None
    data: dict[str, Any] = {}


# --------------------------------------------------------------------------- config


class ControllerInfo(msgspec.Struct, kw_only=True, frozen=True):
    """One controller the vehicle can fly with (an entry of :attr:`Config.controllers`).

    Attributes:
        name: What ``cmd/controller`` takes, e.g. ``"smc"``.
        kind: ``"built-in"``, or the plugin kind for a plugin.
        params: A plugin's parameters (name, default, range …), one object each.
        source: Where a plugin comes from (its entry point), or None.
        summary: A plugin's one-line description, or None.
    """

    name: str
    kind: str
    params: list[dict[str, Any]] = []
    source: str | None = None
    summary: str | None = None


class OperatorConfig(msgspec.Struct, kw_only=True, frozen=True):
    """The operator-heartbeat watchdog.

    Attributes:
        timeout_s: Silence after which ``action`` is taken, s (0: no watchdog).
        action: What the controller does then, e.g. ``"hold"`` or ``"land"``.
    """

    timeout_s: float = 0.0
    action: str = "hold"


class Config(msgspec.Struct, kw_only=True, frozen=True):
    """The controller's configuration, the reply of a query on ``gcs/ID/config``.

    Unknown fields are allowed (unlike every other message), so that a UI keeps reading the
    configuration of a newer controller, or one recorded in an older flight log; every field
    but ``vehicle`` has a default for the same reason.

    Attributes:
        schema: :data:`SCHEMA`.
        vehicle: Vehicle id.
        controller: The controller flying now.
        started_with: The controller it started with (lessons compare against it).
        controllers: Every controller ``cmd/controller`` accepts.
        plant_options: The plant plugins ``cmd/plant_options`` accepts, as described by
            the plugin registry.
        rate_hz: Loop rate, Hz.
        clock: ``"wall"`` (real time) or ``"sim"`` (as fast as it computes).
        plant: The plant: ``kind`` (``"sim"``, ``"mavlink"`` …), its model or link
            settings, and ``failsafe`` (the failsafe timings).
        mocap: The simulated mocap's noise and latency.
        seed: Seed of the simulation's noise.
        gains: Gains at start, by name.
        gain_limits: ``[low, high]`` each gain may be set to, by name.
        options: The controller's fixed options (drag model, tilt and thrust limits).
        limits: The flight envelope: fence, speeds, accelerations, durations (SI units).
        gain_ramp_s: How long a gain change takes to ramp in, s.
        operator: The operator-heartbeat watchdog.
        status_hz: Rate of ``gcs/ID/status``, Hz.
        replay: Set by ``gcs replay``: the file it plays (``{"file": name}``).
    """

    schema: int = SCHEMA
    vehicle: str
    controller: str = ""
    started_with: str | None = None
    controllers: list[ControllerInfo] = []
    plant_options: list[dict[str, Any]] = []
    rate_hz: float = 120.0
    clock: str = "wall"
    plant: dict[str, Any] = {}
    mocap: dict[str, Any] = {}
    seed: int | None = None
    gains: dict[str, float] = {}
    gain_limits: dict[str, tuple[float, float]] = {}
    options: dict[str, Any] = {}
    limits: dict[str, Any] = {}
    gain_ramp_s: float = 0.0
    operator: OperatorConfig = OperatorConfig()
    status_hz: float = 2.0
    replay: dict[str, Any] | None = None
