"""The controller's fixed-rate scheduler: one tick per motion-capture frame (120 Hz).

Real clock. Deadlines are absolute, ``deadline_k = start + floor(k·10⁹/rate)`` ns on
``time.monotonic_ns()``, computed in exact integer arithmetic from the rate as a fraction,
so there is no drift: a late tick delays that tick only, never the schedule. The loop sleeps
until ``spin_s`` before the deadline, then busy-waits the rest. It sleeps on an event rather
than in ``time.sleep`` so that :meth:`FixedRateLoop.wake` can run ``idle`` work (commands)
between ticks. Here an 8 ms ``Event.wait`` overshoots by 170–200 µs at the median against
140–165 µs for ``time.sleep`` (VM timer, 50 µs slack); the spin absorbs either.

No catch-up burst. A tick that ends after the next deadline makes the loop skip every
deadline that has already passed and wait for the first one still ahead. Each skipped
deadline counts as one overrun, and ``k`` advances by the number of periods skipped, so
``t = k/rate`` stays on the wall timeline (the plant, the mocap frames and the log all run
on wall time; running the missed ticks back to back would feed the controller stale
frames at several times its rate and hand the vehicle a burst of commands). Ticks always
start on the deadline grid, so the one after a stall is a whole period or more after it.

Sim clock. Ticks run back to back without sleeping (tests, CI, fast demos); ``t`` is
still ``k/rate``, and the stats read the schedule on that virtual timeline (nominal rate,
zero jitter) while tick durations and CPU share are real.

An exception raised by a tick does not stop the loop: it is counted (``tick_errors``), its
one-line text is kept (``last_error``), the first of a run is logged with its traceback,
and the next tick runs on time. The loop is the controller's heartbeat: if it died, the
commands would stop and nothing would be left to run the failsafe. Deciding that errors
mean a fault (and what to do about it) is the flight state machine's job, which reads the
count. ``KeyboardInterrupt`` and other ``BaseException`` still propagate.

Measured with :func:`compare_spin` (120 Hz, empty tick, 2-core shared Firecracker VM,
Python 3.11, kernel 6.18; 5–8 s per setting, 8 rounds for the normal-priority rows, the
other tenants' usual load, load average 0.3–1.0). Jitter is ``|period − 8.333 ms|``; CPU
is the loop thread's share of one core. The p99 spread between rounds is larger than
between settings:

============= ============= ==================== ============== ============ ========
spin_s        jitter p50    jitter p99 (median)  jitter max     CPU          overruns
============= ============= ==================== ============== ============ ========
0             0.017–0.044   0.20–2.8 (0.76)      0.9–6.9 ms     1.3–1.8 %    0
0.0002        0–0.031       0.10–2.8 (0.67)      0.5–3.9 ms     1.9–2.1 %    0
0.0005        0             0.01–3.1 (1.4)       0.7–6.8 ms     4.7–5.6 %    0–1
0.001         0             0.00–3.1 (1.9)       0.006–7.7 ms   9.9–11.6 %   0
============= ============= ==================== ============== ============ ========

- The spin removes the sleep's own overshoot (timer slack plus wake-up, 0.14–0.2 ms at
  the median), which is what the p50 shows. It does not help with the large events,
  which come from other processes on the same cores and from the host: longer spins even
  did worse at p99 (a guess: the scheduler favours less a thread that burns its share)
  and cost 2.5–5× the CPU. ``DEFAULT_SPIN_S`` = 0.2 ms is therefore the choice: p50 at
  0, the best median p99, +0.4 % of a core over no spin.
- With two CPU hogs on the two cores, every setting misses the target at normal
  priority (p99 2.9–7.9 ms, up to 31 overruns in 8 s). With ``rt_priority=10``
  (SCHED_FIFO) under the same hogs: p99 0.02–0.56 ms at 0.2 ms spin, zero overruns,
  2.5–2.8 % CPU. Bursts of host steal time (up to 1 s of 8 s in /proc/stat) still
  give p99 of 2–2.5 ms even under SCHED_FIFO: nothing inside the VM can fix those.
- Long runs at 0.2 ms spin: 10 min at normal priority, 72 000 ticks, 119.983 Hz, p99
  1.97 ms, max 8.1 ms, 10 overruns, 2.0 % CPU (6.8 s of host steal in that time); 5 min
  with ``rt_priority=10``: 120.000 Hz, p99 1.2 ms, max 4.8 ms, 0 overruns, 2.5 % CPU.
- Most rounds above used ``time.sleep``; one round with the ``Event.wait`` sleep on a
  quiet machine (load 0.13): p99 0.135 / 0.107 / 0.066 / 0.33 ms for the four settings,
  p50 0.016 / 0.006 / 0 / 0 ms, the same CPU.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from fractions import Fraction
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from gcs.core._validate import check_range

__all__ = [
    "DEFAULT_SPIN_S",
    "LATE_START_S",
    "SPIN_SETTINGS",
    "FixedRateLoop",
    "LoopStats",
    "Percentiles",
    "compare_spin",
    "format_stats",
    "measure",
    "window_stats",
]

_log = logging.getLogger(__name__)

DEFAULT_SPIN_S: Final = 0.0002
"""Busy-wait before each deadline, s (chosen by measurement: see the module docstring)."""
LATE_START_S: Final = 0.0005
"""A tick that starts more than this after its deadline is a late start, s."""
SPIN_SETTINGS: Final = (0.0, 0.0002, 0.0005, 0.001)
"""The spin settings :func:`compare_spin` measures, s."""
_ERROR_TEXT_MAX = 200

Tick = Callable[[int, float], None]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Percentiles:
    """The spread of a timing over the stats window (``nan`` while the window is empty).

    Attributes:
        p50: Median, ms.
        p99: 99th percentile, ms.
        max: Largest value, ms.
    """

    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values_ms: npt.ArrayLike) -> Percentiles:
        """The median, 99th percentile and maximum of ``values_ms`` (ms)."""
        v = np.asarray(values_ms, dtype=np.float64)
        if v.size == 0:
            return cls(p50=math.nan, p99=math.nan, max=math.nan)
        p50, p99 = np.percentile(v, (50.0, 99.0))
        return cls(p50=float(p50), p99=float(p99), max=float(v.max()))


@dataclasses.dataclass(frozen=True, kw_only=True)
class LoopStats:
    """A snapshot of the loop's timing.

    Attributes:
        ticks: Ticks run (calls of ``tick``) since ``run`` started.
        rate_hz: Measured tick rate over the stats window, Hz (``nan`` before two ticks).
        period_jitter_ms: ``|actual period − nominal|`` over the window, ms. The nominal
            interval between two ticks is the number of periods between their deadlines,
            so a skipped deadline shows up as an overrun, not as a period of jitter.
        tick_duration_ms: Time spent inside ``tick`` over the window, ms.
        overruns: Deadlines skipped because the loop was still busy (or not yet awake)
            after them, since ``run`` started.
        late_starts: Ticks that started more than ``LATE_START_S`` after their deadline.
        tick_errors: Exceptions raised by ``tick`` (and by ``idle``).
        last_error: ``"Type: message"`` of the last one (one line), or None.
        cpu_share: CPU time of the loop thread (``time.thread_time_ns``) over wall time,
            from the start of ``run`` to the end of the last tick, as a share of one core.
            Other threads of the process are not counted.
        realtime: Whether the run holds ``SCHED_FIFO`` (see ``rt_priority``).
    """

    ticks: int
    rate_hz: float
    period_jitter_ms: Percentiles
    tick_duration_ms: Percentiles
    overruns: int
    late_starts: int
    tick_errors: int
    last_error: str | None
    cpu_share: float
    realtime: bool


def window_stats(
    start_ns: npt.ArrayLike,
    k: npt.ArrayLike,
    duration_ns: npt.ArrayLike,
    *,
    rate_hz: float,
) -> tuple[float, Percentiles, Percentiles]:
    """Rate, period jitter and tick duration of a window of ticks, oldest first.

    Args:
        start_ns: Start time of each tick, ns (integers).
        k: Tick index of each tick (its deadline number); gaps are skipped deadlines.
        duration_ns: Time spent in each tick, ns.
        rate_hz: Nominal rate, Hz.

    Returns:
        (measured rate in Hz, ``nan`` below two ticks; jitter ``|Δstart − Δk/rate|`` in
        ms; tick durations in ms).
    """
    starts = np.asarray(start_ns, dtype=np.int64)
    ks = np.asarray(k, dtype=np.int64)
    if starts.shape != ks.shape:
        raise ValueError(f"window k must have the shape of start_ns {starts.shape}, got {ks.shape}")
    durations = Percentiles.of(np.asarray(duration_ns, dtype=np.float64) * 1e-6)
    if starts.size < 2:
        return math.nan, Percentiles.of([]), durations
    span_ns = int(starts[-1] - starts[0])
    rate = (starts.size - 1) * 1e9 / span_ns if span_ns > 0 else math.inf
    period_ns = 1e9 / rate_hz
    jitter_ns = np.abs(np.diff(starts).astype(np.float64) - np.diff(ks) * period_ns)
    return rate, Percentiles.of(jitter_ns * 1e-6), durations


def _error_text(exc: Exception) -> str:
    text = f"{type(exc).__name__}: {exc}".strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    return line if len(line) <= _ERROR_TEXT_MAX else line[: _ERROR_TEXT_MAX - 1] + "…"


class FixedRateLoop:
    """Calls ``tick(k, t)`` at a fixed rate on absolute deadlines, without drift or bursts.

    Args:
        tick: Called with the tick index ``k`` and the controller time ``t = k/rate_hz``, s.
        rate_hz: Tick rate, Hz, in [1, 1000].
        clock: ``"real"`` (sleep to wall-clock deadlines) or ``"sim"`` (back to back).
        spin_s: Busy-wait before each deadline, s, in [0, 0.005]; 0 sleeps all the way.
        stats_window: Ticks the rolling stats cover, in [10, 10⁶].
        idle: Work to run between ticks when :meth:`wake` is called (real clock only).
        rt_priority: If set, the thread that calls ``run`` switches to ``SCHED_FIFO`` at
            this priority, in [1, 99], for the duration of the run (Linux, needs
            CAP_SYS_NICE; if refused, the run goes on at normal priority and
            ``LoopStats.realtime`` says so). The only setting measured to hold the jitter
            target while other processes load both cores; see the module docstring.
    """

    def __init__(
        self,
        tick: Tick,
        *,
        rate_hz: float = 120.0,
        clock: Literal["real", "sim"] = "real",
        spin_s: float = DEFAULT_SPIN_S,
        stats_window: int = 1200,
        rt_priority: int | None = None,
        idle: Callable[[], None] | None = None,
    ) -> None:
        if not callable(tick):
            raise ValueError(f"loop tick must be callable, got {tick!r}")
        self.rate_hz = check_range("loop", "rate_hz", rate_hz, lo=1.0, hi=1000.0, unit="Hz")
        if clock not in ("real", "sim"):
            raise ValueError(f"loop clock must be 'real' or 'sim', got {clock!r}")
        self.spin_s = check_range("loop", "spin_s", spin_s, lo=0.0, hi=0.005, unit="s")
        if isinstance(stats_window, bool) or not isinstance(stats_window, int):
            raise ValueError(
                f"loop stats_window must be a whole number in [10, 1e+06], got {stats_window!r}"
            )
        check_range("loop", "stats_window", stats_window, lo=10, hi=1_000_000, unit="ticks")
        if rt_priority is not None:
            if isinstance(rt_priority, bool) or not isinstance(rt_priority, int):
                raise ValueError(
                    f"loop rt_priority must be a whole number in [1, 99], got {rt_priority!r}"
                )
            check_range("loop", "rt_priority", rt_priority, lo=1, hi=99)
        self.rt_priority = rt_priority
        self.clock: Literal["real", "sim"] = clock
        self.stats_window = stats_window
        self._tick = tick
        # deadline_k = start + floor(k * _scale / _num): exact, since rate = _num / _den.
        rate = Fraction(self.rate_hz)
        self._num = rate.numerator
        self._scale = 1_000_000_000 * rate.denominator
        self._spin_ns = round(self.spin_s * 1e9)
        self._late_ns = round(LATE_START_S * 1e9)
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._idle = idle
        self._lock = threading.Lock()
        self._running = False
        self._start_ns = np.zeros(stats_window, dtype=np.int64)
        self._k = np.zeros(stats_window, dtype=np.int64)
        self._duration_ns = np.zeros(stats_window, dtype=np.int64)
        self._reset()

    def _reset(self) -> None:
        self._n = 0
        self._overruns = 0
        self._late_starts = 0
        self._errors = 0
        self._last_error: str | None = None
        self._realtime = False
        self._wall0 = self._wall_last = 0
        self._cpu0 = self._cpu_last = 0

    def _deadline(self, k: int) -> int:
        """Offset of deadline ``k`` from the start, ns."""
        return k * self._scale // self._num

    def _latest(self, offset_ns: int) -> int:
        """The largest ``k`` whose deadline offset is ≤ ``offset_ns``."""
        return ((offset_ns + 1) * self._num - 1) // self._scale

    def wake(self) -> None:
        """Runs ``idle`` as soon as the loop is between ticks (thread-safe).

        On the real clock the loop is asleep most of the time; this lets a command take
        effect within a fraction of a millisecond instead of at the next deadline. On the
        sim clock ticks run back to back and ``idle`` is not needed.
        """
        self._wake.set()

    def _call_idle(self) -> None:
        assert self._idle is not None
        try:
            self._idle()
        except Exception as exc:  # same policy as a tick: count it, keep the schedule
            with self._lock:
                self._errors += 1
                self._last_error = _error_text(exc)

    def stop(self) -> None:
        """Asks ``run`` to return after the current tick (thread-safe).

        A stop asked for while no run is in progress makes the next ``run`` return at once.
        It also ends the sleep between ticks, so a stop takes effect within microseconds.
        """
        self._stop.set()
        self._wake.set()

    def run(self, *, ticks: int | None = None, stop: threading.Event | None = None) -> None:
        """Runs ticks until ``ticks`` have run, ``stop`` is set, or :meth:`stop` is called.

        Stats restart with each run. Stopping takes effect after the current tick, or at
        the latest one period after the request while the loop sleeps.

        Args:
            ticks: Number of ticks to run (calls of ``tick``, not deadlines), or None.
            stop: An extra event that stops the loop when set.
        """
        if ticks is not None and (isinstance(ticks, bool) or not isinstance(ticks, int)):
            raise ValueError(f"loop ticks must be a whole number >= 0 or None, got {ticks!r}")
        if ticks is not None and ticks < 0:
            raise ValueError(f"loop ticks must be >= 0, got {ticks!r}")
        with self._lock:
            if self._running:
                raise RuntimeError("loop is already running")
            self._running = True
            self._reset()
        restore = self._enter_realtime() if self.rt_priority is not None else None
        try:
            if self.clock == "sim":
                self._run_sim(ticks, stop)
            else:
                self._run_real(ticks, stop)
        finally:
            if restore is not None:
                os.sched_setscheduler(0, restore[0], os.sched_param(restore[1]))
            with self._lock:
                self._running = False
            self._stop.clear()

    def _enter_realtime(self) -> tuple[int, int] | None:
        """Switches the calling thread to SCHED_FIFO; returns the policy to restore."""
        assert self.rt_priority is not None
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.rt_priority))
        except (AttributeError, OSError) as exc:  # not Linux, or not permitted
            _log.warning("loop runs at normal priority: SCHED_FIFO refused (%s)", exc)
            return None
        with self._lock:
            self._realtime = True
        return old

    def _record(self, n: int, start_ns: int, k: int, end_ns: int) -> None:
        """Writes tick ``n`` into the ring buffers (no allocation); caller holds the lock."""
        i = n % self.stats_window
        self._start_ns[i] = start_ns
        self._k[i] = k
        self._duration_ns[i] = end_ns - start_ns

    def _call(self, k: int, t: float) -> None:
        try:
            self._tick(k, t)
        except Exception as exc:
            text = _error_text(exc)
            with self._lock:
                self._errors += 1
                self._last_error = text
                first = self._errors == 1
            if first:
                _log.exception("loop tick %d raised; the loop goes on (counted in stats)", k)

    def _stopped(self, stop: threading.Event | None) -> bool:
        return self._stop.is_set() or (stop is not None and stop.is_set())

    def _run_sim(self, ticks: int | None, stop: threading.Event | None) -> None:
        clock, cpu_clock = time.monotonic_ns, time.thread_time_ns
        with self._lock:
            self._wall0 = self._wall_last = clock()
            self._cpu0 = self._cpu_last = cpu_clock()
        rate_hz = self.rate_hz
        n = k = 0
        while (ticks is None or n < ticks) and not self._stopped(stop):
            begin = clock()
            self._call(k, k / rate_hz)
            end = clock()
            virtual = self._deadline(k)
            with self._lock:
                self._record(n, virtual, k, virtual + end - begin)
                n = self._n = n + 1
                self._wall_last, self._cpu_last = end, cpu_clock()
            k += 1

    def _run_real(self, ticks: int | None, stop: threading.Event | None) -> None:
        clock, cpu_clock = time.monotonic_ns, time.thread_time_ns
        spin_ns, late_ns, rate_hz = self._spin_ns, self._late_ns, self.rate_hz
        start = clock()
        with self._lock:
            self._wall0 = self._wall_last = start
            self._cpu0 = self._cpu_last = cpu_clock()
        n = k = 0
        while (ticks is None or n < ticks) and not self._stopped(stop):
            deadline = start + self._deadline(k)
            now = clock()
            while now < deadline - spin_ns:
                # Sleep until the spin phase, waking early only to run ``idle`` (work
                # that must happen between ticks, such as applying commands) or to stop.
                if self._wake.wait((deadline - spin_ns - now) * 1e-9):
                    self._wake.clear()
                    if self._stopped(stop):
                        break
                    if self._idle is not None:
                        self._call_idle()
                now = clock()
            if self._stopped(stop):
                break
            while now < deadline:
                now = clock()
            if self._stopped(stop):
                break
            skipped = 0
            latest = self._latest(now - start)
            if latest > k:  # overslept past later deadlines: run the latest, skip the rest
                skipped, k = latest - k, latest
                deadline = start + self._deadline(k)
            self._call(k, k / rate_hz)
            end = clock()
            # Skip every deadline that passed while the tick ran (no catch-up burst).
            k_next = max(k + 1, self._latest(end - 1 - start) + 1)
            skipped += k_next - (k + 1)
            with self._lock:
                self._record(n, now, k, end)
                n = self._n = n + 1
                self._overruns += skipped
                self._late_starts += now - deadline > late_ns
                self._wall_last, self._cpu_last = end, cpu_clock()
            k = k_next

    def stats(self) -> LoopStats:
        """A consistent snapshot of the current (or last) run's stats (thread-safe)."""
        with self._lock:
            n, w = self._n, self.stats_window
            i = n % w
            if n <= w:
                starts, ks, durs = self._start_ns[:n], self._k[:n], self._duration_ns[:n]
            else:  # ring has wrapped: oldest entry is at i
                starts, ks, durs = (
                    np.concatenate((a[i:], a[:i]))
                    for a in (self._start_ns, self._k, self._duration_ns)
                )
            starts, ks, durs = starts.copy(), ks.copy(), durs.copy()
            overruns, late, errors, last = (
                self._overruns,
                self._late_starts,
                self._errors,
                self._last_error,
            )
            realtime = self._realtime
            wall = self._wall_last - self._wall0
            cpu = self._cpu_last - self._cpu0
        rate, jitter, duration = window_stats(starts, ks, durs, rate_hz=self.rate_hz)
        return LoopStats(
            ticks=n,
            rate_hz=rate,
            period_jitter_ms=jitter,
            tick_duration_ms=duration,
            overruns=overruns,
            late_starts=late,
            tick_errors=errors,
            last_error=last,
            cpu_share=cpu / wall if wall > 0 else math.nan,
            realtime=realtime,
        )


