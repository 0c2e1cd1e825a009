"""Isolation of plugin code in the loop: a plugin that raises, returns non-finite values or
takes too long per tick is stopped and reported, and a built-in takes over.

"Too long" is two things:

- a call over its budget for ``strikes`` ticks in a row (measured after it returns; one
  slow tick can be the host's scheduler, not the plugin);
- a call that has not returned after :data:`~gcs.plugins._hang.HANG_LIMIT_S` (an endless
  loop): :class:`~gcs.plugins._hang.HangWatch` stops it from outside.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core.controller import Controller
from gcs.core.layout import CMD_SIZE, DIAG_SIZE, REF_SIZE, STATE_SIZE
from gcs.plugins._hang import HangWatch, PluginStuck

__all__ = ["GuardedController", "GuardedPlantOption", "GuardedTrajectory", "PluginFault"]

FloatArray = npt.NDArray[np.float64]
STRIKES = 3


class PluginFault(Exception):
    """A plugin broke its contract; the message names the plugin and what it did."""


def _describe(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"raised {type(exc).__name__}" + (f": {text}" if text else "")


def as_command(name: str, out: Any) -> tuple[FloatArray, FloatArray | None]:
    """A plugin controller's return value as (command (5,), diagnostics (17,) or None).

    A plugin may return the command alone or ``(command, diagnostics)``.

    Raises:
        PluginFault: Wrong shape or non-finite values.
    """
    diag = None
    if isinstance(out, tuple):
        if len(out) != 2:
            raise PluginFault(f"controller {name}: step must return a command or (command, diag)")
        out, diag = out
    cmd = np.asarray(out, dtype=np.float64).reshape(-1)
    if cmd.shape != (CMD_SIZE,):
        raise PluginFault(
            f"controller {name}: step must return {CMD_SIZE} command values "
            f"(phi_d, theta_d, yaw_rate_d, thrust, yaw_torque), got shape {cmd.shape}"
        )
    if not np.all(np.isfinite(cmd)):
        raise PluginFault(f"controller {name}: returned a non-finite command {cmd.tolist()}")
    d = None
    if diag is not None:
        d = np.asarray(diag, dtype=np.float64).reshape(-1)
        if d.shape != (DIAG_SIZE,) or not np.all(np.isfinite(d)):
            d = None  # diagnostics are for plots; bad ones are dropped, not fatal
    return cmd, d


class GuardedController:
    """A plugin controller behind the :class:`~gcs.core.controller.Controller` protocol.

    Args:
        name: The plugin's name (reported in faults and in ``name``).
        law: The plugin's instance (``step(estimate, reference)``, optional ``reset()``).
        fallback: The built-in controller that flies once the plugin is stopped.
        budget_s: Time a step may take, s (default: a quarter of a 120 Hz tick).
        strikes: Consecutive over-budget steps that stop the plugin.
        clock: Monotonic clock in s (tests inject one).
        hang: Stops a call that never returns (one of its own by default).
    """

    def __init__(
        self,
        name: str,
        law: Any,
        *,
        fallback: Controller,
        budget_s: float = 0.25 / 120.0,
        strikes: int = STRIKES,
        clock: Callable[[], float] = time.perf_counter,
        hang: HangWatch | None = None,
    ) -> None:
        self.plugin = name
        self.law = law
        self.hang = hang if hang is not None else HangWatch()
        self.fallback = fallback
        self.budget_s = budget_s
        self.strikes = strikes
        self.clock = clock
        self.fault: str | None = None
        self.faulted_ticks = 0
        self._slow = 0
        self._cmd = np.zeros(CMD_SIZE)
        self._diag = np.zeros(DIAG_SIZE)

    @property
    def name(self) -> str:
        """The plugin's name while it flies, the fallback's once stopped."""
        return self.plugin if self.fault is None else self.fallback.name

    def reset(self) -> None:
        """Resets the plugin (a faulty reset stops it) and the fallback."""
        self.fallback.reset()
        if self.fault is None:
            try:
                reset = getattr(self.law, "reset", None)
                if reset is not None:
                    self.hang.call(reset)
            except PluginStuck as exc:
                self._stop(f"reset {exc}")
            except Exception as exc:
                self._stop(f"reset {_describe(exc)}")

    def _stop(self, reason: str) -> None:
        self.fault = f"controller plugin {self.plugin}: {reason}"
        self.fallback.reset()

    def step(self, estimate: FloatArray, reference: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One tick of the plugin, or of the fallback once the plugin is stopped."""
        if self.fault is None:
            start = self.clock()
            try:
                out = self.hang.call(self.law.step, estimate.copy(), reference.copy())
                cmd, diag = as_command(self.plugin, out)
            except PluginStuck as exc:
                self._stop(f"step {exc}")
            except PluginFault as exc:
                self._stop(str(exc).split(": ", 1)[1])
            except Exception as exc:  # anything the plugin raises stops the plugin, not us
                self._stop(_describe(exc))
            else:
                elapsed = self.clock() - start
                self._slow = self._slow + 1 if elapsed > self.budget_s else 0
                if self._slow >= self.strikes:
                    self._stop(
                        f"took {1e3 * elapsed:.1f} ms a tick for {self.strikes} ticks in a row "
                        f"(budget {1e3 * self.budget_s:.1f} ms)"
                    )
                else:
                    self._cmd[:] = cmd
                    if diag is None:
                        self._diag[:] = 0.0
                    else:
                        self._diag[:] = diag
                    return self._cmd, self._diag
        self.faulted_ticks += 1
        return self.fallback.step(estimate, reference)


