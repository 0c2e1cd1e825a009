"""Predict before apply: staged gains flown ahead in the simulator, beside the flying ones.

When gains are staged (the Gains tab's *apply* mode), a worker thread flies the next
seconds of the selected vehicle's reference twice (with the flying gains and with the
staged ones) from its live state (:func:`gcs.sim.predict.start_from_poses` on the
telemetry), on the vehicle's model: the one ``gcs ui --model FILE`` loaded, else the
paper's. The page draws both paths as ghosts in 3D and their predicted figures side by
side. Only *Apply staged* sends anything to the controller; afterwards the RMSE tab shows
what was predicted from that moment against what flew.

The prediction runs in the UI process, off the control path: the controller never waits
for it, and a prediction that fails only says why on the page.
"""

from __future__ import annotations

import dataclasses
import html
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any, Final, cast

import numpy as np
import numpy.typing as npt

from gcs.core import palette
from gcs.core.controller import CONTROLLER_KINDS, ControllerName
from gcs.core.estimator import MocapNoise
from gcs.core.settings import ALL_NAMES, ControllerSettings, check_gain
from gcs.core.trajectories import Hover, Trajectory
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.predict import (
    Predicted,
    PredictStart,
    predict,
    predict_one,
    reference_time,
    start_from_poses,
)
from gcs.sim.runner import Scenario
from gcs.ui._buffer import COL, MODE_CODES

__all__ = ["GHOST_COLOURS", "PredictRequest", "PredictView", "Predictor", "flown_rmse_mm"]

_log = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]
GHOST_COLOURS: Final = {"flying": palette.PREDICTED_FLYING, "staged": palette.PREDICTED_STAGED}
"""The predicted paths: the flying gains grey, the staged ones orange."""
_POSE = [COL["x"], COL["y"], COL["z"], COL["phi"], COL["theta"], COL["psi"]]
_GHOST_POINTS = 240


@dataclasses.dataclass(frozen=True, kw_only=True)
class PredictRequest:
    """One prediction to make.

    Attributes:
        vehicle: Whose.
        trajectory: Its loaded reference.
        start: Where the prediction starts.
        controller: The law flying (a built-in name; a plugin law cannot be predicted).
        flying: The gains flying, by bus name.
        staged: The gains staged, by bus name (only the changed ones).
        promise: Made at *Apply*: its staged figures are what the RMSE tab compares with
            what flies next.
        start_row_t: Telemetry time of the row the start was taken from, s.
        ramp_s: The controller's gain ramp (its config's ``gain_ramp_s``), s: staged
            gains blend in over it, in the prediction as in flight.
        staged_controller: A law chosen but not yet switched to (None: the one flying).
    """

    vehicle: str
    trajectory: Trajectory
    start: PredictStart
    controller: str
    flying: dict[str, float]
    staged: dict[str, float]
    promise: bool = False
    start_row_t: float = 0.0
    ramp_s: float = 0.0
    staged_controller: str | None = None


@dataclasses.dataclass(frozen=True)
class PredictOutcome:
    """A finished prediction: both runs and the time it took (ms), or why it failed."""

    request: PredictRequest
    runs: dict[str, Predicted]
    took_ms: float
    error: str | None = None


_WARM_UP = PredictRequest(
    vehicle="",
    trajectory=Hover(duration=1.0),
    start=PredictStart(t=0.0, state=Hover().initial_state()),
    controller="smc",
    flying={},
    staged={},
)


def _settings(gains: dict[str, float]) -> ControllerSettings:
    return ControllerSettings().apply({k: v for k, v in gains.items() if k in ALL_NAMES})


