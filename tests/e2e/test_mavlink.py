"""The MAVLink path end to end: ``gcs controller --plant mavlink`` and ``gcs vehicle-emulator``
as real child processes over real UDP on loopback, or the controller against a test socket
that plays the vehicle (stream checks and fuzzing)."""

from __future__ import annotations

import contextlib
import json
import os
import random
import select
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.bus.session import default_config, session_scope
from gcs.logs import read_log
from gcs.ui._bus import BusClient as UiBusClient
from gcs.vehicles import _mav
from tests.e2e.conftest import (
    REPO,
    BusClient,
    Vehicle,
    child_env,
    gcs_command,
    run_gcs,
    start_vehicle,
    stop_process,
)

# Every test here flies an emulated vehicle on the real clock: not in `make test-fast`.
pytestmark = pytest.mark.slow

HOVER_TIMEOUT_S = 25.0


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _emulator(port: int, log_dir: Path, *args: str) -> Iterator[subprocess.Popen[Any]]:
    log_dir.mkdir(parents=True, exist_ok=True)
    with (log_dir / f"emulator-{port}.err").open("wb") as err:
        proc = subprocess.Popen(
            gcs_command("vehicle-emulator", "--listen", f"udpin:127.0.0.1:{port}", *args),
            cwd=REPO,
            env=child_env(),
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        try:
            yield proc
        finally:
            stop_process(proc)


class _Relay:
    """Sits on the wire between controller and emulator (a thread: the test is not the
    one under time pressure) and keeps every SET_ATTITUDE_TARGET it forwards."""

    def __init__(self, emulator_port: int) -> None:
        self.port = _free_udp_port()
        self.targets: list[tuple[float, Any]] = []
        self._a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._a.bind(("127.0.0.1", self.port))
        self._b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._b.bind(("127.0.0.1", 0))
        self._to = ("127.0.0.1", emulator_port)
        self._stop = threading.Event()
        self._parser = _mavlink().MAVLink(None)
        self._parser.robust_parsing = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        back: Any = None
        for _ in range(10_000_000):
            if self._stop.is_set():
                return
            ready, _, _ = select.select([self._a, self._b], [], [], 0.1)
            for sock in ready:
                data, addr = sock.recvfrom(4096)
                if sock is self._a:
                    back = addr
                    self._b.sendto(data, self._to)
                    now = time.monotonic()
                    for m in _parse_all(self._parser, data):
                        if m.get_type() == "SET_ATTITUDE_TARGET":
                            self.targets.append((now, m))
                elif back is not None:
                    self._a.sendto(data, back)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._a.close()
        self._b.close()


@contextlib.contextmanager
def _flight(
    log_dir: Path,
    autopilot: str,
    *,
    emulator: tuple[str, ...] = (),
    controller: tuple[str, ...] = (),
    relays: list[_Relay] | None = None,
) -> Iterator[tuple[Vehicle, subprocess.Popen[Any]]]:
    """An emulator and a controller flying it, connected to a bus client (through a
    sniffing relay, appended to ``relays``, when that list is given)."""
    port = _free_udp_port()
    # The controller's takeoff does not wait for ArduPilot's 2.5 s spool-up yet (issue 11):
    # these flights fly an emulator without it; the spool-up has its own tests.
    spool = ("--spool-up", "0") if autopilot == "ardupilot" else ()
    with _emulator(port, log_dir, "--autopilot", autopilot, *spool, *emulator) as emu:
        relay = _Relay(port) if relays is not None else None
        if relay is not None and relays is not None:
            relays.append(relay)
        args = [
            "--plant", "mavlink", "--mavlink",
            f"udpout:127.0.0.1:{relay.port if relay is not None else port}",
            "--autopilot", autopilot, "--operator-timeout", "0", *controller,
        ]  # fmt: skip
        if "--mocap-hold" not in controller:
            # Two shared cores: a process can lose 50 ms now and then, which is the mocap
            # failsafe's real threshold; only the mocap test below flies with that default.
            args += ["--mocap-hold", "0.25"]
        gen = start_vehicle(f"mav-{autopilot}", args, log_dir)
        vehicle = next(gen)
        try:
            yield vehicle, emu
        finally:
            with contextlib.suppress(StopIteration):
                next(gen)
            if relay is not None:
                relay.close()


def _arm(bus: BusClient, timeout: float = 15.0) -> None:
    """Arms as soon as the controller allows it (link up, parameters confirmed, mocap fresh)."""
    deadline = time.monotonic() + timeout
    error = ""
    for _ in range(200):
        reply = bus.command("arm")
        if reply.ok:
            return
        error = reply.error or ""
        if time.monotonic() > deadline:
            break
        time.sleep(0.25)
    pytest.fail(f"arm refused for {timeout:g} s: {error}")


def _frames_euler(q: Any) -> tuple[float, float, float]:
    from gcs.core.frames import quat_to_euler

    return quat_to_euler(*q)


def _event_names(bus: BusClient) -> list[str]:
    return [e.name for e in bus.snapshot_events()]


def _wait_event(bus: BusClient, name: str, timeout: float, *, since: int = 0) -> Any:
    """The first ``name`` event at index ``since`` or later of the events received."""

    def first() -> Any:
        return next((e for e in list(bus.events)[since:] if e.name == name), None)

    found = bus.wait_for(first, timeout)
    assert found is not None, f"no {name} event within {timeout:g} s: {_event_names(bus)}"
    return found


def _hover(bus: BusClient) -> None:
    _arm(bus)
    _wait_event(bus, "vehicle_ready", 10.0)
    bus.ok("takeoff", {"height": 1.0})
    bus.wait_state("HOVER", HOVER_TIMEOUT_S)


def _hold_error_mm(bus: BusClient, seconds: float) -> np.ndarray:
    time.sleep(seconds)
    tel = [t for _, t in bus.snapshot_telemetry()[-round(seconds * 120) :]]
    err = np.array([np.subtract(t.state.pos, t.ref.pos) for t in tel])
    return np.sqrt((err**2).mean(axis=0)) * 1e3


def _a_late_pose(fault: Any, events: list[Any]) -> bool:
    """``fault`` is a ``mocap_stale`` whose level hold ended within 0.3 s."""
    if fault.name != "mocap_stale":
        return False
    return any(
        e.name == "failsafe_cleared"
        and e.data.get("from") == "mocap_hold"
        and 0.0 <= e.t - fault.t <= 0.3
        for e in events
    )


@pytest.mark.parametrize(
    ("autopilot", "mode", "sign", "controller"),
    [("px4", "OFFBOARD", "normal", "smc"), ("ardupilot", "GUIDED_NOGPS", "normal", "smc-pid"),
     ("px4", "OFFBOARD", "mirrored", "smc")],
)  # fmt: skip
def test_arm_mode_hover_and_land(
    autopilot: str, mode: str, sign: str, controller: str, log_dir: Path, tmp_path: Path
) -> None:
    flight_logs = tmp_path / "flight-logs"
    # smc-pid is the paper's hardware arrangement, smc its all-SMC future work.
    emulator = ("--mirrored",) if sign == "mirrored" else ()
    relays: list[_Relay] = []
    with _flight(
        log_dir,
        autopilot,
        emulator=emulator,
        controller=(
            "--attitude-sign",
            sign,
            "--controller",
            controller,
            "--log-dir",
            str(flight_logs),
        ),
        relays=relays,
    ) as (v, _):
        bus = v.bus
        st = bus.wait_status(lambda s: s.link_age_s is not None and s.link_age_s < 0.5, 10.0)
        assert st is not None and st.plant == "mavlink"
        _hover(bus)
        names = _event_names(bus)
        acks = [e.detail for e in bus.snapshot_events() if e.name == "command_ack"]
        # Mode first, then arming, each acknowledged (a loaded machine may add a retry, or
        # PX4 a refusal of OFFBOARD while it still counts the stream: both are retried).
        mode_ok = acks.index("DO_SET_MODE: ACCEPTED")
        arm_ok = acks.index("COMPONENT_ARM_DISARM: ACCEPTED")
        assert mode_ok < arm_ok, acks
        assert all(a.startswith("DO_SET_MODE") for a in acks[:mode_ok]), acks
        texts = [e.detail for e in bus.snapshot_events() if e.name == "statustext"]
        assert f"mode {mode}" in texts and "Armed" in texts
        assert names.index("vehicle_ready") < names.index("takeoff")
        # The takeoff (1 m at 0.75 m/s) ends about 55 mm low, on the sliding surface, and
        # that error decays with 1/λz ≈ 0.9 s: the hover is measured once it has settled.
        time.sleep(2.0)
        rms = _hold_error_mm(bus, 3.0)
        assert np.all(rms < 30.0), f"hover RMS error {rms} mm"
        # The stream on the wire, in hover: rate, mask, unit quaternion, thrust near hover.
        wire = relays[0].targets
        # Windowed by the controller's own send time: the relay's receive times bunch up
        # whenever its thread is held up; a skipped deadline (an overrun) sends nothing.
        end_ms = wire[-1][1].time_boot_ms
        last = [m for _, m in wire if m.time_boot_ms > end_ms - 2000]
        assert 200 <= len(last) <= 242, f"{len(last)} setpoints in 2 s"
        assert {m.type_mask for m in last} == {7}
        for m in last:
            assert np.dot(m.q, m.q) == pytest.approx(1.0, abs=1e-6)
            roll, pitch, _ = _frames_euler(m.q)
            assert abs(roll) < 0.1 and abs(pitch) < 0.1  # a hover is nearly level
            assert 0.4 < m.thrust < 0.6  # about the hover throttle, 0.5
        bus.ok("land")
        bus.wait_state("DISARMED", 20.0)
        _wait_event(bus, "vehicle_disarmed", 5.0)
        # The loop's own health faults report the machine (a loaded CI runner), change
        # nothing in flight and have their own tests; so does a pose that came late once
        # (the emulator is a process that a loaded runner can hold for > 50 ms: seen in a
        # fresh-clone run) when its hold ended within 0.3 s. Any other fault fails it.
        events = bus.snapshot_events()
        flight_faults = [
            e
            for e in events
            if e.kind == "fault"
            and e.name not in {"loop_stall", "loop_degraded"}
            and not _a_late_pose(e, events)
        ]
        assert not flight_faults, [
            (e.t, e.name, e.detail, e.data) for e in bus.snapshot_events() if e.kind == "fault"
        ]
    # The parameter the autopilot needs was set or confirmed before arming was accepted.
    # The controller may confirm it before this test's subscriber joins the bus, so the
    # order is read from the flight logs, which hold every event from the process start.
    need = "COM_RCL_EXCEPT" if autopilot == "px4" else "GUID_OPTIONS"
    logged = [e for f in sorted(flight_logs.glob("*.mcap")) for e in read_log(f).events()]
    logged.sort(key=lambda e: e.t)
    ok = next((i for i, e in enumerate(logged) if e.name == "param_ok" and need in e.detail), None)
    arm = next((i for i, e in enumerate(logged) if e.name == "arm" and e.ok), None)
    assert ok is not None and arm is not None and ok < arm, [(e.name, e.detail) for e in logged]


def test_hover_throttle_calibrated_from_a_logged_hover(log_dir: Path, tmp_path: Path) -> None:
    # The vehicle really needs 0.45 to hover; the controller is told 0.5. Its z loop (the
    # PID of smc-pid) makes up the difference, and the log shows what it had to send.
    flight_logs = tmp_path / "flight-logs"
    with _flight(
        log_dir,
        "px4",
        emulator=("--hover-throttle", "0.45"),
        controller=(
            "--controller",
            "smc-pid",
            "--hover-thrust",
            "fixed",
            "--log-dir",
            str(flight_logs),
        ),
    ) as (v, _):
        _hover(v.bus)
        time.sleep(6.0)
        v.bus.ok("land")
        v.bus.wait_state("DISARMED", 20.0)
    flight = [f for f in sorted(flight_logs.glob("*.mcap")) if f.name.endswith("-flight.mcap")]
    assert len(flight) == 1, flight
    result = run_gcs("logs", "calibrate", str(flight[0]), "--json")
    assert result.returncode == 0, result.stderr
    fit = json.loads(result.stdout)
    print(f"\ncalibrate: {fit}")
    assert fit["flown_with"] == 0.5
    assert fit["hover_throttle"] == pytest.approx(0.45, abs=0.01), fit
    assert fit["samples"] >= 300 and fit["spread"] < 0.02, fit
    text = run_gcs("logs", "calibrate", str(flight[0]))
    assert text.returncode == 0, text.stderr
    assert f"fly with: --hover-throttle {fit['hover_throttle']:.3f}" in text.stdout, text.stdout


def test_vehicle_killed_mid_flight_is_link_lost_and_the_loop_goes_on(log_dir: Path) -> None:
    with _flight(log_dir, "px4") as (v, emu):
        bus = v.bus
        _hover(bus)
        emu.kill()
        emu.wait(5.0)
        killed = time.monotonic()
        ev = _wait_event(bus, "link_lost", 5.0)
        lag = time.monotonic() - killed
        # The heartbeat timeout is 3 s (three 1 Hz periods), counted from the last one.
        assert lag < 4.5, f"link loss noticed after {lag:.2f} s"
        assert ev.kind == "fault"
        st = bus.wait_status(lambda s: "link_lost" in s.faults, 3.0)
        assert st is not None and st.flight_state == "LANDING"
        assert st.link_age_s is not None and st.link_age_s > 1.0
        n0 = len(bus.snapshot_telemetry())
        time.sleep(1.0)
        rate = len(bus.snapshot_telemetry()) - n0
        assert rate > 100, f"the loop stalled: {rate} ticks in 1 s without the vehicle"


def test_mocap_stops_hold_then_descent_then_resumes(log_dir: Path) -> None:
    with _flight(log_dir, "px4", controller=("--mocap-hold", "0.05")) as (v, emu):
        bus = v.bus
        _hover(bus)
        # A loaded machine can lose 50 ms before this; only what follows the stop counts.
        n0 = len(bus.snapshot_events())
        emu.send_signal(signal.SIGUSR1)  # the pose stream stops; heartbeats go on
        stale = _wait_event(bus, "mocap_stale", 3.0, since=n0)
        lost = _wait_event(bus, "mocap_lost", 3.0, since=n0)
        assert 0.3 <= lost.t - stale.t <= 0.7
        tel = [t for _, t in bus.snapshot_telemetry() if stale.t + 0.02 < t.t < lost.t - 0.02]
        assert tel, "no telemetry during the hold"
        for t in tel:  # level attitude at hover thrust (m g = 4.9 N)
            assert t.cmd.roll == 0.0 and t.cmd.pitch == 0.0
            assert t.cmd.thrust_n == pytest.approx(4.9)
        st = bus.wait_status(lambda s: s.flight_state == "LANDING", 3.0)
        assert st is not None and "mocap_lost" in st.faults
        n1 = len(bus.snapshot_events())
        emu.send_signal(signal.SIGUSR2)
        _wait_event(bus, "failsafe_cleared", 3.0, since=n1)
        bus.wait_state("DISARMED", 20.0)


def test_wind_out_of_the_fence_holds_then_lands(log_dir: Path) -> None:
    with _flight(log_dir, "ardupilot", emulator=("--wind", "4,0,0")) as (v, _):
        bus = v.bus
        _arm(bus)
        _wait_event(bus, "vehicle_ready", 10.0)
        bus.ok("takeoff", {"height": 1.0})
        ev = _wait_event(bus, "geofence", 15.0)
        assert ev.data["failsafe"] == "fence_hold"
        after = next(i for i, e in enumerate(bus.snapshot_events()) if e is ev) + 1
        land = _wait_event(bus, "geofence", 15.0, since=after)
        assert land.data["failsafe"] == "fence_land", land
        st = bus.wait_status(lambda s: s.flight_state == "LANDING", 6.0)
        assert st is not None and "geofence" in st.faults, land


# ---- the controller against a socket that plays the vehicle --------------------------
def _mavlink() -> Any:
    return _mav.mavutil().mavlink


def _parse_all(parser: Any, data: bytes) -> list[Any]:
    out = []
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:
        return out
    for m in msgs:
        if m.get_type() != "BAD_DATA":
            out.append(m)
    return out


def test_attitude_target_stream_and_fuzzing_the_port(log_dir: Path) -> None:
    mavlink = _mavlink()
    port = _free_udp_port()
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", port))
    vehicle.settimeout(0.2)
    args = ["--plant", "mavlink", "--mavlink", f"udpout:127.0.0.1:{port}", "--autopilot",
            "ardupilot", "--operator-timeout", "0"]  # fmt: skip
    gen = start_vehicle("mav-fuzz", args, log_dir)
    v = next(gen)
    try:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        me = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

        beat = [0.0]

        def collect(seconds: float) -> tuple[list[Any], Any]:
            got: list[Any] = []
            addr = None
            end = time.monotonic() + seconds
            for _ in range(100_000):
                if time.monotonic() > end:
                    break
                try:
                    data, addr = vehicle.recvfrom(4096)
                except TimeoutError:
                    continue
                got += [(time.monotonic(), m) for m in _parse_all(parser, data)]
                if time.monotonic() >= beat[0]:  # a disarmed vehicle: the controller streams
                    beat[0] = time.monotonic() + 0.5
                    vehicle.sendto(me.heartbeat_encode(2, 3, 1, 0, 3).pack(me), addr)
            return got, addr

        collect(2.0)  # the stream starts once it has heard the vehicle (heartbeats below)
        got, controller = collect(2.0)
        targets = [m for _, m in got if m.get_type() == "SET_ATTITUDE_TARGET"]
        # Counted on the controller's own send clock: the socket also holds what queued up
        # before the test started reading.
        end_ms = targets[-1].time_boot_ms
        recent = [m for m in targets if m.time_boot_ms > end_ms - 1500]
        assert 150 <= len(recent) <= 182, f"{len(recent)} setpoints in 1.5 s (120 Hz wanted)"
        for m in targets:
            assert m.type_mask == 7
            assert m.target_system == 1 and m.target_component == 1
            assert all(np.isfinite(m.q)) and np.dot(m.q, m.q) == pytest.approx(1.0, abs=1e-6)
            assert m.thrust == 0.0  # disarmed: level, no thrust
        beats = [m for _, m in got if m.get_type() == "HEARTBEAT"]
        assert 1 <= len(beats) <= 4 and beats[0].type == mavlink.MAV_TYPE_GCS
        assert beats[0].get_srcSystem() == 255
        reads = {m.param_id for _, m in got if m.get_type() == "PARAM_REQUEST_READ"}
        assert reads == {"GUID_OPTIONS", "GUID_TIMEOUT"}
        assert controller is not None

        # The vehicle's first heartbeat pins its address; bad bytes within 2 s of it are
        # a connect's, not news.
        vehicle.sendto(me.heartbeat_encode(2, 3, 1, 0, 3).pack(me), controller)
        time.sleep(2.5)
        # Fuzz: garbage, truncated frames, a wrong system id, unread message types.
        rng = random.Random(5)
        good = me.heartbeat_encode(2, 3, 1, 0, 3).pack(me)
        for i in range(300):
            kind = i % 4
            if kind == 0:
                payload = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            elif kind == 1:
                payload = good[: rng.randrange(1, len(good))]
            elif kind == 2:
                stranger = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
                payload = stranger.heartbeat_encode(2, 3, 0, 0, 3).pack(stranger)
            else:
                # VFR_HUD: a type the controller does not read (GPS_RAW_INT it reads now).
                payload = me.vfr_hud_encode(0.0, 0.0, 0, 0, 0.0, 0.0).pack(me)
            vehicle.sendto(payload, controller)
            if i % 30 == 0:
                vehicle.sendto(os.urandom(2000), controller)
        # A spoofer on another port claims to be the vehicle (sysid 1, compid 1), armed:
        # after the pin, its packets are counted and dropped unread.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as spoofer:
            spoofer.bind(("127.0.0.1", 0))
            for _ in range(10):
                spoofer.sendto(me.heartbeat_encode(2, 3, 128 | 1, 20, 4).pack(me), controller)
        got, _ = collect(1.5)
        targets = [m for _, m in got if m.get_type() == "SET_ATTITUDE_TARGET"]
        assert len(targets) >= 150, f"setpoints stalled under fuzzing: {len(targets)} in 1.5 s"
        assert all(np.isfinite(m.q).all() and np.isfinite(m.thrust) for m in targets)
        wanted = {
            "mavlink_bad_data",
            "mavlink_foreign_system",
            "mavlink_unread",
            "mavlink_foreign_address",
        }
        assert v.bus.wait_for(lambda: wanted <= {e.name for e in v.bus.snapshot_events()}, 5.0), [
            (e.name, e.kind) for e in v.bus.snapshot_events()
        ]
        link_events = [e for e in v.bus.snapshot_events() if e.name in wanted]
        # Each once, as information: none is a fault, and status lists none of them.
        assert sorted(e.name for e in link_events) == sorted(wanted)
        assert all(e.kind == "info" for e in link_events)
        unread = next(e for e in link_events if e.name == "mavlink_unread")
        assert "VFR_HUD" in unread.data["types"]
        foreign = next(e for e in link_events if e.name == "mavlink_foreign_system")
        assert 42 in foreign.data["systems"]
        st = v.bus.latest_status()
        assert st is not None and not {f for f in st.faults if f.startswith("mavlink_")}
        assert v.proc.alive()
        # Arming is refused with a reason (the spoofer's "armed" changed nothing).
        reply = v.bus.command("arm")
        assert not reply.ok and reply.error
    finally:
        vehicle.close()
        with contextlib.suppress(StopIteration):
            next(gen)


def test_plant_switch_from_the_ui_command(log_dir: Path) -> None:
    port = _free_udp_port()
    with _emulator(port, log_dir, "--autopilot", "px4"):
        args = ["--plant", "sim", "--mavlink", f"udpout:127.0.0.1:{port}", "--operator-timeout",
                "0"]  # fmt: skip
        gen = start_vehicle("mav-switch", args, log_dir)
        v = next(gen)
        try:
            bus = v.bus
            assert bus.latest_status().plant == "sim"
            assert bus.ok("plant", {"plant": "mavlink"}).data == {"plant": "mavlink"}
            st = bus.wait_status(lambda s: s.plant == "mavlink" and s.link_age_s is not None, 5.0)
            assert st is not None and bus.config()["plant"]["kind"] == "mavlink"
            _arm(bus)
            refused = bus.command("plant", {"plant": "sim"})
            assert not refused.ok and "DISARMED" in (refused.error or "")
            bus.ok("disarm")
            assert bus.ok("plant", {"plant": "sim"}).data == {"plant": "sim"}
            st = bus.wait_status(lambda s: s.plant == "sim" and s.link_age_s is None, 5.0)
            assert st is not None
        finally:
            with contextlib.suppress(StopIteration):
                next(gen)


@pytest.mark.slow
def test_circle_through_mavlink(log_dir: Path) -> None:
    with _flight(log_dir, "px4") as (v, _):
        bus = v.bus
        _hover(bus)
        bus.ok("trajectory", {"name": "circle", "params": {"laps": 1}})
        bus.ok("start")
        bus.wait_status(lambda s: s.trajectory is not None and s.trajectory.progress > 0.2, 20)
        t0 = bus.latest_status().t
        bus.wait_state("HOVER", 20.0)
        tel = [t for _, t in bus.snapshot_telemetry() if t.t > t0 and t.flight_state == "TRACKING"]
        assert len(tel) > 600
        err = np.array([np.subtract(t.state.pos, t.ref.pos) for t in tel])
        rmse = np.sqrt((err**2).mean(axis=0)) * 1e3
        # The sim plant flies this circle at about 12, 18, 0.3 mm, and this link at 14-20 mm
        # on a quiet machine (gcs bench mavlink holds the figure). Two busy cores late the
        # emulator's poses and setpoints (28 mm in x seen at load 2): the bounds here catch
        # a broken loop (100s of mm), not a slow machine.
        assert rmse[0] < 45.0 and rmse[1] < 50.0 and rmse[2] < 8.0, rmse


@pytest.mark.parametrize(
    ("autopilot", "forward"), [("px4", "att_pos_mocap"), ("ardupilot", "vision")]
)
def test_zenoh_mocap_arms_and_is_forwarded_to_the_vehicle(
    autopilot: str, forward: str, log_dir: Path
) -> None:
    import zenoh

    from gcs.bus import keys
    from gcs.bus.messages import Pose, encode
    from gcs.bus.session import default_config

    port = _free_udp_port()
    with _emulator(port, log_dir, "--autopilot", autopilot) as emu:
        args = ["--plant", "mavlink", "--mavlink", f"udpout:127.0.0.1:{port}", "--mocap", "zenoh",
                "--forward-mocap", forward, "--autopilot", autopilot,
                "--operator-timeout", "0"]  # fmt: skip
        gen = start_vehicle("mav-zenoh", args, log_dir)
        v = next(gen)
        try:
            error = ""
            for _ in range(40):  # link and parameters come first; then only the mocap is missing
                refused = v.bus.command("arm")
                assert not refused.ok
                error = refused.error or ""
                if "mocap" in error:
                    break
                time.sleep(0.25)
            assert "arm: no fresh mocap pose (none yet" in error, error
            stop = time.monotonic() + 30.0
            bridge = zenoh.open(default_config(connect=[v.proc.endpoint]))
            sent = 0
            try:
                key = keys.mocap(v.vehicle)
                armed = False
                for i in range(3000):  # a bridge at 100 Hz: the vehicle still on the ground
                    pose = Pose(stamp_ns=time.time_ns(), pos=(0.0, 0.0, 0.0), quat=(1, 0, 0, 0))
                    bridge.put(key, encode(pose))
                    sent += 1
                    time.sleep(0.01)
                    if i % 25 == 24 and not armed:
                        armed = v.bus.command("arm").ok
                    if (armed and sent > 300) or time.monotonic() > stop:
                        break
                assert armed, "never armed on Zenoh mocap"
                st = v.bus.latest_status()  # published while the poses were streaming
                assert st is not None and st.mocap_age_s is not None and st.mocap_age_s < 0.1
                v.bus.ok("disarm")
            finally:
                bridge.close()
        finally:
            with contextlib.suppress(StopIteration):
                next(gen)
        stop_process(emu)
    text = (log_dir / f"emulator-{port}.err").read_text()
    rx = int(text.split("mocap_rx ")[1].split()[0])
    assert rx >= 0.8 * sent - 50, f"the vehicle got {rx} of {sent} forwarded poses"


def test_a_stalled_controller_meets_px4s_offboard_loss(log_dir: Path, tmp_path: Path) -> None:
    """The controller process freezes for 1.6 s (SIGSTOP): PX4 (the emulator) sees its
    setpoints stop for more than COM_OF_LOSS_T and holds on its own (COM_OBL_RC_ACT Hold, as
    the controller set it); the controller, when it wakes, reports the mode change and
    follows with a landing."""
    flight_logs = tmp_path / "flight-logs"
    with (
        _flight(log_dir, "px4", controller=("--log-dir", str(flight_logs))) as (v, _),
        session_scope(default_config(connect=[v.proc.endpoint])) as ui_session,
    ):
        ui = UiBusClient(ui_session, operator="ui-stall")  # the UI's own bus client
        bus = v.bus
        _hover(bus)
        v.proc.signal(signal.SIGSTOP)
        try:
            time.sleep(1.6)
        finally:
            v.proc.signal(signal.SIGCONT)
        # Status is published every half second, so the bus shows the landing whatever it
        # missed: a freeze longer than the 1 s Zenoh lease drops the test's link to the
        # controller, and what is published before it reconnects is gone from the bus.
        st = bus.wait_status(
            lambda s: (
                s.flight_state in ("LANDING", "ESTOP", "DISARMED") and "vehicle_mode" in s.faults
            ),
            8.0,
        )
        assert st is not None, bus.latest_status()

        # The UI's bus client recovers what its link missed from the controller's event
        # cache: it ends up with every event the flight log has, in the same order.
        def ui_caught_up() -> bool:
            feed = ui.vehicles.get(v.vehicle)
            return feed is not None and any(e.name == "vehicle_mode" for e in feed.events)

        caught_up = bus.wait_for(ui_caught_up, 5.0)
        ui_events = [(e.name, e.stamp_ns) for e in ui.vehicles[v.vehicle].events]
        ui.close()
        assert caught_up, ui_events
    # The events themselves are read from the flight log, which holds all of them.
    logged = [e for f in sorted(flight_logs.glob("*-flight.mcap")) for e in read_log(f).events()]
    logged.sort(key=lambda e: e.t)
    summary = [(e.name, e.detail) for e in logged]
    # COM_OBL_RC_ACT is Hold, as the controller set it: AUTO.LOITER
    auto_loiter = (4 << 16) | (3 << 24)  # PX4 main mode AUTO, sub mode LOITER
    mode = [e for e in logged if e.name == "vehicle_mode"]
    assert mode and f"left OFFBOARD (custom mode {auto_loiter})" in mode[0].detail, summary
    # Its own words, queued while we were frozen (the link's receive buffer holds ~3 s).
    texts = [e.detail for e in logged if e.name == "statustext"]
    assert any("offboard lost" in t for t in texts), texts
    landing = next((e for e in logged if e.kind == "state" and e.name == "LANDING"), None)
    assert landing is not None and landing.t >= next(e.t for e in logged if e.name == "HOVER")
    in_log = [(e.name, e.stamp_ns) for e in logged]
    assert [e for e in ui_events if e in in_log] == [e for e in in_log if e in ui_events]
    # It joined before the flight began, so it misses none of the flight's events.
    assert set(in_log) <= set(ui_events), set(in_log) - set(ui_events)
