"""``gcs vehicle params``: the files parse back in each autopilot's format, hold what the
controller's preflight needs, and load onto a vehicle (the emulator over loopback UDP) the
way MAVProxy's ``param load`` does."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.vehicles import _mav
from gcs.vehicles._params import ParamSync
from gcs.vehicles.emulator import EmulatorConfig, VehicleEmulator
from gcs.vehicles.paramfile import format_qgc_params, parameter_set
from tests.vehicles.test_link import _port


def _read_qgc(text: str) -> list[tuple[int, int, str, float, int]]:
    """QGroundControl's loader: '#' lines skipped, five tab-separated fields a line."""
    rows = []
    for line in text.splitlines():
        if not line or line.startswith("#"):
            continue
        fields = line.split("\t")
        assert len(fields) == 5, line
        sysid, compid, name, value, ptype = fields
        rows.append((int(sysid), int(compid), name, float(value), int(ptype)))
    return rows


def _mavparm() -> object:
    _mav.mavutil()  # the dialect first, as every pymavlink user here
    from pymavlink import mavparm

    return mavparm.MAVParmDict()


def test_px4_params_parse_back_and_meet_the_preflight(tmp_path: Path) -> None:
    out = tmp_path / "hb1.params"
    assert main(["vehicle", "params", "--autopilot", "px4", "--out", str(out), "--sysid", "7"]) == 0
    rows = _read_qgc(out.read_text())
    got = {name: (value, ptype) for _, _, name, value, ptype in rows}
    assert {(s, c) for s, c, *_ in rows} == {(7, 1)}
    assert got["COM_RCL_EXCEPT"] == (4.0, _mav.MAV_PARAM_TYPE_INT32)
    assert got["COM_OF_LOSS_T"] == (1.0, _mav.MAV_PARAM_TYPE_REAL32)
    assert got["COM_OBL_RC_ACT"] == (4.0, _mav.MAV_PARAM_TYPE_INT32)  # Land
    for req in _mav.PX4.params:  # the code's own requirements, met by the file
        assert req.satisfied(got[req.name][0]), req.name
    assert "EKF2_EV_CTRL" not in got
    fused = _read_qgc(format_qgc_params(parameter_set("px4", fuse_mocap=True)))
    assert {r[2]: r[3] for r in fused}["EKF2_HGT_REF"] == 3.0  # vision height


def test_ardupilot_parm_loads_in_pymavlink(tmp_path: Path) -> None:
    out = tmp_path / "hb1.parm"
    argv = ["vehicle", "params", "--autopilot", "ardupilot", "--fuse-mocap", "--out", str(out)]
    assert main(argv) == 0
    parm = _mavparm()
    assert parm.load(str(out))  # type: ignore[attr-defined]
    assert parm["GUID_OPTIONS"] == 8.0  # type: ignore[index]
    assert parm["GUID_TIMEOUT"] == 0.5  # type: ignore[index]
    assert parm["EK3_SRC1_POSXY"] == 6.0  # type: ignore[index]
    for req in _mav.ARDUPILOT.params:
        assert req.satisfied(parm[req.name]), req.name  # type: ignore[index]
    assert set(parm) == {e.name for e in parameter_set("ardupilot", fuse_mocap=True)}  # type: ignore[arg-type]


def test_stdout_is_the_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vehicle", "params", "--autopilot", "ardupilot"]) == 0
    text = capsys.readouterr().out
    lines = [x for x in text.splitlines() if x and not x.startswith("#")]
    assert lines == ["GUID_OPTIONS 8", "GUID_TIMEOUT 0.5", "ARMING_CHECK 1", "ARMING_SKIPCHK 0"]


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["vehicle", "params"], "--autopilot"),
        (["vehicle", "params", "--autopilot", "betaflight"], "--autopilot"),
        (["vehicle", "params", "--autopilot", "px4", "--out", "x.parm"], ".params"),
        (["vehicle", "params", "--autopilot", "ardupilot", "--out", "/no/such/x.parm"], "--out"),
        (["vehicle", "params", "--autopilot", "px4", "--sysid", "0"], "--sysid"),
        (["vehicle"], "params"),
        (["vehicle", "fly"], "params"),
    ],
)
def test_bad_arguments_are_one_line(
    argv: list[str], word: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and word in err, err


@contextlib.contextmanager
def _vehicle(autopilot: str) -> Iterator[tuple[VehicleEmulator, object]]:
    port = _port()
    emu = VehicleEmulator(
        EmulatorConfig(listen=f"udpin:127.0.0.1:{port}", autopilot=autopilot)  # type: ignore[arg-type]
    )
    thread = threading.Thread(target=emu.run, kwargs={"duration": 20.0})
    thread.start()
    conn = _mav.mavutil().mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254)
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # the emulator answers who spoke
        conn.target_system, conn.target_component = 1, 1
        yield emu, conn
    finally:
        emu.stop()
        thread.join(5.0)
        conn.close()
        emu.close()


def _satisfied(emu: VehicleEmulator, requirements: tuple[_mav.ParamRequirement, ...]) -> bool:
    sync = ParamSync(requirements)
    sync.step(time.monotonic_ns(), emu.params)
    return sync.ok()


def test_the_files_load_onto_a_vehicle(tmp_path: Path) -> None:
    """MAVProxy's loader (pymavlink mavparm) sets the .parm on ArduPilot; QGC's PX4 upload
    (byte-wise INT32) sets the .params; the controller's own sync then finds them right."""
    parm = tmp_path / "ap.parm"
    assert main(["vehicle", "params", "--autopilot", "ardupilot", "--out", str(parm)]) == 0
    with _vehicle("ardupilot") as (emu, conn):
        assert not _satisfied(emu, _mav.ARDUPILOT.params)  # stock: 0 and 3 s
        # The emulator knows only GUID_*; an unknown name would wait out 3 retries.
        with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
            assert _mavparm().load(str(parm), "GUID_*", mav=conn, check=False)  # type: ignore[attr-defined]
        assert emu.params["GUID_OPTIONS"][0] == 8.0
        assert emu.params["GUID_TIMEOUT"][0] == 0.5
        assert _satisfied(emu, _mav.ARDUPILOT.params)

    params = tmp_path / "px4.params"
    assert main(["vehicle", "params", "--autopilot", "px4", "--out", str(params)]) == 0
    with _vehicle("px4") as (emu, conn):
        assert not _satisfied(emu, _mav.PX4.params)
        loader = _mavparm()
        with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):
            for _, _, name, value, ptype in _read_qgc(params.read_text()):
                assert loader.mavset(conn, name, value, parm_type=ptype), name  # type: ignore[attr-defined]
        assert emu.params["COM_RCL_EXCEPT"][0] == 4.0  # byte-wise, decoded right
        assert emu.params["COM_OBL_RC_ACT"][0] == 4.0
        assert _satisfied(emu, _mav.PX4.params)
