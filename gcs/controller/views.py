"""What the node shows of itself: the status message and the config reply.

Threads. :func:`status` runs on the loop thread (it reads the loop's state between ticks).
:func:`config_snapshot` runs on the loop thread too, after a change; Zenoh threads read
only the bytes it produced (:attr:`gcs.controller.node.ControllerNode.config_bytes`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any

import msgspec

from gcs.bus.messages import LoopMsg, RmseMsg, Status
from gcs.controller.flight import FlightState
from gcs.core.controller import CONTROLLER_KINDS
from gcs.core.settings import GAIN_LIMITS

if TYPE_CHECKING:
    from gcs.controller.node import ControllerNode

__all__ = ["config_snapshot", "status"]


def status(node: ControllerNode) -> Status:
    """The node's current status message."""
    stats = node.loop.stats()
    info = node.trajectory_info
    if info is not None:
        flight = node.flight
        info = msgspec.structs.replace(
            info,
            progress=flight.trajectory_progress(node.t),
            repeat=flight.repeat and flight.state.value == "TRACKING",
            laps_flown=flight.laps_flown,
            resume_at_s=flight.resume_at,
        )
    rmse = node.rmse.mm()
    hw = node.hardware
    jitter = stats.period_jitter_ms.p99
    health = None if hw is None else hw.link.health()
    return Status(
        vehicle=node.vehicle,
        stamp_ns=time.time_ns(),
        t=node.t,
        armed=_armed(node),
        flight_state=node.flight.state.value,
        plant=node.plant_kind,
        controller=node.law.name,
        gains=node.settings.all_gains(),
        gains_rev=node.gains_rev,
        trajectory=info,
        loop=LoopMsg(
            rate_hz=stats.rate_hz if math.isfinite(stats.rate_hz) else 0.0,
            jitter_p99_ms=jitter if math.isfinite(jitter) else 0.0,
            overruns=stats.overruns,
        ),
        link_age_s=None if hw is None else hw.link.link_age_s(),  # None: the sim plant
        mocap_age_s=node.mocap_age(),
        operator_age_s=node.safety.operator_age(),
        faults=node.faults.active(),
        rmse_mm=RmseMsg(x=rmse[0], y=rmse[1], z=rmse[2]),
        plant_options=[o.plugin for _, o in node.plant_options if not o.fault],
        link_counts={} if hw is None else hw.link.snapshot_counts(),
        battery_v=None if hw is None else hw.link.battery.voltage_v,
        battery_cell_v=None if hw is None else hw.link.battery.cell_v,
        **({} if health is None else dataclasses.asdict(health)),
    )


def _armed(node: ControllerNode) -> bool:
    """A MAVLink vehicle is armed when its heartbeat says so; the sim when we fly it."""
    if node.follower is not None:
        vehicle = node.follower.vehicle_armed()
        if vehicle is not None:
            return vehicle
    return node.flight.state not in (FlightState.DISARMED, FlightState.ESTOP)


def config_snapshot(node: ControllerNode) -> dict[str, Any]:
    """The node's whole current configuration (the ``config`` queryable's reply)."""
    c = node.config
    return {
        "schema": 1,
        "vehicle": node.vehicle,
        "controller": node.law.name,
        "started_with": node.started_with,
        "controllers": [
            *({"name": n, "kind": "built-in", "params": []} for n in CONTROLLER_KINDS),
            *node.law_catalog,
        ],
        "plant_options": list(node.plant_catalog),
        "rate_hz": c.rate_hz,
        "clock": c.clock,
        "plant": _plant_snapshot(node),
        "mocap": dataclasses.asdict(c.mocap),
        "seed": c.seed,
        "gains": node.settings.all_gains(),
        "gain_limits": {k: list(v) for k, v in GAIN_LIMITS.items()},
        "options": dataclasses.asdict(node.settings.options),
        "limits": dataclasses.asdict(c.limits),
        "gain_ramp_s": c.gain_ramp_s,
        "operator": {"timeout_s": c.operator_timeout_s, "action": c.operator_action},
        "status_hz": c.status_hz,
    }


def _plant_snapshot(node: ControllerNode) -> dict[str, Any]:
    c = node.config
    out: dict[str, Any] = {"kind": "sim", "model": c.plant_model, "wind_n": list(c.wind)}
    if c.mavlink is not None:
        out["kind"] = node.plant_kind
        out["mavlink"] = dataclasses.asdict(c.mavlink)
        # What the thrust map divides by: `gcs logs calibrate` rebuilds the throttle sent.
        out["weight_n"] = node.controller.vehicle.hover_thrust
        out["gravity"] = node.controller.vehicle.gravity
        out["mocap_source"] = c.mocap_source
        out["hover_thrust"] = c.hover_thrust
    out["failsafe"] = dataclasses.asdict(c.failsafe)
    return out
