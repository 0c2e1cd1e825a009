"""The controller process of one vehicle: the fixed-rate loop wired to the plant and the
flight state machine.

The node owns the loop and the plant; its collaborators each do one job:

- :mod:`gcs.controller.commands`: the command queue and its table (one entry per command);
- :mod:`gcs.controller.safety`: the fault set and the checks that raise and clear faults;
- :mod:`gcs.controller.port`: the Zenoh keys, the query answering and the publishing;
- :mod:`gcs.controller.views`: the status message and the config reply;
- :mod:`gcs.controller.flight`: the flight state machine (pure, no clock of its own).

Threads. The loop runs on the thread that calls :meth:`ControllerNode.run`; ``_tick`` and
everything it calls (the commands' apply steps, the safety checks, publishing) run there.
Zenoh delivers queries and heartbeats on its own threads; a query is decoded and checked
there, then handed to the loop through the command queue and applied at the next tick
boundary, where it either takes effect whole or not at all. The Zenoh thread waits for that
verdict and replies. The loop hands what it publishes to a publishing thread
(:mod:`gcs.controller._publisher`), so it never waits for Zenoh, a lock held by another
thread, the disk or the UI.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from gcs.bus import keys
from gcs.bus.messages import Event, Status, TrajectoryInfo
from gcs.controller import views
from gcs.controller._memory import release_compiler_pages
from gcs.controller.commands import CommandQueue
from gcs.controller.flight import Flight, FlightLimits, FlightState, Refused
from gcs.controller.follower import VehicleFollower
from gcs.controller.gains import GainRamp
from gcs.controller.loop import FixedRateLoop
from gcs.controller.port import BusPort, StatusThrottle
from gcs.controller.safety import FaultSet, SafetyMonitor
from gcs.core.controller import CONTROLLER_KINDS, Controller, ControllerName, KernelController
from gcs.core.envelope import GainEnvelope
from gcs.core.estimator import (
    ESTIMATOR_SIZE,
    MocapNoise,
    estimator_init,
    estimator_update,
    lowpass_alpha,
)
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, POSE_COLUMNS, PSI, STATE_SIZE
from gcs.core.metrics import RollingRmse
from gcs.core.settings import ControllerSettings
from gcs.core.trajectories import Trajectory
from gcs.core.trajectories import make_trajectory as _core_make_trajectory
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.mocap import SimMocap
from gcs.sim.plant import PlantModel, SimPlant
from gcs.vehicles.failsafe import FailsafeConfig, Failsafes

if TYPE_CHECKING:
    from gcs.vehicles.hardware import HardwarePlant
    from gcs.vehicles.mavlink import MavlinkConfig

__all__ = ["ControllerNode", "NodeConfig", "OperatorLossAction"]

FloatArray = npt.NDArray[np.float64]
OperatorLossAction = Literal["hold", "land", "none"]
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
        plant_vehicle_model: Coefficients of the identified sim plant (``gcs identify``'s
            file), or None for the paper's.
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
        mocap_bridge: With ``zenoh``: the bridge id (``Pose.source``) the gate trusts; None:
            the first one it accepts.
        failsafe: Failsafe thresholds (:mod:`gcs.vehicles.failsafe`).
        envelope: What an in-flight gain change must keep (:mod:`gcs.core.envelope`);
            None lifts it for the sim plant (lessons show what bad gains do). A MAVLink
            vehicle always keeps the default one.
        allow_no_log: Arm even while the flight log cannot be written (``log_failed``).
        hover_thrust: The MAVLink vehicle's hover throttle: ``fixed`` (as given; a flight
            that ``gcs logs calibrate`` can read) or ``learn`` (online, from the given one;
            :mod:`gcs.core.hover_thrust`; opt-in while it overshoots on a spooling vehicle).
    """

    vehicle_id: str = "v1"
    controller: ControllerName = "smc"
    rate_hz: float = 120.0
    clock: Literal["real", "sim"] = "real"
    plant_model: PlantModel = "autopilot"
    plant_vehicle_model: VehicleModel | None = None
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
    mocap_bridge: str | None = None
    failsafe: FailsafeConfig = dataclasses.field(default_factory=FailsafeConfig)
    envelope: GainEnvelope | None = dataclasses.field(default_factory=GainEnvelope)
    allow_no_log: bool = False
    hover_thrust: Literal["learn", "fixed"] = "fixed"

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
        if self.hover_thrust not in ("learn", "fixed"):
            raise ValueError(f"hover thrust must be learn or fixed, got {self.hover_thrust!r}")
        if self.operator_action not in ("hold", "land", "none"):
            raise ValueError(
                f"operator action must be hold, land or none, got {self.operator_action!r}"
            )
        if not 0.5 <= self.status_hz <= 50.0:
            raise ValueError(f"status rate must be in [0.5, 50] Hz, got {self.status_hz:g}")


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
        self.make_law = make_law
        self.law_catalog = [dict(entry) for entry in law_catalog]
        self.make_plant_option = make_plant_option
        self.plant_catalog = [dict(entry) for entry in plant_catalog]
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
        self.started_with = self.law.name  # the config's `started_with`, never changed
        self.make_trajectory = make_trajectory or _core_make_trajectory
        gains, pid = self.controller.live_gains()
        self.ramps = (GainRamp.holding(gains), GainRamp.holding(pid))
        """The blends the kernels read their gains from (sliding-mode, PID)."""
        self.gains_rev = 0
        self.flight = Flight(config.limits)
        self.plant = SimPlant(
            config.plant_model, vehicle_model=config.plant_vehicle_model, wind=config.wind
        )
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
        # Bounded: without a bus nothing drains it, and a flood of refusals must not grow it.
        self.outbox: collections.deque[Event] = collections.deque(maxlen=1000)
        self._outbox = self.outbox  # the name the recorder's and the plugins' tests read
        self.throttle = StatusThrottle(round(config.rate_hz / config.status_hz))
        self.faults = FaultSet(emit=self.event, changed=self.mark_status_dirty)
        self.safety = SafetyMonitor(self)
        self.commands = CommandQueue(self)
        self.rmse = RollingRmse(round(RMSE_WINDOW_S * config.rate_hz))
        self._mocap_tick: int | None = None
        self.loop = FixedRateLoop(
            self._tick,
            rate_hz=config.rate_hz,
            clock=config.clock,
            idle=self.commands.apply_pending,
            rt_priority=config.rt_priority,
            stats_window=config.loop_stats_window,
        )
        self.t = 0.0
        self.k = 0
        self.config_bytes = b""
        """The config reply, JSON (rebuilt by the loop after a change; Zenoh reads it)."""
        self._session = session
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
        self.follower: VehicleFollower | None = None  # keeps the flight in step with it
        self._hw_init = True  # restart the estimator at the next pose (a fresh fix)
        self._warm_up()
        self.port = None if session is None else BusPort(self, session, self.outbox)
        if config.plant == "mavlink":
            self._open_hardware()
        self.refresh_config()

    def _warm_up(self) -> None:
        """Loads (or compiles) every kernel a tick uses before the first tick runs."""
        state = self.plant.state.copy()
        scratch = SimPlant(
            self.config.plant_model,
            vehicle_model=self.config.plant_vehicle_model,
            wind=self.config.wind,
        )
        scratch.reset(state)
        cmd, _ = KernelController(self.config.controller).step(state, self.reference)
        scratch.step(cmd, self.dt)
        memory = self._memory.copy()
        estimator_update(
            state[list(POSE_COLUMNS)], True, self._alpha, self.dt, memory, np.zeros(STATE_SIZE)
        )
        release_compiler_pages()

    def close(self) -> None:
        """Closes the vehicle link and undeclares everything on the bus (the session itself
        belongs to the caller)."""
        if self.hardware is not None:
            self.hardware.close()
            self.hardware = None
        if self.port is not None:
            self.port.close()

    # ---- the collaborators' entry points ----------------------------------------------
    def submit(self, name: str, payload: bytes) -> bytes:
        """Decodes a command, has the loop apply it at the next tick, returns the reply
        (:meth:`gcs.controller.commands.CommandQueue.submit`; any thread but the loop's)."""
        return self.commands.submit(name, payload)

    def status(self) -> Status:
        """The current status message (loop thread, or while the loop is not running)."""
        return views.status(self)

    def config_snapshot(self) -> dict[str, Any]:
        """The whole current configuration (the ``config`` queryable's reply)."""
        return views.config_snapshot(self)

    def refresh_config(self) -> None:
        """Rebuilds the config reply after a change (loop thread)."""
        self.config_bytes = json.dumps(self.config_snapshot()).encode()

    def mark_status_dirty(self) -> None:
        """Publishes a status at the next tick, not at the next period."""
        self.throttle.dirty = True

    def raise_fault(self, name: str, detail: str) -> None:
        """Raises fault ``name`` (a status fault and a fault event); loop thread only."""
        self.faults.raise_fault(name, detail)

    def event(
        self,
        kind: Any,
        name: str,
        *,
        ok: bool = True,
        detail: str = "",
        requester: str | None = None,
        data: dict[str, Any] | None = None,
    ) -> None:
        """Emits an event: onto the bus at the next tick, and to each ``on_event`` observer
        now (on the calling thread)."""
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
        self.outbox.append(event)
        for observer in self.on_event:
            observer(event)

    def state_event(self, before: FlightState) -> None:
        """The flight left ``before`` for its current state: the status and an event."""
        self._state_event_to(self.flight.state, before)

    def _state_event_to(self, state: FlightState, before: FlightState | None = None) -> None:
        self.mark_status_dirty()
        self.safety.state_entered(state)
        self.event("state", state.value, data={"from": before.value if before else None})

    def hold(self) -> bool:
        """Stops a climb or a trajectory where the vehicle is (TAKEOFF or TRACKING → HOVER),
        with its state event; loop thread only. Returns False, changing nothing, in any
        other state: on the ground, already hovering, or landing (which goes on)."""
        before = self.flight.state
        if before not in (FlightState.TAKEOFF, FlightState.TRACKING):
            return False
        self.flight.hold(self.t)
        self.state_event(before)
        return True

    def controller_names(self) -> tuple[str, ...]:
        """What the ``controller`` command can choose: the built-ins, then the plugins."""
        return (*CONTROLLER_KINDS, *(str(e["name"]) for e in self.law_catalog))

    def gain_envelope(self) -> GainEnvelope | None:
        """The envelope in-flight gain changes must keep (None: none, on the sim plant)."""
        if self.config.envelope is None and self.hardware is not None:
            return GainEnvelope()
        return self.config.envelope

    def mocap_age(self) -> float | None:
        """Seconds since the last valid pose (None: none yet)."""
        if self.hardware is not None:
            return self.hardware.mocap_age_s()
        return None if self._mocap_tick is None else (self.k - self._mocap_tick) * self.dt

    # ---- plants ----------------------------------------------------------------------
    @property
    def plant_kind(self) -> str:
        """Which plant is live: ``sim`` or ``mavlink``."""
        return "sim" if self.hardware is None else "mavlink"

    def switch_plant(self, plant: str) -> dict[str, Any]:
        """Makes ``plant`` (``sim`` or ``mavlink``) the live one (loop thread, DISARMED).

        Raises:
            Refused: Not DISARMED, or that plant is not available.
        """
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
            self.follower = None
            self.failsafes = Failsafes(self.config.failsafe, weight=self.failsafes.weight)
            self._new_mocap(self.plant.state.copy())
        else:
            self._open_hardware()
            self.plant_options = []  # sim forces mean nothing to a vehicle in real air
        self.law.reset()
        self.refresh_config()
        return {"plant": plant}

    def _open_hardware(self) -> None:
        from gcs.mocap.gating import GateConfig
        from gcs.vehicles.hardware import HardwarePlant

        assert self.config.mavlink is not None
        self.hardware = HardwarePlant(
            self.config.mavlink,
            mocap=self.config.mocap_source,
            session=self._session,
            vehicle_id=self.vehicle,
            weight=self.controller.vehicle.hover_thrust,
            tilt_max=math.radians(self.config.limits.tilt_max_deg),
            gate=GateConfig(source=self.config.mocap_bridge),
        )
        # The same list object: a recorder attached later is seen by the receiver too.
        self.hardware.link.message_observers = self.on_vehicle_message
        self.follower = VehicleFollower(self, self.hardware)
        self._hw_init = True
        self._mocap_tick = None

    def check_hardware_arm(self, hw: HardwarePlant) -> None:
        """Refuses to arm the MAVLink vehicle unless its link and mocap are ready."""
        try:
            hw.link.check_arm()
        except ValueError as exc:
            raise Refused(str(exc)) from None
        short = hw.pose_rate_shortfall()
        if short is not None:
            raise Refused(f"arm: {short}")
        age = hw.mocap_age_s()
        limit = hw.stale_after_s(self.config.failsafe.mocap_hold_s)
        if age is None or age > limit:
            seen = "none yet" if age is None else f"last {age * 1e3:.0f} ms ago"
            raise Refused(f"arm: no fresh mocap pose ({seen}; needs one within {limit:g} s)")

    def place(self, state: FloatArray) -> None:
        """Puts the sim vehicle at ``state`` and restarts the mocap and estimator there
        (before the loop runs: scenarios start in the air)."""
        self._state0 = np.array(state, dtype=np.float64)
        self.reset_sim_vehicle()

    def reset_sim_vehicle(self) -> None:
        """Puts the sim vehicle back where it started (the ``reset`` command)."""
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
        self.safety.tick_started(k, time.monotonic_ns())
        self.commands.apply_pending()
        hw = self.hardware
        follower = self.follower
        if hw is None:
            pose, valid = self._mocap.sample(self.plant.state)
        else:
            pose, valid = hw.sample()
            if follower is not None:
                follower.pose(valid)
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
        report = None if follower is None else follower.report()
        changed = self.flight.update(t, self.estimate, vehicle=report)
        if changed is not None:
            self._state_event_to(changed, before)
        if follower is not None:
            follower.tick(t, report)
        self.safety.check(t)
        self.reference = self.flight.reference(t)
        self.ramps[0].at(t)
        self.ramps[1].at(t)
        if self.flight.motors_on:
            cmd, diag = self.law.step(self.estimate, self.reference)
            self.command[:] = cmd
            self.diag[:] = diag
            self.safety.check_command(diag)
            if self.flight.state in (FlightState.TRACKING, FlightState.HOVER):
                self.rmse.add(self.estimate[0:3] - self.reference[0:3])
        else:
            self.command[:] = 0.0
            self.diag[:] = 0.0
        if self.flight.motors_on:
            self.failsafes.override(self.command)
        if hw is not None:  # on the wire first: observers (recorders) come after
            hw.send(
                self.command, motors_on=self.flight.motors_on, psi=self.estimate[PSI], dt=self.dt
            )
            if follower is not None:
                follower.sent(self.flight.motors_on)
        for observer in self.on_tick:
            observer(self)
        if hw is None:
            self.plant.step(self.command, self.dt)
        else:
            for ev in hw.events():
                if (
                    ev.kind == "fault"
                    and follower is not None
                    and (follower.link_event_is_expected(ev.name))
                ):
                    self.event("info", ev.name, detail=ev.detail, data=ev.data)
                elif ev.kind == "fault":
                    self.safety.link_fault(ev.name, ev.detail, ev.data)
                elif ev.kind == "clear":  # the link says the cause is gone
                    self.faults.clear(ev.name, event=f"{ev.name}_cleared", detail=ev.detail)
                else:
                    self.event("info", ev.name, detail=ev.detail, data=ev.data)
        if self.port is not None:
            self.port.publish(k, t)
        elif self.on_status and self.throttle.due(k):
            self.throttle.dirty = False
            status = self.status()
            for observer in self.on_status:
                observer(status)

    # ---- running ---------------------------------------------------------------------
    def run(self, *, ticks: int | None = None, stop: threading.Event | None = None) -> None:
        """Runs the loop on this thread until ``ticks`` ran, ``stop`` is set or
        :meth:`stop` is called."""
        self.event("info", "started", detail=f"{self.law.name} on the {self.plant_kind} plant")
        self.loop.run(ticks=ticks, stop=stop)

    def stop(self) -> None:
        """Asks the loop to return after the current tick (thread-safe)."""
        self.loop.stop()
