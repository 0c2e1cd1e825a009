"""Identification through MAVLink: the ``ident`` manoeuvre flown on ``gcs vehicle-emulator``.

The controller node (real clock, 120 Hz, in this process) flies the emulator over MAVLink on
UDP loopback, as in the lab, and records each flight (arm to disarm) as an MCAP log: per
flight a takeoff to 1 m, the ``ident`` manoeuvre from HOVER, and a landing. The emulator
flies a vehicle model of the caller's (``--model``) with its pose noise, and its own thrust
map (``--hover-throttle``), which the controller may be told wrongly.

What the logs hold beyond the model: the setpoint's trip over UDP, the emulator's own
integration on its wall clock, and the pose's trip back (each adds to the fitted delay).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["bench_identify_mavlink", "fly_ident_flights", "format_identify_mavlink"]

REPO = str(Path(__file__).resolve().parents[2])


def _wait(predicate: Any, timeout: float, what: str, node: Any = None) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    where = "" if node is None else f" ({_why(node)})"
    raise RuntimeError(f"identify through MAVLink: no {what} within {timeout:g} s{where}")


def _why(node: Any) -> str:
    """The node's state and active faults, for an error message."""
    return f"state {node.flight.state.name}, faults {sorted(node.faults.active())}"


def fly_ident_flights(
    folder: Path,
    *,
    model: Path | None,
    flights: int = 2,
    seed: int = 0,
    hover_throttle: float = 0.5,
    told_hover_throttle: float = 0.5,
    autopilot: str = "px4",
    emulator_args: Sequence[str] = (),
) -> list[Path]:
    """Flies ``flights`` ident flights through the emulator; returns their logs, in order.

    Args:
        folder: Where the flight logs go.
        model: The emulator's vehicle model file (its identified, eq 12 plant), or None
            for the emulator's default vehicle (the paper's autopilot model).
        flights: Flights (one log each).
        seed: The emulator's noise seed.
        hover_throttle: The emulator's true hover throttle.
        told_hover_throttle: The controller's ``--hover-throttle``.
        autopilot: ``px4`` or ``ardupilot``.
        emulator_args: More ``gcs vehicle-emulator`` flags.

    Raises:
        RuntimeError: A step did not happen within its (generous) time.
    """
    from gcs.bench.mavlink import _free_udp_port, _port_taken
    from gcs.controller.flight import FlightState
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.logs import FlightRecorder
    from gcs.vehicles.failsafe import FailsafeConfig
    from gcs.vehicles.mavlink import MavlinkConfig

    sys.setswitchinterval(0.001)  # as gcs controller does
    port = _free_udp_port()
    spool = ("--spool-up", "0") if autopilot == "ardupilot" else ()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "vehicle-emulator", "--listen",
         f"udpin:127.0.0.1:{port}", "--autopilot", autopilot,
         *(() if model is None else ("--model", str(model))), "--seed", str(seed),
         "--hover-throttle", str(hover_throttle), *spool, *emulator_args],
        env=dict(os.environ, PYTHONPATH=REPO),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    node = None
    recorder = None
    runner = None
    try:
        _wait(lambda: _port_taken(port), 30.0, "emulator port bound")
        node = ControllerNode(
            NodeConfig(
                vehicle_id="ident",
                controller="smc-pid",  # its z integrator carries a wrong hover throttle
                plant="mavlink",
                mavlink=MavlinkConfig(
                    url=f"udpout:127.0.0.1:{port}",
                    autopilot=autopilot,  # type: ignore[arg-type]
                    hover_throttle=told_hover_throttle,
                ),
                operator_timeout_s=0.0,
                # Two shared cores: a process can lose 50 ms now and then (the mocap
                # failsafe's default hold), which would end a flight; the e2e tests' hold.
                failsafe=FailsafeConfig(mocap_hold_s=0.25, mocap_descent_s=0.5),
            )
        )
        recorder = FlightRecorder(folder)
        recorder.attach(node)
        runner = threading.Thread(target=node.run, name="ident-loop", daemon=True)
        runner.start()

        def ok(name: str, body: dict[str, Any] | None = None) -> None:
            assert node is not None
            reply = json.loads(node.submit(name, json.dumps(body or {}).encode()))
            if not reply["ok"]:
                raise RuntimeError(f"identify through MAVLink: {name} refused: {reply['error']}")

        def state() -> FlightState:
            assert node is not None
            return node.flight.state

        for _ in range(flights):
            _wait(lambda: json.loads(node.submit("arm", b"{}"))["ok"], 60.0, "arming", node)
            _wait(
                lambda: node.hardware is not None and node.hardware.link.ready, 30.0, "ready", node
            )
            ok("takeoff", {"height": 1.0})
            _wait(lambda: state() == FlightState.HOVER, 40.0, "hover", node)
            time.sleep(1.0)  # the climb's transient settles
            ok("trajectory", {"name": "ident"})
            ok("start")
            _wait(lambda: state() == FlightState.TRACKING, 10.0, "tracking", node)
            _wait(lambda: state() != FlightState.TRACKING, 120.0, "end of the manoeuvre", node)
            if state() != FlightState.HOVER:
                raise RuntimeError(f"identify through MAVLink: the manoeuvre ended ({_why(node)})")
            ok("land")
            _wait(lambda: state() == FlightState.DISARMED, 60.0, "landing", node)
        node.stop()
        runner.join(timeout=10.0)
    finally:
        if node is not None:
            node.stop()
        if runner is not None:
            runner.join(timeout=10.0)
        if recorder is not None:
            recorder.close()
        if node is not None:
            node.close()
        emulator.terminate()
        try:
            emulator.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            emulator.kill()
            emulator.wait(timeout=10.0)
    return sorted(folder.glob("*-flight.mcap"))


