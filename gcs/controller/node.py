"""The controller process of one vehicle: the fixed-rate loop wired to the plant, the flight
state machine and the public Zenoh interface.

Threads. The loop runs on the thread that calls :meth:`ControllerNode.run`. Zenoh delivers
queries and heartbeats on its own threads; a query is decoded and checked there, then handed
to the loop through a queue and applied at the next tick boundary, where it either takes
effect whole or not at all. The Zenoh thread waits for that verdict and replies. The loop
hands what it publishes to a publishing thread (:mod:`gcs.controller._publisher`), so it
never waits for Zenoh, a lock held by another thread, the disk or the UI.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import TYPE_CHECKING, Any, Literal

import msgspec
import numpy as np
import numpy.typing as npt

from gcs.bus import keys
from gcs.bus.history import declare_event_publisher
from gcs.bus.messages import (
    BadRequest,
    CommandRequest,
    ControllerRequest,
    Event,
    GainsRequest,
    LoopMsg,
    PlantOptionsRequest,
    PlantRequest,
    RmseMsg,
    Status,
    TakeoffRequest,
    TrajectoryInfo,
    TrajectoryRequest,
    decode_heartbeat,
    decode_request,
    encode,
    encode_reply,
    encode_telemetry,
)
from gcs.controller._memory import release_compiler_pages
from gcs.controller._publisher import BackgroundPublisher
from gcs.controller.flight import AIRBORNE, Flight, FlightLimits, FlightState, Refused
from gcs.controller.gains import FLIGHT_GAIN_LIMITS, GainRamp, apply_gain_request
from gcs.controller.loop import FixedRateLoop, LoopStats
from gcs.core.controller import CONTROLLER_KINDS, Controller, ControllerName, KernelController
from gcs.core.estimator import (
    ESTIMATOR_SIZE,
    MocapNoise,
    estimator_init,
    estimator_update,
    lowpass_alpha,
)
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, POSE_COLUMNS, PSI, STATE_SIZE
from gcs.core.trajectories import Trajectory, WaypointSpline
from gcs.core.trajectories import make_trajectory as _core_make_trajectory
from gcs.sim.mocap import SimMocap
from gcs.sim.plant import PlantModel, SimPlant
from gcs.sim.settings import ControllerSettings
from gcs.vehicles.failsafe import FAULT_OF, FailsafeConfig, Failsafes

if TYPE_CHECKING:
    from gcs.vehicles.hardware import HardwarePlant
    from gcs.vehicles.mavlink import MavlinkConfig

__all__ = ["ControllerNode", "NodeConfig", "OperatorLossAction"]

_log = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]
OperatorLossAction = Literal["hold", "land", "none"]
REPLY_TIMEOUT_S = 2.0
PLUGIN_BUILD_BUDGET_S = 1.0  # a plugin's constructor, for the controller/plant_options commands
MAX_WAYPOINTS = 500  # a spline through them builds and checks in a few milliseconds
MAX_TRAJECTORY_JOBS = 2  # trajectory requests being checked or waiting, at most
RMSE_WINDOW_S = 10.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class NodeConfig:
    """How one controller process runs.

    Attributes:
        vehicle_id: The id in every key, ``[A-Za-z0-9_-]{1,32}``.
        controller: ``smc``, ``smc-pid`` or ``pid``.
        rate_hz: Loop (and mocap) rate, Hz.
        clock: ``real`` (wall-clock deadlines) or ``sim`` (ticks back to back).
        plant_model: The sim plant's model.
        mocap: Noise of the sim's motion capture.
        seed: Seed of the sim's noise.
        wind: Constant wind force on the sim vehicle, N.
        settings: Initial gains and controller options.
        limits: Geofence and reference limits.
        gain_ramp_s: Time over which an in-flight gain change blends in, s.
        operator_timeout_s: Heartbeat age that counts as operator loss while tracking,
            s; 0 disables the check.
        operator_action: What operator loss does: ``hold`` (default), ``land`` or ``none``.
        status_hz: Status rate, Hz (and at once on any change).
        rt_priority: Run the loop thread under SCHED_FIFO at this priority (1–99), or
            None for the normal scheduler. Measured to hold the jitter target when other
            processes load both cores (see :mod:`gcs.controller.loop`).
        loop_stats_window: Ticks the loop's jitter percentiles cover (status reports the
            last 10 s; a benchmark asks for its whole run).
        plant: The plant live at start: ``sim`` or ``mavlink``.
        mavlink: The MAVLink vehicle the ``mavlink`` plant talks to (None: sim only).
        mocap_source: Where the ``mavlink`` plant's poses come from: ``mavlink`` (the
            vehicle's own) or ``zenoh`` (a bridge on ``gcs/ID/mocap``).
        failsafe: Failsafe thresholds (:mod:`gcs.vehicles.failsafe`).
    """

    vehicle_id: str = "v1"
    controller: ControllerName = "smc"
    rate_hz: float = 120.0
    clock: Literal["real", "sim"] = "real"
    plant_model: PlantModel = "autopilot"
    mocap: MocapNoise = dataclasses.field(default_factory=MocapNoise)
    seed: int = 0
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    settings: ControllerSettings = dataclasses.field(default_factory=ControllerSettings)
    limits: FlightLimits = dataclasses.field(default_factory=FlightLimits)
    gain_ramp_s: float = 0.5
    operator_timeout_s: float = 0.0
    operator_action: OperatorLossAction = "hold"
    status_hz: float = 2.0
    rt_priority: int | None = None
    loop_stats_window: int = 1200
    plant: Literal["sim", "mavlink"] = "sim"
    mavlink: MavlinkConfig | None = None
    mocap_source: Literal["zenoh", "mavlink"] = "mavlink"
    failsafe: FailsafeConfig = dataclasses.field(default_factory=FailsafeConfig)

    def __post_init__(self) -> None:
        keys.check_vehicle_id(self.vehicle_id)
        if self.plant not in ("sim", "mavlink"):
            raise ValueError(f"plant must be sim or mavlink, got {self.plant!r}")
        if self.plant == "mavlink" and self.mavlink is None:
            raise ValueError("plant mavlink needs a MAVLink link (--mavlink URL)")
        if self.mocap_source not in ("zenoh", "mavlink"):
            raise ValueError(f"mocap source must be zenoh or mavlink, got {self.mocap_source!r}")
        if not 0.0 <= self.gain_ramp_s <= 10.0:
            raise ValueError(f"gain ramp must be in [0, 10] s, got {self.gain_ramp_s:g}")
        if not 0.0 <= self.operator_timeout_s <= 3600.0:
            raise ValueError(
                f"operator timeout must be in [0, 3600] s, got {self.operator_timeout_s:g}"
            )
        if self.operator_action not in ("hold", "land", "none"):
            raise ValueError(
                f"operator action must be hold, land or none, got {self.operator_action!r}"
            )
        if not 0.5 <= self.status_hz <= 50.0:
            raise ValueError(f"status rate must be in [0.5, 50] Hz, got {self.status_hz:g}")


@dataclasses.dataclass
class _Pending:
    name: str
    request: CommandRequest
    reply: Future[dict[str, Any]]
    prepared: Any = None  # work done off the loop (a built and checked trajectory)


class _RollingRmse:
    """RMSE of the estimate against the reference over the last ``window`` ticks."""

    def __init__(self, window: int) -> None:
        self._sq = np.zeros((window, 3))
        self._n = 0
        self._i = 0

    def add(self, error: FloatArray) -> None:
        self._sq[self._i] = error * error
        self._i = (self._i + 1) % self._sq.shape[0]
        self._n = min(self._n + 1, self._sq.shape[0])

    def reset(self) -> None:
        self._n = 0
        self._i = 0

    def mm(self) -> tuple[float, float, float]:
        if self._n == 0:
            return (0.0, 0.0, 0.0)
        r = np.sqrt(self._sq[: self._n].mean(axis=0)) * 1e3
        return (float(r[0]), float(r[1]), float(r[2]))


def _spawn_state() -> FloatArray:
    """Where a sim vehicle starts: on the ground at the origin, level."""
    return np.zeros(STATE_SIZE)


class ControllerNode:
    """One vehicle's controller process.

    Args:
        config: How to run.
        session: An open Zenoh session; None runs without the bus (tests, scenarios).
        initial_state: Where the sim vehicle starts (default: on the ground at the origin).
        law: The controller that flies, if not the built-in one (a guarded plugin, which
            falls back to the built-in; see :mod:`gcs.plugins`).
        make_trajectory: Builds a named trajectory (default: the core's generators; the
            plugin registry's adds the plugins').
        make_law: Builds a controller plugin by name from its parameters, flying with the
            given fallback (the ``controller`` command's hook; ValueError names a bad
            parameter). None: only the built-in controllers can be chosen.
        law_catalog: The controller plugins ``make_law`` builds, as
            :meth:`gcs.plugins.Plugin.describe` gives them (for the config).
        make_plant_option: Builds a plant plugin by name from its parameters (the
            ``plant_options`` command's hook). None: none can be switched on.
        plant_catalog: The plant plugins ``make_plant_option`` builds, described.
    """

    def __init__(
        self,
        config: NodeConfig,
        *,
        session: Any = None,
        initial_state: FloatArray | None = None,
        law: Controller | None = None,
        make_trajectory: Callable[..., Trajectory] | None = None,
        make_law: Callable[[str, dict[str, Any], Controller], Controller] | None = None,
        law_catalog: Sequence[dict[str, Any]] = (),
        make_plant_option: Callable[[str, dict[str, Any]], Any] | None = None,
        plant_catalog: Sequence[dict[str, Any]] = (),
    ) -> None:
        self.config = config
        self._make_law = make_law
        self._law_catalog = [dict(entry) for entry in law_catalog]
        self._make_plant_option = make_plant_option
        self._plant_catalog = [dict(entry) for entry in plant_catalog]
        self.plant_options: list[tuple[float, Any]] = []
        """(controller time switched on, guarded plant plugin) of each pushing the sim
        vehicle; a tick observer (:class:`gcs.plugins.PluginWatch`) applies them."""
        self.vehicle = config.vehicle_id
        self.dt = 1.0 / config.rate_hz
        self.settings = config.settings
        self.controller = KernelController(
            config.controller,
            gains=self.settings.gains,
            pid_gains=self.settings.pid_gains,
            options=self.settings.options,
            rate_hz=config.rate_hz,
        )
        self.law: Controller = self.controller if law is None else law
        self._started_with = self.law.name  # the config's `started_with`, never changed
        self._make_trajectory = make_trajectory or _core_make_trajectory
        gains, pid = self.controller.live_gains()
        self._ramps = (GainRamp.holding(gains), GainRamp.holding(pid))
        self.gains_rev = 0
        self.flight = Flight(config.limits)
        self.plant = SimPlant(config.plant_model, wind=config.wind)
        self._state0 = _spawn_state() if initial_state is None else np.array(initial_state)
        self.plant.reset(self._state0)
        self._alpha = lowpass_alpha(self.dt, config.mocap.cutoff_hz)
        self._memory = np.empty(ESTIMATOR_SIZE)
        self.estimate = np.zeros(STATE_SIZE)
        self._new_mocap(self._state0)
        self.command = np.zeros(CMD_SIZE)
        self.diag = np.zeros(DIAG_SIZE)
        self.reference = self.flight.reference(0.0)
        self.trajectory_info: TrajectoryInfo | None = None
        self.faults: list[str] = []
        self._inbox: collections.deque[_Pending] = collections.deque()
        # Bounded: without a bus nothing drains it, and a flood of refusals must not grow it.
        self._outbox: collections.deque[Event] = collections.deque(maxlen=1000)
        self._rmse = _RollingRmse(round(RMSE_WINDOW_S * config.rate_hz))
        self._status_every = max(1, round(config.rate_hz / config.status_hz))
        self._next_status_k = 0
        self._status_dirty = True
        self._last_heartbeat_ns: int | None = None
        self._tracking_since_ns: int | None = None
        self._mocap_tick: int | None = None
        self.loop = FixedRateLoop(
            self._tick,
            rate_hz=config.rate_hz,
            clock=config.clock,
            idle=self._apply_commands,
            rt_priority=config.rt_priority,
            stats_window=config.loop_stats_window,
        )
        self.t = 0.0
        self.k = 0
        self._config_bytes = b""
        self._session = session
        self._bus: list[Any] = []
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"gcs-{self.vehicle}")
        self._jobs_lock = threading.Lock()  # never taken by the loop thread
        self._trajectory_jobs = 0
        self.on_tick: list[Any] = []  # observers for recorders (called with the node)
        # Recorder hooks: each event as it is raised (on the raising thread), each status
        # as it is built (loop thread), and the raw mocap of the last tick.
        self.on_event: list[Any] = []
        self.on_status: list[Any] = []
        # A plant that talks to a real vehicle calls these with (name, fields, stamp_ns)
        # for each message it receives (MAVLink), from its own thread.
        self.on_vehicle_message: list[Any] = []
        self.stamp_ns = 0  # wall clock at the start of the current tick (telemetry's stamp)
        self.last_pose: FloatArray = np.zeros(len(POSE_COLUMNS))
        self.last_pose_valid = False
        self.failsafes = Failsafes(config.failsafe, weight=self.controller.vehicle.hover_thrust)
        self.hardware: HardwarePlant | None = None  # the live MAVLink plant, or None: sim
        self._hw_init = True  # restart the estimator at the next pose (a fresh fix)
        self._warm_up()
        if session is not None:
            self._declare(session)
        if config.plant == "mavlink":
            self._open_hardware()
        self._refresh_config()

    def _warm_up(self) -> None:
        """Loads (or compiles) every kernel a tick uses before the first tick runs."""
        state = self.plant.state.copy()
        scratch = SimPlant(self.config.plant_model, wind=self.config.wind)
        scratch.reset(state)
        cmd, _ = KernelController(self.config.controller).step(state, self.reference)
        scratch.step(cmd, self.dt)
        memory = self._memory.copy()
        estimator_update(
            state[list(POSE_COLUMNS)], True, self._alpha, self.dt, memory, np.zeros(STATE_SIZE)
        )
        release_compiler_pages()

    # ---- Zenoh (adapter edge) --------------------------------------------------------
    def _declare(self, session: Any) -> None:
        v = self.vehicle
        self._publisher = BackgroundPublisher()
        self._pub_telemetry = session.declare_publisher(keys.telemetry(v))
        self._pub_status = session.declare_publisher(keys.status(v))
        # Events are kept and numbered, so a UI that joins late or loses its link (a stall
        # over the 1 s lease) gets back the ones it missed.
        self._pub_events = declare_event_publisher(session, keys.events(v))
        self._bus += [self._pub_telemetry, self._pub_status, self._pub_events]
        self._bus.append(session.declare_queryable(keys.cmd_all(v), self._on_query))
        self._bus.append(session.declare_queryable(keys.config(v), self._on_config))
        self._bus.append(session.declare_subscriber(keys.heartbeat(v), self._on_heartbeat))
        self._bus.append(session.liveliness().declare_token(keys.alive(v)))

    def close(self) -> None:
        """Undeclares everything on the bus (the session itself belongs to the caller)."""
        self._worker.shutdown(wait=False, cancel_futures=True)
        if self.hardware is not None:
            self.hardware.close()
            self.hardware = None
        if self._session is not None:
            self._publisher.close()
        for entity in reversed(self._bus):
            try:
                entity.undeclare()
            except Exception:  # an already-closed session: nothing left to undeclare
                _log.debug("undeclare failed", exc_info=True)
        self._bus.clear()

    def _on_config(self, query: Any) -> None:
        query.reply(query.key_expr, self._config_bytes)

    def _on_heartbeat(self, sample: Any) -> None:
        try:
            decode_heartbeat(sample.payload)
        except ValueError:
            return  # a malformed heartbeat is not a heartbeat
        self._last_heartbeat_ns = time.monotonic_ns()

    def _on_query(self, query: Any) -> None:
        try:
            name = keys.command_of(query.key_expr)
        except ValueError as exc:
            query.reply(query.key_expr, encode_reply(ok=False, error=str(exc)))
            return
        payload = query.payload.to_bytes() if query.payload is not None else b""
        if name in ("trajectory", "controller", "plant_options"):
            # Building and checking a trajectory takes milliseconds (a plugin controller's
            # constructor is a student's code); on their own worker neither can hold up the
            # queries behind them (an estop among them).
            with self._jobs_lock:
                busy = self._trajectory_jobs >= MAX_TRAJECTORY_JOBS
                if not busy:
                    self._trajectory_jobs += 1
            if busy:
                error = f"{name}: still busy with earlier requests; try again"
                query.reply(query.key_expr, encode_reply(ok=False, error=error))
                query.drop()
                return
            self._worker.submit(self._answer_trajectory, query, name, payload)
        else:
            self._answer(query, name, payload)

    def _answer_trajectory(self, query: Any, name: str, payload: bytes) -> None:
        try:
            self._answer(query, name, payload)
        finally:
            with self._jobs_lock:
                self._trajectory_jobs -= 1

    def _answer(self, query: Any, name: str, payload: bytes) -> None:
        try:
            reply = self.submit(name, payload)
        except Exception as exc:  # every query gets its one reply, whatever went wrong
            _log.exception("command %s failed", name)
            reply = encode_reply(ok=False, error=f"{name}: internal error ({type(exc).__name__})")
        try:
            query.reply(query.key_expr, reply)
        finally:
            query.drop()

    def submit(self, name: str, payload: bytes) -> bytes:
        """Decodes a command, has the loop apply it at the next tick, returns the reply.

        Called on a Zenoh thread (or a test's); blocks only that thread.
        """
        try:
            request = decode_request(name, payload)
        except (BadRequest, ValueError) as exc:
            error = str(exc).splitlines()[0]
            self._event("command", name, ok=False, detail=error)
            return encode_reply(ok=False, error=error)
        prepared: Any = None
        if isinstance(request, TrajectoryRequest | ControllerRequest | PlantOptionsRequest):
            # Building and checking a trajectory (or a plugin controller) can take
            # milliseconds: do it here, on the requester's thread, and leave the loop only
            # the state check.
            started = time.monotonic()
            try:
                if isinstance(request, TrajectoryRequest):
                    prepared = self._prepare_trajectory(request)
                else:
                    if isinstance(request, ControllerRequest):
                        prepared = self._prepare_law(request)
                    else:
                        prepared = self._prepare_plant_options(request)
                    # A student's constructor ran: past the budget its requester may have
                    # given up, and a command must not take effect after a failed reply.
                    took = time.monotonic() - started
                    if took > PLUGIN_BUILD_BUDGET_S:
                        raise ValueError(
                            f"{name}: the plugin took {took:.1f} s to build (at most "
                            f"{PLUGIN_BUILD_BUDGET_S:g} s); nothing changed"
                        )
            except (Refused, ValueError) as exc:
                error = str(exc).splitlines()[0]
                self._event("command", name, ok=False, detail=error, requester=request.requester)
                return encode_reply(ok=False, error=error)
        pending = _Pending(name, request, Future(), prepared)
        self._inbox.append(pending)
        self.loop.wake()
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

    # ---- commands (on the loop thread, at a tick boundary) ---------------------------
    def _apply_commands(self) -> None:
        while self._inbox:
            pending = self._inbox.popleft()
            if not pending.reply.set_running_or_notify_cancel():
                continue  # its requester gave up waiting
            requester = pending.request.requester
            try:
                data = self._apply(pending.name, pending.request, pending.prepared)
            except (Refused, ValueError) as exc:
                error = str(exc).splitlines()[0]
                asked = pending.request  # a refused gain change still says what was asked
                asked_for = {"new": dict(asked.gains)} if isinstance(asked, GainsRequest) else None
                self._event(
                    "command",
                    pending.name,
                    ok=False,
                    detail=error,
                    requester=requester,
                    data=asked_for,
                )
                pending.reply.set_result({"ok": False, "error": error})
                continue
            except Exception as exc:  # a bug must not hang the reply or skip the tick
                _log.exception("command %s raised", pending.name)
                error = f"{pending.name}: internal error ({type(exc).__name__}); nothing changed"
                self._fault("command_error", error)
                pending.reply.set_result({"ok": False, "error": error})
                continue
            self._status_dirty = True
            detail = data.pop("detail", "accepted")
            self._event(
                "command", pending.name, detail=detail, requester=requester, data=dict(data)
            )
            pending.reply.set_result({"ok": True, **data})

    def _apply(self, name: str, request: CommandRequest, pending_prepared: Any) -> dict[str, Any]:
        t, est, flight = self.t, self.estimate, self.flight
        before = flight.state
        if name == "gains":
            assert isinstance(request, GainsRequest)
            return self._apply_gains(request.gains)
        if name == "trajectory":
            traj, info = pending_prepared
            self.flight.set_trajectory(traj, checked=True)
            self.trajectory_info = info
            return {"duration": traj.duration}
        hw = self.hardware
        if name == "arm":
            if hw is not None:
                self._check_hardware_arm(hw)
            flight.arm(t, est)
            self.law.reset()  # no integrator carries over from the last flight
            if hw is not None:
                hw.link.request_arm()
        elif name == "disarm":
            flight.disarm(t)
            if hw is not None:
                hw.link.request_disarm()
        elif name == "takeoff":
            assert isinstance(request, TakeoffRequest)
            if hw is not None and not hw.link.ready:
                raise Refused(
                    f"takeoff: the vehicle is not armed in {hw.link.profile.attitude_mode_name} "
                    f"yet (arming: {hw.link.phase})"
                )
            flight.takeoff(t, est, height=request.height)
        elif name == "land":
            flight.land(t)
        elif name == "hold":
            flight.hold(t)
        elif name == "start":
            flight.start(t)
            self._rmse.reset()
        elif name == "estop":
            flight.estop(t)
            if hw is not None:
                hw.link.request_disarm(force=True)
        elif name == "plant":
            assert isinstance(request, PlantRequest)
            return self._apply_plant(request.plant)
        elif name == "controller":
            return self._apply_law(pending_prepared)
        elif name == "plant_options":
            return self._apply_plant_options(pending_prepared)
        elif name == "reset":
            flight.reset_done(est)  # refuses unless DISARMED or ESTOP
            if hw is not None:
                return {"detail": "estop cleared (the MAVLink vehicle stays where it is)"}
            self.plant.reset(self._state0)
            self._new_mocap(self._state0)
            self.law.reset()
            return {"detail": "sim vehicle back on the ground"}
        if flight.state != before:
            self._state_event(before)
        return {"flight_state": flight.state.value}

    def _apply_gains(self, changes: dict[str, float]) -> dict[str, Any]:
        old = self.settings
        new = apply_gain_request(old, changes)
        ramp = self.config.gain_ramp_s if self.flight.state in AIRBORNE else 0.0
        self.settings = new
        self._ramps[0].retarget(new.gains.to_array(), self.t, ramp)
        self._ramps[1].retarget(new.pid_gains.to_array(), self.t, ramp)
        self.gains_rev += 1
        before = {**old.gains.as_dict(), **old.pid_gains.as_dict()}
        self._refresh_config()
        return {
            "gains_rev": self.gains_rev,
            "ramp_s": ramp,
            "old": {k: before[k] for k in changes},
            "new": {k: float(v) for k, v in changes.items()},
        }

    def _prepare_trajectory(self, request: TrajectoryRequest) -> tuple[Trajectory, TrajectoryInfo]:
        """Builds the requested trajectory and checks it against the limits (pure work,
        safe on any thread)."""
        traj: Trajectory  # the bus already checked that exactly one of the two is given
        if request.name is not None:
            traj = self._make_trajectory(request.name, **request.params)
            name, params = request.name, dict(request.params)
        else:
            assert request.waypoints is not None
            wps = request.waypoints
            if not 2 <= len(wps) <= MAX_WAYPOINTS:
                raise ValueError(
                    f"trajectory: waypoints must number 2 to {MAX_WAYPOINTS}, got {len(wps)}"
                )
            longest = self.flight.limits.max_duration_s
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
        self.flight.check_trajectory(traj)
        info = TrajectoryInfo(name=name, params=params, duration=traj.duration, progress=0.0)
        return traj, info

    def controller_names(self) -> tuple[str, ...]:
        """What the ``controller`` command can choose: the built-ins, then the plugins."""
        return (*CONTROLLER_KINDS, *(str(e["name"]) for e in self._law_catalog))

    def _prepare_law(self, request: ControllerRequest) -> tuple[str, Controller | None]:
        """Checks the choice and builds a plugin controller (safe on any thread)."""
        name, names = request.name, self.controller_names()
        if name not in names:
            raise ValueError(f"controller: name must be one of {', '.join(names)}, got {name!r}")
        if name in CONTROLLER_KINDS:
            if request.params:
                raise ValueError(
                    f"controller: {name} takes no params (tune it with the gains command)"
                )
            return name, None
        assert self._make_law is not None  # a catalog entry comes with its factory
        return name, self._make_law(name, dict(request.params), self.controller)

    def _apply_law(self, prepared: tuple[str, Controller | None]) -> dict[str, Any]:
        name, law = prepared
        if self.flight.state != FlightState.DISARMED:
            raise Refused(f"controller: switch only while DISARMED, now {self.flight.state.value}")
        before = self.law.name
        if law is None:
            self.controller.select(name)
            self.law = self.controller
        else:
            self.controller.select("smc")  # a plugin's fallback is the paper's SMC
            self.law = law
        self.law.reset()
        self._refresh_config()
        return {"controller": name, "detail": f"{before} -> {name}"}

    def _prepare_plant_options(self, request: PlantOptionsRequest) -> list[Any]:
        """Checks and builds the plant plugins asked for (safe on any thread)."""
        names = [str(e["name"]) for e in self._plant_catalog]
        built = []
        for option in request.options:
            if option.name not in names:
                have = ", ".join(names) or "none loaded"
                raise ValueError(f"plant_options: name must be one of {have}, got {option.name!r}")
            assert self._make_plant_option is not None  # a catalog comes with its factory
            built.append(self._make_plant_option(option.name, dict(option.params)))
        return built

    def _apply_plant_options(self, built: list[Any]) -> dict[str, Any]:
        if self.hardware is not None and built:
            raise Refused(
                "plant_options: the sim plant only (the MAVLink vehicle flies in real air)"
            )
        before = [o.plugin for _, o in self.plant_options]
        self.plant_options = [(self.t, option) for option in built]
        names = [o.plugin for o in built]
        self._refresh_config()
        detail = f"{', '.join(before) or 'none'} -> {', '.join(names) or 'none'}"
        return {"plant_options": names, "detail": detail}

    def _apply_plant(self, plant: str) -> dict[str, Any]:
        if self.flight.state != FlightState.DISARMED:
            raise Refused(f"plant: switch only while DISARMED, now {self.flight.state.value}")
        have = "sim, mavlink" if self.config.mavlink is not None else "sim"
        if plant not in have.split(", "):
            raise Refused(f"plant: {plant!r} is not available in this controller; have: {have}")
        if plant == self.plant_kind:
            return {"plant": plant}
        if plant == "sim":
            assert self.hardware is not None
            self.hardware.close()
            self.hardware = None
            self.failsafes = Failsafes(self.config.failsafe, weight=self.failsafes.weight)
            self._new_mocap(self.plant.state.copy())
        else:
            self._open_hardware()
            self.plant_options = []  # sim forces mean nothing to a vehicle in real air
        self.law.reset()
        self._refresh_config()
        return {"plant": plant}

    @property
    def plant_kind(self) -> str:
        """Which plant is live: ``sim`` or ``mavlink``."""
        return "sim" if self.hardware is None else "mavlink"

    def _open_hardware(self) -> None:
        from gcs.vehicles.hardware import HardwarePlant

        assert self.config.mavlink is not None
        self.hardware = HardwarePlant(
            self.config.mavlink,
            mocap=self.config.mocap_source,
            session=self._session,
            vehicle_id=self.vehicle,
            weight=self.controller.vehicle.hover_thrust,
            tilt_max=math.radians(self.config.limits.tilt_max_deg),
        )
        # The same list object: a recorder attached later is seen by the receiver too.
        self.hardware.link.message_observers = self.on_vehicle_message
        self._hw_init = True
        self._mocap_tick = None

    def _check_hardware_arm(self, hw: HardwarePlant) -> None:
        try:
            hw.link.check_arm()
        except ValueError as exc:
            raise Refused(str(exc)) from None
        age = hw.mocap_age_s()
        limit = self.config.failsafe.mocap_hold_s
        if age is None or age > limit:
            seen = "none yet" if age is None else f"last {age * 1e3:.0f} ms ago"
            raise Refused(f"arm: no fresh mocap pose ({seen}; needs one within {limit:g} s)")

    def place(self, state: FloatArray) -> None:
        """Puts the sim vehicle at ``state`` and restarts the mocap and estimator there
        (before the loop runs: scenarios start in the air)."""
        self._state0 = np.array(state, dtype=np.float64)
        self.plant.reset(self._state0)
        self._new_mocap(self._state0)
        self.law.reset()

    # ---- per tick --------------------------------------------------------------------
    def _new_mocap(self, state0: FloatArray) -> None:
        self._mocap = SimMocap(self.config.mocap, seed=self.config.seed, state0=state0, dt=self.dt)
        estimator_init(state0, self.dt, self._memory)

    def _tick(self, k: int, t: float) -> None:
        self.k, self.t = k, t
        self.stamp_ns = time.time_ns()
        self._apply_commands()
        hw = self.hardware
        if hw is None:
            pose, valid = self._mocap.sample(self.plant.state)
        else:
            pose, valid = hw.sample()
            if valid and self._hw_init:  # a fresh fix: start the estimator there
                state = np.zeros(STATE_SIZE)
                state[list(POSE_COLUMNS)] = pose
                estimator_init(state, self.dt, self._memory)
                self._hw_init = False
        self.last_pose, self.last_pose_valid = pose, valid
        estimator_update(pose, valid, self._alpha, self.dt, self._memory, self.estimate)
        if valid:
            self._mocap_tick = k
        before = self.flight.state
        changed = self.flight.update(t, self.estimate)
        if changed is not None:
            self._state_event_to(changed, before)
            if changed == FlightState.DISARMED and hw is not None:
                hw.link.request_disarm()  # landed
        self._check_operator(t)
        self._check_failsafes(t)
        self.reference = self.flight.reference(t)
        self._ramps[0].at(t)
        self._ramps[1].at(t)
        if self.flight.motors_on:
            cmd, diag = self.law.step(self.estimate, self.reference)
            self.command[:] = cmd
            self.diag[:] = diag
            if diag[16] > 0.5 and "guard" not in self.faults:
                self._fault("guard", "non-finite command replaced by level hover thrust")
            if self.flight.state in (FlightState.TRACKING, FlightState.HOVER):
                self._rmse.add(self.estimate[0:3] - self.reference[0:3])
        else:
            self.command[:] = 0.0
            self.diag[:] = 0.0
        if self.flight.motors_on:
            self.failsafes.override(self.command)
        if hw is not None:  # on the wire first: observers (recorders) come after
            hw.send(
                self.command, motors_on=self.flight.motors_on, psi=self.estimate[PSI], dt=self.dt
            )
        for observer in self.on_tick:
            observer(self)
        if hw is None:
            self.plant.step(self.command, self.dt)
        else:
            for ev in hw.events():
                if ev.kind == "fault":
                    self._link_fault(ev.name, ev.detail, ev.data)
                else:
                    self._event("info", ev.name, detail=ev.detail, data=ev.data)
        if self._session is not None:
            self._publish(k, t)
        elif self.on_status and self._status_due(k):
            self._status_dirty = False
            status = self.status()
            for observer in self.on_status:
                observer(status)

    def _mocap_age(self) -> float | None:
        if self.hardware is not None:
            return self.hardware.mocap_age_s()
        return None if self._mocap_tick is None else (self.k - self._mocap_tick) * self.dt

    def _check_failsafes(self, t: float) -> None:
        """Mocap stale or lost, link lost, geofence: each enters its failsafe state once."""
        hw = self.hardware
        lim = self.flight.limits
        margin = self.config.failsafe.fence_margin_m
        est = self.estimate
        outside = False
        for i in range(3):  # plain floats: numpy's reductions cost ~50 µs a tick here
            if not lim.fence_min[i] - margin <= est[i] <= lim.fence_max[i] + margin:
                outside = True
        link_ok = None if hw is None else hw.link.link_ok()
        if hw is not None:
            self._watch_link(link_ok)
        before_fs = self.failsafes.state
        new, action = self.failsafes.update(
            t,
            airborne=self.flight.motors_on,
            mocap_age_s=self._mocap_age(),
            link_ok=link_ok,
            outside_fence=outside,
        )
        if new is not None:
            self._status_dirty = True
            fault = FAULT_OF.get(new)
            old_fault = FAULT_OF.get(before_fs)
            if old_fault is not None and old_fault != fault and old_fault in self.faults:
                self.faults.remove(old_fault)
            if fault is not None:
                data: dict[str, Any] = {"failsafe": new.value, "mocap_age_s": self._mocap_age()}
                if hw is not None:
                    data["counts"] = hw.counts()
                self._fault(fault, f"failsafe {new.value}", data=data)
            else:
                self._event(
                    "info",
                    "failsafe_cleared",
                    detail=f"{before_fs.value} ended",
                    data={"failsafe": new.value, "from": before_fs.value},
                )
        if action is None:
            return
        before = self.flight.state
        state = self.flight.state
        if action == "hold" and state in (FlightState.TAKEOFF, FlightState.TRACKING):
            self.flight.hold(t)
        elif action == "land" and state in (
            FlightState.TAKEOFF,
            FlightState.HOVER,
            FlightState.TRACKING,
        ):
            self.flight.land(t)
        elif action == "off":
            self._fault("mocap_lost", "blind descent timed out: motors off")
            self.flight.estop(t)
            if hw is not None:
                hw.link.request_disarm(force=True)
        if self.flight.state != before:
            self._state_event(before)

    def _watch_link(self, link_ok: bool | None) -> None:
        """The link_lost fault also shows on the ground (the failsafe acts in the air)."""
        if link_ok is False and "link_lost" not in self.faults and self.hardware is not None:
            link = self.hardware.link
            age = link.heartbeat_age_s()
            if age is None and self.k * self.dt <= link.config.heartbeat_timeout_s + 1.5:
                return  # just opened: the first heartbeat may be a second away
            seen = "never heard" if age is None else f"last heartbeat {age:.1f} s ago"
            self._fault("link_lost", f"the vehicle stopped talking ({seen})")
        elif link_ok and "link_lost" in self.faults:
            self.faults.remove("link_lost")
            self._status_dirty = True
            self._event("info", "link_back", detail="vehicle heartbeats resumed")

    def _link_fault(self, name: str, detail: str, data: dict[str, Any]) -> None:
        """A fault the vehicle link reported; some change the flight to match the vehicle."""
        self._fault(name, detail, data=data)
        before = state = self.flight.state
        if name in ("arm_failed", "mode_failed") and state == FlightState.ARMED:
            self.flight.disarm(self.t)
        elif name == "vehicle_disarmed" and state != FlightState.DISARMED:
            self.flight.estop(self.t)  # the motors are off whatever we ask: say so
        elif name == "vehicle_mode" and state in (FlightState.HOVER, FlightState.TRACKING):
            self.flight.land(self.t)  # its own failsafe flies now; if it hands back, land
        if self.flight.state != before:
            self._state_event(before)

    def _check_operator(self, t: float) -> None:
        timeout = self.config.operator_timeout_s
        if timeout <= 0.0 or self.config.clock == "sim":
            return  # heartbeats are wall-clock; a sim-clock flight has no operator to lose
        if self.flight.state != FlightState.TRACKING:
            self._tracking_since_ns = None
            return
        now = time.monotonic_ns()
        if self._tracking_since_ns is None:
            self._tracking_since_ns = now
        last = self._last_heartbeat_ns
        # Silence counts from the later of the last heartbeat and the start of tracking.
        since = self._tracking_since_ns if last is None else max(last, self._tracking_since_ns)
        if (now - since) / 1e9 <= timeout:
            if "operator_lost" in self.faults:  # heartbeats are back (action "none")
                self.faults.remove("operator_lost")
                self._status_dirty = True
                self._event("info", "operator_back", detail="operator heartbeats resumed")
            return
        if "operator_lost" in self.faults:
            return  # raised once, on the edge
        self._fault("operator_lost", f"no operator heartbeat for {timeout:g} s while tracking")
        before = self.flight.state
        if self.config.operator_action == "hold":
            self.flight.hold(t)
        elif self.config.operator_action == "land":
            self.flight.land(t)
        if self.flight.state != before:
            self._state_event(before)

    def _operator_age(self) -> float | None:
        last = self._last_heartbeat_ns
        return None if last is None else (time.monotonic_ns() - last) / 1e9

    def raise_fault(self, name: str, detail: str) -> None:
        """Raises fault ``name`` (a status fault and a fault event); loop thread only."""
        self._fault(name, detail)

    def hold(self) -> bool:
        """Stops a climb or a trajectory where the vehicle is (TAKEOFF or TRACKING → HOVER),
        with its state event; loop thread only. Returns False, changing nothing, in any
        other state: on the ground, already hovering, or landing (which goes on)."""
        before = self.flight.state
        if before not in (FlightState.TAKEOFF, FlightState.TRACKING):
            return False
        self.flight.hold(self.t)
        self._state_event(before)
        return True

    def _fault(self, name: str, detail: str, *, data: dict[str, Any] | None = None) -> None:
        if name not in self.faults:
            self.faults.append(name)
        self._status_dirty = True
        self._event("fault", name, ok=False, detail=detail, data=data)

    def _state_event(self, before: FlightState) -> None:
        self._state_event_to(self.flight.state, before)

    def _state_event_to(self, state: FlightState, before: FlightState | None = None) -> None:
        self._status_dirty = True
        if state == FlightState.TRACKING:
            self.faults = [f for f in self.faults if f != "operator_lost"]
        self._event("state", state.value, data={"from": before.value if before else None})

    def _event(
        self,
        kind: Any,
        name: str,
        *,
        ok: bool = True,
        detail: str = "",
        requester: str | None = None,
        data: dict[str, Any] | None = None,
    ) -> None:
        event = Event(
            vehicle=self.vehicle,
            stamp_ns=time.time_ns(),
            t=self.t,
            kind=kind,
            name=name,
            ok=ok,
            detail=detail,
            requester=requester,
            data=data or {},
        )
        self._outbox.append(event)
        for observer in self.on_event:
            observer(event)

    def _publish(self, k: int, t: float) -> None:
        out = self._publisher
        out.put(
            self._pub_telemetry,
            encode_telemetry(
                vehicle=self.vehicle,
                seq=k,
                t=t,
                state=self.estimate,
                ref=self.reference,
                s=self.diag[0:4],
                cmd=self.command,
                flight_state=self.flight.state.value,
                gains_rev=self.gains_rev,
                stamp_ns=self.stamp_ns,
            ),
            droppable=True,
        )
        while self._outbox:
            out.put(self._pub_events, encode(self._outbox.popleft()), droppable=False)
        if self._status_due(k):
            status = self.status()
            for observer in self.on_status:
                observer(status)
            out.put(self._pub_status, encode(status), droppable=False)
            self._status_dirty = False

    def _status_due(self, k: int) -> bool:
        # By deadline, not k % every: an overrun skips deadlines, and a skipped multiple of
        # `every` would otherwise drop that period's status.
        every = self._status_every
        if k == 0 or k < self._next_status_k - every:  # a new run counts k from 0 again
            self._next_status_k = 0
        if k >= self._next_status_k:
            self._next_status_k = (k // every + 1) * every
            return True
        return self._status_dirty

    # ---- views -----------------------------------------------------------------------
    def status(self) -> Status:
        """The current status message."""
        stats: LoopStats = self.loop.stats()
        info = self.trajectory_info
        if info is not None:
            info = msgspec.structs.replace(info, progress=self.flight.trajectory_progress(self.t))
        rmse = self._rmse.mm()
        mocap_age = self._mocap_age()
        hw = self.hardware
        jitter = stats.period_jitter_ms.p99
        return Status(
            vehicle=self.vehicle,
            stamp_ns=time.time_ns(),
            t=self.t,
            armed=self.flight.state not in (FlightState.DISARMED, FlightState.ESTOP),
            flight_state=self.flight.state.value,
            plant=self.plant_kind,
            controller=self.law.name,
            gains={**self.settings.gains.as_dict(), **self.settings.pid_gains.as_dict()},
            gains_rev=self.gains_rev,
            trajectory=info,
            loop=LoopMsg(
                rate_hz=stats.rate_hz if math.isfinite(stats.rate_hz) else 0.0,
                jitter_p99_ms=jitter if math.isfinite(jitter) else 0.0,
                overruns=stats.overruns,
            ),
            link_age_s=None if hw is None else hw.link.link_age_s(),  # None: the sim plant
            mocap_age_s=mocap_age,
            operator_age_s=self._operator_age(),
            faults=list(self.faults),
            rmse_mm=RmseMsg(x=rmse[0], y=rmse[1], z=rmse[2]),
            plant_options=[o.plugin for _, o in self.plant_options if not o.fault],
        )

    def config_snapshot(self) -> dict[str, Any]:
        """The whole current configuration (the ``config`` queryable's reply)."""
        c = self.config
        return {
            "schema": 1,
            "vehicle": self.vehicle,
            "controller": self.law.name,
            "started_with": self._started_with,
            "controllers": [
                *({"name": n, "kind": "built-in", "params": []} for n in CONTROLLER_KINDS),
                *self._law_catalog,
            ],
            "plant_options": list(self._plant_catalog),
            "rate_hz": c.rate_hz,
            "clock": c.clock,
            "plant": self._plant_snapshot(),
            "mocap": dataclasses.asdict(c.mocap),
            "seed": c.seed,
            "gains": {**self.settings.gains.as_dict(), **self.settings.pid_gains.as_dict()},
            "gain_limits": {k: list(v) for k, v in FLIGHT_GAIN_LIMITS.items()},
            "options": dataclasses.asdict(self.settings.options),
            "limits": dataclasses.asdict(c.limits),
            "gain_ramp_s": c.gain_ramp_s,
            "operator": {"timeout_s": c.operator_timeout_s, "action": c.operator_action},
            "status_hz": c.status_hz,
        }

    def _plant_snapshot(self) -> dict[str, Any]:
        c = self.config
        out: dict[str, Any] = {"kind": "sim", "model": c.plant_model, "wind_n": list(c.wind)}
        if c.mavlink is not None:
            out["kind"] = self.plant_kind
            out["mavlink"] = dataclasses.asdict(c.mavlink)
            # What the thrust map divides by: `gcs logs calibrate` rebuilds the throttle sent.
            out["weight_n"] = self.controller.vehicle.hover_thrust
            out["gravity"] = self.controller.vehicle.gravity
            out["mocap_source"] = c.mocap_source
        out["failsafe"] = dataclasses.asdict(c.failsafe)
        return out

    def _refresh_config(self) -> None:
        import json

        self._config_bytes = json.dumps(self.config_snapshot()).encode()

    # ---- running ---------------------------------------------------------------------
    def run(self, *, ticks: int | None = None, stop: threading.Event | None = None) -> None:
        """Runs the loop on this thread until ``ticks`` ran, ``stop`` is set or
        :meth:`stop` is called."""
        self._event("info", "started", detail=f"{self.law.name} on the {self.plant_kind} plant")
        self.loop.run(ticks=ticks, stop=stop)

    def stop(self) -> None:
        """Asks the loop to return after the current tick (thread-safe)."""
        self.loop.stop()
