"""``gcs bench fuzz``: hostile payloads on every command key of a hovering controller.

A real ``gcs controller`` (sim plant, wall clock) runs in a child process on a loopback
endpoint; this process arms it, takes off to a hover, then sends ``count`` payloads spread
over every ``gcs/ID/cmd/NAME`` from a few threads at once. Every payload is built to be
refused: malformed JSON, wrong types, unknown fields, strings past their cap, payloads past
their size cap (two of 32 MB), 400-digit integers, deep nesting, NaN tokens, and well-formed
requests the flight logic must refuse (gains out of range, unknown trajectories, a plant
switch while armed). Each reply is sorted as a clear error (one line, ``ok: false``), an
internal error, an acceptance (a payload that should not have been) or a timeout; the child's
RSS and loop overruns are read before and after, and the hover position before and after
gives the drift.
"""

from __future__ import annotations

import json
import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcs.bus.keys import COMMAND_NAMES

__all__ = ["Payload", "bench_fuzz", "format_fuzz", "payloads"]

_BIG = "9" * 400
_SIMPLE = ("arm", "disarm", "land", "hold", "start", "resume", "estop", "reset")
_FIELDS: dict[str, dict[str, Any]] = {
    "gains": {"gains": {"lambda_x": 2.0}},
    "trajectory": {"name": "circle", "params": {"radius": 0.5}},
    "takeoff": {"height": 1.0},
    "plant": {"plant": "sim"},
    "controller": {"name": "smc"},
    "plant_options": {"options": []},
    **{name: {} for name in _SIMPLE},
}


@dataclass(frozen=True)
class Payload:
    """One fuzz payload.

    Attributes:
        name: The command key it is sent to.
        kind: What is wrong with it (``garbage``, ``oversize`` …).
        data: The bytes.
    """

    name: str
    kind: str
    data: bytes


def _dumps(body: Any) -> bytes:
    return json.dumps(body).encode()


def _garbage(rng: random.Random, name: str) -> bytes:
    # A leading 0xff keeps it from ever being valid JSON (or empty, which stands for {}).
    return b"\xff" + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))


def _truncated(rng: random.Random, name: str) -> bytes:
    full = _dumps({**_FIELDS[name], "requester": "fuzz"})
    return full[: rng.randrange(1, len(full) - 1)]


def _wrong_type(rng: random.Random, name: str) -> bytes:
    body = dict(_FIELDS[name])
    field = rng.choice([*body, "requester", "schema"])
    # A list of lists fits no field of any request (strings, numbers, objects, object lists).
    body[field] = rng.choice([[[1, 2]], [["x"]], "1"] if field == "schema" else [[[1, 2]], [["x"]]])
    return _dumps(body)


def _unknown_field(rng: random.Random, name: str) -> bytes:
    return _dumps({**_FIELDS[name], f"x{rng.randrange(10**6)}": rng.random()})


def _long_string(rng: random.Random, name: str) -> bytes:
    size = rng.choice([129, 1000, 10_000, 15_000])
    return _dumps({**_FIELDS[name], "requester": "R" * size})


def _oversize(rng: random.Random, name: str) -> bytes:
    # Past the cap of any command (256 KiB is the largest) but kept small to send.
    return _dumps(
        {**_FIELDS[name], "requester": "ok", "pad": " " * rng.randrange(300_000, 600_000)}
    )


def _huge_number(rng: random.Random, name: str) -> bytes:
    if name == "trajectory":
        field = rng.choice(["center", "offset", "laps", "radius"])
        value = f"[{_BIG}, 0, 1]" if field in ("center", "offset") else _BIG
        return f'{{"name": "circle", "params": {{"{field}": {value}}}}}'.encode()
    if name == "plant_options":
        gust = f'{{"name": "gust", "params": {{"direction": [{_BIG}, 0, 0]}}}}'
        return f'{{"options": [{gust}]}}'.encode()
    if name == "gains":
        return f'{{"gains": {{"lambda_x": {_BIG}}}}}'.encode()
    if name == "takeoff":
        return f'{{"height": -{_BIG}}}'.encode()
    if name == "controller":
        return f'{{"name": "smc", "params": {{"k": {_BIG}}}}}'.encode()
    return f'{{"schema": {_BIG}}}'.encode()


