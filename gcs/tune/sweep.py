"""``gcs tune sweep``: a grid of two gains, each cell a ``gcs sim`` run, on every core.

A cell is exactly the scenario ``gcs sim NAME --set X=… --set Y=… --seed S`` would fly
(same defaults, same trajectory, same noise), so a cell's figures equal that command's.
With several seeds a cell holds the mean over seeds ``S … S+K−1``.

The cells fly in batches (:func:`gcs.sim.batch.simulate_batch`: many gain sets and seeds
per compiled call), a few batches per worker, on every core: by default threads of this
process (the compiled call holds no GIL, and threads start in microseconds where a process
pool pays about 1.6 s a worker to import the package and load the kernels). A scenario the
batched kernel cannot fly falls back to one ``simulate`` per cell (engine ``cell``) on a
process pool, since a cell's Python (a plugin law) holds the GIL.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final, Literal

from gcs.core.controller import ControllerName
from gcs.core.estimator import MocapNoise
from gcs.core.settings import GAIN_LIMITS, ControllerSettings
from gcs.core.vehicle_model import VehicleModel
from gcs.sim.batch import batch_refusal, simulate_batch
from gcs.sim.runner import Scenario, simulate
from gcs.sim.scenarios import SCENARIO_NAMES, TrajectoryArgs, build_trajectory

__all__ = [
    "METRICS",
    "SWEEP_SCENARIOS",
    "GridAxis",
    "SweepEngine",
    "SweepResult",
    "cell_scenario",
    "figures",
    "fly_batch",
    "fly_cell",
    "parse_axis",
    "run_sweep",
    "write_csv",
    "write_png",
]

SWEEP_SCENARIOS: Final = tuple(n for n in SCENARIO_NAMES if n != "waypoints")
METRICS: Final = ("rmse_x_mm", "rmse_y_mm", "rmse_z_mm", "chatter_deg_per_tick", "max_tilt_deg")
MAX_CELLS: Final = 10_000
MAX_BATCH: Final = 256
"""Most runs per compiled call: 256 runs of a 30 s circle hold about 80 MB (noise,
positions, commands); more buys nothing (each run is its own loop inside the call)."""
SweepEngine = Literal["batch", "cell"]


@dataclasses.dataclass(frozen=True)
class GridAxis:
    """One swept gain: ``n`` values from ``lo`` to ``hi`` inclusive."""

    name: str
    lo: float
    hi: float
    n: int

    @property
    def values(self) -> list[float]:
        if self.n == 1:
            return [self.lo]
        step = (self.hi - self.lo) / (self.n - 1)
        return [self.lo + i * step for i in range(self.n)]


def parse_axis(flag: str, text: str) -> GridAxis:
    """``NAME:LO:HI:N`` → :class:`GridAxis`; the error names ``flag`` and the gain's range."""
    parts = text.split(":")
    if len(parts) != 4:
        raise ValueError(f"{flag} takes NAME:LO:HI:N (e.g. lambda_x:1:6:11), got {text!r}")
    name, lo_text, hi_text, n_text = parts
    if name not in GAIN_LIMITS:
        raise ValueError(f"{flag}: gain {name!r} is unknown; allowed: {', '.join(GAIN_LIMITS)}")
    g_lo, g_hi = GAIN_LIMITS[name]
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise ValueError(f"{flag}: LO and HI must be numbers, got {text!r}") from None
    for v in (lo, hi):
        if not (math.isfinite(v) and g_lo <= v <= g_hi):
            raise ValueError(f"{flag}: {name} must be in [{g_lo:g}, {g_hi:g}], got {v:g}")
    if hi < lo:
        raise ValueError(f"{flag}: HI must be >= LO, got {lo:g} > {hi:g}")
    try:
        n = int(n_text)
    except ValueError:
        raise ValueError(f"{flag}: N must be a whole number in [1, 100], got {n_text!r}") from None
    if not 1 <= n <= 100:
        raise ValueError(f"{flag}: N must be in [1, 100], got {n}")
    return GridAxis(name, lo, hi, n)


