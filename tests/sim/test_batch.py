"""The batched kernel flies each cell exactly as `gcs sim` flies it alone (bit-equal)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.core.estimator import MocapNoise
from gcs.core.settings import ControllerSettings
from gcs.core.trajectories import Circle, Hover, Step
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.batch import batch_refusal, simulate_batch
from gcs.sim.runner import Scenario, simulate

GAINS = {
    "lambda_x": st.floats(0.5, 8.0),
    "lambda_y": st.floats(0.5, 8.0),
    "lambda_z": st.floats(2.0, 20.0),
    "sigma_x": st.floats(0.0, 6.0),
    "sigma_y": st.floats(0.0, 6.0),
    "sigma_z": st.floats(0.0, 4.0),
    "epsilon": st.floats(0.01, 1.0),
}
gain_sets = st.fixed_dictionaries(GAINS)


def _cells(base: Scenario, gains: list[dict[str, float]], seeds: list[int]) -> list[Scenario]:
    out = []
    for g, seed in zip(gains, seeds, strict=True):
        s = ControllerSettings(options=base.options).apply(g)
        out.append(
            dataclasses.replace(
                base, gains=s.gains, pid_gains=s.pid_gains, options=s.options, seed=seed
            )
        )
    return out


def _assert_each_cell_equals_gcs_sim(cells: list[Scenario]) -> None:
    batch = simulate_batch(cells)
    for i, cell in enumerate(cells):
        alone = simulate(cell)
        np.testing.assert_array_equal(batch.position[i], alone.truth[:, 0:3])
        np.testing.assert_array_equal(batch.tilt_command[i], alone.command[:, 0:2])
        np.testing.assert_array_equal(batch.thrust_command[i], alone.command[:, 3])
        want, got = alone.summary(), batch.summary(i)
        for key in ("rmse_mm", "max_error_mm", "max_tilt_cmd_deg", "chatter_deg_per_tick"):
            assert got[key] == want[key], key  # exactly, not approximately
        assert got["sim_seconds"] == want["sim_seconds"]


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    gains=st.lists(gain_sets, min_size=3, max_size=3),
    seeds=st.lists(st.integers(0, 2**32), min_size=3, max_size=3),
    latency=st.integers(0, 3),
    dropout=st.sampled_from([0.0, 0.2]),
    controller=st.sampled_from(["smc", "smc-pid", "stsmc", "smc-adaptive"]),
    compensation=st.sampled_from(["off", "dc", "lead"]),
)
def test_batched_cells_equal_single_runs_on_the_autopilot_plant(
    gains: list[dict[str, float]],
    seeds: list[int],
    latency: int,
    dropout: float,
    controller: str,
    compensation: str,
) -> None:
    base = Scenario(
        name="circle",
        trajectory=Circle(),
        duration=2.0,
        controller=controller,  # type: ignore[arg-type]
        mocap=MocapNoise(latency_ticks=latency, dropout=dropout),
    )
    base = dataclasses.replace(
        base,
        options=dataclasses.replace(base.options, autopilot_compensation=compensation),  # type: ignore[arg-type]
    )
    _assert_each_cell_equals_gcs_sim(_cells(base, gains, seeds))


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    gains=st.lists(gain_sets, min_size=2, max_size=2),
    delays=st.tuples(st.integers(0, 4), st.integers(0, 4)),
    wind=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
)
def test_batched_cells_equal_single_runs_on_an_identified_plant(
    gains: list[dict[str, float]], delays: tuple[int, int], wind: tuple[float, float, float]
) -> None:
    nominal = VehicleModel()
    model = dataclasses.replace(
        nominal,
        roll=dataclasses.replace(nominal.roll, delay_ticks=delays[0], wn=17.0),
        pitch=dataclasses.replace(nominal.pitch, delay_ticks=delays[1], zeta=0.9),
    )
    base = Scenario(
        name="step",
        trajectory=Step(),
        duration=2.0,
        plant="identified",
        model=model,
        wind=wind,
    )
    _assert_each_cell_equals_gcs_sim(_cells(base, gains, [3, 4]))


def test_ground_contact_matches_too() -> None:
    # A hover on the ground: the noisy z estimate keeps setting the vehicle down and
    # lifting it, through both branches of the ground's handling.
    base = Scenario(
        name="ground", trajectory=Hover(position=(0.0, 0.0, 0.0)), duration=2.0,
        mocap=MocapNoise(position_mm=2.0, dropout=0.3),
    )  # fmt: skip
    cells = _cells(base, [{"sigma_z": 0.0, "lambda_z": 0.5}, {"sigma_z": 3.0}], [0, 1])
    _assert_each_cell_equals_gcs_sim(cells)
    z = simulate_batch(cells).position[:, :, 2]
    assert np.any(z == 0.0) and np.any(z > 0.0)


@pytest.mark.parametrize("threads", [2, 3, 5])
def test_cells_split_over_threads_equal_one_call(threads: int) -> None:
    # Five cells over 2, 3 or 5 threads: uneven shares, and a share of one cell each.
    base = Scenario(name="c", trajectory=Circle(), duration=2.0, mocap=MocapNoise(dropout=0.1))
    cells = _cells(base, [{"lambda_x": 1.0 + i, "sigma_y": 0.5 * i} for i in range(5)], [*range(5)])
    one, split = simulate_batch(cells), simulate_batch(cells, threads=threads)
    np.testing.assert_array_equal(split.position, one.position)
    np.testing.assert_array_equal(split.tilt_command, one.tilt_command)
    assert [split.summary(i) for i in range(5)] == [one.summary(i) for i in range(5)]
    assert not np.array_equal(one.position[0], one.position[1])  # the cells differ


def test_more_threads_than_cells_flies_each_cell_once() -> None:
    cells = [Scenario(name="h", trajectory=Hover(), duration=0.5, seed=7)]
    got = simulate_batch(cells, threads=4)
    np.testing.assert_array_equal(got.position[0], simulate(cells[0]).truth[:, 0:3])


@pytest.mark.parametrize("threads", [0, 257])
def test_a_thread_count_out_of_range_is_one_line(threads: int) -> None:
    cells = [Scenario(name="h", trajectory=Hover(), duration=0.5)]
    with pytest.raises(ValueError, match=rf"^threads must be in \[1, 256\], got {threads}$"):
        simulate_batch(cells, threads=threads)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**63 - 1),
    chunks=st.lists(st.integers(1, 50), min_size=1, max_size=8),
    dropout=st.floats(0.0, 0.9),
)
def test_one_big_draw_equals_many_small_draws(seed: int, chunks: list[int], dropout: float) -> None:
    """gcs sim draws a run's noise at once, the controller process tick by tick (and the
    Python engine in blocks): numpy's streams must give the same numbers either way."""
    mocap = MocapNoise(position_mm=0.5, angle_mrad=0.2, dropout=dropout)
    noise, dropped = mocap.draw(sum(chunks), seed)
    streams = mocap.streams(seed)
    parts = [streams.draw(c) for c in chunks]
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), noise)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), dropped)


