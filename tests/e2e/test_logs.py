"""Flight logs end to end: a real ``gcs controller`` records, is killed, is replayed.

Real child processes, the real ``mcap`` library, real files, Zenoh over loopback.
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from gcs.bus import keys
from gcs.bus.messages import Status, Telemetry, decode_reply, encode
from gcs.bus.session import free_tcp_port
from gcs.logs import read_log, summarize

from .conftest import (
    BusClient,
    ControllerProcess,
    fly_to_hover,
    gcs_command,
    run_gcs,
    stop_process,
)

pytestmark = pytest.mark.slow


class Flown:
    def __init__(self, files: list[Path], received: list[Telemetry], statuses: list[Status]):
        self.files = files
        self.received = received
        self.statuses = statuses


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Flown]:
    """A controller flies hover, then a circle for 11 s with a gain change, and is stopped
    with SIGTERM mid-flight; its flight log and what a subscriber got."""
    logs = tmp_path_factory.mktemp("flight-logs")
    out = tmp_path_factory.mktemp("proc")
    proc = ControllerProcess("lg1", "--log-dir", str(logs), log_dir=out)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, "lg1")
        bus.wait_alive()
        bus.start_heartbeats()
        fly_to_hover(bus)
        bus.ok("trajectory", {"name": "circle", "requester": "e2e"})
        bus.ok("start")
        time.sleep(3.0)
        bus.ok("gains", {"gains": {"lambda_x": 2.5}, "requester": "tuner@e2e"})
        assert not bus.command("gains", {"gains": {"sigma_x": -1.0}, "requester": "x"}).ok
        time.sleep(9.0)  # the 10 s RMSE window fills with tracking since the start
        last = bus.next_status()
        assert last.flight_state == "TRACKING"
        bus.stop_heartbeats()
        proc.signal(signal.SIGTERM)
        proc.proc.wait(timeout=10)
        time.sleep(0.2)
        received = [tel for _, tel in bus.snapshot_telemetry()]
        with bus._cond:
            statuses = list(bus.statuses)
    finally:
        if bus is not None:
            bus.close()
        proc.stop()
    files = sorted(logs.glob("*.mcap"))
    yield Flown(files, received, statuses)


def test_recorded_telemetry_equals_what_was_published(flown: Flown) -> None:
    kinds = [read_log(f).kind for f in flown.files]
    assert kinds == ["session", "flight"], flown.files
    recorded: dict[int, Telemetry] = {}
    for f in flown.files:
        log = read_log(f)
        assert log.complete, log.warning  # SIGTERM closes the file with its summary
        recorded.update({t.seq: t for t in log.telemetry()})
    # At least the 12 s the fixture sleeps through (a loaded machine skips late ticks).
    assert len(flown.received) > 120 * 12
    missing = [t.seq for t in flown.received if t.seq not in recorded]
    assert not missing, f"{len(missing)} published samples not in the log"
    for tel in flown.received:
        assert recorded[tel.seq] == tel  # every field, stamps included
    # Nothing dropped (the real-clock loop itself skips a tick number when it runs late).
    assert all(read_log(f).end["dropped_so_far"] == "0" for f in flown.files)  # type: ignore[index]


def test_recorded_status_and_rmse_equal_the_live_ones(flown: Flown) -> None:
    log = read_log(flown.files[-1])
    by_stamp = {s.stamp_ns: s for s in log.statuses()}
    live = [s for s in flown.statuses if s.flight_state == "TRACKING"]
    assert live
    for st in live:
        assert by_stamp[st.stamp_ns] == st
    summary = summarize(log)
    last_live = flown.statuses[-1]
    # The log ends after the last status the subscriber got; the summary's live window
    # is the controller's at the log's last status, so compare with that one.
    assert summary["last_status_rmse_mm"] == json.loads(encode(log.statuses()[-1].rmse_mm))
    assert last_live.stamp_ns <= log.statuses()[-1].stamp_ns
    for axis in "xyz":
        mine = summary["live_rmse_mm"][axis]
        assert mine == pytest.approx(summary["last_status_rmse_mm"][axis], rel=1e-6, abs=1e-6)
    gains = summary["gain_changes"]
    assert [(g["ok"], g["requester"]) for g in gains] == [(True, "tuner@e2e"), (False, "x")]
    assert gains[0]["old"] == {"lambda_x": 2.0} and gains[0]["new"] == {"lambda_x": 2.5}


def test_calibrate_refuses_a_sim_flight_in_one_line(flown: Flown) -> None:
    flight = next(f for f in flown.files if f.name.endswith("-flight.mcap"))
    result = run_gcs("logs", "calibrate", str(flight))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "plant:" in lines[0] and "sim plant" in lines[0], lines
    result = run_gcs("logs", "calibrate", str(flight), "--settle", "-1")
    assert (
        result.returncode == 2 and "--settle" in result.stderr and "Traceback" not in result.stderr
    )


def test_sigkill_mid_flight_leaves_a_readable_file(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    proc = ControllerProcess("kill1", "--log-dir", str(logs), log_dir=tmp_path)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, "kill1")
        bus.wait_alive()
        fly_to_hover(bus)
        time.sleep(2.0)
        last_seen = bus.snapshot_telemetry()[-1][1]
        proc.signal(signal.SIGKILL)
        killed_ns = time.time_ns()
        proc.proc.wait(timeout=5)
    finally:
        if bus is not None:
            bus.close()
        proc.stop()
    flight = [f for f in sorted(logs.glob("*.mcap")) if f.name.endswith("-flight.mcap")]
    assert len(flight) == 1
    log = read_log(flight[0])
    assert not log.complete and log.warning and "ends early" in log.warning
    tel = log.telemetry()
    # The file opens at arming. A takeoff that lands in the same tick's command queue as the
    # arm leaves no ARMED sample, but the events still say it in order.
    assert [e.name for e in log.events() if e.kind == "state"][:3] == ["ARMED", "TAKEOFF", "HOVER"]
    assert tel[0].flight_state in ("ARMED", "TAKEOFF") and tel[-1].flight_state == "HOVER"
    assert killed_ns - tel[-1].stamp_ns < 1_000_000_000  # lacks at most the last second
    assert last_seen.seq - tel[-1].seq < 120
    assert [t.seq for t in tel] == sorted({t.seq for t in tel})  # whole, in order
    validators = {t: jsonschema.Draft202012Validator(s) for t, s in log.schemas.items()}
    for m in log.messages:  # the killed file's messages still fit their schemas
        validators[m.topic].validate(json.loads(m.data))
    result = run_gcs("logs", "summary", str(flight[0]))
    assert result.returncode == 0, result.stderr
    assert "gcs: warning:" in result.stderr and "Traceback" not in result.stderr
    assert "HOVER" not in result.stderr
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    result = run_gcs("replay", str(flight[0]), "--listen", endpoint, "--once", "--speed", "50")
    assert result.returncode == 0, result.stderr
    assert "gcs: warning:" in result.stderr and "Traceback" not in result.stderr


def _replay_query(bus: BusClient, vehicle: str, body: dict[str, Any]) -> dict[str, Any]:
    replies = bus.query_raw(keys.replay(vehicle), json.dumps(body).encode())
    assert len(replies) == 1 and isinstance(replies[0], bytes), replies
    reply = decode_reply(replies[0])
    assert reply.ok, reply.error
    return reply.data


def test_replay_drives_a_subscriber_with_the_recorded_stamps(flown: Flown, tmp_path: Path) -> None:
    import subprocess

    from .conftest import REPO, child_env

    source = flown.files[-1]
    log = read_log(source)
    recorded = log.telemetry()
    port = free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    err = (tmp_path / "replay.err").open("wb")
    proc = subprocess.Popen(
        gcs_command("replay", str(source), "--listen", endpoint, "--paused", "--speed", "2"),
        cwd=REPO,
        env=child_env(),
        stdout=subprocess.DEVNULL,
        stderr=err,
    )
    vehicle = "replay-lg1"
    bus: BusClient | None = None
    try:
        bus = _connect(endpoint, vehicle, proc)
        info = _replay_query(bus, vehicle, {"action": "info"})
        assert info["paused"] and info["recorded_vehicle"] == "lg1"
        assert info["t_start"] == pytest.approx(recorded[0].t, abs=0.1)
        # Start 6 s before the end, at 2x: 3 s of wall time, then the file ends.
        _replay_query(bus, vehicle, {"action": "seek", "t": info["t_end"] - 6.0})
        st = bus.wait_status(lambda s: s.plant == "replay", 5.0)
        assert st is not None and st.vehicle == vehicle
        wall0 = time.monotonic()
        _replay_query(bus, vehicle, {"action": "resume"})
        time.sleep(1.0)
        paused = _replay_query(bus, vehicle, {"action": "pause"})
        wall = time.monotonic() - wall0
        assert paused["paused"] and not paused["at_end"]
        time.sleep(0.2)  # samples already on their way when the pause was answered
        n_paused = len(bus.snapshot_telemetry())
        time.sleep(0.6)
        assert len(bus.snapshot_telemetry()) - n_paused <= 2  # pause holds still
        assert bus.next_status(2.0).plant == "replay"  # and the vehicle stays visible
        wall0 = time.monotonic()
        _replay_query(bus, vehicle, {"action": "resume"})
        done = bus.wait_for(
            lambda: bus.telemetry and bus.telemetry[-1][1].seq == recorded[-1].seq, 15.0
        )
        wall += time.monotonic() - wall0
        assert done, "the replay did not reach the end"
        got = [tel for _, tel in bus.snapshot_telemetry()]
        by_seq = {t.seq: t for t in recorded}
        assert len(got) > 6 * 120 * 0.9  # ~6 s of samples (a few lost is fine)
        for tel in got:
            rec = by_seq[tel.seq]
            assert tel.vehicle == vehicle
            assert (tel.stamp_ns, tel.t, tel.state, tel.ref) == (
                rec.stamp_ns,
                rec.t,
                rec.state,
                rec.ref,
            )
        assert [t.stamp_ns for t in got] == sorted(t.stamp_ns for t in got)
        span = (got[-1].stamp_ns - got[0].stamp_ns) / 1e9
        assert span == pytest.approx(6.0, abs=0.3)
        assert wall == pytest.approx(span / 2.0, rel=0.5)  # paced by the recorded stamps
        # Pause holds still; commands are refused with a reply.
        info = _replay_query(bus, vehicle, {"action": "pause"})
        assert info["paused"]
        reply = bus.command("arm")
        assert not reply.ok and "replay" in (reply.error or "")
        bad = bus.query_raw(keys.replay(vehicle), b'{"action": "seek"}')
        assert isinstance(bad[0], bytes) and b"seek needs t" in bad[0]
        assert bus.config()["controller"] == "smc"
    finally:
        if bus is not None:
            bus.close()
        stop_process(proc)
        err.close()
    assert proc.returncode == 0, (tmp_path / "replay.err").read_text()


def _connect(endpoint: str, vehicle: str, proc: Any) -> BusClient:
    import socket

    deadline = time.monotonic() + 30.0
    for _ in range(600):
        assert proc.poll() is None, "gcs replay exited early"
        try:
            port = int(endpoint.rsplit(":", 1)[1])
            with socket.create_connection(("127.0.0.1", port), 0.5) as probe:
                if probe.getsockname() != probe.getpeername():  # not a self-connect
                    break
        except OSError:
            pass
        time.sleep(0.05)
        if time.monotonic() > deadline:
            pytest.fail("gcs replay did not listen")
    bus = BusClient(endpoint, vehicle)
    bus.wait_alive()
    return bus


def test_replay_once_plays_to_the_end_and_exits(flown: Flown, tmp_path: Path) -> None:
    source = flown.files[-1]  # about 20 s of flight: 0.4 s at 50x
    port = free_tcp_port()
    result = run_gcs(
        "replay", str(source), "--listen", f"tcp/127.0.0.1:{port}", "--once", "--speed", "50"
    )
    assert result.returncode == 0, result.stderr
    assert "as vehicle replay-lg1" in result.stderr


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 64 kB tmpfs (needs root and a kernel that lets this container mount)."""
    import subprocess

    where = tmp_path / "tiny"
    where.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)],
        capture_output=True,
        check=False,
        timeout=10,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True, check=False, timeout=10)