class Predictor:
    """A worker thread that makes the latest :class:`PredictRequest` (older ones that
    were still waiting are dropped: only what the operator staged last matters).

    Args:
        horizon_s: Seconds flown ahead.
        model: The vehicle's identified model (None: the paper's eqs 12 and 13).
        on_done: Called on the worker thread with each :class:`PredictOutcome`.
    """

    def __init__(
        self,
        *,
        horizon_s: float,
        model: VehicleModel | None,
        on_done: Callable[[PredictOutcome], None],
    ) -> None:
        self.horizon_s = horizon_s
        self.model = model
        self._on_done = on_done
        self._pending: PredictRequest | None = None
        self._wake = threading.Condition()
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="gcs-ui-predict", daemon=True)
        self._thread.start()
        # Loading the compiled loop takes about half a second: do it before anyone waits.
        self.submit(_WARM_UP)

    def submit(self, request: PredictRequest) -> None:
        with self._wake:
            self._pending = request
            self._wake.notify()

    def close(self) -> None:
        with self._wake:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout=2.0)

    def run(self, request: PredictRequest) -> PredictOutcome:
        """Makes one prediction now (the worker's step; tests call it directly)."""
        t0 = time.perf_counter()
        try:
            for law in (request.controller, request.staged_controller or request.controller):
                if law not in CONTROLLER_KINDS:
                    raise ValueError(
                        f"predict: controller {law!r} is not a built-in law, "
                        "so it cannot be flown ahead"
                    )
            flying = _settings(request.flying)
            # The controller's own check: a staged value it would refuse is not predicted.
            staged = flying.apply({k: check_gain(k, v) for k, v in request.staged.items()})
            scenario = Scenario(
                name="predict",
                trajectory=request.trajectory,
                controller=cast(ControllerName, request.controller),
                gains=flying.gains,
                pid_gains=flying.pid_gains,
                options=flying.options,
                plant="autopilot" if self.model is None else "identified",
                model=self.model,
                mocap=MocapNoise(),
            )
            if request.staged_controller in (None, request.controller):
                runs = predict(
                    scenario,
                    start=request.start,
                    horizon_s=self.horizon_s,
                    gains={"flying": flying.gains, "staged": staged.gains},
                    ramp_from=flying.gains,
                    ramp_s=request.ramp_s,
                )
            else:  # another law: switched at once (the controller switches on the ground)
                other = dataclasses.replace(
                    scenario, controller=cast(ControllerName, request.staged_controller)
                )
                runs = {
                    "flying": predict_one(scenario, start=request.start, horizon_s=self.horizon_s),
                    "staged": predict_one(
                        other, start=request.start, horizon_s=self.horizon_s, gains=staged.gains
                    ),
                }
        except ValueError as exc:
            return PredictOutcome(request, {}, (time.perf_counter() - t0) * 1e3, str(exc))
        return PredictOutcome(request, runs, (time.perf_counter() - t0) * 1e3)

    def _loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._stop:
                    self._wake.wait()
                request, self._pending = self._pending, None
                if self._stop or request is None:
                    return
            try:
                outcome = self.run(request)
                if request is not _WARM_UP:
                    self._on_done(outcome)
            except Exception:  # a drawing bug must not end the worker
                _log.exception("prediction failed")


def flown_rmse_mm(rows: FloatArray, *, t0: float, t1: float) -> tuple[np.ndarray, int]:
    """RMSE x, y, z (mm) of the telemetry rows with t0 < t ≤ t1 that were tracking, and
    how many."""
    t = rows[:, COL["t"]] if len(rows) else np.zeros(0)
    tracking = rows[:, COL["mode"]] == MODE_CODES["TRACKING"] if len(rows) else t > 0
    sel = rows[(t > t0) & (t <= t1) & tracking] if len(rows) else rows
    if len(sel) == 0:
        return np.full(3, math.nan), 0
    err = sel[:, [COL["x"], COL["y"], COL["z"]]] - sel[:, [COL["xd"], COL["yd"], COL["zd"]]]
    return np.sqrt(np.mean(err * err, axis=0)) * 1e3, len(sel)


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return (int(hex_colour[1:3], 16), int(hex_colour[3:5], 16), int(hex_colour[5:7], 16))


def _fmt(v: float) -> str:
    return f"{v:.1f}" if math.isfinite(v) else "–"


