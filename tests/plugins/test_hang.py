"""A plugin call that never returns is stopped from outside (``HangWatch``), and the stop
never lands outside the call it was meant for."""

from __future__ import annotations

import random
import sys
import threading
import time

import pytest

from gcs.plugins._hang import HangWatch, PluginStuck


def _spin(seconds: float) -> float:
    end = time.perf_counter() + seconds
    n = 0
    while time.perf_counter() < end:
        n += 1
    return seconds


def test_a_quick_call_returns_its_value() -> None:
    watch = HangWatch(limit_s=0.05)
    assert watch.call(lambda a, b: a + b, 2, 3) == 5
    with pytest.raises(ZeroDivisionError):
        watch.call(lambda: 1 / 0)
    assert watch.stopped == 0


def test_an_endless_loop_is_stopped_within_the_limit() -> None:
    watch = HangWatch(limit_s=0.05)

    def endless() -> None:
        while True:
            pass

    start = time.perf_counter()
    with pytest.raises(PluginStuck, match="did not return within 50 ms and was stopped"):
        watch.call(endless)
    took = time.perf_counter() - start
    assert 0.05 <= took < 1.0, took  # the limit, the poll and the 5 ms switch interval
    assert watch.stopped == 1
    assert watch.call(lambda: "next") == "next"  # the watch goes on working


def test_a_plugin_that_catches_the_stop_is_asked_again() -> None:
    watch = HangWatch(limit_s=0.03)
    caught = [0]

    def stubborn() -> None:
        while True:
            try:
                while True:
                    pass
            except BaseException:
                caught[0] += 1
                if caught[0] >= 3:
                    raise

    with pytest.raises(PluginStuck):
        watch.call(stubborn)
    assert caught[0] == 3


def test_the_stop_never_escapes_the_call_it_was_meant_for() -> None:
    """Calls that end just before, at, or just after the limit, hundreds of times: each
    returns its value or raises PluginStuck, and nothing is raised between calls."""
    watch = HangWatch(limit_s=0.004, poll_s=0.001)
    rng = random.Random(7)
    returned = stuck = 0
    deadline = time.monotonic() + 20.0
    for _ in range(400):
        if time.monotonic() > deadline:
            break
        try:
            watch.call(_spin, rng.uniform(0.0, 0.008))
            returned += 1
        except PluginStuck:
            stuck += 1
        # Plain work between calls, where a stray raise would surface.
        total = 0
        for i in range(2000):
            total += i
        assert total == 1999000
    time.sleep(0.02)  # a raise still pending would land here
    assert returned > 0 and stuck > 0, (returned, stuck)
    assert stuck == watch.stopped


def test_no_stop_lands_after_the_call_even_with_constant_thread_switches() -> None:
    """A switch every 10 us lets the watcher's raise land at almost any check point. Before
    the watch ended ahead of its first check point, one landed in ``call``'s own cleanup:
    it escaped, the watch stayed on, and the watcher went on raising into the caller
    (this killed a CI run)."""
    watch = HangWatch(limit_s=0.002, poll_s=0.001)
    rng = random.Random(1)
    escaped = left_on = 0
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    deadline = time.monotonic() + 20.0
    try:
        for _ in range(1500):
            if time.monotonic() > deadline:
                break
            try:
                watch.call(_spin, rng.uniform(0.0, 0.004))
                if watch._active is not None:
                    left_on += 1
                total = 0
                for i in range(200):
                    total += i
            except PluginStuck:
                pass
            except BaseException:
                escaped += 1
        time.sleep(0.01)
    finally:
        sys.setswitchinterval(old)
    assert (escaped, left_on) == (0, 0)
    assert watch.stopped > 0


def test_bad_limits_are_refused() -> None:
    with pytest.raises(ValueError, match="poll_s <= limit_s"):
        HangWatch(limit_s=0.001, poll_s=0.01)


def test_the_watcher_thread_ends_with_its_watch() -> None:
    before = {t.ident for t in threading.enumerate()}
    watch = HangWatch(limit_s=0.02, poll_s=0.002)
    watch.call(lambda: None)
    mine = [t for t in threading.enumerate() if t.ident not in before]
    assert len(mine) == 1 and mine[0].name == "gcs-plugin-hang-watch"
    del watch
    mine[0].join(1.0)
    assert not mine[0].is_alive()
