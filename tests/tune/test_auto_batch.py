"""Autotune's batched evaluation equals its single `gcs sim` runs, bit for bit."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import json

import pytest

from gcs.cli import main
from gcs.core.estimator import MocapNoise
from gcs.core.settings import ControllerSettings
from gcs.core.vehicle_model import TABLE_I_MODEL
from gcs.tune.auto import _Task, autotune, corner_models, evaluate, evaluate_batch


def _tight_thrust() -> ControllerSettings:
    # A thrust band of ±2 % about hover: the noisy z loop's command touches both ends,
    # so the thrust-limit share is neither 0 nor 1 and a wrong figure would show.
    base = ControllerSettings()
    options = dataclasses.replace(base.options, thrust_min=0.98, thrust_max=1.02)
    return dataclasses.replace(base, options=options)


@pytest.mark.parametrize("model", [None, corner_models(TABLE_I_MODEL, 0.2)[3]])
def test_each_batched_candidate_equals_its_single_run(model: object) -> None:
    base = _tight_thrust()
    gains = [{}, {"lambda_x": 15.0, "sigma_x": 8.0, "epsilon": 0.02}, {"lambda_z": 20.0}]
    tasks = [
        _Task("step", g, base, model, seed, MocapNoise())  # type: ignore[arg-type]
        for g in gains
        for seed in (0, 7)
    ]
    batched = evaluate_batch(tasks)
    alone = [evaluate(t) for t in tasks]
    assert batched == alone  # every figure exactly, not approximately
    assert any(0.0 < run["at_thrust_limit"] < 1.0 for run in alone)
    assert any(run["at_tilt_limit"] > 0.0 for run in alone)


def test_the_batched_autotune_returns_what_single_runs_return() -> None:
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        kw = {"scenario": "step", "robust": 0.1, "seeds": 1, "maxiter": 1, "popsize": 1}
        runs = autotune(**kw, workers=2, executor=pool, engine="run")  # type: ignore[arg-type]
        batched = autotune(**kw, workers=2, executor=pool)  # type: ignore[arg-type]
    assert batched.engine == "batch" and runs.engine == "run"
    assert batched.gains == runs.gains
    assert batched.nominal == runs.nominal and batched.worst == runs.worst
    assert batched.evaluations == runs.evaluations


def test_the_engine_is_chosen_and_reported(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["tune", "auto", "--scenario", "hover", "--robust", "0", "--seeds", "1",
            "--maxiter", "1", "--popsize", "1", "--workers", "1", "--json"]  # fmt: skip
    out = {}
    for engine in ("run", "batch"):
        assert main([*argv, "--engine", engine]) == 0
        out[engine] = json.loads(capsys.readouterr().out)
    assert out["run"]["engine"] == "run" and out["batch"]["engine"] == "batch"
    assert out["run"]["gains"] == out["batch"]["gains"]
    assert out["run"]["worst"] == out["batch"]["worst"]
    assert main([*argv, "--engine", "gpu"]) == 2
    assert "--engine" in capsys.readouterr().err


def test_a_scenario_that_cannot_batch_falls_back_to_single_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # No built-in law or plant that autotune flies is refused today, so the refusal is
    # forced; the fallback must still fly, and say why.
    import gcs.tune.auto as auto

    monkeypatch.setattr(auto, "batch_refusal", lambda _s: "plant 'full' is not batched")
    kw = {"scenario": "hover", "robust": 0.0, "seeds": 1, "maxiter": 1, "popsize": 1}
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        got = autotune(**kw, executor=pool)  # type: ignore[arg-type]
        assert got.engine == "run"
        assert got.note == "one run per candidate, not batched: plant 'full' is not batched"
        with pytest.raises(ValueError, match=r"^engine batch: plant 'full' is not batched$"):
            autotune(**kw, executor=pool, engine="batch")  # type: ignore[arg-type]