def _deep(rng: random.Random, name: str) -> bytes:
    depth = rng.choice([100, 1000, 5000])
    return b'{"requester": ' + b"[" * depth + b"]" * depth + b"}"


def _nan(rng: random.Random, name: str) -> bytes:
    token = rng.choice([b"NaN", b"Infinity", b"-Infinity", b"1e999"])
    field = {"gains": b'"gains": {"lambda_x": %s}', "takeoff": b'"height": %s'}.get(
        name, b'"schema": %s'
    )
    return b"{" + field % token + b"}"


def _semantic(rng: random.Random, name: str) -> bytes:
    """Well-formed requests that the flight logic itself must refuse while hovering."""
    if name == "gains":
        gain = rng.choice(["lambda_x", "sigma_z", "epsilon", "kp_z", "no_such_gain"])
        return _dumps({"gains": {gain: rng.choice([-1.0, 1e6, 1e300, -1e-320])}})
    if name == "trajectory":
        return rng.choice(
            [
                _dumps({"name": "no-such-trajectory"}),
                _dumps({"name": "circle", "params": {"radius": -1.0}}),
                _dumps({"name": "circle", "params": {"bogus": 1}}),
                _dumps({"waypoints": [{"t": i, "x": 0, "y": 0, "z": 1} for i in range(501)]}),
                _dumps({"waypoints": [{"t": 0, "x": 1e6, "y": 0, "z": 1}]}),
            ]
        )
    if name == "takeoff":
        return _dumps({"height": rng.choice([-5.0, 1e6, 0.0])})
    if name == "plant":
        return _dumps({"plant": rng.choice(["sim", "mavlink", "no-such-plant"])})
    if name == "controller":
        return _dumps({"name": rng.choice(["pid", "smc-pid", "no-such-law"])})
    if name == "plant_options":
        return _dumps({"options": [{"name": "no-such-plugin"}] * rng.randrange(1, 10)})
    return _unknown_field(rng, name)


_KINDS: dict[str, Callable[[random.Random, str], bytes]] = {
    "garbage": _garbage,
    "truncated": _truncated,
    "wrong_type": _wrong_type,
    "unknown_field": _unknown_field,
    "long_string": _long_string,
    "oversize": _oversize,
    "huge_number": _huge_number,
    "deep": _deep,
    "nan": _nan,
    "semantic": _semantic,
}


