"""``gcs bench logs`` runs and reports its figures (a short smoke run; numbers vary)."""

from __future__ import annotations

import json

import pytest

from gcs.cli import main


@pytest.mark.slow
def test_bench_logs_quick_reports_cost_and_size(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "logs", "--quick", "--json", "--seconds", "2"]) == 0
    f = json.loads(capsys.readouterr().out)
    assert f["rounds"] == 1 and f["dropped"] == 0 and not f["failed"]
    assert 0.5 < f["mb_per_minute"] < 10.0  # ~2.2 MB per minute of 120 Hz flight
    assert 0.0 < f["recorder_hook_p50_us"] < 1000.0
    for key in ("added_cpu_pct_of_one_core", "added_tick_p99_ms", "added_tick_p50_ms"):
        assert isinstance(f[key], float)
