"""Closed-loop scenarios with asserted numbers, and the two engines agreeing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.core.estimator import MocapNoise
from gcs.core.models import PITCH_INPUT, PITCH_STIFFNESS, ROLL_INPUT, ROLL_STIFFNESS
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle, Fig7Tour, Hover, Step
from gcs.sim.runner import Scenario, simulate

QUIET = MocapNoise(position_mm=0.0, angle_mrad=0.0)


@pytest.mark.parametrize("controller", ["smc", "smc-pid", "pid"])
@pytest.mark.parametrize("plant", ["autopilot", "full"])
def test_compiled_and_python_engines_agree(controller: str, plant: str) -> None:
    s = Scenario(
        name="c",
        trajectory=Circle(),
        duration=4.0,
        controller=controller,  # type: ignore[arg-type]
        plant=plant,
        mocap=MocapNoise(latency_ticks=2, dropout=0.1),  # type: ignore[arg-type]
    )
    a = simulate(s, engine="compiled")
    b = simulate(s, engine="python")
    np.testing.assert_allclose(a.truth, b.truth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.command, b.command, rtol=0, atol=1e-12)


def test_same_seed_same_numbers_other_seed_other_numbers() -> None:
    s = Scenario(name="h", trajectory=Hover(duration=3.0))
    a, b = simulate(s), simulate(s)
    np.testing.assert_array_equal(a.truth, b.truth)
    c = simulate(Scenario(name="h", trajectory=Hover(duration=3.0), seed=1))
    assert not np.array_equal(a.truth, c.truth)


def test_hover_meets_the_papers_figure_with_margin() -> None:
    s = simulate(Scenario(name="hover", trajectory=Hover())).summary()
    for axis in "xyz":
        assert s["rmse_mm"][axis] < 0.5  # paper, hardware: < 3.5 mm
    assert s["guarded_ticks"] == 0


def test_circle_y_tracks_worse_than_x_as_on_hardware() -> None:
    # Roll's autopilot gain 0.669 is below pitch's 0.728: y lags more (paper: 4.5 / 16.8).
    s = simulate(Scenario(name="circle", trajectory=Circle())).summary()
    assert 8.0 < s["rmse_mm"]["x"] < 20.0
    assert s["rmse_mm"]["y"] > 1.2 * s["rmse_mm"]["x"]
    assert s["rmse_mm"]["z"] < 1.0
    assert s["max_tilt_cmd_deg"] < 10.0


def test_unit_gain_autopilot_tracks_the_circle_much_better() -> None:
    s = simulate(Scenario(name="circle", trajectory=Circle(), plant="full")).summary()
    assert s["rmse_mm"]["x"] < 4.0 and s["rmse_mm"]["y"] < 4.0


def test_chatter_rises_as_epsilon_falls_fig6() -> None:
    chatter = [
        simulate(
            Scenario(name="h", trajectory=Hover(duration=8.0), gains=SlidingModeGains(epsilon=e))
        ).summary()["chatter_deg_per_tick"]
        for e in (0.5, 0.2, 0.05, 1e-3)
    ]
    assert chatter[0] < chatter[1] < chatter[2]
    # Below ε ≈ 0.05 sat(s) is already a sign: the command flips between ±σ (bang-bang)
    # rather than moving further per tick.
    assert chatter[3] > 3 * chatter[0]


def _predicted_wind_offset(force: float, attitude_gain: float) -> float:
    """Steady state of the boundary layer: σ sat(λe) must supply the wind's acceleration
    through an autopilot that delivers ``attitude_gain`` of the commanded angle."""
    m, g = 0.5, 9.8
    g_ = SlidingModeGains()
    tilt = math.atan(force / (m * g))  # level thrust balances gravity, tilt the wind
    u1 = m * g / math.cos(tilt)
    acc = math.sin(tilt / attitude_gain) * u1 / m
    sat = acc / g_.sigma_x
    s = g_.epsilon * sat / (1.0 - sat)
    return s / g_.lambda_x


@pytest.mark.parametrize(
    ("axis", "gain"), [(0, PITCH_INPUT / PITCH_STIFFNESS), (1, ROLL_INPUT / ROLL_STIFFNESS)]
)
def test_wind_leaves_the_offset_the_boundary_layer_predicts(axis: int, gain: float) -> None:
    wind = [0.0, 0.0, 0.0]
    wind[axis] = 0.1
    r = simulate(
        Scenario(name="w", trajectory=Hover(duration=30.0), wind=tuple(wind), mocap=QUIET)  # type: ignore[arg-type]
    )
    offset = float(np.mean(r.truth[-600:, axis] - r.reference[-600:, axis]))
    assert offset == pytest.approx(_predicted_wind_offset(0.1, gain), rel=0.01)
    assert offset > 0.05  # 56–62 mm: the price of ε = 0.5


def test_step_response_times() -> None:
    r = simulate(Scenario(name="step", trajectory=Step()))
    times = r.step_response()
    for axis in "xy":
        rise = times["rise_time_s"][axis]
        settle = times["settle_time_s"][axis]
        assert rise is not None and 1.0 < rise < 2.5
        assert settle is not None and rise < settle < 5.0


def test_latency_and_dropouts_keep_flying() -> None:
    s = simulate(
        Scenario(name="c", trajectory=Circle(), mocap=MocapNoise(latency_ticks=3, dropout=0.3))
    ).summary()
    assert max(s["rmse_mm"].values()) < 30.0
    assert s["guarded_ticks"] == 0


@pytest.mark.parametrize("plant", ["autopilot", "identified", "full"])
@pytest.mark.parametrize("controller", ["smc", "smc-pid", "pid"])
def test_every_controller_flies_the_fig7_tour_on_every_plant(plant: str, controller: str) -> None:
    s = simulate(
        Scenario(name="fig7", trajectory=Fig7Tour(), plant=plant, controller=controller)  # type: ignore[arg-type]
    ).summary()
    # The identified model's biases (0.16, −0.28 m/s², eq 12) cost the integrator-free
    # SMC a boundary-layer offset of about 0.1 m in y.
    assert s["max_error_mm"] < (200.0 if plant == "identified" else 50.0)
    assert s["max_tilt_cmd_deg"] < 30.0


def test_integral_action_removes_the_identified_models_bias() -> None:
    def final_y_offset(controller: str) -> float:
        scenario = Scenario(
            name="h",
            trajectory=Hover(duration=40.0),
            plant="identified",
            controller=controller,
            mocap=QUIET,  # type: ignore[arg-type]
        )
        r = simulate(scenario)
        return abs(float(np.mean(r.truth[-240:, 1] - r.reference[-240:, 1])))

    smc = final_y_offset("smc")
    assert smc > 0.05
    assert final_y_offset("pid") < 0.1 * smc


def test_duration_bounds() -> None:
    with pytest.raises(ValueError, match="duration must give 2 to"):
        simulate(Scenario(name="h", trajectory=Hover(), duration=0.001))
