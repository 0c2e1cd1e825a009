"""``gcs bench core``: how fast the controller, the plant and the simulator run.

Figures are medians and 99th percentiles, not single timings: these machines are shared.
The same run measures the alternatives side by side: the compiled kernels called from
Python, the whole loop compiled, and the same source interpreted (``NUMBA_DISABLE_JIT=1``,
in a child process), which is what a straightforward pure-Python simulator costs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

__all__ = ["bench_core", "format_core"]


def _per_call_us(fn: Any, calls: int) -> dict[str, float]:
    """Median and p99 of single calls, µs, with the timer's own cost removed."""
    clock = time.perf_counter_ns
    overhead = np.empty(2000)
    for i in range(overhead.size):
        a = clock()
        overhead[i] = clock() - a
    base = float(np.median(overhead))
    samples = np.empty(calls)
    for i in range(calls):
        a = clock()
        fn()
        samples[i] = clock() - a
    samples = np.maximum(samples - base, 0.0) / 1e3
    return {"median_us": float(np.median(samples)), "p99_us": float(np.percentile(samples, 99))}


def _controller_figures(calls: int) -> dict[str, dict[str, float]]:
    from gcs.core.controller import KernelController

    est = np.zeros(12)
    est[0:3] = (0.51, 0.02, 0.99)
    est[3:6] = (0.01, 0.3, 0.0)
    ref = np.zeros(12)
    ref[0:3] = (0.5, 0.0, 1.0)
    ref[4] = 0.314
    out = {}
    for name in ("smc", "smc-pid", "pid", "smc-i", "stsmc", "smc-adaptive"):
        c = KernelController(name)
        c.step(est, ref)
        out[name] = _per_call_us(lambda c=c: c.step(est, ref), calls)
    return out


def _plugin_figures(calls: int) -> dict[str, dict[str, float]]:
    """The ``pd`` example plugin called bare, and through its guard (the checks on what it
    returns, the time budget, and the hang watch that can stop an endless call)."""
    from gcs.core.controller import KernelController
    from gcs.plugins import discover

    try:
        plugin = discover(entry_points=False).get("controller", "pd")
    except (KeyError, ValueError):
        return {}  # an installed copy without the checkout's plugins/ folder
    bare = plugin.instance()
    guarded = plugin.controller(fallback=KernelController("smc"))
    est = np.zeros(12)
    est[0:3] = (0.51, 0.02, 0.99)
    ref = np.zeros(12)
    ref[0:3] = (0.5, 0.0, 1.0)
    guarded.step(est, ref)
    return {
        "bare": _per_call_us(lambda: bare.step(est, ref), calls),
        "guarded": _per_call_us(lambda: guarded.step(est, ref), calls),
    }


def _plant_figures(calls: int) -> dict[str, dict[str, float]]:
    from gcs.sim.plant import SimPlant

    cmd = np.array([0.01, 0.02, 0.0, 4.9, 0.0])
    out = {}
    for model in ("autopilot", "identified", "full"):
        plant = SimPlant(model, ground=False)
        plant.reset(np.array([0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))
        plant.step(cmd, 1 / 120)
        out[model] = _per_call_us(lambda p=plant: p.step(cmd, 1 / 120), calls)
    return out


def _sim_speed(engine: str, repeats: int, duration: float | None = None) -> dict[str, float]:
    from gcs.core.trajectories import Circle
    from gcs.sim.runner import Scenario, simulate

    scenario = Scenario(name="circle", trajectory=Circle(), duration=duration)
    simulate(Scenario(name="warm", trajectory=Circle(), duration=1.0), engine=engine)  # type: ignore[arg-type]
    ratios = []
    for _ in range(repeats):
        r = simulate(scenario, engine=engine)  # type: ignore[arg-type]
        ratios.append(scenario.flight_time / r.wall_seconds)
    return {
        "median_x_real_time": float(np.median(ratios)),
        "min_x_real_time": float(np.min(ratios)),
        "sim_seconds": scenario.flight_time,
        "repeats": repeats,
    }


def _interpreted(quick: bool) -> dict[str, Any]:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    cmd = [sys.executable, "-m", "gcs.bench.core", "--interpreted-worker"]
    if quick:
        cmd.append("--quick")
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, check=False)
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr else "failed"}
    parsed: dict[str, Any] = json.loads(done.stdout)
    return parsed