@dataclasses.dataclass(frozen=True)
class CellJob:
    """What one worker flies: the scenario's knobs (all picklable) and the cell's gains."""

    scenario: str
    gains: dict[str, float]
    seeds: tuple[int, ...]
    model: VehicleModel | None
    base: ControllerSettings
    mocap: MocapNoise


def cell_scenario(
    *,
    scenario: str,
    gains: dict[str, float],
    base: ControllerSettings,
    model: VehicleModel | None,
    mocap: MocapNoise,
    seed: int,
    controller: ControllerName = "smc",
) -> Scenario:
    """The `gcs sim` run of ``scenario`` with ``gains`` over ``base`` (a sweep cell or an
    autotune candidate) flown by the built-in ``controller``: on ``model``, or on the
    autopilot plant when None."""
    settings = base.apply(gains)
    return Scenario(
        name=scenario,
        controller=controller,
        trajectory=build_trajectory(scenario, TrajectoryArgs()),
        gains=settings.gains,
        pid_gains=settings.pid_gains,
        options=settings.options,
        plant="autopilot" if model is None else "identified",
        model=model,
        mocap=mocap,
        seed=seed,
    )


def fly_cell(job: CellJob) -> tuple[dict[str, float], float]:
    """Flies one cell for each seed; returns its mean figures and the simulated seconds."""
    sums = dict.fromkeys(METRICS, 0.0)
    sim_s = 0.0
    for seed in job.seeds:
        s = simulate(
            cell_scenario(
                scenario=job.scenario,
                gains=job.gains,
                base=job.base,
                model=job.model,
                mocap=job.mocap,
                seed=seed,
            )
        ).summary()
        row = figures(s)
        for k in METRICS:
            sums[k] += row[k]
        sim_s += s["sim_seconds"]
    count = len(job.seeds)
    if count == 1:
        return sums, sim_s
    return {name: v / count for name, v in sums.items()}, sim_s


def figures(s: dict[str, Any]) -> dict[str, float]:
    """The figures of :data:`METRICS` from a ``gcs sim`` summary (mm, °/tick, °)."""
    return {
        "rmse_x_mm": s["rmse_mm"]["x"],
        "rmse_y_mm": s["rmse_mm"]["y"],
        "rmse_z_mm": s["rmse_mm"]["z"],
        "chatter_deg_per_tick": s["chatter_deg_per_tick"],
        "max_tilt_deg": s["max_tilt_cmd_deg"],
    }


@dataclasses.dataclass(frozen=True)
class BatchJob:
    """What one worker flies in one compiled call: (gains, seed) runs of one scenario."""

    scenario: str
    runs: tuple[tuple[dict[str, float], int], ...]
    model: VehicleModel | None
    base: ControllerSettings
    mocap: MocapNoise


def fly_batch(job: BatchJob) -> list[tuple[dict[str, float], float]]:
    """Flies every run of ``job`` in one batch; returns each run's figures and simulated
    seconds, in order (each equal to :func:`fly_cell` of that run alone)."""
    scenarios = [
        cell_scenario(
            scenario=job.scenario,
            gains=gains,
            base=job.base,
            model=job.model,
            mocap=job.mocap,
            seed=seed,
        )
        for gains, seed in job.runs
    ]
    flown = simulate_batch(scenarios)
    out = []
    for i in range(len(scenarios)):
        s = flown.summary(i)
        out.append((figures(s), float(s["sim_seconds"])))
    return out


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """A flown grid: one row per cell (x-major), and the throughput."""

    x: GridAxis
    y: GridAxis
    rows: list[dict[str, float]]
    sim_seconds: float
    wall_seconds: float
    workers: int
    engine: SweepEngine = "cell"
    batch_size: int = 1
    note: str | None = None

    @property
    def vehicle_seconds_per_second(self) -> float:
        return self.sim_seconds / max(self.wall_seconds, 1e-9)

    def best(self) -> dict[str, float]:
        """The cell with the least horizontal RMSE, √(x² + y²), among those with chatter
        ≤ 1 °/tick (all cells if none)."""
        calm = [r for r in self.rows if r["chatter_deg_per_tick"] <= 1.0] or self.rows
        return min(calm, key=lambda r: math.hypot(r["rmse_x_mm"], r["rmse_y_mm"]))


