"""``gcs bench predict``: how honest the tuning view's prediction is, and how fast.

Each of N staged changes is a random gain set (λx, λy, σx, σy, ε). A circle (r 0.5 m,
T 10 s, the default noisy mocap, its own seed) is flown with Table I's gains for a random
5–15 s, then the change is applied and the same run goes on with it for the horizon: that
is what *flew*. At the tick of the change the prediction starts as the UI starts it: from
the telemetry's estimated poses up to that tick (:func:`start_from_poses`: the last pose,
and rates from a fit to the last 0.2 s), with noise it cannot know (another seed). What *flew*
and what was *predicted* are then compared per axis: |predicted − flew| / flew of the
RMSE x and y.

Three more predictors run on the same changes, to show where a prediction's error comes
from: one started from the estimator's own velocity (low-pass filtered, so late); one
from the true state and the estimator's memory, with other noise (the noise's share);
and one with the future noise too (exact: the check that the comparison is fair, 0 %).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from gcs.core.estimator import MocapNoise
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle
from gcs.sim.predict import PredictStart, predict, predict_one, start_from_poses
from gcs.sim.runner import Scenario

__all__ = ["RANGES", "bench_predict", "format_predict"]

_RATE = 120.0
RANGES: dict[str, tuple[float, float]] = {
    "lambda_x": (1.0, 8.0),
    "lambda_y": (1.0, 8.0),
    "sigma_x": (0.0, 5.0),
    "sigma_y": (0.0, 5.0),
    "epsilon": (0.03, 0.5),
}


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))] if s else math.nan


def _rel(predicted: dict[str, float], flew: dict[str, float]) -> list[float]:
    return [abs(predicted[k] - flew[k]) / flew[k] * 100.0 for k in ("rmse_x_mm", "rmse_y_mm")]


def bench_predict(*, changes: int = 20, horizon_s: float = 10.0, seed: int = 0) -> dict[str, Any]:
    """Flies ``changes`` random staged changes and their predictions (see the module).

    Returns:
        Per predictor, the relative RMSE error (%) median, p90 and max over both axes of
        every change; the time of one two-gain-set prediction (ms) median and p99; and
        each change's gains and figures.
    """
    rng = np.random.default_rng(seed)
    mocap = MocapNoise()
    rel: dict[str, list[float]] = {"ui": [], "filtered": [], "truth": [], "exact": []}
    took_ms: list[float] = []
    rows: list[dict[str, Any]] = []
    for i in range(changes):
        scenario = Scenario(
            name="circle", trajectory=Circle(laps=1000), mocap=mocap, seed=seed * 1000 + i
        )
        staged = dataclasses.replace(
            SlidingModeGains(), **{k: float(rng.uniform(*r)) for k, r in RANGES.items()}
        )
        before_s = float(rng.uniform(5.0, 15.0))
        k = round(before_s * _RATE)
        flown_before = predict_one(
            scenario,
            start=PredictStart(t=0.0, state=scenario.trajectory.initial_state()),
            horizon_s=k / _RATE,
        )
        t_change = (k + 1) / _RATE  # the first tick flown with the staged gains
        flew = predict_one(
            scenario,
            start=PredictStart(
                t=t_change,
                state=flown_before.final_state,
                memory=flown_before.final_memory,
                noise_tick=k + 1,
            ),
            horizon_s=horizon_s,
            gains=staged,
        ).figures()
        # What the UI has at that moment: the telemetry rows' estimated poses up to it.
        est = flown_before.estimate
        times = np.arange(est.shape[0]) / _RATE
        poses = est[:, [0, 1, 2, 6, 7, 8]]
        start_ui = start_from_poses(times, poses, t_ref=k / _RATE)
        other_noise = dataclasses.replace(scenario, seed=scenario.seed + 10_000_000)
        t0 = time.perf_counter()
        both = predict(
            other_noise,
            start=start_ui,
            horizon_s=horizon_s,
            gains={"flying": SlidingModeGains(), "staged": staged},
        )
        took_ms.append((time.perf_counter() - t0) * 1e3)
        ui = both["staged"].figures()
        truth_start = PredictStart(
            t=t_change, state=flown_before.final_state, memory=flown_before.final_memory
        )
        truth = predict_one(
            other_noise, start=truth_start, horizon_s=horizon_s, gains=staged
        ).figures()
        exact = predict_one(
            scenario,
            start=dataclasses.replace(truth_start, noise_tick=k + 1),
            horizon_s=horizon_s,
            gains=staged,
        ).figures()
        # The alternative: the estimator's own (filtered, lagging) velocity, no rates.
        seen = est[-1].copy()
        seen[9:12] = 0.0
        filtered = predict_one(
            other_noise, start=PredictStart(t=k / _RATE, state=seen),
            horizon_s=horizon_s, gains=staged,
        ).figures()  # fmt: skip
        rel["filtered"] += _rel(filtered, flew)
        rel["ui"] += _rel(ui, flew)
        rel["truth"] += _rel(truth, flew)
        rel["exact"] += _rel(exact, flew)
        rows.append(
            {
                "gains": {n: getattr(staged, n) for n in RANGES},
                "changed_at_s": t_change,
                "flew": flew,
                "predicted": ui,
                "flying_predicted": both["flying"].figures(),
            }
        )
    summary = {
        name: {
            "median_pct": float(np.median(v)),
            "p90_pct": _pct(v, 0.9),
            "max_pct": max(v),
            "within_15_pct": sum(1 for x in v if x <= 15.0) / len(v),
        }
        for name, v in rel.items()
    }
    return {
        "changes": changes,
        "horizon_s": horizon_s,
        "relative_rmse_error": summary,
        "prediction_ms": {"median": float(np.median(took_ms)), "p99": _pct(took_ms, 0.99)},
        "target_pct": 15.0,
        "target_ms": 200.0,
        "rows": rows,
    }


def format_predict(figures: dict[str, Any]) -> str:
    """The benchmark's figures as text."""
    n, h = figures["changes"], figures["horizon_s"]
    lines = [
        f"predicted against flown RMSE x and y, {n} random staged changes, {h:g} s each "
        "(circle r 0.5 m, T 10 s, noisy mocap; sim plant)",
        "  |predicted - flew| / flew, %      median    p90    max   within 15 %",
    ]
    labels = {
        "ui": "from the telemetry (the UI)",
        "filtered": "the same, estimator's velocity",
        "truth": "from the true state, other noise",
        "exact": "true state and its noise (check)",
    }
    for name, label in labels.items():
        s = figures["relative_rmse_error"][name]
        lines.append(
            f"  {label:<33} {s['median_pct']:6.1f} {s['p90_pct']:6.1f} {s['max_pct']:6.1f}"
            f"   {s['within_15_pct'] * 100:5.0f} %"
        )
    ms = figures["prediction_ms"]
    lines.append(
        f"one prediction (flying and staged gains, {h:g} s each): median {ms['median']:.1f} ms, "
        f"p99 {ms['p99']:.1f} ms (target: shown within {figures['target_ms']:.0f} ms)"
    )
    lines.append("  flew / predicted RMSE x, y (mm) of each change:")
    for r in figures["rows"]:
        f, p = r["flew"], r["predicted"]
        g = r["gains"]
        lines.append(
            f"    λ {g['lambda_x']:.2f}/{g['lambda_y']:.2f} σ {g['sigma_x']:.2f}/{g['sigma_y']:.2f}"
            f" ε {g['epsilon']:.3f}: flew {f['rmse_x_mm']:6.1f} {f['rmse_y_mm']:6.1f}"
            f"  predicted {p['rmse_x_mm']:6.1f} {p['rmse_y_mm']:6.1f}"
        )
    return "\n".join(lines)