def payloads(count: int, *, seed: int = 0, giant: int = 2) -> list[Payload]:
    """``count`` hostile payloads, spread evenly over every command and kind (deterministic).

    Args:
        count: How many, >= 1.
        seed: Seed of the random choices.
        giant: How many of them are a 10^6-point, 32 MB trajectory (included in ``count``).
    """
    rng = random.Random(seed)
    out: list[Payload] = []
    kinds = list(_KINDS)
    for i in range(max(count - giant, 0)):
        name = COMMAND_NAMES[i % len(COMMAND_NAMES)]
        kind = kinds[(i // len(COMMAND_NAMES)) % len(kinds)]
        out.append(Payload(name, kind, _KINDS[kind](rng, name)))
    point = b'{"t": 1.000000, "x": 0.1234567, "y": 0.1234567, "z": 1.0000000},'
    blob = b'{"waypoints": [' + point * 499_999 + point[:-1] + b"]}"
    out += [Payload("trajectory", "giant", blob) for _ in range(min(giant, count))]
    rng.shuffle(out)
    return out


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


class _Watch:
    """The newest telemetry and status of the vehicle (Zenoh threads write, others read)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.positions: list[tuple[float, float, float]] = []
        self.max_error_m = 0.0
        self.flight_state = ""
        self.overruns: int | None = None
        self.recording = False

    def on_telemetry(self, sample: Any) -> None:
        from gcs.bus.messages import decode_telemetry

        tel = decode_telemetry(sample.payload)
        with self.lock:
            self.flight_state = tel.flight_state
            if self.recording:
                self.positions.append(tel.state.pos)
                self.max_error_m = max(self.max_error_m, math.dist(tel.state.pos, tel.ref.pos))

    def on_status(self, sample: Any) -> None:
        from gcs.bus.messages import decode_status

        with self.lock:
            self.overruns = decode_status(sample.payload).loop.overruns

    def mean_position(self, seconds: float) -> tuple[float, float, float]:
        with self.lock:
            self.positions.clear()
            self.recording = True
        time.sleep(seconds)
        with self.lock:
            pts = list(self.positions)
        if not pts:
            raise RuntimeError("no telemetry while hovering")
        n = len(pts)
        return (sum(p[0] for p in pts) / n, sum(p[1] for p in pts) / n, sum(p[2] for p in pts) / n)


def bench_fuzz(
    *, count: int = 10_000, threads: int = 8, seed: int = 0, giant: int = 2
) -> dict[str, Any]:
    """Runs the fuzz benchmark; returns its figures (see :func:`format_fuzz`).

    Args:
        count: Payloads to send, >= 20.
        threads: Senders at once, 1 to 64.
        seed: Seed of the payloads.
        giant: How many of the payloads are a 32 MB trajectory.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 20:
        raise ValueError(f"fuzz count must be an integer >= 20, got {count!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= 64:
        raise ValueError(f"fuzz threads must be an integer in [1, 64], got {threads!r}")
    import zenoh

    from gcs.bench.bus import _wait_alive, spawn_controller
    from gcs.bus import keys
    from gcs.bus.messages import decode_reply
    from gcs.bus.session import default_config, free_tcp_port

    vehicle = "fuzz"
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    child = spawn_controller(vehicle, endpoint)
    session: Any = zenoh.open(default_config(connect=[endpoint]))
    watch = _Watch()
    subs: list[Any] = []
    try:
        if not _wait_alive(session, vehicle, 60.0):
            raise RuntimeError("the controller did not come up within 60 s")
        subs.append(session.declare_subscriber(keys.telemetry(vehicle), watch.on_telemetry))
        subs.append(session.declare_subscriber(keys.status(vehicle), watch.on_status))

        def command(name: str, body: dict[str, Any]) -> None:
            data = _dumps({**body, "requester": "bench-fuzz"})
            replies = list(session.get(keys.cmd(vehicle, name), payload=data, timeout=5.0))
            if not replies or replies[0].ok is None or not decode_reply(replies[0].ok.payload).ok:
                raise RuntimeError(f"bench fuzz: {name} was refused")

        command("arm", {})
        command("takeoff", {"height": 1.0})
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            with watch.lock:
                if watch.flight_state.lower() == "hover":
                    break
            time.sleep(0.05)
        else:
            raise RuntimeError("the vehicle did not reach HOVER within 30 s")
        time.sleep(2.0)  # settle
        items = payloads(count, seed=seed, giant=giant)
        tally = dict.fromkeys(
            ("clear_error", "internal_error", "accepted", "timeout", "multiline"), 0
        )
        accepted: list[str] = []
        internal: list[str] = []
        latencies: list[float] = []
        lock = threading.Lock()
        queue: list[Payload] = []

        def sender() -> None:
            while True:
                with lock:
                    if not queue:
                        return
                    item = queue.pop()
                start = time.perf_counter()
                try:
                    replies = list(
                        session.get(keys.cmd(vehicle, item.name), payload=item.data, timeout=5.0)
                    )
                except Exception:
                    replies = []
                took = time.perf_counter() - start
                ok = replies[0].ok if replies else None
                verdict = "timeout"
                if ok is not None:
                    reply = decode_reply(ok.payload)
                    if reply.ok:
                        verdict = "accepted"
                    elif "internal error" in (reply.error or ""):
                        verdict = "internal_error"
                    elif "\n" in (reply.error or ""):
                        verdict = "multiline"
                    else:
                        verdict = "clear_error"
                with lock:
                    tally[verdict] += 1
                    latencies.append(took)
                    if verdict == "accepted":
                        accepted.append(f"{item.name}/{item.kind}")
                    elif verdict == "internal_error":
                        internal.append(f"{item.name}/{item.kind}")

        def blast(batch: list[Payload]) -> float:
            queue[:] = batch
            started = time.perf_counter()
            workers = [threading.Thread(target=sender, daemon=True) for _ in range(threads)]
            for w in workers:
                w.start()
            for w in workers:
                w.join()
            return time.perf_counter() - started

        # The same machine's load without the fuzz, for comparison (status is 2 Hz).
        with watch.lock:
            idle_start = watch.overruns or 0
        idle_s = 5.0
        time.sleep(idle_s)
        with watch.lock:
            idle_overruns = (watch.overruns or 0) - idle_start
        # One round of every kind on every key first (its figures are not counted): the
        # code paths it loads once (trajectory building, plugin lookup, Zenoh's buffers
        # for a 32 MB message) are not growth.
        blast(payloads(len(COMMAND_NAMES) * len(_KINDS), seed=seed + 1, giant=min(giant, 1)))
        warmup = dict(tally)
        for k in tally:
            tally[k] = 0
        accepted.clear()
        internal.clear()
        latencies.clear()
        time.sleep(1.0)
        before = watch.mean_position(1.0)
        rss_before = _rss_mb(child.pid)
        with watch.lock:
            overruns_before = watch.overruns or 0
        wall = blast(items)
        time.sleep(1.0)
        after = watch.mean_position(1.0)
        rss_after = _rss_mb(child.pid)
        with watch.lock:
            overruns_after = watch.overruns or 0
            state = watch.flight_state
            max_error = watch.max_error_m
        latencies.sort()
        return {
            "payloads": len(items),
            "answered": sum(tally.values()) - tally["timeout"],
            **tally,
            "crashed": child.poll() is not None,
            "accepted_examples": sorted(set(accepted))[:10],
            "internal_examples": sorted(set(internal))[:10],
            "seconds": wall,
            "reply_p50_ms": 1e3 * latencies[len(latencies) // 2],
            "reply_p99_ms": 1e3 * latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))],
            "rss_before_mb": rss_before,
            "rss_after_mb": rss_after,
            "overruns": overruns_after - overruns_before,
            "overruns_per_1000": 1000.0
            * (overruns_after - overruns_before)
            / (120.0 * (wall + 2.0)),
            "idle_overruns_per_1000": 1000.0 * idle_overruns / (120.0 * idle_s),
            "drift_mm": 1e3 * math.dist(before, after),
            "max_error_mm": 1e3 * max_error,
            "flight_state_after": state,
            "warmup": warmup,
        }
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
        child.terminate()
        try:
            child.wait(5)
        except Exception:
            child.kill()


def format_fuzz(f: dict[str, Any]) -> str:
    """The figures as a table, with the targets beside them."""
    rss = f["rss_after_mb"] - f["rss_before_mb"]
    lines = [
        f"{f['payloads']} hostile payloads over {len(COMMAND_NAMES)} command keys while hovering,"
        f" in {f['seconds']:.1f} s",
        f"  answered            {f['answered']:>6}   target all",
        f"  clear errors        {f['clear_error']:>6}",
        f"  internal errors     {f['internal_error']:>6}   target 0  "
        + " ".join(f["internal_examples"]),
        f"  accepted            {f['accepted']:>6}   target 0  " + " ".join(f["accepted_examples"]),
        f"  multi-line errors   {f['multiline']:>6}   target 0",
        f"  timeouts            {f['timeout']:>6}   target 0",
        f"  crashed             {'yes' if f['crashed'] else 'no':>6}   target no",
        f"  reply p50 / p99     {f['reply_p50_ms']:.2f} / {f['reply_p99_ms']:.2f} ms",
        f"  loop overruns       {f['overruns']:>6}   ({f['overruns_per_1000']:.0f} per 1000 ticks;"
        f" {f['idle_overruns_per_1000']:.0f} per 1000 idle just before)",
        f"  controller RSS      {f['rss_before_mb']:.0f} -> {f['rss_after_mb']:.0f} MB"
        f" ({rss:+.1f})   target <= +20",
        f"  hover drift         {f['drift_mm']:.2f} mm   target <= 5"
        f"  (max error {f['max_error_mm']:.1f} mm; {f['flight_state_after']} after)",
    ]
    return "\n".join(lines)
