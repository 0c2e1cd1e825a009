"""``gcs bench predict --emulator``: the predictor's honesty through MAVLink.

The controller node (real clock, 120 Hz) flies ``gcs vehicle-emulator`` over MAVLink on
UDP, as in the lab, along a repeating circle (r 0.5 m, T 10 s). Every ``horizon_s`` a
random staged change (the sim bench's ranges, σ from 0.6) is predicted as the UI predicts
it: from the last 0.2 s of the node's estimates, at the reference time of its last
reference position, with the controller's gain ramp, on two models in the same run: the
paper's (which the emulator's autopilot model is), and one identified from an ``ident``
flight through the same emulator first (``gcs identify`` on its log, as an operator would
make one; ``identified=False`` skips it). The change is then applied and flown for the
horizon, and the flown RMSE (estimate against reference, as the RMSE tab counts it) is
compared with each prediction.

What the paper's model leaves out is the link itself: the emulator's own integration,
MAVLink's thrust map, the setpoint's trip over UDP and the estimate's delay. The
identified model has what of them the log shows (the delay above all, in whole ticks).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs.bench.predict import RANGES
from gcs.core.estimator import MocapNoise
from gcs.core.settings import ControllerSettings
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle
from gcs.sim.predict import predict, reference_time, start_from_poses
from gcs.sim.runner import Scenario

__all__ = ["bench_predict_mavlink", "format_predict_mavlink"]

REPO = str(Path(__file__).resolve().parents[2])
# The sim bench's ranges, but σ from 0.6: the controller's flight envelope refuses less in
# the air (x could not reach its sliding surface against its disturbance bound).
_RANGES = {**RANGES, "sigma_x": (0.6, 5.0), "sigma_y": (0.6, 5.0)}


def _wait(predicate: Any, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.05)
    raise RuntimeError(f"bench predict: no {what} within {timeout:g} s")


_IDENTIFY_CHILD = """
import json, sys, tempfile
from pathlib import Path
from gcs.bench.identify_mavlink import fly_ident_flights
from gcs.core.identify import identify
from gcs.tune._logdata import flight_data_from_log
with tempfile.TemporaryDirectory(prefix="gcs-bench-predict-") as tmp:
    logs = fly_ident_flights(
        Path(tmp), model=None, flights=1, seed=int(sys.argv[1]), autopilot=sys.argv[2]
    )
    data, _ = flight_data_from_log(logs[0])
