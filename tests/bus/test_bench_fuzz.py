"""The payloads of `gcs bench fuzz`: each is hostile, and the bus refuses every malformed one."""

from __future__ import annotations

import collections

import pytest

from gcs.bench.fuzz import bench_fuzz, format_fuzz, payloads
from gcs.bus import messages as m
from gcs.bus.keys import COMMAND_NAMES


def test_payloads_cover_every_command_and_kind_deterministically() -> None:
    items = payloads(1300, seed=3, giant=1)
    assert len(items) == 1300
    by = collections.Counter((p.name, p.kind) for p in items)
    assert {name for name, _ in by} == set(COMMAND_NAMES)
    assert sum(1 for p in items if p.kind == "giant" and len(p.data) > 32_000_000) == 1
    assert [p.data for p in payloads(200, seed=3)] == [p.data for p in payloads(200, seed=3)]


def test_every_malformed_payload_is_refused_by_the_bus_with_one_line() -> None:
    for p in payloads(2600, seed=1, giant=1):
        if p.kind == "semantic":
            continue  # well-formed: the flight logic refuses those (the benchmark checks)
        with pytest.raises(m.BadRequest) as info:
            m.decode_request(p.name, p.data)
        text = str(info.value)
        assert "\n" not in text and len(text) < 300, (p.name, p.kind, text)


@pytest.mark.slow
def test_bench_fuzz_against_a_real_controller() -> None:
    f = bench_fuzz(count=300, threads=4, giant=1)
    assert f["crashed"] is False
    assert f["answered"] == f["payloads"] == 300
    assert f["internal_error"] == 0 and f["accepted"] == 0 and f["timeout"] == 0
    assert f["flight_state_after"] == "HOVER"
    assert "hover drift" in format_fuzz(f)
