"""Sweeps and autotune on a real Dask cluster (a LocalCluster over loopback TCP) give the
same cells as local processes, and a bad --dask says why in one line."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest

from gcs.cli import main

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
        host="127.0.0.1", dashboard_address=None,
    )  # fmt: skip
    try:
        yield str(cluster.scheduler_address)
    finally:
        cluster.close()


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> Any:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_a_sweep_on_dask_equals_the_local_one(
    scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "sweep", "--x", "lambda_x:1:4:2", "--y", "sigma_x:0.5:2:2",
            "--scenario", "hover", "--json"]  # fmt: skip
    local = _json(capsys, [*argv, "--workers", "1"])
    on_dask = _json(capsys, [*argv, "--dask", scheduler])
    assert on_dask["rows"] == local["rows"]  # bit for bit
    assert len(on_dask["rows"]) == 4


def test_autotune_on_dask_equals_the_local_one(
    scheduler: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["tune", "auto", "--scenario", "hover", "--robust", "0", "--seeds", "1",
            "--maxiter", "1", "--popsize", "1", "--json"]  # fmt: skip
    local = _json(capsys, [*argv, "--workers", "1"])
    on_dask = _json(capsys, [*argv, "--dask", scheduler])
    assert on_dask["gains"] == local["gains"] and on_dask["nominal"] == local["nominal"]


@pytest.mark.slow  # the scheduler's 10 s connect timeout
def test_an_unreachable_scheduler_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["tune", "sweep", "--x", "lambda_x:1:4:2", "--y", "sigma_x:0.5:2:2",
                 "--scenario", "hover", "--dask", "tcp://127.0.0.1:9"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "gcs: error: --dask 'tcp://127.0.0.1:9': cannot reach the scheduler"
    )
