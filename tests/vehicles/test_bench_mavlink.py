"""``gcs bench mavlink`` end to end (three processes, one lap): it measures what it says."""

from __future__ import annotations

import pytest

from gcs.bench.mavlink import bench_mavlink, format_mavlink


@pytest.mark.slow
def test_bench_mavlink_one_lap() -> None:
    # slack for a loaded machine
    f = bench_mavlink(laps=1, mocap_hold_s=0.25, flood_s=4.0, forward_s=3.0)
    assert f["ticks_matched"] > 1000
    lat = f["latency_ms"]
    assert 0.0 < lat["p50"] <= lat["p99"] <= lat["max"]
    # The target (p99 <= 1 ms) is the benchmark's to show on a quiet machine; here, with
    # three processes on two shared cores, only that the path is not broken.
    assert lat["p50"] < 5.0 and lat["p99"] < 50.0
    assert f["mavlink"]["samples"] > 500 and f["sim"]["samples"] > 500
    assert 0.7 < f["rmse_ratio"] < 1.5
    flood, base = f["flood"]["flood"], f["flood"]["baseline"]
    assert flood["pps_sent"] > 5000 and base["pps_sent"] == 0
    # The pin drops the garbage unread (the flooder sends from its own port); every
    # datagram that reached the socket is counted, and the vehicle still hovers.
    assert flood["dropped_foreign_address"] > 0.8 * flood["pps_sent"] * 4.0
    if flood["state_before"] == "HOVER" and not base["faults"]:  # a quiet enough machine
        assert flood["state_after"] == "HOVER", flood
    assert flood["setpoints_per_s"]["median"] > 60  # 120 on a quiet machine; here, alive
    fw = f["forward"]
    assert fw["qgc_received"].get("HEARTBEAT", 0) >= 2  # relayed only while not paused
    assert fw["qgc_received"].get("ATTITUDE", 0) > 100 and fw["relayed_per_s"] > 100
    assert fw["dropped_from_qgc"] >= 2  # its mode changes, while we fly
    for name in ("paused", "forward", "pass_guard"):
        assert (
            fw[name]["ticks"] > 100 and 0 < fw[name]["tick_ms"]["p50"] <= fw[name]["tick_ms"]["p99"]
        )
    where = fw["where"]  # the forwarder's passes, and the ticks they overlapped
    assert where["pass_ms"]["n"] > 0 and 0 < where["pass_ms"]["p50"] <= where["pass_ms"]["p99"]
    ticks = where["ticks_overlapped"]["n"] + where["ticks_clear"]["n"]
    assert ticks == fw["forward"]["ticks"]
    assert fw["enqueue_us_per_frame"] > 0 and fw["forwarder_us_per_frame"] > 0
    text = format_mavlink(f)
    assert "SET_ATTITUDE_TARGET on the wire" in text and "ratio" in text
    assert "ticks one overlapped" in text
    assert "garbage datagrams/s" in text and "load" in text
    assert "the overlaps' cost to the tick p99" in text and "guard before each pass only" in text
    assert where["overlap_cost_p99_ms"] >= -1.0  # a quantile of more ticks may sit lower
