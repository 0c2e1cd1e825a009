"""``gcs bench bus``: command round trip and telemetry latency between two processes.

A controller runs in a child process on a loopback endpoint; this process connects as a
client. Three paths are timed side by side: a ``config`` query (Zenoh alone), a command
that goes through the loop (``disarm`` while disarmed: decoded, applied at a tick
boundary, replied), and telemetry one way (the sample's source ``stamp_ns`` against the
arrival time; both ends read the same wall clock).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["bench_bus", "bench_encode", "format_bus", "spawn_controller"]


def _ms(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
    }


def spawn_controller(vehicle: str, endpoint: str, *extra: str) -> subprocess.Popen[bytes]:
    """Starts ``gcs controller`` in a child process listening on ``endpoint``."""
    repo = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (repo, env.get("PYTHONPATH")) if p)
    cmd = [
        sys.executable,
        "-m",
        "gcs.cli",
        "controller",
        "--vehicle",
        vehicle,
        "--listen",
        endpoint,
        "--operator-timeout",
        "0",
        *extra,
    ]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _wait_alive(session: Any, vehicle: str, timeout: float) -> bool:
    from gcs.bus import keys

    seen = threading.Event()

    def on_token(sample: Any) -> None:
        if keys.vehicle_of(sample.key_expr) == vehicle:
            seen.set()

    sub = session.liveliness().declare_subscriber(keys.ALIVE_ANY, on_token, history=True)
    try:
        return seen.wait(timeout)
    finally:
        sub.undeclare()


def bench_bus(
    *, seconds: float = 5.0, queries: int = 500, encode_calls: int = 20000
) -> dict[str, Any]:
    """Runs the bus benchmark; returns its figures (see :func:`format_bus`)."""
    codec = bench_encode(calls=encode_calls)
    import zenoh

    from gcs.bus import keys
    from gcs.bus.messages import decode_reply, decode_telemetry
    from gcs.bus.session import default_config, free_tcp_port

    vehicle = "bench"
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    child = spawn_controller(vehicle, endpoint)
    session: Any = zenoh.open(default_config(connect=[endpoint]))
    try:
        if not _wait_alive(session, vehicle, 60.0):
            raise RuntimeError("the controller did not come up within 60 s")
        one_way: list[float] = []

        def on_telemetry(sample: Any) -> None:
            now = time.time_ns()
            one_way.append((now - decode_telemetry(sample.payload).stamp_ns) / 1e9)

        sub: Any = session.declare_subscriber(keys.telemetry(vehicle), on_telemetry)
        results: dict[str, list[float]] = {"config_query": [], "command_through_loop": []}
        failures = 0
        for i in range(queries):
            for name, key, payload in (
                ("config_query", keys.config(vehicle), None),
                ("command_through_loop", keys.cmd(vehicle, "disarm"), b"{}"),
            ):
                start = time.perf_counter()
                replies = list(session.get(key, payload=payload, timeout=5.0))
                elapsed = time.perf_counter() - start
                answer = replies[0].ok if replies else None
                ok = answer is not None
                if answer is not None and name == "command_through_loop":
                    ok = decode_reply(answer.payload).ok
                if ok:
                    results[name].append(elapsed)
                else:
                    failures += 1
            if i % 50 == 0:
                time.sleep(0.01)
        window = max(1.0, seconds)
        before = len(one_way)
        time.sleep(window)
        sub.undeclare()
        rate = (len(one_way) - before) / window
        return {
            "config_query": _ms(results["config_query"]),
            "command_through_loop": _ms(results["command_through_loop"]),
            "telemetry_one_way": _ms(one_way[100:]),
            "telemetry_rate_hz": rate,
            "failures": failures,
            "codec": codec,
        }
    finally:
        session.close()
        child.terminate()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()


def format_bus(f: dict[str, Any]) -> str:
    """The figures as a table."""
    lines = ["between two processes on loopback, ms: p50 / p99 / max (n)   target p99 ≤ 5"]
    for name in ("config_query", "command_through_loop", "telemetry_one_way"):
        v = f[name]
        if v.get("n"):
            lines.append(
                f"  {name:<22} {v['p50_ms']:6.3f} / {v['p99_ms']:6.3f} / {v['max_ms']:7.3f}"
                f"  ({v['n']})"
            )
    lines.append(
        f"  telemetry received at {f['telemetry_rate_hz']:.1f} Hz; failures {f['failures']}"
    )
    c = f.get("codec")
    if c:
        lines.append(
            f"  one telemetry sample: {c['telemetry_bytes']:.0f} bytes; encode "
            f"{c['encode_telemetry_us']:.1f} µs (p99 {c['encode_telemetry_p99_us']:.1f}), decode "
            f"{c['decode_telemetry_us']:.1f} µs (p99 {c['decode_telemetry_p99_us']:.1f})"
        )
    return "\n".join(lines)


def _sample_arrays() -> tuple[npt.NDArray[np.float64], ...]:
    state = np.zeros(12)
    state[0:3] = (0.5012, -0.0021, 0.9987)
    state[3:6] = (0.0132, 0.3141, -0.0004)
    state[6:9] = (0.0123, -0.0087, 0.0011)
    ref = np.zeros(12)
    ref[0:3] = (0.5, 0.0, 1.0)
    ref[3:6] = (0.0, 0.314159, 0.0)
    ref[6:9] = (-0.197392, 0.0, 0.0)
    s = np.array([0.0155, 0.3099, -0.0030, 0.0022])
    cmd = np.array([0.0121, -0.0201, 0.0, 4.9031, 0.0])
    return state, ref, s, cmd


def bench_encode(*, calls: int = 20000) -> dict[str, float]:
    """Times ``encode_telemetry`` and ``decode_telemetry`` of :mod:`gcs.bus.messages`.

    Args:
        calls: Timed calls of each, >= 100.

    Returns:
        ``encode_telemetry_us`` / ``decode_telemetry_us`` (medians), their ``_p99_us``,
        and ``telemetry_bytes`` (size of one sample).
    """
    if isinstance(calls, bool) or not isinstance(calls, int) or calls < 100:
        raise ValueError(f"bench calls must be an integer >= 100, got {calls!r}")
    from gcs.bus.messages import decode_telemetry, encode_telemetry

    state, ref, s, cmd = _sample_arrays()

    def enc() -> bytes:
        return encode_telemetry(
            vehicle="qd1",
            seq=1234,
            t=10.283,
            state=state,
            ref=ref,
            s=s,
            cmd=cmd,
            flight_state="tracking",
            gains_rev=2,
        )

    blob = enc()
    clock = time.perf_counter_ns
    base = statistics.median(_lap(clock, lambda: None) for _ in range(2000))
    out: dict[str, float] = {"telemetry_bytes": float(len(blob))}
    for label, fn in (
        ("encode_telemetry", enc),
        ("decode_telemetry", lambda: decode_telemetry(blob)),
    ):
        for _ in range(200):
            fn()
        laps = sorted(max(_lap(clock, fn) - base, 0) / 1e3 for _ in range(calls))
        out[f"{label}_us"] = statistics.median(laps)
        out[f"{label}_p99_us"] = laps[min(len(laps) - 1, int(0.99 * len(laps)))]
    return out


def _lap(clock: Any, fn: Any) -> int:
    a: int = clock()
    fn()
    b: int = clock()
    return b - a


if __name__ == "__main__":
    print(json.dumps(bench_bus(seconds=5.0, queries=100)))
