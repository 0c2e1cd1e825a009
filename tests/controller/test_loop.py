"""The fixed-rate loop: schedule, stop, overruns without bursts, drift, errors, stats.

Real-clock checks are loose on purpose (shared 2-core machine); none asserts p99 jitter.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
import tracemalloc

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.controller.loop import (
    SPIN_SETTINGS,
    FixedRateLoop,
    compare_spin,
    measure,
    window_stats,
)

RATE = 120.0
PERIOD_NS = 1e9 / RATE


class Recorder:
    """A tick that records (k, t, monotonic start ns) of every call."""

    def __init__(self) -> None:
        self.k: list[int] = []
        self.t: list[float] = []
        self.start_ns: list[int] = []

    def __call__(self, k: int, t: float) -> None:
        self.start_ns.append(time.monotonic_ns())
        self.k.append(k)
        self.t.append(t)


# ---- sim clock ---------------------------------------------------------------------


def test_sim_runs_exact_tick_count_with_t_equal_k_over_rate() -> None:
    rec = Recorder()
    loop = FixedRateLoop(rec, rate_hz=RATE, clock="sim")
    loop.run(ticks=250)
    assert rec.k == list(range(250))
    assert rec.t == [k / RATE for k in range(250)]
    s = loop.stats()
    assert s.ticks == 250
    assert s.rate_hz == pytest.approx(RATE)
    assert s.period_jitter_ms.max < 1e-5  # integer-ns deadlines: <= 1 ns
    assert s.overruns == s.late_starts == s.tick_errors == 0
    assert s.last_error is None


def test_sim_zero_ticks_calls_nothing() -> None:
    rec = Recorder()
    loop = FixedRateLoop(rec, clock="sim")
    loop.run(ticks=0)
    assert rec.k == []
    s = loop.stats()
    assert s.ticks == 0
    assert math.isnan(s.rate_hz) and math.isnan(s.period_jitter_ms.p50)


def test_sim_stop_from_inside_tick_returns_after_that_tick() -> None:
    calls: list[int] = []

    def tick(k: int, t: float) -> None:
        calls.append(k)
        if k == 10:
            loop.stop()

    loop = FixedRateLoop(tick, clock="sim")
    loop.run(ticks=1000)
    assert calls == list(range(11))


def test_sim_stop_from_another_thread_is_bounded() -> None:
    started = threading.Event()

    def tick(k: int, t: float) -> None:
        if k == 100:
            started.set()

    loop = FixedRateLoop(tick, clock="sim")
    runner = threading.Thread(target=loop.run, daemon=True)
    runner.start()
    assert started.wait(5.0)
    loop.stop()
    runner.join(timeout=2.0)
    assert not runner.is_alive()
    assert loop.stats().ticks >= 101


def test_sim_unbounded_run_ends_on_stop_event() -> None:
    stop = threading.Event()
    calls: list[int] = []

    def tick(k: int, t: float) -> None:
        calls.append(k)
        if k == 20:
            stop.set()

    FixedRateLoop(tick, clock="sim").run(ticks=None, stop=stop)
    assert calls == list(range(21))


def test_stop_before_run_returns_at_once_then_loop_is_reusable() -> None:
    rec = Recorder()
    loop = FixedRateLoop(rec, clock="sim")
    loop.stop()
    loop.run(ticks=5)
    assert rec.k == []
    loop.run(ticks=5)
    assert rec.k == list(range(5))
    assert loop.stats().ticks == 5


def test_each_run_restarts_the_schedule_and_stats() -> None:
    rec = Recorder()
    loop = FixedRateLoop(rec, clock="sim")
    loop.run(ticks=3)
    loop.run(ticks=4)
    assert rec.k == [0, 1, 2, 0, 1, 2, 3]
    assert loop.stats().ticks == 4


def test_second_concurrent_run_is_refused() -> None:
    inside = threading.Event()
    release = threading.Event()

    def tick(k: int, t: float) -> None:
        inside.set()
        release.wait(5.0)

    loop = FixedRateLoop(tick, clock="sim")
    runner = threading.Thread(target=loop.run, kwargs={"ticks": 1}, daemon=True)
    runner.start()
    assert inside.wait(5.0)
    with pytest.raises(RuntimeError, match="already running"):
        loop.run(ticks=1)
    release.set()
    runner.join(timeout=2.0)
    assert not runner.is_alive()


def test_ring_buffer_wraps_in_order() -> None:
    loop = FixedRateLoop(lambda k, t: None, clock="sim", stats_window=10)
    loop.run(ticks=37)
    s = loop.stats()
    assert s.ticks == 37
    # A mis-ordered ring would show a jump of ~10 periods at its seam.
    assert s.period_jitter_ms.max < 1e-5  # integer-ns deadlines: <= 1 ns
    assert s.rate_hz == pytest.approx(RATE)


def test_ticking_does_not_allocate_per_tick() -> None:
    loop = FixedRateLoop(lambda k, t: None, clock="sim", stats_window=100)
    tracemalloc.start()
    try:
        loop.run(ticks=200)
        _, peak_short = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        loop.run(ticks=20_000)
        _, peak_long = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak_long - peak_short < 16_384


# ---- errors in tick ----------------------------------------------------------------


def test_tick_errors_are_counted_and_the_loop_goes_on(caplog: pytest.LogCaptureFixture) -> None:
    calls: list[int] = []

    def tick(k: int, t: float) -> None:
        calls.append(k)
        if k % 2 == 0:
            raise ValueError(f"boom {k}\nsecond line")

    loop = FixedRateLoop(tick, clock="sim")
    with caplog.at_level(logging.ERROR, logger="gcs.controller.loop"):
        loop.run(ticks=20)
    assert calls == list(range(20))
    s = loop.stats()
    assert s.tick_errors == 10
    assert s.last_error == "ValueError: boom 18"
    assert s.ticks == 20
    assert len([r for r in caplog.records if r.name == "gcs.controller.loop"]) == 1


@pytest.mark.realclock
def test_tick_errors_on_real_clock_keep_the_schedule() -> None:
    rec = Recorder()

    def tick(k: int, t: float) -> None:
        rec(k, t)
        raise RuntimeError("always")

    loop = FixedRateLoop(tick, rate_hz=200.0)
    loop.run(ticks=10)
    s = loop.stats()
    assert s.ticks == 10 and s.tick_errors == 10
    assert s.last_error == "RuntimeError: always"
    assert rec.t == [k / 200.0 for k in rec.k]


def test_base_exceptions_propagate() -> None:
    def tick(k: int, t: float) -> None:
        raise KeyboardInterrupt

    loop = FixedRateLoop(tick, clock="sim")
    with pytest.raises(KeyboardInterrupt):
        loop.run(ticks=3)
    loop.run(ticks=0)  # not left "running"


# ---- real clock ----------------------------------------------------------------------


def test_real_half_second_gives_sixty_ticks_at_the_rate() -> None:
    rec = Recorder()
    stop = threading.Event()

    def tick(k: int, t: float) -> None:
        rec(k, t)
        if t >= 0.5:  # stopped on the loop's own timeline, not by a timer thread
            stop.set()

    loop = FixedRateLoop(tick, rate_hz=RATE)
    loop.run(stop=stop)
    s = loop.stats()
    # Deadlines, not ticks, are what the schedule promises: a shared machine may skip a
    # few (each counted as an overrun), never shift the grid.
    assert 60 <= rec.k[-1] <= 62
    assert s.ticks + s.overruns >= 60 and s.ticks >= 45
    grid_hz = (rec.k[-1] - rec.k[0]) * 1e9 / (rec.start_ns[-1] - rec.start_ns[0])
    assert grid_hz == pytest.approx(RATE, rel=0.05)
    assert 90.0 < s.rate_hz < 1.05 * RATE
    assert rec.t == [k / RATE for k in rec.k]
    assert 0.0 < s.cpu_share < 1.0


def test_stall_counts_overruns_and_causes_no_burst() -> None:
    rec = Recorder()
    stall_at = 5

    def tick(k: int, t: float) -> None:
        rec(k, t)
        if k == stall_at:
            time.sleep(0.030)

    loop = FixedRateLoop(tick, rate_hz=RATE)
    loop.run(ticks=20)
    s = loop.stats()
    assert s.ticks == 20
    assert s.overruns >= 3  # 30 ms spans at least three 8.3 ms deadlines
    i = rec.k.index(stall_at)
    # k skips the deadlines the stall missed, and each is counted as an overrun; a loaded
    # machine may add overruns elsewhere in the run, never fewer at the stall.
    skipped = rec.k[i + 1] - rec.k[i] - 1
    assert 3 <= skipped <= s.overruns
    assert rec.t == [k / RATE for k in rec.k]  # t stays on the wall timeline
    gaps = np.diff(rec.start_ns[i:])
    assert gaps[0] >= 0.030e9
    # A catch-up burst would run the missed ticks back to back, microseconds apart; a
    # late start on a loaded machine shortens one gap by a few ms at most.
    assert np.all(gaps[1:6] >= 1e6), gaps[:6] / 1e6


@pytest.mark.realclock
def test_real_clock_does_not_drift() -> None:
    rec = Recorder()
    loop = FixedRateLoop(rec, rate_hz=RATE)
    loop.run(ticks=121)  # 1 s
    start = rec.start_ns[0]
    # Each start against start + k·period; the last several, so that noisy ticks
    # cannot fail the test while a drift (which only grows) still would.
    offsets_ms = [
        (s - start - k * PERIOD_NS) / 1e6 for s, k in zip(rec.start_ns, rec.k, strict=True)
    ]
    assert rec.k[-1] >= 120
    # The last 20 (a sixth of a second): at load 5 on two cores, five in a row came late.
    assert min(abs(o) for o in offsets_ms[-20:]) < 2.0, offsets_ms[-20:]


def test_stats_can_be_read_from_another_thread_while_running() -> None:
    loop = FixedRateLoop(lambda k, t: None, rate_hz=500.0, stats_window=10)
    runner = threading.Thread(target=loop.run, kwargs={"ticks": 100}, daemon=True)
    runner.start()
    seen = []
    while runner.is_alive():
        seen.append(loop.stats().ticks)
        time.sleep(0.005)
    runner.join()
    assert seen == sorted(seen)
    assert loop.stats().ticks == 100


def test_rt_priority_is_restored_after_the_run() -> None:
    if not hasattr(os, "sched_getscheduler"):
        pytest.skip("no POSIX scheduling")
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    loop = FixedRateLoop(lambda k, t: None, rate_hz=500.0, rt_priority=5)
    loop.run(ticks=5)
    assert loop.stats().ticks == 5  # realtime or not (permission), it runs
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_wake_runs_idle_between_ticks_without_extra_ticks() -> None:
    rec = Recorder()
    idle_calls: list[int] = []

    def idle() -> None:
        idle_calls.append(len(rec.k))
        raise RuntimeError("idle failed")

    loop = FixedRateLoop(rec, rate_hz=50.0, idle=idle)
    runner = threading.Thread(target=loop.run, kwargs={"ticks": 15}, daemon=True)
    runner.start()
    for _ in range(5):
        time.sleep(0.03)
        loop.wake()
    runner.join(timeout=5.0)
    assert not runner.is_alive()
    assert 1 <= len(idle_calls) <= 5
    assert rec.k == list(range(15)) or loop.stats().overruns > 0
    s = loop.stats()
    assert s.ticks == 15
    assert s.tick_errors == len(idle_calls)  # idle errors follow the tick policy
    assert s.last_error == "RuntimeError: idle failed"


def test_measure_and_compare_spin() -> None:
    s = measure(RATE, 0.1, spin_s=0.0002, work_us=300.0)
    assert s.ticks == 12
    assert s.tick_duration_ms.p50 >= 0.3
    assert 0.0 < s.cpu_share <= 1.0
    runs = compare_spin(0.02)
    assert tuple(runs) == SPIN_SETTINGS
    assert all(r.ticks >= 2 for r in runs.values())


# ---- the pure stats ------------------------------------------------------------------


def test_window_stats_on_a_synthetic_sequence() -> None:
    P = PERIOD_NS
    # deviations from the grid (µs): 0, +100, -50, (k=3 skipped), +200, 0
    ks = np.array([0, 1, 2, 4, 5])
    dev_us = np.array([0.0, 100.0, -50.0, 200.0, 0.0])
    starts = np.round(1e12 + ks * P + dev_us * 1e3).astype(np.int64)
    durations = np.array([1e6, 2e6, 3e6, 4e6, 5e6])  # 1..5 ms
    rate, jitter, dur = window_stats(starts, ks, durations, rate_hz=RATE)
    # |Δdeviation| per interval: 100, 150, 250, 200 µs
    expected = np.array([0.100, 0.150, 0.250, 0.200])
    assert jitter.p50 == pytest.approx(np.median(expected), abs=1e-6)
    assert jitter.p99 == pytest.approx(np.percentile(expected, 99), abs=1e-6)
    assert jitter.max == pytest.approx(0.250, abs=1e-6)
    assert rate == pytest.approx(4 / ((starts[-1] - starts[0]) / 1e9))
    assert dur.p50 == 3.0 and dur.max == 5.0
    assert dur.p99 == pytest.approx(np.percentile([1.0, 2.0, 3.0, 4.0, 5.0], 99))


@given(st.lists(st.integers(1, 4), min_size=1, max_size=50), st.floats(1.0, 1000.0))
def test_window_stats_perfect_grid_has_no_jitter(steps: list[int], rate: float) -> None:
    ks = np.concatenate(([0], np.cumsum(steps)))
    starts = (5_000_000 + ks * (1e9 / rate)).astype(np.int64)
    r, jitter, _ = window_stats(starts, ks, np.zeros(ks.size), rate_hz=rate)
    assert jitter.max <= 1.001e-6  # 1 ns at most: integer truncation only
    assert r == pytest.approx(len(steps) * rate / ks[-1], rel=1e-6)


def test_window_stats_short_windows() -> None:
    rate, jitter, dur = window_stats([7], [0], [2e6], rate_hz=RATE)
    assert math.isnan(rate) and math.isnan(jitter.max)
    assert dur.max == 2.0
    with pytest.raises(ValueError, match="window k"):
        window_stats([0, 1], [0], [0, 0], rate_hz=RATE)


# ---- validation ----------------------------------------------------------------------


def _noop(k: int, t: float) -> None:
    pass


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate_hz": 0.5}, r"loop rate_hz must be in \[1, 1000\] Hz, got 0.5"),
        ({"rate_hz": 1001}, r"loop rate_hz must be in \[1, 1000\] Hz"),
        ({"rate_hz": math.nan}, r"loop rate_hz must be in \[1, 1000\] Hz"),
        ({"rate_hz": True}, r"loop rate_hz must be a number in \[1, 1000\] Hz"),
        ({"spin_s": -0.001}, r"loop spin_s must be in \[0, 0.005\] s"),
        ({"spin_s": 0.006}, r"loop spin_s must be in \[0, 0.005\] s, got 0.006"),
        ({"stats_window": 9}, r"loop stats_window must be in \[10, 1e\+06\] ticks, got 9"),
        ({"stats_window": 1_000_001}, r"loop stats_window must be in \[10, 1e\+06\]"),
        ({"stats_window": 100.0}, r"loop stats_window must be a whole number"),
        ({"clock": "wall"}, r"loop clock must be 'real' or 'sim', got 'wall'"),
        ({"rt_priority": 0}, r"loop rt_priority must be in \[1, 99\]"),
    ],
)
def test_validation_messages(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FixedRateLoop(_noop, **kwargs)  # type: ignore[arg-type]


def test_validation_bounds_are_inclusive() -> None:
    FixedRateLoop(_noop, rate_hz=1, spin_s=0.0, stats_window=10)
    FixedRateLoop(_noop, rate_hz=1000, spin_s=0.005, stats_window=1_000_000)


def test_validation_of_tick_and_run_arguments() -> None:
    with pytest.raises(ValueError, match="loop tick must be callable"):
        FixedRateLoop(42)  # type: ignore[arg-type]
    loop = FixedRateLoop(_noop, clock="sim")
    with pytest.raises(ValueError, match="loop ticks must be >= 0, got -1"):
        loop.run(ticks=-1)
    with pytest.raises(ValueError, match="loop ticks must be a whole number"):
        loop.run(ticks=2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"measure seconds must be in \(0, 3600\] s"):
        measure(RATE, 0.0, spin_s=0.0)
