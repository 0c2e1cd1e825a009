"""``gcs bench mavlink``: tick to SET_ATTITUDE_TARGET on the wire, and the circle over MAVLink.

Three processes, as in the lab: this one runs the controller node (real clock, 120 Hz);
``gcs vehicle-emulator`` flies the vehicle; a relay process between them owns the UDP port
the controller sends to, stamps each datagram with the kernel's receive time
(SO_TIMESTAMPNS: when it came off the loopback wire, whatever the relay's scheduling) and
forwards both ways. Latency = kernel stamp of tick k's SET_ATTITUDE_TARGET − the wall
time at which tick k began. The same circle is then flown on the sim plant, same node,
same flight sequence, and the two RMSEs are compared.

The flood: while the vehicle hovers, a fourth process sends garbage (random bytes, and one
in ten a valid HEARTBEAT that claims to be the vehicle) to the link's own socket from
another port, at ``flood_pps``. The setpoints that reach the relay in each second of it,
and every fault raised meanwhile, are the figures, printed with the machine's load.
"""

from __future__ import annotations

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
    node: Any, laps: int, *, hardware: bool, flood_pps: int = 0, flood_s: float = 0.0
) -> dict[str, Any]:
    """Arms, takes off, (floods the link while hovering,) flies the circle; returns its RMSE
    (estimate vs reference, mm, over the last 80 % of the trajectory)."""
    from gcs.controller.flight import FlightState

    errors: list[np.ndarray] = []

    progress = [0.0]

    def record(n: Any) -> None:
        if n.flight.state == FlightState.TRACKING:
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
        ok("trajectory", {"name": "circle", "params": {"laps": laps}})
        ok("start")
        duration = 10.0 * laps + 15.0
        # Done when flown to its end, as seen by the loop itself (this poll can miss the
        # last tick of the trajectory leg on a loaded machine), or when a failsafe hold
        # ended it early (a loaded machine's stall of 50 ms is a stale mocap).
        _wait(
            lambda: (
                progress[0] >= 0.98
                or (progress[0] > 0.0 and node.flight.state != FlightState.TRACKING)
            ),
            duration,
            "the circle",
            node,
        )
    finally:
        node.stop()
        runner.join(timeout=5.0)
    e = np.array(errors)
    rmse = np.sqrt((e**2).mean(axis=0)) * 1e3
    return {
        "rmse_mm": [float(v) for v in rmse],
        "rmse_xy_mm": float(np.sqrt((e[:, 0:2] ** 2).sum(axis=1).mean()) * 1e3),
        "samples": len(errors),
        "completed": progress[0],
        "overruns": node.loop.stats().overruns,
        "tick_duration_ms": vars(node.loop.stats().tick_duration_ms),
        "flood": flood,
    }


def bench_mavlink(
    *,
    laps: int = 3,
    autopilot: AutopilotKind = "px4",
    mocap_hold_s: float = 0.05,
    controller: ControllerName = "smc",
    flood_pps: int = 10_000,
    flood_s: float = 10.0,
) -> dict[str, Any]:
    """Runs the benchmark; returns its figures.

    Args:
        laps: Laps of the circle (10 s each).
        autopilot: Which autopilot the emulator plays.
        flood_pps: Garbage datagrams a second sent to the link's socket while hovering
            (0: no flood).
        flood_s: How long the flood lasts, s.
        mocap_hold_s: The mocap-stale failsafe's threshold (a test on a loaded machine may
            widen it: a 50 ms stall of any of the three processes trips it).
        controller: The built-in law flown on both plants.
    """
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.vehicles.failsafe import FailsafeConfig
    from gcs.vehicles.mavlink import MavlinkConfig

    sys.setswitchinterval(0.001)  # as gcs controller does
    env = dict(os.environ, PYTHONPATH=REPO)
    emu_port, relay_port = _free_udp_port(), _free_udp_port()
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
    try:
        # Both bind their ports (a loaded machine takes seconds to start a Python): a
        # setpoint sent before the relay listens is lost and shifts the tick matching.
        for port in (emu_port, relay_port):
            _wait(lambda p=port: _port_taken(p), 20.0, f"UDP port {port} bound")
        config = NodeConfig(
            vehicle_id="bench",
            controller=controller,
            plant="mavlink",
            mavlink=MavlinkConfig(url=f"udpout:127.0.0.1:{relay_port}", autopilot=autopilot),
            operator_timeout_s=0.0,
            loop_stats_window=120 * (10 * laps + 60),
            failsafe=FailsafeConfig(mocap_hold_s=mocap_hold_s),
        )
        node = ControllerNode(config)
        inner = node.loop._tick

        def stamped(k: int, t: float) -> None:
            # Only the ticks that sent a setpoint: none goes out until the vehicle was heard.
            start = time.time_ns()
            hw = node.hardware
            before = -1 if hw is None else hw.link.sent
            inner(k, t)
            if hw is not None and hw.link.sent != before:
                tick_ns.append(start)

        node.loop._tick = stamped
        try:
            over_mavlink = _fly_circle(
                node, laps, hardware=True, flood_pps=flood_pps, flood_s=flood_s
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
        ]
    )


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
    elif len(sys.argv) == 5 and sys.argv[1] == "--flood":
        _flood(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))
