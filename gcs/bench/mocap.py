"""``gcs bench mocap``: what ``gcs mocap`` adds from a frame's arrival to the pose on the bus.

libmotioncapture's own mock at 240 Hz feeds a real :class:`~gcs.mocap.bridge.Bridge` on a
Zenoh session listening on loopback, with a second session subscribed to the poses. Two
figures per frame: *put*, the bridge's own latency (arrival after ``waitForNextFrame`` to the
last ``put`` returning, the figure its status reports), and *delivered*, arrival to the
subscriber's callback (loopback TCP included). One body, then four (a room).
"""

from __future__ import annotations

import itertools
import math
import socket
import threading
import time
from typing import Any

__all__ = ["bench_mocap", "format_mocap"]


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))] if s else math.nan


def _run(n_bodies: int, seconds: float, rate_hz: float) -> dict[str, Any]:
    from gcs.bus.session import default_config, open_session
    from gcs.mocap._convention import Convention
    from gcs.mocap.bridge import Bridge, BridgeConfig, libmotioncapture_frames

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    pub = open_session(default_config(listen=[f"tcp/127.0.0.1:{port}"]))
    sub = open_session(default_config(connect=[f"tcp/127.0.0.1:{port}"]))
    bodies = {f"cf{i}": f"bench{i}" for i in range(n_bodies)}
    config = BridgeConfig(
        system="mock", bodies=bodies, convention=Convention(), rate_hz=rate_hz, bridge_id="bench"
    )
    arrivals: dict[int, int] = {}
    delivered: list[float] = []
    lock = threading.Lock()
    last_key = f"gcs/bench{n_bodies - 1}/mocap"

    def on_pose(sample: Any) -> None:
        now = time.monotonic_ns()
        if str(sample.key_expr) != last_key:
            return
        stamp = int(sample.payload.to_bytes().split(b'"stamp_ns":')[1].split(b",")[0])
        with lock:
            arrival = arrivals.pop(stamp, None)
        if arrival is not None:
            delivered.append((now - arrival) / 1e6)

    subscriber = sub.declare_subscriber("gcs/*/mocap", on_pose)
    time.sleep(0.5)  # the peers find each other
    pubs = {f"gcs/{v}/mocap": pub.declare_publisher(f"gcs/{v}/mocap") for v in bodies.values()}
    bridge = Bridge(config, lambda key, payload: pubs[key].put(payload))
    put_ms: list[float] = []
    frames = libmotioncapture_frames(config)
    warm = time.monotonic() + 0.5  # the first frames pay for first-use costs: not counted
    end = warm + seconds
    for frame in itertools.islice(frames, 1_000_000):
        counted = time.monotonic() >= warm
        if counted:
            with lock:
                arrivals[frame.wall_ns] = frame.arrival_ns
        bridge.handle(frame)
        if counted:
            put_ms.append((time.monotonic_ns() - frame.arrival_ns) / 1e6)
        if time.monotonic() >= end:
            break
    time.sleep(0.2)
    subscriber.undeclare()  # type: ignore[no-untyped-call]
    sub.close()  # type: ignore[no-untyped-call]
    pub.close()  # type: ignore[no-untyped-call]
    return {
        "bodies": n_bodies,
        "frames": len(put_ms),
        "rate_hz": round(bridge.health.rate_hz(), 1),
        "put_p50_ms": _pct(put_ms, 0.5),
        "put_p99_ms": _pct(put_ms, 0.99),
        "delivered": len(delivered),
        "delivered_p50_ms": _pct(delivered, 0.5),
        "delivered_p99_ms": _pct(delivered, 0.99),
    }


def bench_mocap(*, seconds: float = 10.0, rate_hz: float = 240.0) -> dict[str, Any]:
    """Both figures for one body and four, ``seconds`` each, at ``rate_hz``."""
    return {"rate_hz": rate_hz, "runs": [_run(n, seconds, rate_hz) for n in (1, 4)]}


def format_mocap(figures: dict[str, Any]) -> str:
    """The table ``gcs bench mocap`` prints."""
    lines = [
        f"gcs bench mocap: libmotioncapture mock at {figures['rate_hz']:g} Hz "
        "(target: put p99 <= 1 ms)",
        "bodies  frames  rate Hz  put p50/p99 ms   delivered p50/p99 ms",
    ]
    for r in figures["runs"]:
        lines.append(
            f"{r['bodies']:>6}  {r['frames']:>6}  {r['rate_hz']:>7.1f}  "
            f"{r['put_p50_ms']:.3f} / {r['put_p99_ms']:.3f}    "
            f"{r['delivered_p50_ms']:.3f} / {r['delivered_p99_ms']:.3f}"
        )
    return "\n".join(lines)