def bench_core(*, quick: bool = False, interpreted: bool = True) -> dict[str, Any]:
    """Runs the core benchmark; returns the figures (see :func:`format_core`)."""
    calls = 2000 if quick else 20000
    figures: dict[str, Any] = {
        "controller_step": _controller_figures(calls),
        "plugin_step": _plugin_figures(calls),
        "plant_tick": _plant_figures(calls),
        "sim_circle": {
            "compiled_loop": _sim_speed("compiled", 3 if quick else 7),
            "python_loop": _sim_speed("python", 1 if quick else 3),
        },
    }
    figures["batch_kernel"] = _batch_kernel_speed(quick)
    figures["sweep"] = _sweep_speed(quick)
    figures["autotune"] = _autotune_speed(quick)
    if interpreted:
        figures["interpreted"] = _interpreted(quick)
    return figures


ROTORPY_BATCHED_VS_PER_S = 178.0
"""rotorpy's batched simulator, vehicle-seconds per wall second, measured on these machines."""


def _sweep_figures(results: list[Any]) -> dict[str, float]:
    rates = [r.vehicle_seconds_per_second for r in results]
    return {
        "median": float(np.median(rates)),
        "min": float(np.min(rates)),
        "max": float(np.max(rates)),
        "repeats": float(len(rates)),
        "cells": float(len(results[0].rows)),
        "vehicle_seconds": float(results[0].sim_seconds),
        "batch_size": float(results[0].batch_size),
    }


def _batch_kernel_speed(quick: bool) -> dict[str, float]:
    """The batched kernel in this process: vehicle-s per wall second of its compiled call
    on one thread and on a thread per core, beside the per-run compiled loop's figure of
    the same runs, interleaved in the same repeats."""
    from gcs.core.trajectories import Circle
    from gcs.sim.batch import simulate_batch
    from gcs.sim.runner import Scenario, simulate

    n = 4 if quick else 16
    threads = os.cpu_count() or 1
    cells = [Scenario(name="circle", trajectory=Circle(), seed=i) for i in range(n)]
    simulate_batch(cells[:1])
    batched, spread, single, batched_cpu, single_cpu = [], [], [], [], []
    for _ in range(3 if quick else 5):
        cpu = time.process_time()
        b = simulate_batch(cells)
        batched_cpu.append(b.sim_seconds / (time.process_time() - cpu))
        batched.append(b.sim_seconds / b.wall_seconds)
        t = simulate_batch(cells, threads=threads)
        spread.append(t.sim_seconds / t.wall_seconds)
        cpu = time.process_time()
        walls = [simulate(c).wall_seconds for c in cells]
        single_cpu.append(b.sim_seconds / (time.process_time() - cpu))
        single.append(b.sim_seconds / sum(walls))
    return {
        "batched_per_cpu_s_median": float(np.median(batched_cpu)),
        "per_run_per_cpu_s_median": float(np.median(single_cpu)),
        "runs": float(n),
        "threads": float(threads),
        "batched_median": float(np.median(batched)),
        "batched_min": float(np.min(batched)),
        "batched_max": float(np.max(batched)),
        "batched_threads_median": float(np.median(spread)),
        "batched_threads_min": float(np.min(spread)),
        "batched_threads_max": float(np.max(spread)),
        "per_run_median": float(np.median(single)),
        "per_run_min": float(np.min(single)),
        "per_run_max": float(np.max(single)),
    }


