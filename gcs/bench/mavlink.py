"""``gcs bench mavlink``: tick to SET_ATTITUDE_TARGET on the wire, and the circle over MAVLink.

Three processes, as in the lab: this one runs the controller node (real clock, 120 Hz);
``gcs vehicle-emulator`` flies the vehicle; a relay process between them owns the UDP port
the controller sends to, stamps each datagram with the kernel's receive time
(SO_TIMESTAMPNS: when it came off the loopback wire, whatever the relay's scheduling) and
forwards both ways. Latency = kernel stamp of tick k's SET_ATTITUDE_TARGET − the wall
time at which tick k began. The same circle is then flown on the sim plant, same node,
same flight sequence, and the two RMSEs are compared.

The forward: while the vehicle hovers, a fifth process plays QGroundControl on the link's
``--mavlink-forward`` (it listens, sends its heartbeat, a parameter list request and a mode
change a second, all judged by the filter); the loop's tick (its duration, and tick start to
SET_ATTITUDE_TARGET on the wire) is compared with the relay paused, in alternate 1 s slices
of the same hover, three ways: paused, relaying with the between-ticks guard before each
frame (the product), and with it before each pass only. Where the time goes: the receiver's
time queueing a frame, the forwarder thread's CPU a frame, its stretches of work (wall) and
the ticks they overlapped.

The flood: while the vehicle hovers, a fourth process sends garbage (random bytes, and one
in ten a valid HEARTBEAT that claims to be the vehicle) to the link's own socket from
another port, at ``flood_pps``. The setpoints that reach the relay in each second of it,
and every fault raised meanwhile, are the figures, printed with the machine's load.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.vehicles._mav import AutopilotKind

if TYPE_CHECKING:
    from gcs.core.controller import ControllerName

__all__ = ["bench_mavlink", "format_mavlink"]

SET_ATTITUDE_TARGET_ID = 82
# Linux's SO_TIMESTAMPNS (also the control message's type); Python's socket module lacks it.
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
REPO = str(Path(__file__).resolve().parents[2])


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _flood(port: int, pps: int, seconds: float) -> None:
    """Sends ``pps`` garbage datagrams a second to 127.0.0.1:``port`` for ``seconds``."""
    import random

    from gcs.vehicles import _mav

    rng = random.Random(12)
    mav = _mav.mavutil().mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    spoof = mav.heartbeat_encode(2, 3, 0, 0, 3).pack(mav)  # "disarmed", from the vehicle's ids
    junk = [bytes(rng.randrange(256) for _ in range(rng.randrange(20, 200))) for _ in range(64)]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    start = time.monotonic()
    batch = pps // 1000  # one batch a millisecond (0: the baseline, nothing sent)
    for k in range(int(seconds * 1000) + 1):
        due = start + k / 1000.0
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for i in range(batch):
            data = spoof if (sent + i) % 10 == 0 else junk[(sent + i) % 64]
            with contextlib.suppress(OSError):
                sock.sendto(data, ("127.0.0.1", port))
        sent += batch
        if time.monotonic() - start >= seconds:
            break
    print(json.dumps({"sent": sent, "seconds": time.monotonic() - start}), flush=True)


def _port_taken(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def _relay(listen_port: int, emulator_port: int, out_path: str) -> None:
    """Forwards controller ⇄ emulator; records kernel stamps of SET_ATTITUDE_TARGET."""
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    a.bind(("127.0.0.1", listen_port))
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b.bind(("127.0.0.1", 0))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    stamps: list[int] = []
    controller: Any = None
    cmsg_size = socket.CMSG_SPACE(16)
    while not stop.is_set():
        try:
            ready, _, _ = select.select([a, b], [], [], 0.1)
        except InterruptedError:
            continue
        for sock in ready:
            if sock is a:
                data, anc, _, addr = a.recvmsg(4096, cmsg_size)
                controller = addr
                if len(data) > 9 and data[0] == 0xFD:
                    msgid = data[7] | (data[8] << 8) | (data[9] << 16)
                    if msgid == SET_ATTITUDE_TARGET_ID:
                        for level, kind, raw in anc:
                            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                                sec, nsec = struct.unpack("qq", raw[:16])
                                stamps.append(sec * 1_000_000_000 + nsec)
                b.sendto(data, ("127.0.0.1", emulator_port))
            else:
                data = b.recv(4096)
                if controller is not None:
                    a.sendto(data, controller)
    Path(out_path).write_text(json.dumps(stamps))


def _qgc(port: int, seconds: float) -> None:
    """Plays QGroundControl on udpin 127.0.0.1:``port`` for ``seconds``: counts what it is
    sent by type, and sends a heartbeat, a PARAM_REQUEST_LIST once and a mode change a
    second (dropped while the vehicle is flown)."""
    from gcs.vehicles import _mav

    conn = _mav.mavutil().mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254)
    counts: dict[str, int] = {}
    start = time.monotonic()
    next_beat = start
    asked = False
    for _ in range(100_000_000):
        now = time.monotonic()
        if now - start >= seconds:
            break
        if now >= next_beat and conn.clients:  # udpin answers whoever sent to it
            next_beat = now + 1.0
            conn.mav.heartbeat_send(6, 8, 0, 0, 4)
            conn.mav.command_long_send(1, 1, _mav.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
            if not asked:
                asked = True
                conn.mav.param_request_list_send(1, 1)
        msg = conn.recv_match(blocking=True, timeout=0.05)
        if msg is not None:
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    print(json.dumps({"counts": counts, "seconds": time.monotonic() - start}), flush=True)


def _forward_phase(node: Any, port: int, seconds: float) -> dict[str, Any]:
    """Hovers ``seconds`` with the forward paused and ``seconds`` relaying to a QGC process,
    in alternate 1 s slices (so that both halves see the same machine load); returns the
    slices (wall ns) and what QGC received."""
    fwd = node.hardware.link.forwarder
    load_before = os.getloadavg()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.bench.mavlink", "--qgc", str(port), str(3 * seconds + 2)],
        env=dict(os.environ, PYTHONPATH=REPO),
        stdout=subprocess.PIPE,
        text=True,
    )
    windows: dict[str, list[tuple[int, int]]] = {"paused": [], "forward": [], "pass_guard": []}
    relayed = busy = 0
    fwd.passes = collections.deque(maxlen=1_000_000)
    enqueue_ns = 0
    try:
        time.sleep(0.5)  # its interpreter starts; the relay waits for nobody
        for k in range(3 * max(1, round(seconds))):
            mode = ("paused", "forward", "pass_guard")[k % 3]
            on = mode == "forward"
            before, enqueued = fwd.counts, fwd.enqueue_ns
            fwd.paused = mode == "paused"
            fwd.frame_guard = mode != "pass_guard"
            t0 = time.time_ns()
            time.sleep(1.0)
            windows[mode].append((t0, time.time_ns()))
            after = fwd.counts
            if on:
                relayed += after.get("to_gcs", 0) - before.get("to_gcs", 0)
                busy += after.get("busy_us", 0) - before.get("busy_us", 0)
                enqueue_ns += fwd.enqueue_ns - enqueued
        fwd.paused, fwd.frame_guard = True, True
        counts = fwd.counts
        out, _ = proc.communicate(timeout=3 * seconds + 60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    report = json.loads(out.strip().splitlines()[-1])
    on_s = len(windows["forward"])
    passes, fwd.passes = list(fwd.passes), None
    return {
        "windows_ns": windows,
        "passes_ns": passes,
        "qgc_received": report["counts"],
        "relayed_per_s": relayed / on_s,
        "forwarder_cpu": busy / 1e6 / on_s,
        "forwarder_us_per_frame": busy / max(1, relayed),
        "enqueue_us_per_frame": enqueue_ns / 1e3 / max(1, relayed),
        "dropped_from_qgc": counts.get("dropped", 0),
        "passed_from_qgc": counts.get("to_vehicle", 0),
        "load_avg": [load_before[0], os.getloadavg()[0]],
    }


def _window_figures(
    ticks: list[tuple[int, int]], lat: tuple[Any, Any], windows: list[tuple[int, int]]
) -> dict[str, Any]:
    def inside(t: int) -> bool:
        return any(lo <= t < hi for lo, hi in windows)

    dur = np.array([(e - s) / 1e6 for s, e in ticks if inside(s)])
    starts, lat_ms = lat
    sel = np.array([v for t, v in zip(starts, lat_ms, strict=True) if inside(int(t))])
    return {
        "ticks": len(dur),
        "tick_ms": {"p50": float(np.percentile(dur, 50)), "p99": float(np.percentile(dur, 99))},
        "wire_ms": {"p50": float(np.percentile(sel, 50)), "p99": float(np.percentile(sel, 99))},
    }


def _overlap_figures(
    ticks: list[tuple[int, int]], passes: list[tuple[int, int]], windows: list[tuple[int, int]]
) -> dict[str, Any]:
    """Where the forward's time goes: its passes (each a burst of relaying and reading on
    its thread, holding the GIL but for its socket calls) and the ticks they overlap."""

    def inside(t: int) -> bool:
        return any(lo <= t < hi for lo, hi in windows)

    mine = [(a, b) for a, b in passes if inside(a)]
    ps = np.array([a for a, _ in mine], dtype=np.int64)
    pe = np.array([b for _, b in mine], dtype=np.int64)
    hit: list[float] = []
    clear: list[float] = []
    for s0, e0 in ticks:
        if inside(s0):
            overlaps = bool(np.any((ps < e0) & (pe > s0))) if len(ps) else False
            (hit if overlaps else clear).append((e0 - s0) / 1e6)

    def stats(values: list[float]) -> dict[str, float]:
        if not values:
            return {"n": 0, "p50": 0.0, "p99": 0.0}
        a = np.array(values)
        return {"n": len(a), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}

    every = stats(hit + clear)
    return {
        # What the overlapped ticks do to the p99, in the same slices (so not the slices'
        # load): the forward's only way onto the loop's thread is the GIL, in an overlap.
        "overlap_cost_p99_ms": every["p99"] - stats(clear)["p99"] if clear else 0.0,
        "pass_ms": stats(list((pe - ps) / 1e6)),
        "ticks_overlapped": stats(hit),
        "ticks_clear": stats(clear),
    }


def _wait(predicate: Any, timeout: float, what: str, node: Any = None) -> None:
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / 0.02) + 2):
        if predicate():
            return
        if time.monotonic() > deadline:
            break
        time.sleep(0.02)
    where = "" if node is None else f" (flight {node.flight.state.value}, faults {node.faults})"
    raise RuntimeError(f"bench mavlink: {what} not within {timeout:g} s{where}")


def _flood_phase(node: Any, pps: int, seconds: float) -> dict[str, Any]:
    """Floods the link's socket while hovering (``pps`` 0: hovers as long, the baseline);
    returns the phase's own figures."""
    faults: list[str] = []

    def watch(event: Any) -> None:
        if event.kind == "fault":
            faults.append(event.name)

    node.on_event.append(watch)
    state_before = node.flight.state.value
    port = node.hardware.link.conn.port.getsockname()[1]
    before = node.hardware.link.snapshot_counts()
    load_before = os.getloadavg()
    t0 = time.time_ns()
    proc = subprocess.run(
        [sys.executable, "-m", "gcs.bench.mavlink", "--flood", str(port), str(pps), str(seconds)],
        env=dict(os.environ, PYTHONPATH=REPO),
        capture_output=True,
        text=True,
        timeout=seconds + 60.0,
        check=True,
    )
    t1 = time.time_ns()
    node.on_event.remove(watch)
    after = node.hardware.link.snapshot_counts()
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "pps_asked": pps,
        "pps_sent": report["sent"] / report["seconds"],
        "window_ns": (t0, t1),
        "faults": faults,
        "state_before": state_before,
        "state_after": node.flight.state.value,
        "dropped_foreign_address": after.get("foreign_address", 0)
        - before.get("foreign_address", 0),
        "rx_dropped": after.get("rx_dropped", 0) - before.get("rx_dropped", 0),
        "load_avg": [load_before[0], os.getloadavg()[0]],
    }


