"""``gcs tune auto``: gains that minimise the worst-case tracking RMSE, by SciPy.

The objective of a gain set is the worst, over plants and seeds, of the larger of the x
and y RMSE (mm). The plants are the nominal model and, for ``--robust r``, the eq 13
coefficients (damping, stiffness, input of roll and pitch) scaled by 1 ± r in four
corners: all up, all down, and the two mixed ones (roll up with pitch down, and the
reverse). Constraints enter as penalties that dominate any RMSE: chatter over
1 °/tick, a tilt command at the limit, and a thrust command at its limit.

The optimiser is ``scipy.optimize.differential_evolution``: bounded, derivative-free
(the RMSE of a noisy closed loop is not smooth in the gains), and it evaluates each
generation through a ``map`` that a process pool provides, so all cores work.

A generation's runs fly batched (:func:`gcs.sim.batch.simulate_batch`) when the scenario
can be: every member and seed on one plant in a few compiled calls, one per worker. Each
batched run's figures are bit-equal to its single ``gcs sim`` run's, so the optimiser
takes the same steps and returns the same gains either way; only the wall time differs.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from gcs._cliutil import Parser, UsageError, finite_float, flag_range, whole
from gcs.core import metrics
from gcs.core.controller import ControllerName
from gcs.core.estimator import MocapNoise
from gcs.core.settings import ControllerSettings
from gcs.core.vehicle_model import TABLE_I_MODEL, VehicleModel
from gcs.sim.batch import batch_refusal, simulate_batch
from gcs.sim.runner import Scenario, simulate
from gcs.tune.sweep import SWEEP_SCENARIOS, cell_scenario, figures

__all__ = [
    "TUNED",
    "AutoEngine",
    "AutoResult",
    "auto_main",
    "autotune",
    "evaluate",
    "evaluate_batch",
]

AutoEngine = Literal["batch", "run"]
"""How a generation flies: batched kernels, or one ``gcs sim`` run each."""

TUNED: Final[dict[str, tuple[float, float]]] = {
    "lambda_x": (0.5, 15.0),
    "lambda_y": (0.5, 15.0),
    "sigma_x": (0.0, 8.0),
    "sigma_y": (0.0, 8.0),
    "epsilon": (0.02, 1.0),
}
"""The gains tuned and their search bounds (inside the bus's gain limits)."""
CHATTER_MAX: Final = 1.0  # deg/tick
PENALTY: Final = 1e4  # mm: any constraint broken costs more than any RMSE


@dataclasses.dataclass(frozen=True)
class _Task:
    scenario: str
    gains: dict[str, float]
    base: ControllerSettings
    model: VehicleModel | None  # None: the autopilot plant, as `gcs sim` flies it
    seed: int
    mocap: MocapNoise
    controller: ControllerName = "smc"


def _scenario(task: _Task) -> Scenario:
    return cell_scenario(
        scenario=task.scenario,
        gains=task.gains,
        base=task.base,
        model=task.model,
        mocap=task.mocap,
        seed=task.seed,
        controller=task.controller,
    )


def _limit_shares(scenario: Scenario, tilt_cmd: Any, u1: Any) -> dict[str, float]:
    """The share of the window's ticks whose tilt command (φd, θd in rad, (T, 2)) or
    thrust command (u1 in N, (T,)) sat at its limit."""
    opts = scenario.options
    weight = scenario.vehicle.hover_thrust
    tilt = np.degrees(np.maximum(np.abs(tilt_cmd[:, 0]), np.abs(tilt_cmd[:, 1])))
    at_tilt = float(np.mean(tilt >= opts.tilt_max_deg - 1e-6))
    at_thrust = float(
        np.mean((u1 <= opts.thrust_min * weight + 1e-9) | (u1 >= opts.thrust_max * weight - 1e-9))
    )
    return {"at_tilt_limit": at_tilt, "at_thrust_limit": at_thrust}


def evaluate(task: _Task) -> dict[str, float]:
    """One run's figures: RMSE per axis (mm), chatter, max tilt, and the share of ticks
    whose tilt or thrust command sat at its limit."""
    scenario = _scenario(task)
    result = simulate(scenario)
    cmd = result.command[result.window]
    return {**figures(result.summary()), **_limit_shares(scenario, cmd[:, 0:2], cmd[:, 3])}


def evaluate_batch(tasks: Sequence[_Task]) -> list[dict[str, float]]:
    """:func:`evaluate` of each task, bit-equal, flown in one batch (the tasks may differ
    only in gains and seed)."""
    scenarios = [_scenario(t) for t in tasks]
    flown = simulate_batch(scenarios)
    out = []
    for i, scenario in enumerate(scenarios):
        w = metrics.eval_window(flown.t.size, scenario.eval_from)
        shares = _limit_shares(scenario, flown.tilt_command[i, w], flown.thrust_command[i, w])
        out.append({**figures(flown.summary(i)), **shares})
    return out


def _cost(run: dict[str, float]) -> float:
    worst = max(run["rmse_x_mm"], run["rmse_y_mm"])
    if not math.isfinite(worst):
        return PENALTY * 10.0
    over = max(0.0, run["chatter_deg_per_tick"] - CHATTER_MAX)
    limits = run["at_tilt_limit"] + run["at_thrust_limit"]
    return worst + PENALTY * (over + limits) if over or limits else worst


def corner_models(nominal: VehicleModel, robust: float) -> list[VehicleModel]:
    """The nominal model and its four ±``robust`` corners of eq 13 (none when 0)."""
    if robust == 0.0:
        return [nominal]
    out = [nominal]
    for roll, pitch in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
        f: dict[str, float] = {}
        for axis, sign in (("roll", roll), ("pitch", pitch)):
            for term in ("damping", "stiffness", "input"):
                f[f"{axis}_{term}"] = 1.0 + sign * robust
        out.append(nominal.perturbed(f))
    return out


@dataclasses.dataclass(frozen=True)
class AutoResult:
    """The tuned gains and the figures they promise."""

    gains: dict[str, float]
    nominal: dict[str, float]
    worst: dict[str, float]
    evaluations: int
    wall_seconds: float
    message: str
    engine: AutoEngine = "run"
    note: str | None = None


def autotune(
    *,
    scenario: str,
    model: VehicleModel | None = None,
    robust: float = 0.2,
    seeds: int = 2,
    seed: int = 0,
    base: ControllerSettings | None = None,
    mocap: MocapNoise | None = None,
    maxiter: int = 8,
    popsize: int = 4,
    workers: int | None = None,
    rng_seed: int = 0,
    progress: Callable[[int, int, int], None] | None = None,
    controller: ControllerName = "smc",
    executor: concurrent.futures.Executor | None = None,
    engine: AutoEngine | None = None,
) -> AutoResult:
    """Minimises the worst-case max(RMSE x, RMSE y) over the corners and seeds, flying
    the built-in ``controller`` (its other gains and options from ``base``).

    ``progress`` is called after each generation with (generations flown, at most
    ``maxiter + 1``, runs so far); the optimiser may stop earlier when it converges.
    ``executor`` flies the runs (default: a pool of ``workers`` local processes), e.g. a
    Dask cluster's. ``engine`` None batches when the scenario can be batched and flies
    single runs otherwise (the result says which, and why in its ``note``); either
    engine gives the same result for the same seeds."""
    base = base or ControllerSettings()
    mocap = mocap or MocapNoise()
    names = list(TUNED)
    bounds = [TUNED[n] for n in names]
    plants: list[VehicleModel | None] = [model]  # as `gcs sim` flies it
    if robust > 0.0:
        plants += corner_models(model or TABLE_I_MODEL, robust)[1:]
    seed_list = list(range(seed, seed + seeds))
    refusals = {
        batch_refusal(
            cell_scenario(
                scenario=scenario, gains={}, base=base, model=p, mocap=mocap, seed=seed,
                controller=controller,
            )
        )
        for p in plants
    } - {None}  # fmt: skip
    refusal = "; ".join(sorted(str(r) for r in refusals)) or None
    note = None
    if engine is None:
        engine = "run" if refusal else "batch"
        if refusal:
            note = f"one run per candidate, not batched: {refusal}"
    elif engine == "batch" and refusal:
        raise ValueError(f"engine batch: {refusal}")
    start = time.perf_counter()
    n_workers = workers or os.cpu_count() or 1
    evaluations = 0
    generations = 0

    def tasks(x: Sequence[float]) -> list[_Task]:
        g = {n: float(v) for n, v in zip(names, x, strict=True)}
        return [
            _Task(scenario, g, base, p, s, mocap, controller) for p in plants for s in seed_list
        ]

    with contextlib.ExitStack() as stack:
        pool = executor or stack.enter_context(
            concurrent.futures.ProcessPoolExecutor(max_workers=n_workers)
        )

        def fly(flat: list[_Task]) -> list[dict[str, float]]:
            """Every task's figures, in order: one run each, or a few batches per plant
            (a batch's cells share the plant, so each plant's tasks split over workers)."""
            if engine == "run":
                return list(pool.map(evaluate, flat))
            jobs: list[list[int]] = []
            for p in range(len(plants)):
                mine = [i for i, t in enumerate(flat) if t.model is plants[p]]
                shares = np.array_split(np.arange(len(mine)), min(n_workers, len(mine)))
                jobs += [[mine[j] for j in share] for share in shares if share.size]
            flown = pool.map(evaluate_batch, [[flat[i] for i in job] for job in jobs])
            out: list[dict[str, float]] = [{} for _ in flat]
            for job, runs in zip(jobs, flown, strict=True):
                for i, run in zip(job, runs, strict=True):
                    out[i] = run
            return out

        def vector_cost(population: Any) -> Any:
            nonlocal evaluations, generations
            # vectorized=True hands the generation as (gains, members).
            pop = np.asarray(population).reshape(len(names), -1).T
            jobs = [tasks(member.tolist()) for member in pop]
            flat = [t for group in jobs for t in group]
            runs = fly(flat)
            evaluations += len(flat)
            generations += 1
            if progress is not None:
                progress(generations, maxiter + 1, evaluations)
            per = len(jobs[0])
            return np.array(
                [max(_cost(r) for r in runs[i * per : (i + 1) * per]) for i in range(len(jobs))]
            )

        from scipy import optimize

        start_gains = base.gains.as_dict()
        x0 = np.array(
            [min(max(start_gains[n], lo), hi) for n, (lo, hi) in zip(names, bounds, strict=True)]
        )
        sol = optimize.differential_evolution(
            vector_cost,
            bounds,
            x0=x0,
            maxiter=maxiter,
            popsize=popsize,
            seed=rng_seed,
            polish=False,
            vectorized=True,
            updating="deferred",
            tol=1e-3,
        )
        best = {n: float(v) for n, v in zip(names, sol.x, strict=True)}
        runs = fly(tasks(sol.x.tolist()))
    nominal = runs[0]  # the plant `gcs sim` flies, the first seed
    worst = max(runs, key=_cost)
    return AutoResult(
        gains=best,
        nominal=nominal,
        worst=worst,
        evaluations=evaluations,
        wall_seconds=time.perf_counter() - start,
        message=str(sol.message),
        engine=engine,
        note=note,
    )


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string is a JSON string
    return repr(float(value))  # type: ignore[arg-type]


def preset_toml(
    result: AutoResult,
    *,
    command: str,
    robust: float,
    seeds: Sequence[int],
    base: ControllerSettings | None = None,
    controller: str = "smc",
) -> str:
    """A gain preset for ``gcs sim --gains FILE`` with the promised figures as comments:
    the tuned gains over every gain and option of ``base`` that is not the default, so
    the file alone (with ``--controller``) flies what was tuned."""
    base = base or ControllerSettings()
    default = ControllerSettings()

    def figures(f: dict[str, float]) -> str:
        return (
            f"RMSE x {f['rmse_x_mm']:.3f} / y {f['rmse_y_mm']:.3f} / z {f['rmse_z_mm']:.3f} mm, "
            f"chatter {f['chatter_deg_per_tick']:.3f} deg/tick, "
            f"max tilt {f['max_tilt_deg']:.2f} deg"
        )

    fly = "" if controller == "smc" else f" --controller {controller}"
    lines = [
        f"# Gains from `{command}`.",
        f"# Fly it: gcs sim SCENARIO{fly} --gains THIS (and the --model it was tuned on).",
        f"# Predicted nominal (--seed {seeds[0]}): " + figures(result.nominal),
        f"# Predicted worst case (eq 13 at +-{robust:g}, seeds {seeds[0]}..{seeds[-1]}): "
        + figures(result.worst),
        "[gains]",
    ]
    gains = {
        k: v for k, v in base.gains.as_dict().items() if v != default.gains.as_dict()[k]
    } | result.gains
    lines += [f"{k} = {_toml_value(v)}" for k, v in gains.items()]
    pid = {k: v for k, v in base.pid_gains.as_dict().items() if v != default.pid_gains.as_dict()[k]}
    if pid:
        lines += ["", "[pid_gains]", *(f"{k} = {_toml_value(v)}" for k, v in pid.items())]
    options = {
        f.name: getattr(base.options, f.name)
        for f in dataclasses.fields(base.options)
        if getattr(base.options, f.name) != getattr(default.options, f.name)
    }
    if options:
        lines += ["", "[options]", *(f"{k} = {_toml_value(v)}" for k, v in options.items())]
    return "\n".join(lines) + "\n"


def _print_progress(done: int, total: int, runs: int) -> None:
    print(f"progress: {done} of {total} generations, {runs} runs", file=sys.stderr, flush=True)


def _broken(run: dict[str, float]) -> str:
    out = []
    if run["chatter_deg_per_tick"] > CHATTER_MAX:
        out.append(f"chatter {run['chatter_deg_per_tick']:.3f} > {CHATTER_MAX:g} deg/tick")
    if run["at_tilt_limit"] > 0.0:
        out.append(f"tilt command at its limit {100 * run['at_tilt_limit']:.1f} % of ticks")
    if run["at_thrust_limit"] > 0.0:
        out.append(f"thrust command at its limit {100 * run['at_thrust_limit']:.1f} % of ticks")
    return "; ".join(out)


def _parser() -> Parser:
    p = Parser(
        prog="gcs tune auto",
        description="Tune lambda_x,y, sigma_x,y and epsilon for the least worst-case RMSE.",
    )
    p.add_argument("--scenario", required=True, choices=SWEEP_SCENARIOS)
    p.add_argument(
        "--controller",
        default="smc",
        choices=("smc", "smc-i"),
        help="the sliding-mode law whose λ, σ and ε are tuned (default smc; smc-i adds "
        "the integral that holds an autopilot's trim)",
    )
    p.add_argument("--model", metavar="FILE.toml", help="vehicle model from `gcs identify`")
    p.add_argument("--robust", type=finite_float, default=0.2, help="eq 13 spread, [0, 0.5]")
    p.add_argument("--seeds", type=whole(1, 20), default=2, help="noise seeds [1, 20]")
    p.add_argument("--seed", type=whole(0, 2**63 - 1), default=0, help="first seed")
    p.add_argument("--maxiter", type=whole(1, 1000), default=8, help="generations [1, 1000]")
    p.add_argument("--popsize", type=whole(1, 50), default=4, help="population per gain [1, 50]")
    p.add_argument("--workers", type=whole(1, 256), default=None, help="processes (all cores)")
    p.add_argument(
        "--engine", choices=("batch", "run"), default=None,
        help="batch: each generation in batched kernels (the default when the scenario "
        "can be); run: one gcs sim run per candidate. Both give the same result",
    )  # fmt: skip
    p.add_argument(
        "--dask", metavar="ADDRESS",
        help="fly on a Dask cluster (tcp://HOST:8786; the dask extra) instead of local processes",
    )  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="fixed gain")
    p.add_argument("--gains", metavar="FILE.toml", help="base gains and options (the start)")
    p.add_argument("--out", metavar="FILE.toml", help="write the gain preset here")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--progress", action="store_true",
        help="one line on stderr per generation: 'progress: K of N generations, R runs'",
    )  # fmt: skip
    return p


