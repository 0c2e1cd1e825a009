"""The recorder on a real node (sim clock): files per flight, channels, schemas, faults."""

from __future__ import annotations

import errno
import io
import json
import time
from pathlib import Path
from typing import IO, Any

import jsonschema
import pytest
from mcap.reader import make_reader

from gcs.bus.messages import Telemetry, encode_telemetry
from gcs.logs import CHANNELS, read_log

from .conftest import Running, command, fly_for, wait_state


def test_one_file_per_flight_and_session_files_between(
    recorded: tuple[Running, list[Path]],
) -> None:
    run, files = recorded
    kinds = [read_log(f).kind for f in files]
    assert kinds == ["session", "flight", "session"]
    assert all(f.exists() and f.stat().st_size > 0 for f in files)
    assert run.recorder.dropped == 0 and run.recorder.failed is None
    flight = read_log(files[1])
    assert flight.complete and flight.warning is None and flight.bad == 0
    states = [t.flight_state for t in flight.telemetry()]
    assert states[0] == "ARMED" and states[-1] in ("LANDING", "DISARMED")
    assert "TRACKING" in states
    events = flight.events()
    assert events[0].kind == "state" and events[0].name == "ARMED"
    assert any(e.kind == "command" and e.name == "arm" for e in events)
    assert read_log(files[2]).telemetry()[0].flight_state == "DISARMED"


def test_telemetry_is_every_tick_with_source_stamps(recorded: tuple[Running, list[Path]]) -> None:
    _, files = recorded
    seqs: list[int] = []
    for f in files:
        log = read_log(f)
        tel = log.telemetry()
        stamps = [m.log_time_ns for m in log.messages if m.topic == "/telemetry"]
        assert stamps == [t.stamp_ns for t in tel]  # log time is the source's stamp
        seqs += [t.seq for t in tel]
        mocap = log.mocap()
        assert [m.seq for m in mocap] == [t.seq for t in tel]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # nothing lost between files


def test_commands_channel_holds_every_gain_change(recorded: tuple[Running, list[Path]]) -> None:
    _, files = recorded
    gains = [c for c in read_log(files[1]).commands() if c.command == "gains"]
    assert [(c.ok, c.requester) for c in gains] == [(True, "tuner@lab"), (False, "tuner@lab")]
    assert gains[0].old == {"lambda_x": 2.0} and gains[0].new == {"lambda_x": 3.0}
    assert gains[1].new == {"lambda_y": 300.0} and gains[1].old == {"lambda_y": 2.0}
    assert "lambda_y" in gains[1].detail


def test_every_message_validates_against_its_schema_with_the_mcap_library(
    recorded: tuple[Running, list[Path]],
) -> None:
    _, files = recorded
    checked: dict[str, int] = {}
    for f in files:
        with f.open("rb") as stream:
            reader = make_reader(stream)  # a closed file: the seeking reader, its summary
            summary = reader.get_summary()
            assert summary is not None
            assert {c.topic for c in summary.channels.values()} >= set(CHANNELS)
            validators: dict[int, Any] = {}
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                assert schema is not None and schema.encoding == "jsonschema"
                assert channel.message_encoding == "json"
                if channel.id not in validators:
                    body = json.loads(schema.data)
                    jsonschema.Draft202012Validator.check_schema(body)
                    validators[channel.id] = jsonschema.Draft202012Validator(body)
                validators[channel.id].validate(json.loads(message.data))
                checked[channel.topic] = checked.get(channel.topic, 0) + 1
    assert set(checked) >= set(CHANNELS), checked


def test_a_schema_refuses_a_wrong_message() -> None:
    from gcs.logs import json_schema

    validator = jsonschema.Draft202012Validator(json_schema(Telemetry))
    good = json.loads(
        encode_telemetry(
            vehicle="v",
            seq=1,
            t=0.0,
            state=[0.0] * 12,
            ref=[0.0] * 12,
            s=[0.0] * 4,
            cmd=[0.0] * 5,
            flight_state="HOVER",
            gains_rev=0,
        )
    )
    validator.validate(good)
    bad = dict(good, seq="one")
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(bad)


class _FailingFile(io.BufferedWriter):
    """A file that fails every write after ``room`` bytes, as a full disk does."""

    def __init__(self, path: Path, room: int) -> None:
        super().__init__(io.FileIO(path, "w"))
        self.room = room

    def write(self, data: Any) -> int:
        n = len(data)
        if self.room < n:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= n
        return super().write(data)

    def flush(self) -> None:
        super().flush()


def test_a_full_disk_stops_recording_with_a_fault_not_the_loop(tmp_path: Path) -> None:
    def opener(path: Path) -> IO[bytes]:
        return _FailingFile(path, room=200_000)

    run = Running(tmp_path, opener=opener)
    try:
        n = run.node
        assert command(n, "arm")["ok"]
        assert command(n, "takeoff", height=1.0)["ok"]
        for _ in range(2000):  # the flight file fills its 200 kB in about 4 s of flight
            if run.recorder.failed:
                break
            fly_for(n, 0.2)
        assert run.recorder.failed and "No space left on device" in run.recorder.failed
        fly_for(n, 0.5)
        assert "log_failed" in n.faults
        assert any(e.kind == "fault" and e.name == "log_failed" for e in n._outbox)
        k = n.k
        fly_for(n, 2.0)  # the loop goes on, and so does the flight
        assert n.k > k + 200
        wait_state(n, "HOVER")
    finally:
        run.close()