def _fly_circle(
    node: Any,
    laps: int,
    *,
    hardware: bool,
    flood_pps: int = 0,
    flood_s: float = 0.0,
    forward_port: int = 0,
    forward_s: float = 0.0,
) -> dict[str, Any]:
    """Arms, takes off, (floods the link while hovering,) flies the circle; returns its RMSE
    (estimate vs reference, mm, over the last 80 % of the trajectory)."""
    from gcs.controller.flight import FlightState

    errors: list[np.ndarray] = []

    progress = [0.0]
    tracked = [False]

    def record(n: Any) -> None:
        if n.flight.state == FlightState.TRACKING:
            tracked[0] = True
            progress[0] = max(progress[0], n.flight.trajectory_progress(n.t))
            if progress[0] > 0.2:
                errors.append(n.estimate[0:3] - n.reference[0:3])

    node.on_tick.append(record)
    runner = threading.Thread(target=node.run, name="bench-loop", daemon=True)
    runner.start()

    def ok(name: str, body: dict[str, Any] | None = None) -> None:
        reply = json.loads(node.submit(name, json.dumps(body or {}).encode()))
        if not reply["ok"]:
            raise RuntimeError(f"bench mavlink: {name} refused: {reply['error']}")

    try:
        if hardware:
            _wait(lambda: json.loads(node.submit("arm", b"{}"))["ok"], 20.0, "arming", node)
            _wait(lambda: node.hardware.link.ready, 10.0, "the vehicle's ready", node)
        else:
            ok("arm")
        ok("takeoff", {"height": 1.0})
        _wait(lambda: node.flight.state == FlightState.HOVER, 20.0, "hover", node)
        flood = None
        if hardware and flood_pps > 0:
            # The same hover without the flood first: on a loaded machine some faults come
            # from the load, and only the difference is the flood's.
            flood = {
                "baseline": _flood_phase(node, 0, flood_s),
                "flood": _flood_phase(node, flood_pps, flood_s),
            }
        forward = None
        if hardware and forward_port:
            forward = _forward_phase(node, forward_port, forward_s)
        ok("trajectory", {"name": "circle", "params": {"laps": laps}})
        ok("start")
        duration = 10.0 * laps + 15.0
        # Done when flown to its end, as seen by the loop itself (this poll can miss the
        # last tick of the trajectory leg on a loaded machine), or when a failsafe hold
        # ended it early (a loaded machine's stall of 50 ms is a stale mocap).
        _wait(
            lambda: (
                progress[0] >= 0.98 or (tracked[0] and node.flight.state != FlightState.TRACKING)
            ),
            duration,
            "the circle",
            node,
        )
    finally:
        node.stop()
        runner.join(timeout=5.0)
    # A failsafe hold before 20 % of the circle (a loaded machine) leaves no samples: NaN,
    # and the "cut short" line says why; the other phases' figures still stand.
    e = np.array(errors) if errors else np.full((1, 3), np.nan)
    rmse = np.sqrt((e**2).mean(axis=0)) * 1e3
    return {
        "rmse_mm": [float(v) for v in rmse],
        "rmse_xy_mm": float(np.sqrt((e[:, 0:2] ** 2).sum(axis=1).mean()) * 1e3),
        "samples": len(errors),
        "completed": progress[0],
        "overruns": node.loop.stats().overruns,
        "tick_duration_ms": vars(node.loop.stats().tick_duration_ms),
        "flood": flood,
        "forward": forward,
    }