class PredictView:
    """The predicted figures (in the Gains tab), the ghosts (in 3D) and, after *Apply*,
    "predicted X mm, flew Y mm" (handed to the RMSE tab by :meth:`promise_html`).

    Args:
        gui: Where the figures go (the Gains tab, under the gains).
        scene: viser's scene, for the ghosts.
        horizon_s: Seconds flown ahead.
        model: The vehicle's model (None: the paper's).
        model_label: How the page names that model.
    """

    def __init__(
        self,
        gui: Any,
        scene: Any,
        *,
        horizon_s: float,
        model: VehicleModel | None,
        model_label: str,
    ) -> None:
        self.scene = scene
        self.model_label = model_label
        self.html = gui.add_html("")
        self.predictor = Predictor(horizon_s=horizon_s, model=model, on_done=self._done)
        self._ghosts: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._promise: PredictOutcome | None = None
        self._promise_text = ""
        self.last: PredictOutcome | None = None
        self.last_error: str | None = None
        self._ghost_lock = threading.Lock()
        self.shown = 0  # predictions drawn (tests wait on it)

    def close(self) -> None:
        self.predictor.close()

    # ---- requests (from the gains panel's callbacks) ---------------------------------
    @staticmethod
    def request(
        *,
        vehicle: str,
        trajectory: Trajectory | None,
        rows: FloatArray,
        status: Any,
        staged: dict[str, float],
        origin: float | None,
        promise: bool = False,
        flying: dict[str, float] | None = None,
        ramp_s: float = 0.0,
        staged_controller: str | None = None,
    ) -> PredictRequest | str:
        """The request for ``vehicle`` now, or why none can be made (one line).

        Tracking, it starts from the live poses at their time into the reference: the
        time whose reference is the last row's x_d, y_d, z_d, near the guess that the
        trajectory's start ``origin`` on the controller's clock gives. Otherwise it flies
        the trajectory from its start, as *Start* would once the vehicle is on it.
        ``flying`` overrides the status's gains (at *Apply* the status may already show
        the new ones).
        """
        if trajectory is None or status is None:
            return "predict: load a trajectory first"
        info = status.trajectory
        repeat = bool(info.repeat) if info is not None else False
        on_trajectory = status.flight_state == "TRACKING" and origin is not None
        if on_trajectory and origin is not None and len(rows) >= 3:
            t_row = float(rows[-1, COL["t"]])
            guess = max(0.0, t_row - origin)
            if repeat:
                guess = guess % trajectory.duration
            ref_pos = rows[-1, [COL["xd"], COL["yd"], COL["zd"]]]
            t_ref = reference_time(trajectory, ref_pos, guess=guess)
            start = start_from_poses(rows[:, COL["t"]], rows[:, _POSE], t_ref=t_ref, repeat=repeat)
        else:
            t_row = float(rows[-1, COL["t"]]) if len(rows) else 0.0
            start = PredictStart(t=0.0, state=trajectory.initial_state(), repeat=repeat)
        return PredictRequest(
            vehicle=vehicle,
            trajectory=trajectory,
            start=start,
            controller=str(status.controller),
            flying=dict(status.gains if flying is None else flying),
            staged=dict(staged),
            # On the approach leg (tracking, the trajectory's start not yet seen) there is
            # nothing yet to compare what flies with.
            promise=promise and on_trajectory and len(rows) >= 3,
            start_row_t=t_row,
            ramp_s=ramp_s,
            staged_controller=staged_controller,
        )

    def submit(self, request: PredictRequest | str) -> None:
        if isinstance(request, str):
            self.html.content = self._note(request)
            return
        self.predictor.submit(request)

    def clear(self) -> None:
        """Nothing staged any more: the figures and ghosts go."""
        self.html.content = ""
        with self._ghost_lock:  # the worker may be drawing them meanwhile
            ghosts, self._ghosts = self._ghosts, {}
            for handle in ghosts.values():
                handle.remove()

    # ---- results (on the worker thread) ----------------------------------------------
    def _done(self, outcome: PredictOutcome) -> None:
        if outcome.error is not None:
            self.last_error = outcome.error
            self.html.content = self._note(outcome.error)
            return
        self.last = outcome
        if outcome.request.promise:
            with self._lock:
                self._promise = outcome
            self.clear()
            return
        self.html.content = self.render(outcome)
        self.shown += 1
        self._draw_ghosts(outcome)

    def _draw_ghosts(self, outcome: PredictOutcome) -> None:
        with self._ghost_lock:
            self._draw_ghosts_locked(outcome)

    def _draw_ghosts_locked(self, outcome: PredictOutcome) -> None:
        for name, run in outcome.runs.items():
            if not np.all(np.isfinite(run.truth[:, 0:3])):
                continue  # a diverging prediction: its figures say so, the path cannot
            step = max(1, run.truth.shape[0] // _GHOST_POINTS)
            points = np.ascontiguousarray(run.truth[::step, 0:3])
            old = self._ghosts.pop(name, None)
            if old is not None:
                old.remove()
            self._ghosts[name] = self.scene.add_spline_catmull_rom(
                f"/predict/{name}", points, color=_rgb(GHOST_COLOURS[name]),
                thickness=3.0 if name == "staged" else 2.0, thickness_units="screen",
            )  # fmt: skip

    def render(self, outcome: PredictOutcome) -> str:
        """The figures of both runs, side by side."""
        horizon = self.predictor.horizon_s
        where = (
            f"from the live state, {outcome.request.start.t:.1f} s into the reference"
            if outcome.request.start_row_t and outcome.request.start.t > 0.0
            else "from the trajectory's start"
        )
        head = (
            "<tr><th></th><th>RMSE x</th><th>y</th><th>z mm</th><th>max |e| mm</th>"
            "<th>tilt °</th><th>chatter °/tick</th></tr>"
        )
        body = ""
        req = outcome.request
        laws = {"flying": req.controller, "staged": req.staged_controller or req.controller}
        for name in ("flying", "staged"):
            f = outcome.runs[name].figures()
            colour = GHOST_COLOURS[name]
            law = f" ({html.escape(laws[name])})" if laws["staged"] != laws["flying"] else ""
            body += (
                f"<tr data-testid='predict-{name}'><td style='color:{colour}'><b>{name}</b>"
                f"{law}</td>"
                + "".join(
                    f"<td>{_fmt(f[k])}</td>"
                    for k in ("rmse_x_mm", "rmse_y_mm", "rmse_z_mm", "max_error_mm")
                )
                + f"<td>{f['max_tilt_deg']:.1f}</td><td>{f['chatter_deg_per_tick']:.2f}</td></tr>"
            )
        return (
            "<div style='padding:0 0.75em;font-size:0.8em' data-testid='predict'>"
            f"<b>Predicted, next {horizon:g} s</b> <span style='color:#666'>({where}; "
            f"{html.escape(self.model_label)}; {outcome.took_ms:.0f} ms)</span>"
            f"<table style='width:100%;text-align:right'>{head}{body}</table>"
            "<div style='color:#666'>ghost paths in 3D: grey flying, orange staged. "
            "Nothing is sent until Apply staged.</div></div>"
        )

    @staticmethod
    def _note(text: str) -> str:
        return (
            "<div style='padding:0 0.75em;font-size:0.8em;color:#666' data-testid='predict'>"
            f"{html.escape(text)}</div>"
        )

    # ---- after Apply: predicted against flown ----------------------------------------
    def promise_html(self, rows: FloatArray) -> str:
        """ "predicted X mm, flew Y mm" for the seconds since the last *Apply* (empty
        before any)."""
        with self._lock:
            promise = self._promise
        if promise is None:
            return ""
        horizon = self.predictor.horizon_s
        t0 = promise.request.start_row_t
        flew, n = flown_rmse_mm(rows, t0=t0, t1=t0 + horizon)
        predicted = promise.runs["staged"].figures()
        span = (float(rows[-1, COL["t"]]) - t0) if len(rows) else 0.0
        done = span >= horizon
        so_far = "" if done else f" so far ({max(0.0, min(span, horizon)):.1f} of {horizon:g} s)"
        return (
            "<div style='padding:0 0.75em;font-size:0.8em' data-testid='predicted-flew'>"
            f"After Apply, x / y: predicted {_fmt(predicted['rmse_x_mm'])} / "
            f"{_fmt(predicted['rmse_y_mm'])} mm, flew {_fmt(float(flew[0]))} / "
            f"{_fmt(float(flew[1]))} mm{so_far}"
            f"<span style='color:#666'> ({n} ticks, the {horizon:g} s after Apply)</span></div>"
        )