def test_a_full_disk_raises_a_fault_and_the_flight_goes_on(tiny_disk: Path, tmp_path: Path) -> None:
    proc = ControllerProcess("full1", "--log-dir", str(tiny_disk), log_dir=tmp_path)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, "full1")
        bus.wait_alive()
        fly_to_hover(bus)  # the 64 kB fill within a few seconds of 120 Hz records
        st = bus.wait_status(lambda s: "log_failed" in s.faults, 20.0)
        assert st is not None, "no log_failed fault"
        faults = [e for e in bus.snapshot_events() if e.kind == "fault" and e.name == "log_failed"]
        assert faults and "No space left on device" in faults[0].detail
        n0 = len(bus.snapshot_telemetry())
        time.sleep(1.0)
        assert len(bus.snapshot_telemetry()) - n0 > 100  # the loop goes on at 120 Hz
        assert bus.ok("land").ok
        bus.wait_state("DISARMED", 20.0)
        assert proc.alive()
    finally:
        if bus is not None:
            bus.close()
        proc.stop()
    assert proc.proc.returncode == 0, proc.stderr()[-2000:]
    files = sorted(tiny_disk.glob("*.mcap"))
    assert files and read_log(files[-1]).messages  # what fitted is readable


def test_replay_shows_in_the_ui_with_pause_and_seek(flown: Flown, tmp_path: Path) -> None:
    import subprocess

    from gcs.bus.session import default_config, open_session
    from gcs.ui.app import GroundStation, UiConfig

    from .conftest import REPO, child_env
    from .ui_harness import wait_until

    source = flown.files[-1]
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = subprocess.Popen(
        gcs_command("replay", str(source), "--listen", endpoint, "--paused"),
        cwd=REPO, env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    session = open_session(default_config(connect=[endpoint]))
    station = GroundStation(
        session, config=UiConfig(port=free_tcp_port(), preset_dir=tmp_path, operator="ui-replay")
    )
    station.start()
    try:
        feed = wait_until(
            lambda: (f := station.bus.vehicles.get("replay-lg1")) and f.status and f, 20.0, "replay"
        )
        assert feed.status.plant == "replay"
        wait_until(lambda: station.replay.folder.visible, 5.0, "the replay controls")
        wait_until(lambda: station.replay.last.get("paused"), 5.0, "the playback state")
        t_end = station.replay.last["t_end"]
        span = t_end - station.replay.last["t_start"]
        # Flight time, not the controller's clock; no flight command a replay would refuse.
        assert (station.replay.seek.min, station.replay.seek.max) == (0.0, pytest.approx(span))
        wait_until(
            lambda: all(b.disabled for b in station.commands.buttons.values()),
            5.0,
            "the command buttons disabled for a replay",
        )
        wait_until(lambda: "(replay)" in station.status.text, 5.0, "the vehicle labelled replay")
        station.replay._send({"action": "seek", "t": t_end - 4.0}, None)
        station.replay._send({"action": "resume"}, None)
        wait_until(lambda: len(feed.ring.snapshot()) > 120, 10.0, "replayed telemetry in the UI")
        times = feed.ring.snapshot()[:, 0]
        assert times.min() >= t_end - 4.1  # it played from the seek, with the recorded clock
        recorded = {round(t.t, 6) for t in read_log(source).telemetry()}
        assert all(round(float(t), 6) in recorded for t in times)
        station.replay._send({"action": "pause"}, None)
        assert station.replay.last["paused"]
        assert "a replay" in station.bus.command("replay-lg1", "arm").error  # type: ignore[operator]
    finally:
        station.close()
        session.close()
        proc.terminate()
        proc.wait(timeout=10)