def bench_mavlink(
    *,
    laps: int = 3,
    autopilot: AutopilotKind = "px4",
    mocap_hold_s: float = 0.05,
    controller: ControllerName = "smc",
    flood_pps: int = 10_000,
    flood_s: float = 10.0,
    forward_s: float = 10.0,
) -> dict[str, Any]:
    """Runs the benchmark; returns its figures.

    Args:
        laps: Laps of the circle (10 s each).
        autopilot: Which autopilot the emulator plays.
        flood_pps: Garbage datagrams a second sent to the link's socket while hovering
            (0: no flood).
        flood_s: How long the flood lasts, s.
        forward_s: How long each half of the forward comparison lasts, s (0: none).
        mocap_hold_s: The mocap-stale failsafe's threshold (a test on a loaded machine may
            widen it: a 50 ms stall of any of the three processes trips it).
        controller: The built-in law flown on both plants.
    """
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.vehicles.failsafe import FailsafeConfig
    from gcs.vehicles.mavlink import MavlinkConfig

    sys.setswitchinterval(0.001)  # as gcs controller does
    env = dict(os.environ, PYTHONPATH=REPO)
    emu_port, relay_port, qgc_port = _free_udp_port(), _free_udp_port(), _free_udp_port()
    stamps_path = Path(f"/tmp/gcs-bench-mavlink-{os.getpid()}.json")
    emulator = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs.cli",
            "vehicle-emulator",
            "--listen",
            f"udpin:127.0.0.1:{emu_port}",
            "--autopilot",
            autopilot,
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    relay = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs.bench.mavlink",
            "--relay",
            str(relay_port),
            str(emu_port),
            str(stamps_path),
        ],
        env=env,
    )
    tick_ns: list[int] = []
    ticks: list[tuple[int, int]] = []
    try:
        # Both bind their ports (a loaded machine takes seconds to start a Python): a
        # setpoint sent before the relay listens is lost and shifts the tick matching.
        for port in (emu_port, relay_port):
            _wait(lambda p=port: _port_taken(p), 20.0, f"UDP port {port} bound")
        config = NodeConfig(
            vehicle_id="bench",
            controller=controller,
            plant="mavlink",
            mavlink=MavlinkConfig(
                url=f"udpout:127.0.0.1:{relay_port}",
                autopilot=autopilot,
                forward=(f"udpout:127.0.0.1:{qgc_port}",) if forward_s > 0 else (),
            ),
            operator_timeout_s=0.0,
            loop_stats_window=120 * (10 * laps + 60),
            failsafe=FailsafeConfig(mocap_hold_s=mocap_hold_s),
        )
        node = ControllerNode(config)
        if node.hardware is not None and node.hardware.link.forwarder is not None:
            node.hardware.link.forwarder.paused = True  # on only for its own phase
        inner = node.loop._tick

        def stamped(k: int, t: float) -> None:
            # Only the ticks that sent a setpoint: none goes out until the vehicle was heard.
            start = time.time_ns()
            hw = node.hardware
            before = -1 if hw is None else hw.link.sent
            inner(k, t)
            ticks.append((start, time.time_ns()))
            if hw is not None and hw.link.sent != before:
                tick_ns.append(start)

        node.loop._tick = stamped
        try:
            over_mavlink = _fly_circle(
                node,
                laps,
                hardware=True,
                flood_pps=flood_pps,
                flood_s=flood_s,
                forward_port=qgc_port if forward_s > 0 else 0,
                forward_s=forward_s,
            )
            jitter = node.loop.stats().period_jitter_ms.p99
        finally:
            node.close()
    finally:
        relay.send_signal(signal.SIGTERM)
        relay.wait(timeout=10.0)
        emulator.terminate()
        emulator.wait(timeout=10.0)
    stamps = json.loads(stamps_path.read_text())
    stamps_path.unlink()
    n = min(len(stamps), len(tick_ns))
    lat_ms = (np.array(stamps[:n]) - np.array(tick_ns[:n])) / 1e6
    sim_node = ControllerNode(
        NodeConfig(vehicle_id="bench", controller=controller, operator_timeout_s=0.0)
    )
    try:
        on_sim = _fly_circle(sim_node, laps, hardware=False)
    finally:
        sim_node.close()
    ratio = over_mavlink["rmse_xy_mm"] / on_sim["rmse_xy_mm"]
    flood = over_mavlink.pop("flood")
    forward = over_mavlink.pop("forward")
    if forward is not None:
        lat = (np.array(tick_ns[:n]), lat_ms)
        slices_ns = forward.pop("windows_ns")
        for name, slices in slices_ns.items():
            forward[name] = _window_figures(ticks, lat, slices)
        passes = forward.pop("passes_ns")
        forward["where"] = _overlap_figures(ticks, passes, slices_ns["forward"])
        forward["where_pass_guard"] = _overlap_figures(ticks, passes, slices_ns["pass_guard"])
    for phase in (flood or {}).values():
        lo, hi = phase.pop("window_ns")
        lo += 1_000_000_000  # the flooder's own start-up, then whole seconds
        edges = np.arange(lo, hi - 500_000_000, 1_000_000_000)
        per_s = np.histogram(stamps, bins=edges)[0] if len(edges) > 1 else np.zeros(1)
        phase["setpoints_per_s"] = {
            "min": int(per_s.min()),
            "median": float(np.median(per_s)),
            "windows": len(per_s),
        }
    return {
        "autopilot": autopilot,
        "controller": controller,
        "laps": laps,
        "ticks_matched": int(n),
        "latency_ms": {
            "p50": float(np.percentile(lat_ms, 50)),
            "p99": float(np.percentile(lat_ms, 99)),
            "max": float(lat_ms.max()),
        },
        "loop_jitter_p99_ms": float(jitter),
        "mavlink": over_mavlink,
        "sim": on_sim,
        "rmse_ratio": float(ratio),
        "flood": flood,
        "forward": forward,
    }