def _sweep_speed(quick: bool) -> dict[str, Any]:
    """``gcs tune sweep`` over the default circle (30 s a run), in the same run:
    vehicle-seconds per wall second batched on its default pool (a thread per core, in
    this process), batched and one run per cell on one warm process pool of every core
    (each worker has loaded the compiled kernels), and batched once from a cold process
    pool (process start and kernel loading included)."""
    import concurrent.futures

    from gcs.tune.sweep import SweepEngine, parse_axis, run_sweep

    workers = os.cpu_count() or 1
    repeats = 3 if quick else 5

    def grid(n: int, engine: SweepEngine, pool: concurrent.futures.Executor | None) -> Any:
        return run_sweep(
            x=parse_axis("--x", f"lambda_x:1:6:{n}"),
            y=parse_axis("--y", f"sigma_x:0.5:4:{n}"),
            scenario="circle",
            engine=engine,
            workers=workers,
            executor=pool,
        )

    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as cold_pool:
        cold = grid(4 if quick else 8, "batch", cold_pool)
    cold_wall = time.perf_counter() - start
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        for engine in ("batch", "cell"):  # load both paths' kernels in every worker
            run_sweep(
                x=parse_axis("--x", f"lambda_x:1:2:{2 * workers}"),
                y=parse_axis("--y", "sigma_x:1:1:1"),
                scenario="hover",
                engine=engine,
                workers=workers,
                batch_size=1,
                executor=pool,
            )
        batched = [grid(4 if quick else 8, "batch", pool) for _ in range(repeats)]
        threaded = [grid(4 if quick else 8, "batch", None) for _ in range(repeats)]
        per_cell = [grid(2 if quick else 4, "cell", pool) for _ in range(repeats)]
    return {
        "workers": float(workers),
        "batched_threads": _sweep_figures(threaded),
        "batched": _sweep_figures(batched),
        "per_cell": _sweep_figures(per_cell),
        "cold_batched": {
            "vehicle_seconds_per_second": cold.sim_seconds / cold_wall,
            "cells": float(len(cold.rows)),
            "batch_size": float(cold.batch_size),
        },
        "rotorpy_batched": ROTORPY_BATCHED_VS_PER_S,
        "target": 20000.0,
    }


def _autotune_speed(quick: bool) -> dict[str, float]:
    """``gcs tune auto`` on the circle (30 s a run, ±0.2, one seed: five plants a
    candidate), batched and one run per candidate, interleaved on one warm process pool
    of every core: wall seconds and runs per wall second, and whether both engines
    returned the same gains and figures (they must)."""
    import concurrent.futures

    from gcs.tune.auto import AutoEngine, autotune

    workers = os.cpu_count() or 1
    maxiter, popsize = (1, 1) if quick else (2, 3)
    engines: tuple[AutoEngine, ...] = ("batch", "run")
    walls: dict[str, list[float]] = {"batch": [], "run": []}
    results: dict[str, Any] = {}
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:

        def tune(engine: AutoEngine, maxiter: int, popsize: int) -> Any:
            return autotune(
                scenario="circle", robust=0.2, seeds=1, maxiter=maxiter, popsize=popsize,
                workers=workers, executor=pool, engine=engine,
            )  # fmt: skip

        for engine in engines:  # load both paths' kernels in every worker
            tune(engine, 1, 1)
        for _ in range(2 if quick else 3):
            for engine in engines:
                r = tune(engine, maxiter, popsize)
                walls[engine].append(r.wall_seconds)
                results[engine] = r
    b, r = results["batch"], results["run"]
    same = (b.gains, b.nominal, b.worst) == (r.gains, r.nominal, r.worst)
    return {
        "workers": float(workers),
        "runs": float(b.evaluations),
        "batched_wall_s_median": float(np.median(walls["batch"])),
        "per_run_wall_s_median": float(np.median(walls["run"])),
        "speedup": float(np.median(walls["run"]) / np.median(walls["batch"])),
        "repeats": float(len(walls["batch"])),
        "same_result": float(same),
    }


