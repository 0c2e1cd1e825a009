"""``gcs bench mavlink`` end to end (three processes, one lap): it measures what it says."""

from __future__ import annotations

import pytest

from gcs.bench.mavlink import bench_mavlink, format_mavlink


@pytest.mark.slow
def test_bench_mavlink_one_lap() -> None:
    f = bench_mavlink(laps=1, mocap_hold_s=0.25)  # slack for a loaded machine
    assert f["ticks_matched"] > 1000
    lat = f["latency_ms"]
    assert 0.0 < lat["p50"] <= lat["p99"] <= lat["max"]
    # The target (p99 <= 1 ms) is the benchmark's to show on a quiet machine; here, with
    # three processes on two shared cores, only that the path is not broken.
    assert lat["p50"] < 5.0 and lat["p99"] < 50.0
    assert f["mavlink"]["samples"] > 500 and f["sim"]["samples"] > 500
    assert 0.7 < f["rmse_ratio"] < 1.5
    text = format_mavlink(f)
    assert "SET_ATTITUDE_TARGET on the wire" in text and "ratio" in text