def format_mavlink(f: dict[str, Any]) -> str:
    """The figures as a table."""
    lat, m, s = f["latency_ms"], f["mavlink"], f["sim"]
    return "\n".join(
        [
            f"MAVLink plant ({f['autopilot']} emulator over UDP loopback), circle r 0.5 m "
            f"period 10 s, {f['laps']} laps:",
            f"  tick → SET_ATTITUDE_TARGET on the wire   p50 {lat['p50']:.3f}  "
            f"p99 {lat['p99']:.3f}  max {lat['max']:.3f} ms   (target p99 ≤ 1; "
            f"{f['ticks_matched']} ticks)",
            f"  circle RMSE x, y, z  MAVLink {m['rmse_mm'][0]:.1f}, {m['rmse_mm'][1]:.1f}, "
            f"{m['rmse_mm'][2]:.1f} mm   sim {s['rmse_mm'][0]:.1f}, {s['rmse_mm'][1]:.1f}, "
            f"{s['rmse_mm'][2]:.1f} mm",
            f"  circle RMSE xy       MAVLink {m['rmse_xy_mm']:.2f} mm, sim {s['rmse_xy_mm']:.2f} "
            f"mm: ratio {f['rmse_ratio']:.3f}   (target within 10 %)",
            f"  loop overruns        MAVLink {m['overruns']}, sim {s['overruns']}",
            *(
                [f"  (the MAVLink circle was cut short at {m['completed']:.0%} by a failsafe hold)"]
                if m["completed"] < 0.98
                else []
            ),
            *_flood_lines(f.get("flood")),
            *_forward_lines(f.get("forward")),
        ]
    )