def format_core(f: dict[str, Any]) -> str:
    """The benchmark as a readable table."""
    lines = ["controller step (Python call into the compiled kernel), µs: median / p99"]
    for name, v in f["controller_step"].items():
        lines.append(f"  {name:<12} {v['median_us']:7.2f} / {v['p99_us']:7.2f}   (target ≤ 3)")
    lines.append("pd plugin step (plugins/pd.py, Python), µs: median / p99")
    for name, v in f["plugin_step"].items():
        lines.append(f"  {name:<12} {v['median_us']:7.2f} / {v['p99_us']:7.2f}   (tick 8333)")
    lines.append("plant tick (RK4, 10 sub-steps, Python call), µs: median / p99")
    for name, v in f["plant_tick"].items():
        lines.append(f"  {name:<12} {v['median_us']:7.2f} / {v['p99_us']:7.2f}")
    lines.append("default circle (smc, autopilot plant, 30 s), simulated s per wall s:")
    for name, v in f["sim_circle"].items():
        target = "   (target ≥ 1000x)" if name == "compiled_loop" else ""
        lines.append(
            f"  {name:<14} median {v['median_x_real_time']:8.0f}x  min "
            f"{v['min_x_real_time']:8.0f}x  over {v['repeats']} runs{target}"
        )
    bk = f.get("batch_kernel")
    if bk:
        lines.append(
            f"{bk['runs']:.0f} circle runs in one process, vehicle-s per wall s: "
            "median [min, max]; per CPU-s (less hit by other load): median"
        )
        rows = (
            ("batched", "one batched call", f"  per CPU-s {bk['batched_per_cpu_s_median']:.0f}"),
            ("batched_threads", f"same, {bk['threads']:.0f} threads", ""),
            ("per_run", "one loop per run", f"  per CPU-s {bk['per_run_per_cpu_s_median']:.0f}"),
        )
        for key, label, cpu in rows:
            lines.append(
                f"  {label:<17} {bk[key + '_median']:8.0f}  [{bk[key + '_min']:.0f}, "
                f"{bk[key + '_max']:.0f}]{cpu}"
            )
    sw = f.get("sweep")
    if sw:
        lines.append(
            f"gcs tune sweep, circle (30 s a run), vehicle-s per wall s on "
            f"{sw['workers']:.0f} workers: median [min, max] over repeats"
        )
        for name, label in (
            ("batched_threads", "batched, threads"),
            ("batched", "batched, processes"),
            ("per_cell", "per cell, processes"),
        ):
            v = sw[name]
            lines.append(
                f"  {label:<19} {v['median']:8.0f}  [{v['min']:.0f}, {v['max']:.0f}]  "
                f"{v['cells']:.0f} cells x {v['repeats']:.0f}, {v['batch_size']:.0f} runs "
                "per compiled call"
            )
        c = sw["cold_batched"]
        lines.append(
            f"  {'batched, cold pool':<19} {c['vehicle_seconds_per_second']:8.0f}  "
            f"(one sweep of {c['cells']:.0f} cells, process start and kernel loading included)"
        )
        lines.append(
            f"  rotorpy batched: {sw['rotorpy_batched']:.0f}; the issue's target {sw['target']:.0f}"
        )
    at = f.get("autotune")
    if at:
        lines.append(
            f"gcs tune auto, circle (30 s a run, +-0.2, 1 seed), {at['runs']:.0f} runs on "
            f"{at['workers']:.0f} processes, wall s median of {at['repeats']:.0f}:"
        )
        lines.append(
            f"  batched {at['batched_wall_s_median']:.2f} s, one run per candidate "
            f"{at['per_run_wall_s_median']:.2f} s: {at['speedup']:.1f}x; same gains and "
            f"figures: {'yes' if at['same_result'] else 'NO'}"
        )
    interp = f.get("interpreted")
    if interp:
        if "error" in interp:
            lines.append(f"interpreted (NUMBA_DISABLE_JIT=1): failed: {interp['error']}")
        else:
            lines.append("same code interpreted (NUMBA_DISABLE_JIT=1), for comparison:")
            lines.append(
                f"  smc step   {interp['controller_step_us']['median_us']:7.2f} µs median; "
                f"autopilot tick {interp['plant_tick_us']['median_us']:8.2f} µs median; "
                f"circle {interp['x_real_time']:6.1f}x real time"
            )
    return "\n".join(lines)


def _interpreted_worker(quick: bool) -> None:
    from gcs.core.controller import KernelController
    from gcs.core.trajectories import Circle
    from gcs.sim.plant import SimPlant
    from gcs.sim.runner import Scenario, simulate

    calls = 300 if quick else 3000
    c = KernelController("smc")
    est = np.zeros(12)
    est[2] = 0.99
    ref = np.zeros(12)
    ref[2] = 1.0
    plant = SimPlant("autopilot", ground=False)
    plant.reset(np.array([0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))
    cmd = np.array([0.01, 0.02, 0.0, 4.9, 0.0])
    scenario = Scenario(name="circle", trajectory=Circle(), duration=1.0 if quick else 3.0)
    r = simulate(scenario, engine="compiled")
    print(
        json.dumps(
            {
                "controller_step_us": _per_call_us(lambda: c.step(est, ref), calls),
                "plant_tick_us": _per_call_us(lambda: plant.step(cmd, 1 / 120), calls // 10),
                "x_real_time": scenario.flight_time / r.wall_seconds,
            }
        )
    )


if __name__ == "__main__":
    if "--interpreted-worker" in sys.argv:
        _interpreted_worker("--quick" in sys.argv)
