"""The batched sweep gives the same rows as one `simulate` per cell, however it is split."""

from __future__ import annotations

import concurrent.futures

import pytest

from gcs.core.estimator import MocapNoise
from gcs.tune.sweep import parse_axis, run_sweep

X = parse_axis("--x", "lambda_x:1:5:3")
Y = parse_axis("--y", "epsilon:0.1:0.5:2")
MOCAP = MocapNoise(latency_ticks=1, dropout=0.1)


def _sweep(engine: str, batch_size: int | None = None) -> list[dict[str, float]]:
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        result = run_sweep(
            x=X, y=Y, scenario="step", seeds=2, mocap=MOCAP, executor=pool,
            workers=2, engine=engine, batch_size=batch_size,  # type: ignore[arg-type]
        )  # fmt: skip
    assert result.engine == engine
    assert result.sim_seconds > 0.0
    return result.rows


def test_batched_rows_equal_per_cell_rows_exactly() -> None:
    cells = _sweep("cell")
    assert len(cells) == 6
    assert _sweep("batch") == cells  # seed means included: same sums in the same order
    assert _sweep("batch", batch_size=1) == cells
    assert _sweep("batch", batch_size=5) == cells


def test_default_engine_is_batched_and_reports_its_batch_size() -> None:
    progress: list[float] = []
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        result = run_sweep(
            x=parse_axis("--x", "sigma_x:1:2:2"), y=Y, scenario="hover", executor=pool,
            workers=1, progress=progress.append,
        )  # fmt: skip
    assert (result.engine, result.batch_size, result.note) == ("batch", 4, None)
    assert progress[-1] == 1.0 and progress == sorted(progress)


def test_a_bad_batch_size_is_one_line() -> None:
    with pytest.raises(ValueError, match=r"^batch size must be in \[1, 256\], got 0$"):
        run_sweep(x=X, y=Y, scenario="hover", batch_size=0)