def auto_main(argv: Sequence[str]) -> int:
    """``gcs tune auto --scenario NAME [--model FILE] [--robust 0.2] [--out FILE.toml]``."""
    import argparse

    from gcs._simargs import plant_from_args, settings_from_args

    args = _parser().parse_args(argv)
    flag_range("--robust", args.robust, 0.0, 0.5, "")
    _, model = plant_from_args(argparse.Namespace(plant=None, model=args.model))
    base = settings_from_args(args)
    from gcs.tune._executor import executor_for

    with executor_for(dask=args.dask, workers=args.workers) as (pool, _):
        try:
            result = _autotune_on(pool, args, model, base)
        except ValueError as exc:
            if not str(exc).startswith("engine batch:"):
                raise
            raise UsageError(f"--engine {exc}") from None
    return _report(result, args, argv, base)


def _autotune_on(pool: concurrent.futures.Executor, args: Any, model: Any, base: Any) -> AutoResult:
    return autotune(
        scenario=args.scenario,
        model=model,
        robust=args.robust,
        seeds=args.seeds,
        seed=args.seed,
        base=base,
        maxiter=args.maxiter,
        popsize=args.popsize,
        workers=args.workers,
        progress=_print_progress if args.progress else None,
        controller=args.controller,
        executor=pool,
        engine=args.engine,
    )