class GuardedTrajectory:
    """A plugin trajectory that can never hand the loop a bad reference.

    Construction samples it once (a broken plugin is refused there, naming it). In flight,
    a sample that raises or is not finite is replaced by holding the last good position at
    rest, and ``fault`` says why.
    """

    def __init__(self, name: str, inner: Any, *, hang: HangWatch | None = None) -> None:
        self.plugin = name
        self.inner = inner
        self.fault: str | None = None
        self.hang = hang if hang is not None else HangWatch()
        try:
            duration = float(inner.duration)
            probe = np.asarray(
                self.hang.call(inner.sample, np.array([0.0, duration])), dtype=np.float64
            )
            state0 = np.asarray(self.hang.call(inner.initial_state), dtype=np.float64).reshape(-1)
        except PluginStuck as exc:
            raise PluginFault(f"trajectory {name}: {exc}") from None
        except Exception as exc:
            raise PluginFault(f"trajectory {name}: {_describe(exc)}") from None
        if not (math.isfinite(duration) and duration > 0.0):
            raise PluginFault(f"trajectory {name}: duration must be finite and > 0, got {duration}")
        if probe.shape != (2, REF_SIZE) or not np.all(np.isfinite(probe)):
            raise PluginFault(
                f"trajectory {name}: sample(t) must return finite rows of shape (N, {REF_SIZE}), "
                f"got shape {probe.shape}"
            )
        if state0.shape != (STATE_SIZE,) or not np.all(np.isfinite(state0)):
            raise PluginFault(
                f"trajectory {name}: initial_state() must return {STATE_SIZE} finite values"
            )
        self._duration = duration
        self._state0 = state0
        self._last = probe[0].copy()

    @property
    def duration(self) -> float:
        """Length, s (read once at construction)."""
        return self._duration

    def initial_state(self) -> FloatArray:
        """Where a simulation starts (read once at construction)."""
        return self._state0.copy()

    def _hold(self, n: int) -> FloatArray:
        rows = np.zeros((n, REF_SIZE))
        rows[:, 0:3] = self._last[0:3]
        rows[:, 9] = self._last[9]
        return rows

    def sample(self, t: npt.ArrayLike) -> FloatArray:
        """The plugin's rows, or the hold rows once it has failed."""
        times = np.asarray(t, dtype=np.float64).reshape(-1)
        if self.fault is None:
            try:
                rows = np.asarray(self.hang.call(self.inner.sample, times), dtype=np.float64)
            except PluginStuck as exc:
                self.fault = f"trajectory plugin {self.plugin}: sample {exc}"
            except Exception as exc:
                self.fault = f"trajectory plugin {self.plugin}: sample {_describe(exc)}"
            else:
                if rows.shape == (times.size, REF_SIZE) and np.all(np.isfinite(rows)):
                    if times.size:
                        self._last = rows[-1].copy()
                    return rows
                self.fault = f"trajectory plugin {self.plugin}: sample returned bad rows"
        return self._hold(times.size)


class GuardedPlantOption:
    """A plant plugin's force, checked every tick; a broken one is switched off (zero force).

    Args:
        name: The plugin's name.
        option: The plugin's instance: ``force(t, state, command) -> (fx, fy, fz)`` in N,
            world frame, and optionally ``reset()``.
        hang: Stops a call that never returns (one of its own by default).
    """

    def __init__(self, name: str, option: Any, *, hang: HangWatch | None = None) -> None:
        self.plugin = name
        self.option = option
        self.hang = hang if hang is not None else HangWatch()
        self.fault: str | None = None
        self._zero = np.zeros(3)

    def reset(self) -> None:
        """Resets the option (a faulty reset switches it off)."""
        reset = getattr(self.option, "reset", None)
        if reset is not None and self.fault is None:
            try:
                self.hang.call(reset)
            except PluginStuck as exc:
                self.fault = f"plant plugin {self.plugin}: reset {exc}"
            except Exception as exc:
                self.fault = f"plant plugin {self.plugin}: reset {_describe(exc)}"

    def force(self, t: float, state: FloatArray, command: FloatArray) -> FloatArray:
        """World-frame force on the vehicle over the next tick, N."""
        if self.fault is not None:
            return self._zero
        try:
            out = self.hang.call(self.option.force, t, state.copy(), command.copy())
            f = np.asarray(out, dtype=np.float64)
        except PluginStuck as exc:
            self.fault = f"plant plugin {self.plugin}: force {exc}"
            return self._zero
        except Exception as exc:
            self.fault = f"plant plugin {self.plugin}: force {_describe(exc)}"
            return self._zero
        f = f.reshape(-1)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or np.max(np.abs(f)) > 50.0:
            self.fault = (
                f"plant plugin {self.plugin}: force must be 3 finite values within ±50 N, "
                f"got {f.tolist()}"
            )
            return self._zero
        return f