def test_what_cannot_be_batched_says_why_in_one_line() -> None:
    full = Scenario(name="c", trajectory=Circle(), plant="full")
    assert batch_refusal(full) == "plant 'full' is not batched (autopilot and identified are)"
    assert batch_refusal(Scenario(name="c", trajectory=Circle())) is None
    with pytest.raises(ValueError, match=r"^cannot batch: plant 'full'"):
        simulate_batch([full])
    a = Scenario(name="c", trajectory=Circle(), duration=1.0)
    with pytest.raises(ValueError, match="may differ only in gains, options, pid_gains, seed; "
                       "trajectory differs"):  # fmt: skip
        simulate_batch([a, dataclasses.replace(a, trajectory=Circle(radius=0.4))])
    with pytest.raises(ValueError, match="at least one"):
        simulate_batch([])


@settings(max_examples=60, deadline=None)
@given(
    model=st.sampled_from(["autopilot", "identified"]),
    yaw_input=st.sampled_from(["torque", "rate"]),
    state=st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12),
    z=st.sampled_from([0.0, -1e-3, 0.3]),
    command=st.tuples(
        st.floats(-0.5, 0.5),
        st.floats(-0.5, 0.5),
        st.floats(-1, 1),
        st.floats(0, 15),
        st.floats(-0.1, 0.1),
    ),
    wind=st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2)),
)
def test_the_written_out_rk4_tick_is_rk4_tick(
    model: str,
    yaw_input: str,
    state: list[float],
    z: float,
    command: tuple[float, ...],
    wind: tuple[float, float, float],
) -> None:
    """The plant step alone, every branch: both models, both yaw inputs, on and off the
    ground (a z at or below 0 with random vertical speed and thrust)."""
    from gcs.sim._integrator import rk4_tick
    from gcs.sim.batch import _rk4_tick
    from gcs.sim.plant import SimPlant

    plant = SimPlant(model, wind=wind, yaw_input=yaw_input)  # type: ignore[arg-type]
    kind, vp, fp, w, yaw, ground, substeps = plant.kernel_args()
    s0 = np.array(state)
    s0[2] = z
    cmd = np.array(command)
    want, got = s0.copy(), s0.copy()
    rk4_tick(kind, want, cmd, vp, fp, w, yaw, ground, 1 / 120, substeps)
    _rk4_tick(kind, got, cmd, vp, fp, w, yaw, ground, 1 / 120, substeps)
    np.testing.assert_array_equal(got, want)