def _forward_lines(fw: dict[str, Any] | None) -> list[str]:
    if fw is None:
        return []
    q = fw["qgc_received"]
    out = [
        f"  --mavlink-forward to a QGC process, hovering ({fw['relayed_per_s']:.0f} frames/s "
        f"relayed; QGC got HEARTBEAT {q.get('HEARTBEAT', 0)}, ATTITUDE {q.get('ATTITUDE', 0)}, "
        f"SYS_STATUS {q.get('SYS_STATUS', 0)}; from QGC dropped {fw['dropped_from_qgc']}, "
        f"passed {fw['passed_from_qgc']}; the forwarder thread's CPU "
        f"{100 * fw['forwarder_cpu']:.1f} % of a core), against the relay paused (alternate "
        "1 s slices of one hover, three ways):"
    ]
    labels = {
        "paused": "paused",
        "forward": "relaying (guard before each frame: now)",
        "pass_guard": "relaying (guard before each pass only)",
    }
    for name, label in labels.items():
        w = fw.get(name)
        if w is None:
            continue
        out.append(
            f"    {label}: tick p50 {w['tick_ms']['p50']:.3f} p99 {w['tick_ms']['p99']:.3f} ms"
            f"   tick → wire p50 {w['wire_ms']['p50']:.3f} p99 {w['wire_ms']['p99']:.3f} ms"
            f"   ({w['ticks']} ticks)"
        )
    out.append(
        f"    where: the receiver queues a frame in {fw['enqueue_us_per_frame']:.1f} µs (wall, "
        f"its thread); the forwarder thread spends {fw['forwarder_us_per_frame']:.0f} µs of "
        "CPU a frame, between ticks"
    )
    for key, label in (("where", "guard before each frame"), ("where_pass_guard", "each pass")):
        where = fw.get(key)
        if where is None:
            continue
        ps, hit, clear = where["pass_ms"], where["ticks_overlapped"], where["ticks_clear"]
        out.append(
            f"    {label}: {ps['n']} stretches of work, p50 {ps['p50']:.3f} p99 {ps['p99']:.3f} "
            f"ms (wall); ticks one overlapped {hit['n']} (p50 {hit['p50']:.3f} p99 "
            f"{hit['p99']:.3f} ms), the other {clear['n']} (p50 {clear['p50']:.3f} p99 "
            f"{clear['p99']:.3f} ms): the overlaps' cost to the tick p99 "
            f"{where['overlap_cost_p99_ms']:+.3f} ms (target ≤ 0.1)"
        )
    load = fw["load_avg"]
    for name in ("forward", "pass_guard"):
        if name not in fw:
            continue
        p50 = fw[name]["tick_ms"]["p50"] - fw["paused"]["tick_ms"]["p50"]
        p99 = fw[name]["tick_ms"]["p99"] - fw["paused"]["tick_ms"]["p99"]
        out.append(
            f"    {labels[name]}: against the paused slices, tick p50 {p50:+.3f} ms, "
            f"p99 {p99:+.3f} ms (the slices' own load in it)"
        )
    out.append(f"    load {load[0]:.1f}→{load[1]:.1f} on {os.cpu_count()} cores")
    return out