def measure(
    rate_hz: float,
    seconds: float,
    *,
    spin_s: float,
    work_us: float = 0.0,
    rt_priority: int | None = None,
) -> LoopStats:
    """Runs a real-clock loop whose tick busy-works ``work_us``, for the benchmark.

    The stats window covers the whole run, so the percentiles are the run's.

    Args:
        rate_hz: Tick rate, Hz.
        seconds: Length of the run, s, in (0, 3600].
        spin_s: Busy-wait before each deadline, s.
        work_us: Busy work inside each tick, µs, in [0, 10⁶].
        rt_priority: ``SCHED_FIFO`` priority of the run, or None (see :class:`FixedRateLoop`).
    """
    check_range("measure", "seconds", seconds, lo=0.0, hi=3600.0, lo_open=True, unit="s")
    check_range("measure", "work_us", work_us, lo=0.0, hi=1e6, unit="µs")
    work_ns = round(work_us * 1e3)
    clock = time.perf_counter_ns

    def busy(k: int, t: float) -> None:
        until = clock() + work_ns
        while clock() < until:
            pass

    rate = check_range("measure", "rate_hz", rate_hz, lo=1, hi=1000, unit="Hz")
    ticks = max(2, round(seconds * rate))
    window = min(1_000_000, max(10, ticks))
    loop = FixedRateLoop(
        busy, rate_hz=rate_hz, spin_s=spin_s, stats_window=window, rt_priority=rt_priority
    )
    loop.run(ticks=ticks)
    return loop.stats()


def compare_spin(
    seconds: float,
    *,
    rate_hz: float = 120.0,
    work_us: float = 0.0,
    rt_priority: int | None = None,
) -> dict[float, LoopStats]:
    """Measures each of ``SPIN_SETTINGS`` back to back for ``seconds`` (s) each.

    Returns:
        The stats of each run, keyed by ``spin_s`` (s).
    """
    return {
        s: measure(rate_hz, seconds, spin_s=s, work_us=work_us, rt_priority=rt_priority)
        for s in SPIN_SETTINGS
    }


def format_stats(stats: LoopStats) -> str:
    """One line: rate, jitter p50/p99/max, duration p99, CPU share, overruns."""
    j = stats.period_jitter_ms
    return (
        f"{stats.rate_hz:8.3f} Hz  jitter p50 {j.p50:.3f} p99 {j.p99:.3f} max {j.max:.3f} ms  "
        f"tick p99 {stats.tick_duration_ms.p99:.3f} ms  cpu {100 * stats.cpu_share:.1f} %  "
        f"overruns {stats.overruns}  late {stats.late_starts}"
    )
