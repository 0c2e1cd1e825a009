"""``gcs bench loop``: the real controller loop on the real clock, with a subscriber.

The node flies the default circle on the sim plant at 120 Hz, publishing telemetry and
status on Zenoh to a subscriber in another process (as the UI would be). Reported: the
tick rate, period jitter p50/p99/max, overruns, time inside a tick, CPU share, and
resident memory sampled through the run (its growth shows a leak).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["bench_loop", "format_loop"]


def _rss_mb() -> float:
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def bench_loop(*, seconds: float = 60.0, rt_priority: int | None = None) -> dict[str, Any]:
    """Runs the loop benchmark for ``seconds``; returns its figures."""
    import zenoh

    from gcs.bus.session import default_config, free_tcp_port
    from gcs.controller._memory import freeze_startup_objects
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.core.trajectories import Circle

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    session: Any = zenoh.open(default_config(listen=[endpoint]))
    repo = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=repo)
    child = subprocess.Popen(
        [sys.executable, "-m", "gcs.bench.loop", "--subscriber", endpoint, str(seconds + 30)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        sys.setswitchinterval(0.001)  # as gcs controller does
        ticks = round(seconds * 120.0)
        config = NodeConfig(
            vehicle_id="bench",
            clock="real",
            rt_priority=rt_priority,
            loop_stats_window=max(ticks, 10),  # percentiles over the whole run
        )
        node = ControllerNode(config, session=session)
        freeze_startup_objects()  # as gcs controller does
        laps = int(seconds // 10) + 2
        circle = Circle(laps=laps)
        node.place(circle.initial_state())
        node.flight.begin_scenario(0.0, circle)
        rss: list[tuple[float, float]] = []
        start_cpu = time.process_time()
        start_wall = time.perf_counter()

        def sample_rss(n: ControllerNode) -> None:
            if n.k % 600 == 0:
                rss.append((time.perf_counter() - start_wall, _rss_mb()))

        node.on_tick.append(sample_rss)
        time.sleep(1.0)  # let the subscriber connect
        node.run(ticks=ticks)
        wall = time.perf_counter() - start_wall - 0.0
        cpu = time.process_time() - start_cpu
        stats = node.loop.stats()
        node.close()
    finally:
        session.close()
    try:
        out, _ = child.communicate(timeout=60)
        received = json.loads(out.strip().splitlines()[-1])["received"]
    except (subprocess.TimeoutExpired, ValueError, IndexError, KeyError):
        child.kill()
        received = -1
    settled = [m for t, m in rss if t > min(10.0, seconds / 3)] or [m for _, m in rss]
    return {
        "seconds": seconds,
        "rt_priority": rt_priority,
        "realtime": stats.realtime,
        "ticks": stats.ticks,
        "rate_hz": stats.rate_hz,
        "period_jitter_ms": vars(stats.period_jitter_ms),
        "tick_duration_ms": vars(stats.tick_duration_ms),
        "overruns": stats.overruns,
        "late_starts": stats.late_starts,
        "tick_errors": stats.tick_errors,
        "loop_thread_cpu_share": stats.cpu_share,
        "process_cpu_share": cpu / wall,
        "rss_mb_start": settled[0] if settled else None,
        "rss_mb_end": settled[-1] if settled else None,
        "rss_growth_pct": 100.0 * (settled[-1] / settled[0] - 1.0) if settled else None,
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "telemetry_received_by_subscriber": received,
    }


def format_loop(f: dict[str, Any]) -> str:
    """The figures as a table."""
    j, d = f["period_jitter_ms"], f["tick_duration_ms"]
    return "\n".join(
        [
            f"controller loop, real clock, {f['seconds']:g} s (figures over the whole run), "
            "sim plant + Zenoh subscriber, "
            + (f"SCHED_FIFO {f['rt_priority']}:" if f["realtime"] else "normal scheduler:"),
            f"  rate                {f['rate_hz']:.3f} Hz               (target 120.0)",
            f"  period jitter       p50 {j['p50']:.3f}  p99 {j['p99']:.3f}  max {j['max']:.3f} ms"
            "   (target p99 ≤ 0.5)",
            f"  overruns            {f['overruns']}   late starts {f['late_starts']}"
            f"   tick errors {f['tick_errors']}   (target 0)",
            f"  time in tick        p50 {d['p50']:.3f}  p99 {d['p99']:.3f}  max {d['max']:.3f} ms",
            f"  CPU share           loop thread {100 * f['loop_thread_cpu_share']:.1f} %, "
            f"process {100 * f['process_cpu_share']:.1f} % of one core",
            f"  resident memory     {f['rss_mb_start']:.1f} → {f['rss_mb_end']:.1f} MB "
            f"({f['rss_growth_pct']:+.2f} %), peak {f['max_rss_mb']:.1f} MB"
            "   (target ≤ 150, growth ≤ 5 %)",
            f"  subscriber got      {f['telemetry_received_by_subscriber']} telemetry samples",
        ]
    )


def _subscriber(endpoint: str, seconds: float) -> None:
    import threading

    import zenoh

    from gcs.bus import keys
    from gcs.bus.session import default_config

    count = 0
    done = threading.Event()

    def on_sample(sample: Any) -> None:
        nonlocal count
        count += 1

    session: Any = zenoh.open(default_config(connect=[endpoint]))
    try:
        sub: Any = session.declare_subscriber(keys.telemetry("bench"), on_sample)
        alive: Any = session.liveliness().declare_subscriber(
            keys.alive("bench"),
            lambda s: done.set() if s.kind == zenoh.SampleKind.DELETE else None,
        )
        done.wait(seconds)
        sub.undeclare()
        alive.undeclare()
    finally:
        session.close()
    print(json.dumps({"received": count}))


if __name__ == "__main__" and "--subscriber" in sys.argv:
    i = sys.argv.index("--subscriber")
    _subscriber(sys.argv[i + 1], float(sys.argv[i + 2]))