def _flood_lines(fl: dict[str, Any] | None) -> list[str]:
    if fl is None:
        return []
    f, b = fl["flood"], fl["baseline"]
    out = [
        f"  flood {f['pps_asked']} garbage datagrams/s to the link's socket (sent "
        f"{f['pps_sent']:.0f}/s), hovering, against the same hover without it:"
    ]
    for name, p in (("no flood", b), ("flood", f)):
        sp, load = p["setpoints_per_s"], p["load_avg"]
        out.append(
            f"    {name:8s}  setpoints on the wire/s min {sp['min']} median {sp['median']:.0f} "
            f"({sp['windows']} s; target >= 115)   faults: {', '.join(p['faults']) or 'none'}"
            f"   load {load[0]:.1f}→{load[1]:.1f} on {os.cpu_count()} cores"
        )
    out.append(
        f"    dropped unread (another address) {f['dropped_foreign_address']}, "
        f"over the receiver's parse budget {f['rx_dropped']}; state after: {f['state_after']}"
    )
    return out


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--relay":
        _relay(int(sys.argv[2]), int(sys.argv[3]), sys.argv[4])
    elif len(sys.argv) == 4 and sys.argv[1] == "--qgc":
        _qgc(int(sys.argv[2]), float(sys.argv[3]))
    elif len(sys.argv) == 5 and sys.argv[1] == "--flood":
        _flood(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))