_FACTORS = tuple(f"{a}_{c}" for a in ("roll", "pitch") for c in ("damping", "stiffness", "input"))


def bench_identify_mavlink(
    *, runs: int = 3, seed: int = 0, autopilot: str = "px4", folder: Path | None = None
) -> dict[str, Any]:
    """``gcs bench identify``: ``runs`` vehicles, each eq 13 coefficient of the paper's
    model scaled by a random factor in [0.7, 1.3], flown through the emulator twice; the
    first log identified with the delay refined to a fraction of a tick and with whole
    ticks only (the same log), the second predicted by the refined model.

    Returns:
        Per run the factors, each coefficient's relative error (%) both ways, the fitted
        delays, the held-out R² per axis and the thrust map; the worst errors overall.
    """
    import tempfile

    import numpy as np

    from gcs.core.identify import identify, predict_attitude
    from gcs.core.vehicle_model import PAPER_MODEL
    from gcs.tune._logdata import flight_data_from_log

    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="gcs-bench-identify-") as tmp:
        root = Path(folder) if folder is not None else Path(tmp)
        for run in range(runs):
            factors = {k: float(rng.uniform(0.7, 1.3)) for k in _FACTORS}
            truth = PAPER_MODEL.perturbed(factors)
            where = root / f"run{run}"
            where.mkdir(parents=True, exist_ok=True)
            plant = where / "plant.toml"
            plant.write_text(truth.to_toml(), encoding="utf-8")
            logs = fly_ident_flights(
                where, model=plant, seed=seed + run, hover_throttle=0.45, autopilot=autopilot
            )
            data, _ = flight_data_from_log(logs[0])
            held, _ = flight_data_from_log(logs[1])
            row: dict[str, Any] = {"factors": factors, "error_pct": {}, "delay_fit_ticks": {}}
            for fractional in (True, False):
                found = identify(data, fractional_delay=fractional)
                way = "fractional" if fractional else "whole_ticks"
                errors: dict[str, float] = {}
                for name in ("roll", "pitch"):
                    want, got = getattr(truth, name), getattr(found.model, name)
                    for key in ("wn", "zeta", "dc_gain"):
                        errors[f"{name}.{key}"] = 100.0 * (
                            getattr(got, key) / getattr(want, key) - 1
                        )
                    for key, w, g in zip(
                        ("damping", "stiffness", "input"), want.eq13, got.eq13, strict=True
                    ):
                        errors[f"{name}.{key}"] = 100.0 * (g / w - 1.0)
                    row["delay_fit_ticks"].setdefault(way, {})[name] = getattr(found, name).values[
                        "delay_fit_ticks"
                    ]
                row["error_pct"][way] = errors
                if fractional:
                    row["held_out_r2"] = {
                        name: predict_attitude(
                            getattr(found.model, name),
                            held.pose[:, j],
                            held.command[:, j - 3],
                            held.dt,
                            valid=held.valid,
                        )
                        for j, name in ((3, "roll"), (4, "pitch"))
                    }
                    row["thrust_map"] = (
                        None if found.thrust_map is None else found.thrust_map.values
                    )
            rows.append(row)
    worst = {
        way: max(abs(e) for r in rows for e in r["error_pct"][way].values())
        for way in ("fractional", "whole_ticks")
    }
    return {
        "autopilot": autopilot,
        "runs": rows,
        "worst_error_pct": worst,
        "min_held_out_r2": min(min(r["held_out_r2"].values()) for r in rows),
        "true_hover_throttle": 0.45,
    }


def format_identify_mavlink(f: dict[str, Any]) -> str:
    """The figures as text."""
    w = f["worst_error_pct"]
    lines = [
        f"identification through MAVLink ({f['autopilot']} emulator, eq 13 scaled by 0.7-1.3, "
        f"noise 0.3 mm / 0.3 mrad), {len(f['runs'])} vehicles, the ident manoeuvre, 2 flights each",
        f"  worst |error| over wn, zeta, K and eq 13's damping, stiffness, input: "
        f"{w['fractional']:.2f} % (delay refined to a fraction of a tick), "
        f"{w['whole_ticks']:.2f} % (whole ticks only; the same logs); target 5 %",
        f"  held-out flight's attitude R2: min {f['min_held_out_r2']:.4f} (target 0.95)",
    ]
    for i, r in enumerate(f["runs"]):
        e, d = r["error_pct"], r["delay_fit_ticks"]["fractional"]
        t = r["thrust_map"] or {}
        lines.append(
            f"    vehicle {i}: worst {max(abs(v) for v in e['fractional'].values()):.2f} % / "
            f"{max(abs(v) for v in e['whole_ticks'].values()):.2f} %, delay roll "
            f"{d['roll']:.2f} pitch {d['pitch']:.2f} ticks, held-out R2 "
            f"{r['held_out_r2']['roll']:.4f} / {r['held_out_r2']['pitch']:.4f}, hover throttle "
            f"{t.get('hover_throttle', float('nan')):.4f} (true {f['true_hover_throttle']})"
        )
    return "\n".join(lines)