def run_sweep(
    *,
    x: GridAxis,
    y: GridAxis,
    scenario: str,
    model: VehicleModel | None = None,
    seed: int = 0,
    seeds: int = 1,
    base: ControllerSettings | None = None,
    mocap: MocapNoise | None = None,
    workers: int | None = None,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[float], None] | None = None,
    engine: SweepEngine | None = None,
    batch_size: int | None = None,
) -> SweepResult:
    """Flies every cell of the grid ``x`` × ``y`` (on ``executor``; by default on
    ``workers`` local threads for the batched engine, processes for the cell engine;
    ``workers`` defaults to all cores).

    Args:
        engine: ``batch`` flies many runs per compiled call (the default when the
            scenario allows it), ``cell`` one ``simulate`` per cell.
        batch_size: Runs per compiled call (default: four batches per worker, of at
            least 16 runs when there are enough, at most :data:`MAX_BATCH`).
    """
    if x.name == y.name:
        raise ValueError(f"--x and --y must sweep two different gains, got {x.name} twice")
    if x.n * y.n > MAX_CELLS:
        raise ValueError(f"a sweep holds at most {MAX_CELLS} cells, got {x.n} x {y.n}")
    if scenario not in SWEEP_SCENARIOS:
        names = ", ".join(SWEEP_SCENARIOS)
        raise ValueError(f"--scenario must be one of {names}, got {scenario!r}")
    if batch_size is not None and not 1 <= batch_size <= MAX_BATCH:
        raise ValueError(f"batch size must be in [1, {MAX_BATCH}], got {batch_size}")
    base = base or ControllerSettings()
    mocap = mocap or MocapNoise()
    seed_list = tuple(range(seed, seed + seeds))
    jobs = [
        CellJob(scenario, {x.name: xv, y.name: yv}, seed_list, model, base, mocap)
        for xv in x.values
        for yv in y.values
    ]
    for job in jobs:  # a bad combination fails here, in one line, not in a worker
        job.base.apply(job.gains)
    note = None
    refusal = batch_refusal(
        cell_scenario(
            scenario=scenario, gains=jobs[0].gains, base=base, model=model, mocap=mocap, seed=seed
        )
    )
    if engine is None:
        engine = "cell" if refusal else "batch"
        if refusal:
            note = f"one run per cell, not batched: {refusal}"
    elif engine == "batch" and refusal:
        raise ValueError(f"engine batch: {refusal}")
    n_workers = workers or os.cpu_count() or 1
    start = time.perf_counter()
    own = executor is None
    pool = executor or (
        concurrent.futures.ThreadPoolExecutor(max_workers=n_workers)
        if engine == "batch"
        else concurrent.futures.ProcessPoolExecutor(max_workers=n_workers)
    )
    try:
        if engine == "batch":
            results, size = _fly_batched(pool, jobs, n_workers, batch_size, progress)
        else:
            results, size = _fly_cells(pool, jobs, progress), 1
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    wall = time.perf_counter() - start
    rows = [
        {x.name: job.gains[x.name], y.name: job.gains[y.name], **figs}
        for job, (figs, _) in zip(jobs, results, strict=True)
    ]
    sim_s = sum(s for _, s in results)
    return SweepResult(x, y, rows, sim_s, wall, n_workers, engine, size, note)


def _fly_cells(
    pool: concurrent.futures.Executor,
    jobs: list[CellJob],
    progress: Callable[[float], None] | None,
) -> list[tuple[dict[str, float], float]]:
    futures = [pool.submit(fly_cell, job) for job in jobs]
    for done, _ in enumerate(concurrent.futures.as_completed(futures), 1):
        if progress is not None:
            progress(done / len(futures))
    return [f.result() for f in futures]