def _report(result: AutoResult, args: Any, argv: Sequence[str], base: Any) -> int:
    """Prints (and writes, with ``--out``) what ``gcs tune auto`` found."""
    seeds = list(range(args.seed, args.seed + args.seeds))
    if result.note:
        print(f"gcs: note: {result.note}", file=sys.stderr)
    broken = _broken(result.worst)
    if broken:
        print(f"gcs: warning: the worst case breaks a constraint: {broken}", file=sys.stderr)
    if args.out:
        command = "gcs tune auto " + " ".join(argv)
        text = preset_toml(
            result,
            command=command,
            robust=args.robust,
            seeds=seeds,
            base=base,
            controller=args.controller,
        )
        try:
            Path(args.out).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise UsageError(f"--out {args.out!r}: cannot write ({exc.strerror})") from None
    out = dataclasses.asdict(result)
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        g = ", ".join(f"{k} {v:.4g}" for k, v in result.gains.items())
        n, w = result.nominal, result.worst
        print(
            f"tuned in {result.evaluations} runs, {result.wall_seconds:.1f} s, "
            f"{'batched' if result.engine == 'batch' else 'one run per candidate'} "
            f"({result.message})\n"
            f"gains: {g}\n"
            f"nominal: RMSE x/y {n['rmse_x_mm']:.2f} / {n['rmse_y_mm']:.2f} mm, chatter "
            f"{n['chatter_deg_per_tick']:.3f} deg/tick\n"
            f"worst (+-{args.robust:g}, {len(seeds)} seeds): RMSE x/y {w['rmse_x_mm']:.2f} / "
            f"{w['rmse_y_mm']:.2f} mm, chatter {w['chatter_deg_per_tick']:.3f} deg/tick"
        )
    return 0
