"""The UI's predictor without a browser: what it asks for, what it refuses, what it measures."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.core.trajectories import Circle
from gcs.ui._buffer import COL, COLUMNS
from gcs.ui.predictor import Predictor, PredictView, flown_rmse_mm


def _rows(traj: Circle, t0: float, n: int, *, offset: float = 0.0) -> np.ndarray:
    """Telemetry rows of a vehicle ``offset`` m off the circle in x, from t0 (trajectory
    time) on; the controller's clock runs 100 s ahead of the trajectory's."""
    t = t0 + np.arange(n) / 120.0
    ref = traj.sample(t)
    rows = np.zeros((n, len(COLUMNS)))
    rows[:, COL["t"]] = t + 100.0
    rows[:, COL["x"]] = ref[:, 0] + offset
    rows[:, COL["y"]] = ref[:, 1]
    rows[:, COL["z"]] = ref[:, 2]
    rows[:, COL["xd"]], rows[:, COL["yd"]], rows[:, COL["zd"]] = ref[:, 0], ref[:, 1], ref[:, 2]
    return rows


def _status(state: str = "TRACKING", controller: str = "smc") -> SimpleNamespace:
    return SimpleNamespace(
        flight_state=state,
        controller=controller,
        gains={"lambda_x": 2.0},
        trajectory=SimpleNamespace(repeat=False),
    )


def test_tracking_it_starts_where_the_reference_is_not_where_the_guess_says() -> None:
    traj = Circle(laps=10)
    rows = _rows(traj, 3.0, 60)
    # The status-based origin is 40 ms off: the reference position corrects it.
    req = PredictView.request(
        vehicle="v", trajectory=traj, rows=rows, status=_status(), staged={"lambda_x": 5.0},
        origin=100.04, ramp_s=0.5,
    )  # fmt: skip
    assert not isinstance(req, str)
    assert req.start.t == pytest.approx(3.0 + 59 / 120.0, abs=1e-6)
    np.testing.assert_allclose(req.start.state[0:3], rows[-1, 1:4])
    assert req.ramp_s == 0.5 and req.flying == {"lambda_x": 2.0}


def test_before_start_it_flies_the_trajectory_from_its_first_point() -> None:
    traj = Circle(laps=2)
    req = PredictView.request(
        vehicle="v", trajectory=traj, rows=np.zeros((0, len(COLUMNS))),
        status=_status("HOVER"), staged={"sigma_x": 3.0}, origin=None, promise=True,
    )  # fmt: skip
    assert not isinstance(req, str)
    assert req.start.t == 0.0 and not req.promise  # no promise unless tracking
    np.testing.assert_array_equal(req.start.state, traj.initial_state())
    approach = PredictView.request(
        vehicle="v", trajectory=traj, rows=_rows(traj, 0.0, 30), status=_status("TRACKING"),
        staged={"sigma_x": 3.0}, origin=None, promise=True,
    )  # fmt: skip
    assert not isinstance(approach, str)
    assert approach.start.t == 0.0 and not approach.promise  # the approach leg: no promise


def test_what_cannot_be_predicted_says_why() -> None:
    req = PredictView.request(
        vehicle="v", trajectory=None, rows=np.zeros((0, 20)), status=_status(), staged={},
        origin=None,
    )  # fmt: skip
    assert req == "predict: load a trajectory first"
    done = threading.Event()
    predictor = Predictor(horizon_s=2.0, model=None, on_done=lambda o: done.set())
    try:
        plugin = PredictView.request(
            vehicle="v", trajectory=Circle(), rows=_rows(Circle(), 1.0, 30),
            status=_status(controller="pd"), staged={"lambda_x": 3.0}, origin=100.0,
        )  # fmt: skip
        assert not isinstance(plugin, str)
        out = predictor.run(plugin)
        assert (
            out.error
            == "predict: controller 'pd' is not a built-in law, so it cannot be flown ahead"
        )
        bad = PredictView.request(
            vehicle="v", trajectory=Circle(), rows=_rows(Circle(), 1.0, 30),
            status=_status(), staged={"lambda_x": 500.0}, origin=100.0,
        )  # fmt: skip
        assert not isinstance(bad, str)
        assert "lambda_x" in (predictor.run(bad).error or "")
    finally:
        predictor.close()


def test_a_prediction_off_the_circle_predicts_the_error_decaying() -> None:
    traj = Circle(laps=10)
    rows = _rows(traj, 3.0, 60, offset=0.02)
    predictor = Predictor(horizon_s=3.0, model=None, on_done=lambda o: None)
    try:
        req = PredictView.request(
            vehicle="v", trajectory=traj, rows=rows, status=_status(),
            staged={"lambda_x": 6.0, "sigma_x": 4.0}, origin=100.0,
        )  # fmt: skip
        assert not isinstance(req, str)
        out = predictor.run(req)
        assert out.error is None
        f, s = out.runs["flying"].figures(), out.runs["staged"].figures()
        first = out.runs["flying"]
        start_error = np.linalg.norm(first.truth[0, 0:3] - first.reference[0, 0:3]) * 1e3
        assert start_error == pytest.approx(20.0, abs=1e-6)  # it starts where the rows are
        assert s["rmse_x_mm"] < f["rmse_x_mm"]  # the stiffer x gains close it faster
    finally:
        predictor.close()


def test_flown_rmse_is_over_the_horizon_after_apply_only() -> None:
    """Hand-derived: 3 mm off in x after t0, 100 mm off before: RMSE x 3 mm."""
    rows = np.zeros((240, len(COLUMNS)))
    rows[:, COL["t"]] = np.arange(240) / 120.0
    rows[:, COL["mode"]] = 2.0  # TRACKING
    rows[:120, COL["x"]] = 0.1
    rows[120:, COL["x"]] = 0.003
    rows[200:, COL["x"]] = 9.0  # an E-STOP: no longer tracking, and not counted
    rows[200:, COL["mode"]] = 0.0
    rmse, n = flown_rmse_mm(rows, t0=119 / 120.0, t1=2.0)
    assert n == 80 and rmse[0] == pytest.approx(3.0) and rmse[1] == 0.0
    assert flown_rmse_mm(rows, t0=5.0, t1=6.0)[1] == 0


def test_a_chosen_law_is_flown_ahead_beside_the_one_flying() -> None:
    traj = Circle(laps=2)
    predictor = Predictor(horizon_s=2.0, model=None, on_done=lambda o: None)
    try:
        req = PredictView.request(
            vehicle="v", trajectory=traj, rows=np.zeros((0, len(COLUMNS))),
            status=_status("DISARMED"), staged={}, origin=None, staged_controller="pid",
        )  # fmt: skip
        assert not isinstance(req, str)
        out = predictor.run(req)
        assert out.error is None
        assert not np.array_equal(out.runs["flying"].command, out.runs["staged"].command)
        view = SimpleNamespace(predictor=predictor, model_label="the paper's model")
        text = PredictView.render(view, out)  # type: ignore[arg-type]
        assert "staged</b> (pid)" in text and "flying</b> (smc)" in text
        plugin = PredictView.request(
            vehicle="v", trajectory=traj, rows=np.zeros((0, len(COLUMNS))),
            status=_status("DISARMED"), staged={}, origin=None, staged_controller="pd",
        )  # fmt: skip
        assert not isinstance(plugin, str)
        assert "'pd' is not a built-in law" in (predictor.run(plugin).error or "")
    finally:
        predictor.close()
