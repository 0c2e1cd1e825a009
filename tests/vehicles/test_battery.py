"""The low-battery failsafe (:mod:`gcs.vehicles.battery`): hand-derived thresholds and
holds, a property, the emulator's draining pack, and arming refused on a low one (the link
against the emulator over loopback UDP)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.cli import main
from gcs.vehicles.battery import BatteryConfig, BatteryMonitor
from gcs.vehicles.emulator import EmulatorConfig, VehicleEmulator

S = 1_000_000_000  # ns


def _names(events: list) -> list[tuple[str, str]]:  # type: ignore[type-arg]
    return [(e.kind, e.name) for e in events]


def test_a_level_counts_after_its_hold_and_clears_after_as_long() -> None:
    m = BatteryMonitor(BatteryConfig(cells=3, warn_v=3.5, critical_v=3.3, hold_s=2.0))
    assert m.update(0, 11_100) == [] and m.level == "ok"  # 3.70 V a cell
    assert m.cell_v == pytest.approx(3.7)
    assert m.update(1 * S, 10_400) == []  # 3.467 V a cell: below 3.5, not for 2 s yet
    assert m.update(2 * S, 11_000) == []  # a sag under a climb's thrust, recovered
    assert m.update(3 * S, 10_400) == []
    assert _names(m.update(5 * S, 10_400)) == [("fault", "battery_low")]  # 2 s below
    assert m.level == "low" and m.arm_refusal() is not None
    assert m.update(6 * S, 9_800) == []  # 3.267 V a cell: below 3.3 from now
    events = m.update(8 * S, 9_800)
    assert _names(events) == [("fault", "battery_critical")] and m.level == "critical"
    assert "9.80 V (3.27 V a cell)" in events[0].detail and "land" in events[0].detail
    assert m.update(9 * S, 11_100) == []  # back above both (at rest)
    assert _names(m.update(11 * S, 11_100)) == [
        ("clear", "battery_low"),
        ("clear", "battery_critical"),
    ]
    assert m.level == "ok" and m.arm_refusal() is None


def test_no_voltage_is_no_verdict() -> None:
    m = BatteryMonitor(BatteryConfig())
    for mv in (None, 65535, 0):
        assert m.update(10 * S, mv) == []
    assert m.level == "unknown" and m.voltage_v is None and m.arm_refusal() is None


def test_arming_is_refused_below_the_warning_level_at_once() -> None:
    m = BatteryMonitor(BatteryConfig(cells=4, warn_v=3.6, critical_v=3.4))
    m.update(0, 14_200)  # 3.55 V a cell: no fault yet, but no arming
    line = m.arm_refusal()
    assert line is not None and "14.20 V (3.55 V a cell, 4 cells)" in line and "3.60" in line


@given(
    cells=st.integers(1, 6),
    cell_mv=st.lists(st.integers(3_501, 4_350), min_size=1, max_size=50),
)
def test_a_pack_above_the_warning_level_raises_nothing(cells: int, cell_mv: list[int]) -> None:
    m = BatteryMonitor(BatteryConfig(cells=cells))
    for k, mv in enumerate(cell_mv):
        assert m.update(k * S, mv * cells) == []
    assert m.level == "ok"


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [({"cells": 0}, "cells"), ({"critical_v": 3.6, "warn_v": 3.5}, "warn_v"),
     ({"hold_s": -1.0}, "hold_s")],
)  # fmt: skip
def test_bad_config_names_the_field(kwargs: dict[str, float], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        BatteryConfig(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["controller", "--vehicle", "a", "--plant", "mavlink", "--mavlink",
          "udpout:127.0.0.1:1", "--battery-warn", "3.2"], "--battery-warn"),
        (["controller", "--vehicle", "a", "--plant", "mavlink", "--mavlink",
          "udpout:127.0.0.1:1", "--battery-cells", "0"], "--battery-cells"),
        (["vehicle-emulator", "--listen", "udpin:127.0.0.1:1", "--battery-drain", "-1"],
         "--battery-drain"),
    ],
)  # fmt: skip
def test_bad_battery_flags_are_one_line(
    argv: list[str], word: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and word in err, err


def test_the_emulators_pack_drains_only_while_armed() -> None:
    emu = VehicleEmulator(
        EmulatorConfig(listen="udpin:127.0.0.1:0", battery_start_v=4.0, battery_drain_v_per_min=6.0)
    )
    try:
        assert emu.cell_v(0.0) == 4.0
        assert emu.cell_v(10.0) == 4.0  # disarmed: no drain
        emu.armed = True
        assert emu.cell_v(12.0) == pytest.approx(3.8)  # 0.1 V/s for 2 s
        emu.armed = False
        assert emu.cell_v(20.0) == pytest.approx(3.8)
        emu.armed = True
        assert emu.cell_v(100.0) == 3.0  # never below empty
    finally:
        emu.close()


def test_the_link_reads_the_pack_and_refuses_to_arm_on_a_low_one() -> None:
    from tests.vehicles.test_link import Bench, _arm_line

    bench = Bench(
        "ardupilot",
        emulator={"battery_start_v": 3.45, "battery_cells": 4},
        battery=BatteryConfig(cells=4),
    )
    try:
        assert bench.run(8.0, until=lambda: "battery" in _arm_line(bench.link)), _arm_line(
            bench.link
        )
        assert bench.link.battery_v() == pytest.approx(13.8)  # 4 x 3.45 V
        assert "13.80 V (3.45 V a cell" in _arm_line(bench.link)
    finally:
        bench.close()