print("--- model ---")
print(identify(data).model.to_toml())
"""


def _identify_through_emulator(autopilot: str, seed: int) -> tuple[Any, dict[str, Any]]:
    """One ``ident`` flight through the emulator, identified: the same vehicle the bench
    then flies (the emulator's default), not a model file of its own.

    It flies in a child process, so that nothing of it (its node's threads, the log's
    heap) stays in the process whose loop then flies the changes.
    """
    from gcs.core.vehicle_model import PAPER_MODEL, VehicleModel

    child = subprocess.run(
        [sys.executable, "-c", _IDENTIFY_CHILD, str(seed), autopilot],
        env=dict(os.environ, PYTHONPATH=REPO),
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    if child.returncode != 0:
        last = (child.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"bench predict: the identification flight failed: {last}")
    model = VehicleModel.from_toml(child.stdout.split("--- model ---\n", 1)[-1])
    summary = {
        name: {
            "wn": getattr(model, name).wn,
            "zeta": getattr(model, name).zeta,
            "dc_gain": getattr(model, name).dc_gain,
            "delay_ticks": getattr(model, name).delay_ticks,
            "paper_wn": getattr(PAPER_MODEL, name).wn,
            "paper_delay_ticks": getattr(PAPER_MODEL, name).delay_ticks,
        }
        for name in ("roll", "pitch")
    }
    return model, summary


def _relative(rows: list[dict[str, Any]], model: str) -> dict[str, float]:
    rel = [
        abs(p - f) / f * 100.0
        for r in rows
        for p, f in zip(r["predicted_mm"][model], r["flew_mm"], strict=True)
    ]
    return {
        "median_pct": float(np.median(rel)),
        "p90_pct": float(np.percentile(rel, 90)),
        "max_pct": float(max(rel)),
        "within_25_pct": sum(1 for x in rel if x <= 25.0) / len(rel),
    }


def bench_predict_mavlink(
    *,
    changes: int = 20,
    horizon_s: float = 10.0,
    seed: int = 0,
    autopilot: str = "px4",
    identified: bool = True,
) -> dict[str, Any]:
    """Flies ``changes`` staged changes through the emulator; see the module.

    Args:
        changes: Staged changes counted.
        horizon_s: Seconds each is predicted and flown, s.
        seed: The draws' seed (and the identification flight's noise).
        autopilot: ``px4`` or ``ardupilot``, as the emulator plays it.
        identified: Also predict on a model identified through the emulator first.

    Returns:
        Per model (``paper``, ``identified``) the relative RMSE error (%) median, p90 and
        max over both axes; per change the gains, the predicted RMSE x and y per model and
        the flown ones; the identified coefficients; the loop's overruns.
    """
    from gcs.bench.mavlink import _free_udp_port, _port_taken
    from gcs.controller.flight import FlightState
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.vehicles.mavlink import MavlinkConfig

    models: dict[str, Any] = {"paper": None}
    identification: dict[str, Any] | None = None
    if identified:
        models["identified"], identification = _identify_through_emulator(autopilot, seed)
    sys.setswitchinterval(0.001)  # as gcs controller does
    rng = np.random.default_rng(seed)
    port = _free_udp_port()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "vehicle-emulator", "--listen",
         f"udpin:127.0.0.1:{port}", "--autopilot", autopilot],
        env=dict(os.environ, PYTHONPATH=REPO),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    circle = Circle(laps=100)
    lock = threading.Lock()
    # (t, estimate, reference, time into the trajectory by the node's progress)
    rows: list[tuple[float, np.ndarray, np.ndarray, float]] = []

    def record(n: Any) -> None:
        if n.flight.state == FlightState.TRACKING:
            tau = n.flight.trajectory_progress(n.t) * circle.duration
            with lock:
                rows.append((float(n.t), n.estimate.copy(), n.reference.copy(), tau))

    out: list[dict[str, Any]] = []
    node = None
    try:
        _wait(lambda: _port_taken(port), 20.0, "emulator port bound")
        node = ControllerNode(
            NodeConfig(
                vehicle_id="bench",
                plant="mavlink",
                mavlink=MavlinkConfig(url=f"udpout:127.0.0.1:{port}", autopilot=autopilot),  # type: ignore[arg-type]
                operator_timeout_s=0.0,
            )
        )
        node.on_tick.append(record)
        runner = threading.Thread(target=node.run, name="bench-loop", daemon=True)
        runner.start()

        def ok(name: str, body: dict[str, Any] | None = None) -> dict[str, Any]:
            reply = json.loads(node.submit(name, json.dumps(body or {}).encode()))
            if not reply["ok"]:
                raise RuntimeError(f"bench predict: {name} refused: {reply['error']}")
            return dict(reply.get("data") or {})

        _wait(lambda: json.loads(node.submit("arm", b"{}"))["ok"], 30.0, "arming")
        hw = node.hardware
        _wait(lambda: hw is not None and hw.link.ready, 20.0, "the vehicle ready")
        ok("takeoff", {"height": 1.0})
        _wait(lambda: node.flight.state == FlightState.HOVER, 30.0, "hover")
        ok("trajectory", {"name": "circle", "params": {"laps": 100}})
        ok("start")
        time.sleep(12.0)  # the approach leg, then a lap on the circle
        ramp_s = float(node.config.gain_ramp_s)
        flying = SlidingModeGains()
        refused = 0
        interrupted: list[str] = []
        while len(out) < changes:
            if refused > 20 * changes:
                raise RuntimeError("bench predict: the flight envelope refused every draw")
            staged = dataclasses.replace(
                flying, **{k: float(rng.uniform(*r)) for k, r in _RANGES.items()}
            )
            with lock:
                recent = rows[-24:]
            t = np.array([r[0] for r in recent])
            poses = np.array([r[1][[0, 1, 2, 6, 7, 8]] for r in recent])
            t_ref = reference_time(circle, recent[-1][2][0:3], guess=recent[-1][3])
            start = start_from_poses(t, poses, t_ref=t_ref)
            t0 = time.perf_counter()
            predicted: dict[str, Any] = {}
            for name, model in models.items():
                scenario = Scenario(
                    name="circle", trajectory=circle, mocap=MocapNoise(),
                    plant="autopilot" if model is None else "identified", model=model,
                )  # fmt: skip
                predicted[name] = predict(
                    scenario, start=start, horizon_s=horizon_s,
                    gains={"staged": staged}, ramp_from=flying, ramp_s=ramp_s,
                )["staged"].figures()  # fmt: skip
            took_ms = (time.perf_counter() - t0) * 1e3 / len(models)
            changed_at = t[-1]
            body = json.dumps({"gains": {k: getattr(staged, k) for k in _RANGES}}).encode()
            if not json.loads(node.submit("gains", body))["ok"]:
                refused += 1  # the flight envelope's: draw again (the UI shows the refusal)
                continue
            flying = staged
            time.sleep(horizon_s + 0.3)
            with lock:
                window = [r for r in rows if changed_at < r[0] <= changed_at + horizon_s]
            if len(window) < 0.9 * horizon_s * 120.0:
                # It stopped tracking meanwhile (a failsafe Hold on a loaded machine, say):
                # the change is not counted, and the circle starts again from the hover.
                interrupted.append(f"{node.flight.state.name}: {sorted(node.faults.active())}")
                if len(interrupted) > changes:
                    raise RuntimeError(f"bench predict: tracking kept stopping: {interrupted[-1]}")
                _wait(lambda: node.flight.state == FlightState.HOVER, 30.0, "hover again")
                ok("start")
                time.sleep(12.0)
                continue
            err = np.array([r[1][0:3] - r[2][0:3] for r in window])
            flew = np.sqrt((err**2).mean(axis=0)) * 1e3
            out.append(
                {
                    "gains": {k: getattr(staged, k) for k in _RANGES},
                    "predicted_mm": {
                        name: [p["rmse_x_mm"], p["rmse_y_mm"]] for name, p in predicted.items()
                    },
                    "flew_mm": [float(flew[0]), float(flew[1])],
                    "ticks": len(window),
                    "prediction_ms": took_ms,
                }
            )
        overruns = node.loop.stats().overruns
        node.stop()
        runner.join(timeout=5.0)
    finally:
        if node is not None:
            node.close()
        emulator.terminate()
        emulator.wait(timeout=10.0)
    return {
        "autopilot": autopilot,
        "changes": changes,
        "horizon_s": horizon_s,
        "relative_rmse_error": {name: _relative(out, name) for name in models},
        "identification": identification,
        "overruns": int(overruns),
        "refused_draws": refused,
        "interrupted": interrupted,
        "rows": out,
        "settings": ControllerSettings().gains.as_dict(),
    }


def format_predict_mavlink(f: dict[str, Any]) -> str:
    """The figures as text."""
    lines = [
        f"predicted against flown RMSE x and y through MAVLink ({f['autopilot']} emulator), "
        f"{f['changes']} random staged changes, {f['horizon_s']:g} s each "
        f"(loop overruns {f['overruns']}; {f['refused_draws']} draws refused by the flight "
        "envelope, drawn again)",
    ]
    ident = f.get("identification")
    if ident:
        lines.append(
            "  identified through the emulator (one ident flight): "
            + "; ".join(
                f"{axis} wn {a['wn']:.2f} rad/s (paper {a['paper_wn']:.2f}), zeta {a['zeta']:.3f},"
                f" delay {a['delay_ticks']} ticks (paper {a['paper_delay_ticks']})"
                for axis, a in ident.items()
            )
        )
    for name, s in f["relative_rmse_error"].items():
        lines.append(
            f"  {name + ' model:':18s} |predicted - flew| / flew: median {s['median_pct']:.1f} %,"
            f" p90 {s['p90_pct']:.1f} %, max {s['max_pct']:.1f} %; within 25 %: "
            f"{s['within_25_pct'] * 100:.0f} %"
        )
    for why in f["interrupted"]:
        lines.append(f"  not counted: tracking stopped during a change ({why})")
    for r in f["rows"]:
        g = r["gains"]
        lines.append(
            f"    λ {g['lambda_x']:.2f}/{g['lambda_y']:.2f} σ {g['sigma_x']:.2f}/{g['sigma_y']:.2f}"
            f" ε {g['epsilon']:.3f}: flew {r['flew_mm'][0]:6.1f} {r['flew_mm'][1]:6.1f}"
            + "".join(f"  {name} {p[0]:6.1f} {p[1]:6.1f}" for name, p in r["predicted_mm"].items())
        )
    return "\n".join(lines)