def _fly_batched(
    pool: concurrent.futures.Executor,
    jobs: list[CellJob],
    workers: int,
    batch_size: int | None,
    progress: Callable[[float], None] | None,
) -> tuple[list[tuple[dict[str, float], float]], int]:
    """Every (cell, seed) run in batches; each cell's figures summed over its seeds in
    seed order, then averaged, as :func:`fly_cell` does."""
    runs = [(job.gains, s) for job in jobs for s in job.seeds]
    # Four batches a worker keep the progress bar moving and the cores even; at least 16
    # runs a batch (when there are enough to keep every worker busy) keep the per-batch
    # cost (the reference, the pool's round trip) small.
    share = math.ceil(len(runs) / workers)
    size = batch_size or min(MAX_BATCH, max(math.ceil(share / 4), min(16, share)))
    j0 = jobs[0]
    batches = [
        BatchJob(j0.scenario, tuple(runs[i : i + size]), j0.model, j0.base, j0.mocap)
        for i in range(0, len(runs), size)
    ]
    futures = [pool.submit(fly_batch, b) for b in batches]
    flown = 0
    for future in concurrent.futures.as_completed(futures):
        flown += len(future.result())
        if progress is not None:
            progress(flown / len(runs))
    per_run = [r for f in futures for r in f.result()]
    out = []
    for c, job in enumerate(jobs):
        count = len(job.seeds)
        sums = dict.fromkeys(METRICS, 0.0)
        sim_s = 0.0
        for figures, seconds in per_run[c * count : (c + 1) * count]:
            for k in METRICS:
                sums[k] += figures[k]
            sim_s += seconds
        out.append((sums if count == 1 else {k: v / count for k, v in sums.items()}, sim_s))
    return out, size


def write_csv(result: SweepResult, path: Path) -> None:
    """One row per cell: the two gains, then :data:`METRICS` (full float precision)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([result.x.name, result.y.name, *METRICS])
        for r in result.rows:
            names = (result.x.name, result.y.name, *METRICS)
            w.writerow([repr(r[name]) for name in names])


def write_png(result: SweepResult, path: Path, *, current: dict[str, float] | None = None) -> None:
    """Heatmaps of each metric over the grid, the best cell (○) and the current gains (×).

    Raises:
        ImportError: matplotlib is missing (the ``plot`` extra).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    xs, ys = result.x.values, result.y.values
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 3.8))
    best = result.best()
    for ax, metric in zip(axes, METRICS, strict=True):
        grid = np.array([r[metric] for r in result.rows]).reshape(len(xs), len(ys)).T
        mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax)
        ax.plot(best[result.x.name], best[result.y.name], "o", mfc="none", mec="red", ms=12)
        if current is not None:
            ax.plot(current[result.x.name], current[result.y.name], "x", color="white", ms=10)
        ax.set_title(metric)
        ax.set_xlabel(result.x.name)
        ax.set_ylabel(result.y.name)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def format_sweep(result: SweepResult) -> str:
    """The summary ``gcs tune sweep`` prints."""
    best = result.best()
    x, y = result.x.name, result.y.name
    return "\n".join(
        [
            f"{len(result.rows)} cells ({result.x.n} x {result.y.n}), "
            f"{result.sim_seconds:.0f} vehicle-s in {result.wall_seconds:.1f} s on "
            f"{result.workers} workers: {result.vehicle_seconds_per_second:.0f} "
            "vehicle-seconds per wall second "
            + (
                f"(batched, {result.batch_size} runs per compiled call)"
                if result.engine == "batch"
                else "(one run per cell)"
            ),
            f"best (least RMSE x,y with chatter <= 1 deg/tick): {x} {best[x]:g}, {y} {best[y]:g}: "
            f"RMSE x/y/z {best['rmse_x_mm']:.2f} / {best['rmse_y_mm']:.2f} / "
            f"{best['rmse_z_mm']:.2f} mm, chatter {best['chatter_deg_per_tick']:.3f} deg/tick, "
            f"max tilt {best['max_tilt_deg']:.2f} deg",
        ]
    )
