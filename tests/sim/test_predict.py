"""The predictor flies what `gcs sim` flies: from t = 0 it equals the run, and from a
recorded state (truth, estimator memory, seed and tick) it continues the run exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.core.estimator import MocapNoise
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle, Hover
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.predict import PredictStart, predict, predict_one, reference_time, start_from_poses
from gcs.sim.runner import Scenario, simulate

NOISY = MocapNoise(position_mm=0.5, angle_mrad=2.0)


def _circle(**kw: object) -> Scenario:
    base = dict(name="circle", trajectory=Circle(laps=1), duration=6.0, mocap=NOISY, seed=7)
    base.update(kw)
    return Scenario(**base)  # type: ignore[arg-type]


def test_from_the_start_it_is_the_sim_run() -> None:
    scenario = _circle()
    run = simulate(scenario)
    start = PredictStart(t=0.0, state=scenario.trajectory.initial_state())
    p = predict_one(scenario, start=start, horizon_s=6.0)
    np.testing.assert_array_equal(p.truth, run.truth)
    np.testing.assert_array_equal(p.command, run.command)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    split_s=st.floats(0.5, 4.0),
    seed=st.integers(0, 2**16),
    dropout=st.sampled_from([0.0, 0.1]),
    identified=st.booleans(),
)
def test_from_a_recorded_state_it_continues_the_run(
    split_s: float, seed: int, dropout: float, identified: bool
) -> None:
    """The first segment's final truth and estimator memory, with the noise stream moved
    on by its ticks, make the second segment the rest of one `gcs sim` run."""
    model = VehicleModel.from_mapping({"attitude": {"roll": {"wn": 14.0}}}) if identified else None
    scenario = _circle(
        seed=seed,
        mocap=dataclasses.replace(NOISY, dropout=dropout),
        model=model,
        plant="identified" if identified else "autopilot",
    )
    run = simulate(scenario)
    k0 = round(split_s * 120.0)
    first = predict_one(
        scenario,
        start=PredictStart(t=0.0, state=scenario.trajectory.initial_state()),
        horizon_s=(k0 - 1) / 120.0,
    )
    assert first.truth.shape[0] == k0
    rest = predict_one(
        scenario,
        start=PredictStart(
            t=k0 / 120.0, state=first.final_state, memory=first.final_memory, noise_tick=k0
        ),
        horizon_s=6.0 - k0 / 120.0,
    )
    # Equal up to the reference's times: k0·T + j·T against (k0 + j)·T, a last-bit matter.
    np.testing.assert_allclose(rest.truth, run.truth[k0:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rest.command, run.command[k0:], rtol=0, atol=1e-7)


def test_staged_and_flying_share_start_and_noise_so_only_the_gains_differ() -> None:
    scenario = _circle()
    start = PredictStart(t=2.0, state=_state_on(scenario, 2.0))
    same = predict(
        scenario, start=start, horizon_s=3.0,
        gains={"flying": SlidingModeGains(), "staged": SlidingModeGains()},
    )  # fmt: skip
    np.testing.assert_array_equal(same["flying"].truth, same["staged"].truth)
    other = predict_one(
        scenario, start=start, horizon_s=3.0,
        gains=dataclasses.replace(SlidingModeGains(), lambda_x=4.0, sigma_x=3.0),
    )  # fmt: skip
    assert not np.array_equal(other.truth[:, 0], same["flying"].truth[:, 0])
    np.testing.assert_array_equal(other.truth[0], same["flying"].truth[0])  # the same start


def _state_on(scenario: Scenario, t: float) -> np.ndarray:
    ref = scenario.trajectory.sample(t)[0]
    state = np.zeros(12)
    state[0:6] = ref[0:6]
    state[8] = ref[9]
    return state


def test_figures_are_the_horizons_own() -> None:
    """Hand-derived: a vehicle started at rest 30 mm off a noise-free hover point has its
    largest error at the start (30 mm), since the loop only brings it closer."""
    scenario = Scenario(
        name="hover",
        trajectory=Hover(position=(0.0, 0.0, 1.0)),
        mocap=MocapNoise(position_mm=0.0, angle_mrad=0.0),
    )
    state = np.zeros(12)
    state[0:3] = (0.03, 0.0, 1.0)
    p = predict_one(scenario, start=PredictStart(t=0.0, state=state), horizon_s=5.0)
    f = p.figures()
    assert f["max_error_mm"] == pytest.approx(30.0, abs=1e-9)
    assert 0.0 < f["rmse_x_mm"] < 30.0
    assert f["rmse_y_mm"] < 0.5
    assert p.truth[-1, 0] == pytest.approx(0.0, abs=2e-3)  # it converges within 5 s


def test_repeat_wraps_the_reference_time() -> None:
    circle = Circle(laps=1, period=4.0)
    scenario = Scenario(name="c", trajectory=circle)
    start = PredictStart(t=3.5, state=_state_on(scenario, 3.5), repeat=True)
    p = predict_one(scenario, start=start, horizon_s=1.0)
    np.testing.assert_allclose(p.reference[-1, :3], circle.sample(0.5)[0, :3], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon_s": 0.0}, "horizon must be in (0, 120] s"),
        ({"horizon_s": float("nan")}, "horizon must be in (0, 120] s"),
        ({"start": PredictStart(t=0.0, state=np.zeros(12)), "horizon_s": 500.0}, "horizon"),
    ],
)
def test_a_bad_horizon_is_one_line(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"start": PredictStart(t=0.0, state=np.zeros(12)), **kwargs}
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        predict_one(_circle(), **args)  # type: ignore[arg-type]


def test_a_bad_start_names_the_field() -> None:
    with pytest.raises(ValueError, match="start state must be 12 finite values"):
        PredictStart(t=0.0, state=np.full(12, np.nan))
    with pytest.raises(ValueError, match="start t must be a finite time >= 0 s"):
        PredictStart(t=-1.0, state=np.zeros(12))


@settings(max_examples=30, deadline=None)
@given(
    v=st.tuples(*[st.floats(-2.0, 2.0)] * 6),
    a=st.tuples(*[st.floats(-1.0, 1.0)] * 6),
    rows=st.integers(3, 60),
)
def test_rates_of_a_start_are_the_slope_of_quadratic_poses(
    v: tuple[float, ...], a: tuple[float, ...], rows: int
) -> None:
    """Poses p(t) = p0 + v·t + a·t² give, at the last row, the rates v + 2a·t exactly."""
    t = np.arange(rows) / 120.0
    vel, acc = np.array(v), np.array(a)
    pose = np.array([0.1, -0.2, 1.0, 0.01, -0.02, 3.0]) + t[:, None] * vel + t[:, None] ** 2 * acc
    start = start_from_poses(t, pose, t_ref=4.0)
    rates = vel + 2.0 * acc * t[-1]
    np.testing.assert_allclose(start.state[3:6], rates[0:3], atol=1e-6)
    np.testing.assert_allclose(start.state[9:12], rates[3:6], atol=1e-6)
    np.testing.assert_array_equal(start.state[0:3], pose[-1, 0:3])
    np.testing.assert_array_equal(start.state[6:9], pose[-1, 3:6])
    assert start.t == 4.0


def test_a_start_unwraps_the_yaw_and_needs_three_rows() -> None:
    t = np.arange(10) / 120.0
    pose = np.zeros((10, 6))
    pose[:, 5] = np.angle(np.exp(1j * (3.1 + 1.2 * t)))  # crosses +π → −π
    start = start_from_poses(t, pose, t_ref=0.0)
    assert start.state[11] == pytest.approx(1.2, abs=1e-6)
    assert np.all(start_from_poses(t[:2], pose[:2], t_ref=0.0).state[3:][[0, 1, 2, 6, 7, 8]] == 0.0)
    with pytest.raises(ValueError, match="poses must be N x 6"):
        start_from_poses(t, pose[:, :3], t_ref=0.0)


def test_the_honesty_bench_is_exact_when_it_knows_everything() -> None:
    from gcs.bench.predict import bench_predict, format_predict

    figures = bench_predict(changes=2, horizon_s=4.0, seed=3)
    errors = figures["relative_rmse_error"]
    assert errors["exact"]["max_pct"] == 0.0
    assert errors["ui"]["median_pct"] < 15.0
    text = format_predict(figures)
    assert "from the telemetry (the UI)" in text and "flew" in text


def test_a_ramp_blends_the_gains_as_the_controller_does() -> None:
    """With a ramp, the first tick flies the old gains, and once the ramp is done the path
    is much nearer the instant change's than the unchanged one's."""
    scenario = _circle(mocap=MocapNoise(position_mm=0.0, angle_mrad=0.0))
    start = PredictStart(t=2.0, state=_state_on(scenario, 2.0))
    new = dataclasses.replace(SlidingModeGains(), lambda_x=6.0, sigma_x=4.0)
    instant = predict_one(scenario, start=start, horizon_s=2.0, gains=new)
    ramped = predict_one(
        scenario, start=start, horizon_s=2.0, gains=new, ramp_from=SlidingModeGains(), ramp_s=0.5
    )
    unchanged = predict_one(scenario, start=start, horizon_s=2.0)
    np.testing.assert_array_equal(ramped.command[0], unchanged.command[0])  # w = 0
    end = slice(-60, None)
    to_instant = np.abs(ramped.truth[end, 0] - instant.truth[end, 0]).max()
    to_unchanged = np.abs(ramped.truth[end, 0] - unchanged.truth[end, 0]).max()
    assert to_instant < 0.5 * to_unchanged, (to_instant, to_unchanged)
    assert not np.allclose(ramped.truth, instant.truth)
    same = predict_one(scenario, start=start, horizon_s=2.0, gains=new, ramp_from=new, ramp_s=0.5)
    np.testing.assert_array_equal(same.truth, instant.truth)


def test_the_reference_time_is_found_from_the_reference_position() -> None:
    circle = Circle(laps=5)
    at = circle.sample(7.3456)[0, 0:3]
    assert reference_time(circle, at, guess=7.2) == pytest.approx(7.3456, abs=1e-6)
    assert reference_time(circle, at + 1.0, guess=7.2) == 7.2  # nothing close: the guess


def test_the_emulator_bench_compares_each_model_with_what_flew() -> None:
    from gcs.bench.predict_mavlink import _relative, format_predict_mavlink

    gains = {"lambda_x": 2.0, "lambda_y": 2.0, "sigma_x": 1.0, "sigma_y": 1.0, "epsilon": 0.1}
    rows = [
        {"gains": gains, "flew_mm": [10.0, 20.0],
         "predicted_mm": {"paper": [11.0, 14.0], "identified": [10.0, 21.0]}},
        {"gains": gains, "flew_mm": [5.0, 4.0],
         "predicted_mm": {"paper": [5.5, 6.0], "identified": [5.0, 4.4]}},
    ]  # fmt: skip
    paper, identified = _relative(rows, "paper"), _relative(rows, "identified")
    # |p - f| / f: paper 10, 30, 10, 50 %; identified 0, 5, 0, 10 %.
    assert paper["median_pct"] == pytest.approx(20.0) and paper["max_pct"] == pytest.approx(50.0)
    assert paper["within_25_pct"] == 0.5
    assert identified["median_pct"] == pytest.approx(2.5) and identified["within_25_pct"] == 1.0
    text = format_predict_mavlink(
        {
            "autopilot": "px4", "changes": 2, "horizon_s": 10.0, "overruns": 0,
            "refused_draws": 0, "interrupted": [], "rows": rows,
            "relative_rmse_error": {"paper": paper, "identified": identified},
            "identification": {
                axis: {"wn": 17.0, "zeta": 1.7, "dc_gain": 1.2, "delay_ticks": 1,
                       "paper_wn": 17.0, "paper_delay_ticks": 0}
                for axis in ("roll", "pitch")
            },
        }
    )  # fmt: skip
    assert "paper model:" in text and "identified model:" in text
    assert "median 20.0 %" in text and "median 2.5 %" in text
    assert "delay 1 ticks (paper 0)" in text
