"""``gcs bench logs``: what recording costs the 120 Hz loop, and how big the files get.

The real controller node flies the default circle on the real clock with its Zenoh
session, in rounds that alternate between recording and not recording (A, B, B, A, …) so
that the load of a shared machine falls on both alike. Reported, each as the median over
the rounds of (with recording − without): the process CPU share (of one core), the p99
and p50 of the time inside a tick, and the period jitter p99; plus the recorder's own
cost on the loop thread per tick, samples dropped, and the file size per minute of
flight.
"""

from __future__ import annotations

import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["bench_logs", "format_logs"]


def _run(
    seconds: float, folder: Path | None, session: Any, rt_priority: int | None
) -> dict[str, Any]:
    from gcs.controller.node import ControllerNode, NodeConfig
    from gcs.core.trajectories import Circle
    from gcs.logs import FlightRecorder

    ticks = round(seconds * 120.0)
    node = ControllerNode(
        NodeConfig(
            vehicle_id="benchlog",
            clock="real",
            loop_stats_window=max(ticks, 10),
            rt_priority=rt_priority,
        ),
        session=session,
    )
    circle = Circle(laps=int(seconds // 10) + 2)
    node.place(circle.initial_state())
    recorder = None
    hook_ns: list[int] = []
    if folder is not None:
        recorder = FlightRecorder(folder)
        recorder.attach(node)
        inner = node.on_tick[-1]

        def timed(n: Any) -> None:  # the recorder's loop-side cost, measured in place
            a = time.perf_counter_ns()
            inner(n)
            hook_ns.append(time.perf_counter_ns() - a)

        node.on_tick[-1] = timed
    node.flight.begin_scenario(0.0, circle)
    time.sleep(0.5)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    node.run(ticks=ticks)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    stats = node.loop.stats()
    out: dict[str, Any] = {
        "cpu_share": cpu / wall,
        "tick_p50_ms": stats.tick_duration_ms.p50,
        "tick_p99_ms": stats.tick_duration_ms.p99,
        "jitter_p99_ms": stats.period_jitter_ms.p99,
        "overruns": stats.overruns,
    }
    if recorder is not None:
        recorder.close()
        size = sum(p.stat().st_size for p in recorder.files if p.exists())
        hooks = sorted(hook_ns)
        out.update(
            {
                "bytes": size,
                "flight_s": ticks / 120.0,
                "dropped": recorder.dropped,
                "failed": recorder.failed,
                "hook_p50_us": hooks[len(hooks) // 2] / 1e3,
                "hook_p99_us": hooks[int(0.99 * (len(hooks) - 1))] / 1e3,
            }
        )
    node.close()
    return out


def bench_logs(
    *, seconds: float = 20.0, rounds: int = 3, rt_priority: int | None = None
) -> dict[str, Any]:
    """Runs ``rounds`` pairs of ``seconds``-long flights, with and without recording.

    Args:
        seconds: Length of each flight, s.
        rounds: Pairs of flights (the order alternates).
        rt_priority: Run the loop under SCHED_FIFO at this priority (the writer thread
            stays on the normal scheduler), or None.

    Returns:
        Medians of the differences and of each side, file size per minute of flight.
    """
    import zenoh

    from gcs.bus.session import default_config, free_tcp_port
    from gcs.controller._memory import freeze_startup_objects

    if rounds < 1:
        raise ValueError(f"bench rounds must be >= 1, got {rounds}")
    sys.setswitchinterval(0.001)  # as gcs controller does
    folder = Path(tempfile.mkdtemp(prefix="gcs-bench-logs-"))
    session: Any = zenoh.open(default_config(listen=[f"tcp/127.0.0.1:{free_tcp_port()}"]))
    plain: list[dict[str, Any]] = []
    recorded: list[dict[str, Any]] = []
    try:
        freeze_startup_objects()
        for r in range(rounds):
            order = (False, True) if r % 2 == 0 else (True, False)
            for record in order:
                sub = folder / f"round{r}" if record else None
                (recorded if record else plain).append(_run(seconds, sub, session, rt_priority))
    finally:
        session.close()
        shutil.rmtree(folder, ignore_errors=True)

    def med(rows: list[dict[str, Any]], key: str) -> float:
        return float(statistics.median(row[key] for row in rows))

    def diff(key: str) -> float:
        return float(
            statistics.median(b[key] - a[key] for a, b in zip(plain, recorded, strict=True))
        )

    mb_per_min = statistics.median(r["bytes"] / 2**20 / (r["flight_s"] / 60.0) for r in recorded)
    return {
        "seconds": seconds,
        "rounds": rounds,
        "rt_priority": rt_priority,
        "added_cpu_pct_of_one_core": 100.0 * diff("cpu_share"),
        "added_tick_p99_ms": diff("tick_p99_ms"),
        "added_tick_p50_ms": diff("tick_p50_ms"),
        "added_jitter_p99_ms": diff("jitter_p99_ms"),
        "without": {
            k: med(plain, k) for k in ("cpu_share", "tick_p50_ms", "tick_p99_ms", "jitter_p99_ms")
        },
        "with": {
            k: med(recorded, k)
            for k in ("cpu_share", "tick_p50_ms", "tick_p99_ms", "jitter_p99_ms")
        },
        "recorder_hook_p50_us": med(recorded, "hook_p50_us"),
        "recorder_hook_p99_us": med(recorded, "hook_p99_us"),
        "dropped": sum(r["dropped"] for r in recorded),
        "failed": [r["failed"] for r in recorded if r["failed"]],
        "overruns": {
            "without": sum(r["overruns"] for r in plain),
            "with": sum(r["overruns"] for r in recorded),
        },
        "mb_per_minute": mb_per_min,
    }


def format_logs(f: dict[str, Any]) -> str:
    """The figures as a table."""
    w, wo = f["with"], f["without"]
    return "\n".join(
        [
            f"flight recording at 120 Hz, real clock, {f['rounds']} rounds x 2 x "
            f"{f['seconds']:g} s, "
            + (
                f"loop under SCHED_FIFO {f['rt_priority']}"
                if f["rt_priority"]
                else "normal scheduler"
            )
            + " (medians of with − without):",
            f"  CPU                 +{f['added_cpu_pct_of_one_core']:.2f} % of one core"
            f"   ({100 * wo['cpu_share']:.1f} → {100 * w['cpu_share']:.1f} %; target ≤ 5)",
            f"  time in tick p99    {f['added_tick_p99_ms'] * 1e3:+.1f} µs"
            f"   ({wo['tick_p99_ms']:.3f} → {w['tick_p99_ms']:.3f} ms; target ≤ +100 µs)",
            f"  time in tick p50    {f['added_tick_p50_ms'] * 1e3:+.1f} µs",
            f"  period jitter p99   {f['added_jitter_p99_ms'] * 1e3:+.1f} µs",
            f"  recorder in a tick  p50 {f['recorder_hook_p50_us']:.1f} µs  "
            f"p99 {f['recorder_hook_p99_us']:.1f} µs   (its own time on the loop thread, "
            "measured in place: the direct part of what it adds)",
            f"  dropped             {f['dropped']}   overruns {f['overruns']['without']} → "
            f"{f['overruns']['with']}",
            f"  file size           {f['mb_per_minute']:.2f} MB per minute of flight",
        ]
    )
