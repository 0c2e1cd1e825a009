"""Stopping a plugin call that never returns.

Python cannot pre-empt a thread, but CPython can ask one to raise: a watcher thread that
sees a plugin call run past its limit raises :class:`PluginHung` inside it
(``PyThreadState_SetAsyncExc``, the same mechanism as Ctrl-C's ``KeyboardInterrupt``). The
calling thread gets it at its next Python instruction, so a loop in Python code stops
within the limit plus the interpreter's switch interval (5 ms). A call blocked inside C
(a ten-second ``time.sleep``, a socket read) gets it only when the C call returns.

The raise can arrive anywhere the calling thread runs Python, including just after the
plugin returned. :meth:`HangWatch.call` therefore ends the watch before its first check
point, then clears any raise still pending under the same lock the watcher raises under,
so none escapes into the loop.
"""

from __future__ import annotations

import ctypes
import threading
import time
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["HANG_LIMIT_S", "HangWatch", "PluginHung", "PluginStuck"]

HANG_LIMIT_S = 0.1
"""How long one plugin call may run before it is stopped, s (12 ticks at 120 Hz: past any
stall of a loaded host, short of an autopilot's setpoint timeout, 0.5 s or more)."""

T = TypeVar("T")


class PluginHung(BaseException):
    """Raised inside a plugin call that ran past its limit, by the watcher only.

    A BaseException, so that a plugin's own ``except Exception`` cannot swallow it.
    """


class PluginStuck(Exception):
    """What :meth:`HangWatch.call` raises for a call it had to stop."""


def _async_raise(thread_id: int, exc: type[BaseException] | None) -> None:
    # None clears a raise not yet delivered (the C API's documented NULL).
    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(thread_id), ctypes.py_object(exc) if exc is not None else None
    )


class HangWatch:
    """Runs calls under a time limit, stopping one that runs past it.

    The watcher thread starts with the first call, looks every ``poll_s`` and ends when
    the watch is garbage. A plugin that catches :class:`PluginHung` anyway is asked again
    every ``limit_s``.

    Args:
        limit_s: Longest call, s.
        poll_s: How often the watcher looks, s.
    """

    def __init__(self, *, limit_s: float = HANG_LIMIT_S, poll_s: float = 0.01) -> None:
        if not (0.0 < poll_s <= limit_s):
            raise ValueError(f"hang watch: need 0 < poll_s <= limit_s, got {poll_s}, {limit_s}")
        self.limit_s = limit_s
        self.poll_s = poll_s
        self.stopped = 0
        self._lock = threading.Lock()
        self._active: tuple[int, int] | None = None  # thread, call number
        self._next_raise = 0.0  # monotonic s
        self._raised = -1  # the call number last raised into
        self._calls = 0
        self._thread: threading.Thread | None = None

    def call(self, fn: Callable[..., T], *args: Any) -> T:
        """``fn(*args)``, or :class:`PluginStuck` once it has run past the limit.

        Calls from one thread at a time (the loop's).
        """
        if self._thread is None:
            self._start()
        me = threading.get_ident()
        hung = False
        result: Any = None
        number = -1
        try:
            with self._lock:
                self._calls += 1
                number = self._calls
                self._next_raise = time.monotonic() + self.limit_s
                self._active = (me, number)
            result = fn(*args)
        except PluginHung:
            hung = True
        finally:
            # CPython delivers a raise only at a check point (a call, a function's entry, a
            # backward jump). Between here and the first call below there is none, so the
            # store ends the watch before one can land outside a ``try``. At most two raises
            # can still arrive after it (one pending, one from a look already under way),
            # and each attempt below takes one; the third finds the lock free of looks and
            # nothing left to clear. A loop would not do: its backward jump is a check point
            # outside the ``try``, where a raise once escaped into the caller.
            self._active = None
            try:
                hung = self._settle(me, number) or hung
            except PluginHung:
                hung = True
                try:
                    hung = self._settle(me, number) or hung
                except PluginHung:
                    hung = True
                    hung = self._settle(me, number) or hung
        if hung:
            self.stopped += 1
            raise PluginStuck(f"did not return within {1e3 * self.limit_s:.0f} ms and was stopped")
        return result  # type: ignore[no-any-return]

    def _settle(self, me: int, number: int) -> bool:
        # Under the lock no look is under way, and _active is None, so none will start a
        # raise: clearing what is pending leaves nothing to land later.
        with self._lock:
            raised = self._raised == number
            _async_raise(me, None)
        return raised

    def _start(self) -> None:
        ref = weakref.ref(self)
        thread = threading.Thread(target=_watch, args=(ref, self.poll_s), daemon=True)
        thread.name = "gcs-plugin-hang-watch"
        self._thread = thread
        thread.start()

    def _look(self) -> None:
        with self._lock:
            active = self._active
            if active is None:
                return
            now = time.monotonic()
            if now < self._next_raise:
                return
            thread_id, number = active
            self._raised = number
            self._next_raise = now + self.limit_s  # again if swallowed
            _async_raise(thread_id, PluginHung)


def _watch(ref: weakref.ReferenceType[HangWatch], poll_s: float) -> None:
    while True:
        time.sleep(poll_s)
        watch = ref()
        if watch is None:
            return
        watch._look()
        del watch