class _SlowFile(io.BufferedWriter):
    """A disk that takes ``delay`` s for every write."""

    delay = 0.3

    def write(self, data: Any) -> int:
        time.sleep(self.delay)
        return super().write(data)


@pytest.mark.realclock
def test_a_slow_disk_drops_and_counts_and_says_so_on_the_real_clock(tmp_path: Path) -> None:
    def opener(path: Path) -> IO[bytes]:
        return _SlowFile(io.FileIO(path, "w"))

    run = Running(tmp_path, clock="real", opener=opener, capacity=30)
    try:
        n = run.node
        for _ in range(200):  # from the loop's first tick: its start-up is not its rate
            if n.k > 0:
                break
            time.sleep(0.01)
        wall0, k0 = time.monotonic(), n.k
        for _ in range(100):  # 0.25 s chunks that take 0.3 s each: the queue fills
            if "log_dropping" in n.faults:
                break
            time.sleep(0.1)
        assert run.recorder.dropped > 0 and "log_dropping" in n.faults
        time.sleep(0.5)
        rate = (n.k - k0) / (time.monotonic() - wall0)
        assert rate > 100.0  # the loop kept its 120 Hz: it never waited for the disk
    finally:
        _SlowFile.delay = 0.0  # let the close finish quickly
        run.close()
        _SlowFile.delay = 0.3
    log = read_log(run.recorder.files[0])
    assert log.complete
    assert int(log.end["dropped_so_far"]) > 0  # type: ignore[index]
    tel = log.telemetry()
    assert 0 < len(tel) < run.node.k  # some were written, some dropped


def test_on_the_sim_clock_a_slow_disk_slows_the_loop_instead(tmp_path: Path) -> None:
    class Slow(_SlowFile):
        delay = 0.005

    run = Running(tmp_path, opener=lambda path: Slow(io.FileIO(path, "w")), capacity=30)
    try:
        fly_for(run.node, 10.0)
    finally:
        run.close()
    assert run.recorder.dropped == 0
    tel = read_log(run.recorder.files[0]).telemetry()
    assert [t.seq for t in tel] == list(range(run.node.k + 1))


def test_vehicle_messages_get_a_channel_each(tmp_path: Path) -> None:
    run = Running(tmp_path)
    try:
        fly_for(run.node, 0.5)
        for observer in run.node.on_vehicle_message:  # as a MAVLink plant calls it
            observer("ATTITUDE", {"roll": 0.1, "time_boot_ms": 5}, None)
        run.recorder.record_vehicle_message("HEARTBEAT", {"type": 2, "raw": b"\x01\x02"})
        fly_for(run.node, 0.5)
    finally:
        run.close()
    log = read_log(run.recorder.files[0])
    assert "/vehicle/ATTITUDE" in log.topics() and "/vehicle/HEARTBEAT" in log.topics()
    att = [m for m in log.messages if m.topic == "/vehicle/ATTITUDE"]
    assert json.loads(att[0].data)["fields"] == {"roll": 0.1, "time_boot_ms": 5}
    assert log.schemas["/vehicle/ATTITUDE"]["title"] == "VehicleRecord"


def test_foxglove_pose_and_transform_channels_use_its_well_known_schemas(
    recorded: tuple[Running, list[Path]],
) -> None:
    from gcs.logs import _foxglove

    flight = next(f for f in recorded[1] if f.name.endswith("-flight.mcap"))
    seen: dict[str, list[dict[str, Any]]] = {}
    telemetry = 0
    with flight.open("rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            if channel.topic == "/telemetry":
                telemetry += 1
            if channel.topic.startswith("/foxglove/"):
                assert schema is not None
                seen.setdefault(f"{channel.topic} {schema.name}", []).append(
                    json.loads(message.data)
                )
    assert set(seen) == {
        "/foxglove/vehicle foxglove.PoseInFrame",
        "/foxglove/reference foxglove.PoseInFrame",
        "/foxglove/tf foxglove.FrameTransform",
    }
    poses = seen["/foxglove/vehicle foxglove.PoseInFrame"]
    # One in four ticks (30 Hz of 120 Hz), all in the world frame with unit quaternions.
    assert abs(len(poses) - telemetry / _foxglove.EVERY) <= 1
    for p in poses:
        q = p["pose"]["orientation"]
        assert p["frame_id"] == "world"
        assert abs(q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 - 1.0) < 1e-9
    tf = seen["/foxglove/tf foxglove.FrameTransform"][-1]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", recorded[0].node.vehicle)
    # The flight went up: the last pose's height is the transform's.
    assert tf["translation"]["z"] == poses[-1]["pose"]["position"]["z"]
