"""``gcs bench soak``: a TRACKING circle under a gain fuzzer, with the UI attached.

A controller (child process, real clock, flight log on) flies the default circle
(r = 0.5 m, 10 s a lap) on the sim plant; ``gcs ui`` runs as a second child process on the
same bus. The circle is flown first for a minute untouched: its 10 s RMSE is the *normal*
one. Then a fuzzer sends one of the nine SMC gains, at an end of its configured range or
uniform inside it, 20 times a second for ``minutes``; the flight envelope
(:mod:`gcs.core.envelope`) refuses the ones that would leave an axis unable to hold the
circle. Reported: the window RMSE during the
fuzz against normal (target: at most 2x), the commands accepted and refused, the loop's
overruns and jitter, and the resident memory of the controller and the UI at the start
and the end of the fuzz (target: at most 10 % growth).
"""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs.bench.bus import _wait_alive, spawn_controller

__all__ = ["bench_soak", "format_soak"]

FUZZ_HZ = 20.0
NORMAL_S = 60.0  # the untouched circle the fuzzed one is compared with
_VEHICLE = "soak"


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def _xy_mm(status: Any) -> float:
    return float(math.hypot(status.rmse_mm.x, status.rmse_mm.y))


class _Watch:
    """The controller's statuses, kept on the Zenoh thread."""

    def __init__(self, session: Any) -> None:
        from gcs.bus import keys
        from gcs.bus.messages import decode_status

        self.lock = threading.Lock()
        self.statuses: list[tuple[float, Any]] = []

        def on_status(sample: Any) -> None:
            with self.lock:
                self.statuses.append((time.monotonic(), decode_status(sample.payload)))

        self.sub = session.declare_subscriber(keys.status(_VEHICLE), on_status)

    def latest(self) -> Any:
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None

    def between(self, t0: float, t1: float) -> list[Any]:
        with self.lock:
            return [s for t, s in self.statuses if t0 <= t <= t1]

    def wait_state(self, state: str, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            s = self.latest()
            if s is not None and s.flight_state == state:
                return s
            time.sleep(0.05)
        raise RuntimeError(f"soak: the vehicle did not reach {state} in {timeout:g} s")


def _query(session: Any, name: str, body: dict[str, Any]) -> Any:
    from gcs.bus import keys
    from gcs.bus.messages import decode_reply

    replies = list(session.get(keys.cmd(_VEHICLE, name), payload=json.dumps(body), timeout=3.0))
    for reply in replies:
        if reply.ok is not None:
            return decode_reply(reply.ok.payload)
    return None


def _ok(session: Any, name: str, body: dict[str, Any] | None = None) -> Any:
    reply = _query(session, name, body or {})
    if reply is None or not reply.ok:
        raise RuntimeError(f"soak: {name} failed ({None if reply is None else reply.error})")
    return reply


def _random_gain(rng: random.Random) -> dict[str, float]:
    """One of the nine gains the flying SMC uses, uniform in its configured range (the
    other laws' and the PID gains would not touch the flight)."""
    from gcs.core.settings import GAIN_LIMITS
    from gcs.core.smc import GAIN_NAMES

    name = rng.choice(GAIN_NAMES)
    lo, hi = GAIN_LIMITS[name]
    # The ends of the ranges too (sigma = 0, epsilon = 5), as a hostile fuzzer picks them.
    return {name: rng.choice((lo, lo, hi, rng.uniform(lo, hi), rng.uniform(lo, hi)))}


def bench_soak(
    *, minutes: float = 10.0, seed: int = 0, normal_s: float = NORMAL_S
) -> dict[str, Any]:
    """Runs the soak; returns its figures (see :func:`format_soak`)."""
    import zenoh

    from gcs.bus.session import default_config, free_tcp_port

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    fuzz_s = minutes * 60.0
    laps = math.ceil((normal_s + fuzz_s) / 10.0) + 2
    with tempfile.TemporaryDirectory(prefix="gcs-soak-") as logs:
        ctl = spawn_controller(_VEHICLE, endpoint, "--log-dir", logs)
        repo = str(Path(__file__).resolve().parents[2])
        path = os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH")) if p)
        env = dict(os.environ, PYTHONPATH=path)
        port = str(free_tcp_port())
        ui = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli", "ui", "--port", port, "--connect", endpoint],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        session: Any = None
        try:
            time.sleep(1.0)
            session = zenoh.open(default_config(connect=[endpoint]))
            if not _wait_alive(session, _VEHICLE, 120.0):  # a first start may compile
                raise RuntimeError("soak: the controller did not come up within 120 s")
            watch = _Watch(session)
            _ok(session, "arm")
            _ok(session, "takeoff", {"height": 1.0})
            watch.wait_state("HOVER", 30.0)
            _ok(session, "trajectory", {"name": "circle", "params": {"laps": laps}})
            _ok(session, "start")
            t_start = time.monotonic()
            time.sleep(normal_s)
            t_fuzz = time.monotonic()
            rss0 = {"controller": _rss_mb(ctl.pid), "ui": _rss_mb(ui.pid)}
            loop0 = watch.latest().loop
            rng = random.Random(seed)
            counts = {"accepted": 0, "refused": 0, "no_reply": 0}
            refusals: dict[str, int] = {}
            period = 1.0 / FUZZ_HZ
            next_t = time.monotonic()
            end = t_fuzz + fuzz_s
            while time.monotonic() < end:
                reply = _query(session, "gains", {"gains": _random_gain(rng), "requester": "soak"})
                if reply is None:
                    counts["no_reply"] += 1
                elif reply.ok:
                    counts["accepted"] += 1
                else:
                    counts["refused"] += 1
                    why = "envelope" if "envelope" in (reply.error or "") else "other"
                    why = "removes control" if "removes control" in (reply.error or "") else why
                    refusals[why] = refusals.get(why, 0) + 1
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))
            t_end = time.monotonic()
            rss1 = {"controller": _rss_mb(ctl.pid), "ui": _rss_mb(ui.pid)}
            last = watch.latest()
            # The 10 s window RMSE: untouched, once the window holds only circle (10 s in);
            # fuzzed, from 10 s after the fuzz began (the window then holds only fuzz).
            normal = [_xy_mm(s) for s in watch.between(t_start + 10.0, t_fuzz)]
            fuzzed = [_xy_mm(s) for s in watch.between(t_fuzz + 10.0, t_end)]
            state = last.flight_state
            _query(session, "hold", {})
        finally:
            if session is not None:
                session.close()
            for proc in (ui, ctl):
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    normal_mm = float(np.median(normal)) if normal else math.nan
    return {
        "minutes": minutes,
        "fuzz_hz": FUZZ_HZ,
        "seed": seed,
        "normal_rmse_xy_mm": {"median": normal_mm, "max": max(normal, default=math.nan)},
        "fuzzed_rmse_xy_mm": {
            "median": float(np.median(fuzzed)) if fuzzed else math.nan,
            "max": max(fuzzed, default=math.nan),
        },
        # The window RMSE swings on a loaded machine even untouched: worst against worst.
        "worst_ratio": max(fuzzed, default=math.nan) / max(normal, default=math.nan),
        "worst_vs_normal_median": max(fuzzed, default=math.nan) / normal_mm,
        "commands": counts,
        "refusals": refusals,
        "flight_state_at_end": state,
        "faults_at_end": list(last.faults),
        "overruns": last.loop.overruns - loop0.overruns,
        "loop_rate_hz": last.loop.rate_hz,
        "jitter_p99_ms": last.loop.jitter_p99_ms,
        "rss_mb": {"start": rss0, "end": rss1},
        "rss_growth": {k: rss1[k] / rss0[k] - 1.0 for k in rss0},
        "load_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }


def format_soak(f: dict[str, Any]) -> str:
    """The figures as a few lines (targets: ratio <= 2, RSS growth <= 10 %)."""
    n, z = f["normal_rmse_xy_mm"], f["fuzzed_rmse_xy_mm"]
    c, rss, g = f["commands"], f["rss_mb"], f["rss_growth"]
    return "\n".join(
        [
            f"soak: TRACKING circle, {f['minutes']:g} min of random in-range gains at "
            f"{f['fuzz_hz']:g}/s (seed {f['seed']}), UI attached; load {f['load_1min']:.1f} "
            f"on {f['cpus']} cores",
            f"  10 s RMSE xy, normal:  median {n['median']:.1f} mm, max {n['max']:.1f} mm",
            f"  10 s RMSE xy, fuzzed:  median {z['median']:.1f} mm, max {z['max']:.1f} mm  "
            f"(worst {f['worst_ratio']:.2f}x the normal worst, target <= 2x; "
            f"{f['worst_vs_normal_median']:.2f}x the normal median)",
            f"  gains commands: {c['accepted']} accepted, {c['refused']} refused "
            f"{f['refusals']}, {c['no_reply']} unanswered",
            f"  loop: {f['loop_rate_hz']:.1f} Hz, jitter p99 {f['jitter_p99_ms']:.2f} ms, "
            f"{f['overruns']} overruns during the fuzz; ended {f['flight_state_at_end']}, "
            f"faults {f['faults_at_end'] or 'none'}",
            f"  RSS controller {rss['start']['controller']:.0f} -> {rss['end']['controller']:.0f}"
            f" MB ({g['controller']:+.1%}), UI {rss['start']['ui']:.0f} -> "
            f"{rss['end']['ui']:.0f} MB ({g['ui']:+.1%}); target <= +10 %",
        ]
    )
