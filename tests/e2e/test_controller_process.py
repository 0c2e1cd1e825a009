"""End to end: ``gcs controller`` as a child process, driven over Zenoh on loopback.

These tests check behaviour (what the bus shows), not absolute timing: the machines are
shared. One controller process serves each test class; the liveliness test, the scenario
comparison and the command-line checks run their own processes.
"""

from __future__ import annotations

import collections
import itertools
import json
import math
import random
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.bus import keys
from gcs.bus.messages import Telemetry, decode_reply
from gcs.bus.session import free_tcp_port
from gcs.core.pid import PID_GAIN_NAMES
from gcs.core.smc import GAIN_NAMES as SMC_GAIN_NAMES

from .conftest import (
    REPO,
    BusClient,
    ControllerProcess,
    Vehicle,
    child_env,
    descendants,
    fly_to_hover,
    gcs_command,
    pid_alive,
    start_vehicle,
)

RATE_HZ = 120.0
GAIN_NAMES = SMC_GAIN_NAMES + PID_GAIN_NAMES


def pause(seconds: float) -> None:
    """A bounded sleep that does not spin."""
    threading.Event().wait(seconds)


def one_line(text: str | None) -> bool:
    return bool(text) and "\n" not in text and "Traceback" not in text  # type: ignore[operator]


def state_names(events: list[Any]) -> list[str]:
    return [e.name for e in events if e.kind == "state"]


def mean(values: list[float]) -> float:
    assert values, "no samples to average"
    return sum(values) / len(values)


def samples_between(bus: BusClient, t0: float, t1: float) -> list[Telemetry]:
    """Telemetry samples with controller time ``t`` in [t0, t1)."""
    return [tel for _, tel in bus.snapshot_telemetry() if t0 <= tel.t < t1]


# --------------------------------------------------------------------------- 1 liveliness


def test_liveliness_token_and_clean_shutdown(
    log_dir: Path, reap: list[subprocess.Popen[Any]]
) -> None:
    vid = "e2e_live"
    proc = ControllerProcess(vid, "--operator-timeout", "0", log_dir=log_dir)
    reap.append(proc.proc)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, vid)
        bus.wait_alive()
        alive_key = keys.alive(vid)
        assert [k for k, e, _ in bus.snapshot_alive() if e == alive_key] == ["PUT"]
        children = descendants(proc.pid)

        sent = time.monotonic_ns()
        proc.signal(signal.SIGTERM)
        try:
            rc = proc.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pytest.fail("controller still running 5 s after SIGTERM")
        exit_s = (time.monotonic_ns() - sent) / 1e9
        deleted = bus.wait_for(
            lambda: [ts for k, e, ts in bus.alive if k == "DELETE" and e == alive_key], 5.0
        )
        assert deleted, "liveliness DELETE not seen within 5 s of SIGTERM"
        assert (deleted[0] - sent) / 1e9 < 5.0
        assert rc == 0, proc.stderr()[-2000:]
        print(f"\nSIGTERM to exit: {exit_s:.2f} s")
        # The target is 1 s (quoted by this print); a loaded machine gets slack up to the
        # 5 s bound above, which is what an operator's Ctrl-C must never exceed.
        assert exit_s < 4.5, f"exit took {exit_s:.2f} s after SIGTERM (target 1 s)"
        leftover = [pid for pid in children if pid_alive(pid)]
        assert not leftover, f"child processes left behind: {leftover}"
        assert "Traceback" not in proc.stderr()
    finally:
        if bus is not None:
            bus.close()
        proc.stop()


# --------------------------------------------------------------------------- main vehicle

MAIN_VID = "e2e_main"
WIND_VID = "e2e_wind"


@pytest.fixture(scope="class")
def main_vehicle(log_dir: Path) -> Iterator[Vehicle]:
    """Real clock, operator timeout off, no wind; stopped when its class is done."""
    yield from start_vehicle(MAIN_VID, ["--operator-timeout", "0"], log_dir)


@pytest.fixture(scope="class")
def windy_vehicle(log_dir: Path) -> Iterator[Vehicle]:
    """A steady 0.2 N wind in +x and a 1 s operator timeout."""
    yield from start_vehicle(WIND_VID, ["--wind", "0.2,0,0", "--operator-timeout", "1"], log_dir)


@pytest.mark.slow  # a real-clock controller flown for ~30 s
class TestMainVehicle:
    """One controller on the real clock, operator timeout off, no wind."""

    VID = MAIN_VID

    @pytest.fixture
    def vehicle(self, main_vehicle: Vehicle) -> Vehicle:
        return main_vehicle

    @pytest.fixture
    def bus(self, vehicle: Vehicle) -> BusClient:
        assert vehicle.proc.alive(), vehicle.proc.stderr()[-2000:]
        return vehicle.bus

    @pytest.fixture
    def disarmed(self, bus: BusClient) -> BusClient:
        st = bus.latest_status()
        assert st is not None and st.flight_state == "DISARMED", st
        return bus

    # ---- 2 telemetry and status ------------------------------------------------------
    def test_telemetry_at_loop_rate_and_status(self, bus: BusClient) -> None:
        pause(0.5)  # let the subscription settle
        t0 = time.time_ns()
        s0 = bus.status_count
        pause(2.0)
        t1 = time.time_ns()
        s1 = bus.status_count
        window = [(rx, tel) for rx, tel in bus.snapshot_telemetry() if t0 <= rx < t1]
        seqs = [tel.seq for _, tel in window]
        # The rate on the controller's deadline grid (seq counts deadlines), and nearly every
        # deadline's sample received: receive times alone bunch up on a loaded machine.
        span = seqs[-1] - seqs[0]
        rate = span / ((t1 - t0) / 1e9)
        assert rate == pytest.approx(RATE_HZ, rel=0.15), f"telemetry at {rate:.1f} Hz"
        assert len(window) >= 0.9 * (span + 1), f"{len(window)} samples for {span + 1} ticks"
        assert all(b > a for a, b in itertools.pairwise(seqs)), "seq not increasing"
        for rx, tel in window:
            assert tel.t == pytest.approx(tel.seq / RATE_HZ, rel=1e-12, abs=1e-12)
            assert abs(rx - tel.stamp_ns) < 1_000_000_000, "stamp_ns is off the wall clock"
            assert tel.schema == 1 and tel.vehicle == self.VID
            assert tel.flight_state == "DISARMED"
            assert len(tel.state.pos) == len(tel.state.vel) == len(tel.state.rpy) == 3
            assert len(tel.ref.pos) == 3 and len(tel.s) == 4
            assert all(math.isfinite(v) for v in (*tel.state.pos, tel.cmd.thrust_n, tel.t))

        # The wire format itself: every documented field, nothing else.
        raw: list[bytes] = []
        got = threading.Event()

        def on_raw(sample: Any) -> None:
            if not raw:
                raw.append(sample.payload.to_bytes())
                got.set()

        sub = bus.session.declare_subscriber(keys.telemetry(self.VID), on_raw)
        try:
            assert got.wait(5.0), "no raw telemetry within 5 s"
        finally:
            sub.undeclare()
        body = json.loads(raw[0])
        assert set(body) == {
            "schema",
            "vehicle",
            "seq",
            "t",
            "stamp_ns",
            "state",
            "ref",
            "s",
            "cmd",
            "flight_state",
            "gains_rev",
        }
        assert set(body["state"]) == {"pos", "vel", "rpy"}
        assert set(body["ref"]) == {"pos", "vel", "acc", "yaw"}
        assert set(body["cmd"]) == {"roll", "pitch", "yaw_rate", "thrust_n"}

        statuses = list(bus.statuses)[-(s1 - s0) :] if s1 > s0 else []
        assert len(statuses) >= 3, f"{len(statuses)} statuses in 2 s"
        ts = [st.t for st in statuses]
        assert max(b - a for a, b in itertools.pairwise(ts)) <= 0.5 + 1e-6
        st = statuses[-1]
        assert st.flight_state == "DISARMED" and st.armed is False
        assert set(GAIN_NAMES) <= set(st.gains)
        assert st.loop.rate_hz == pytest.approx(RATE_HZ, rel=0.10)
        assert st.controller == "smc" and st.plant == "sim"
        assert not bus.decode_errors, bus.decode_errors[:3]

    # ---- 4 commands: ok and error paths ------------------------------------------------
    def test_state_commands_ok_and_refused(self, disarmed: BusClient) -> None:
        bus = disarmed
        n0 = len(bus.snapshot_events())

        r = bus.command("start", {})
        assert not r.ok and "DISARMED" in r.error and one_line(r.error)
        for name in ("hold", "land", "takeoff"):
            r = bus.command(name, {})
            assert not r.ok and "DISARMED" in r.error, (name, r)
        r = bus.command("plant", {"plant": "mavlink"})
        assert not r.ok and "mavlink" in r.error
        assert bus.ok("plant", {"plant": "sim"}).data == {"plant": "sim"}

        assert bus.ok("arm", {}).data == {"flight_state": "ARMED"}
        r = bus.command("takeoff", {"height": 99})
        assert not r.ok and "height" in r.error and "99" in r.error
        r = bus.command("takeoff", {"height": 0.05})
        assert not r.ok and "height" in r.error
        r = bus.command("plant", {"plant": "sim"})
        assert not r.ok and "DISARMED" in r.error
        r = bus.command("reset", {})
        assert not r.ok and "ARMED" in r.error
        r = bus.command("arm", {})
        assert not r.ok and "ARMED" in r.error
        assert bus.wait_state("ARMED", 3.0).armed
        assert bus.ok("disarm").data == {"flight_state": "DISARMED"}  # empty payload

        assert bus.ok("estop", {}).data == {"flight_state": "ESTOP"}
        assert bus.wait_state("ESTOP", 3.0).armed is False
        r = bus.command("arm", {})
        assert not r.ok and "ESTOP" in r.error
        assert bus.ok("reset", {}).ok
        assert bus.ok("disarm", {}).data == {"flight_state": "DISARMED"}
        bus.wait_state("DISARMED", 3.0)
        assert bus.ok("arm", {}).data == {"flight_state": "ARMED"}  # armable after reset
        assert bus.ok("disarm", {}).data == {"flight_state": "DISARMED"}

        events = bus.wait_for(
            lambda: (
                state_names(bus.events[n0:]) if len(state_names(bus.events[n0:])) >= 6 else None
            ),
            3.0,
        )
        assert events == ["ARMED", "DISARMED", "ESTOP", "DISARMED", "ARMED", "DISARMED"]
        bus.wait_state("DISARMED", 3.0)

    def test_gains_ok_and_refused(self, disarmed: BusClient) -> None:
        bus = disarmed
        before = bus.next_status()
        rev = before.gains_rev
        old_x = before.gains["lambda_x"]

        r = bus.ok("gains", {"gains": {"lambda_x": 3.0}, "requester": "e2e"})
        assert r.data["gains_rev"] == rev + 1
        assert r.data["old"] == {"lambda_x": old_x} and r.data["new"] == {"lambda_x": 3.0}
        assert r.data["ramp_s"] == 0.0  # on the ground: at once
        st = bus.wait_status(lambda s: s.gains_rev == rev + 1, 3.0)
        assert st is not None and st.gains["lambda_x"] == 3.0
        assert {k: v for k, v in st.gains.items() if k != "lambda_x"} == {
            k: v for k, v in before.gains.items() if k != "lambda_x"
        }
        assert bus.wait_for(
            lambda: bus.telemetry and bus.telemetry[-1][1].gains_rev == rev + 1, 3.0
        ), "telemetry gains_rev did not follow"
        assert bus.config()["gains"]["lambda_x"] == 3.0

        refused = [
            ({"gains": {"lambda_x": -1}}, "lambda_x"),
            ({"gains": {"lambda_x": 50}}, "lambda_x"),
            ({"gains": {"lambda_x": "3"}}, "lambda_x"),
            ({"gains": {"lambda_x": True}}, "lambda_x"),
            ({"gains": {"lambda_x": None}}, "lambda_x"),
            ({"gains": {"lambda_q": 1.0}}, "lambda_q"),
            ({"gains": {"xy_drag": 1.0}}, "xy_drag"),
            ({"gains": {"lambda_x": 4.0, "sigma_x": -1.0}}, "sigma_x"),  # all or nothing
            ({"gains": {}}, "gain"),
            ({"gainz": {"lambda_x": 3}}, "gainz"),
            ({}, "gains"),
        ]
        for body, named in refused:
            r = bus.command("gains", body)
            assert not r.ok, body
            assert named in r.error and one_line(r.error), (body, r.error)
        for raw, named in [
            (b'{"gains": {"lambda_x": NaN}}', "JSON"),
            (b'{"gains": {"lambda_x": Infinity}}', "JSON"),
            (b'{"gains": {"lambda_x": 1e999}}', "lambda_x"),
            (b"", "gains"),
        ]:
            r = bus.command("gains", raw=raw)
            assert not r.ok and named in r.error and one_line(r.error), (raw, r.error)
        after = bus.next_status()
        assert after.gains_rev == rev + 1 and after.gains == st.gains, "a refused change leaked"

        r = bus.ok("gains", {"gains": {"lambda_x": old_x}})
        assert r.data["gains_rev"] == rev + 2

    def test_trajectory_ok_and_refused(self, disarmed: BusClient) -> None:
        bus = disarmed
        wp_ok = [
            {"t": 0.0, "x": 0.0, "y": 0.0, "z": 1.0},
            {"t": 4.0, "x": 0.5, "y": 0.0, "z": 1.2, "yaw": 0.3},
            {"t": 8.0, "x": 0.5, "y": 0.5, "z": 1.0, "yaw": None},
        ]
        r = bus.ok("trajectory", {"waypoints": wp_ok})
        assert r.data["duration"] == pytest.approx(8.0)
        st = bus.wait_status(lambda s: s.trajectory is not None, 3.0)
        assert st is not None and st.trajectory.name == "waypoints"

        refused = [
            ({"name": "spiral"}, "spiral"),
            ({"name": "circle", "params": {"radius": -1}}, "radius"),
            ({"name": "circle", "params": {"radiuss": 1}}, "radiuss"),
            ({"name": "circle", "params": {"laps": 1.5}}, "laps"),
            ({"name": "circle", "params": {"center": [0, 0]}}, "center"),
            ({"name": "circle", "params": {"radius": 2.0, "period": 1.0}}, "limit"),
            ({"name": "circle", "params": {"center": [2.8, 0, 1], "radius": 1.0}}, "fence"),
            ({"name": ""}, "name"),
            ({"name": "circle", "waypoints": wp_ok}, "exactly one"),
            ({}, "exactly one"),
            ({"waypoints": []}, "waypoints"),
            ({"waypoints": wp_ok[:1]}, "2"),
            ({"waypoints": [{"t": 0, "x": 0, "y": 0}]}, "z"),
            (
                {
                    "waypoints": [
                        {"t": 0.0, "x": 0.0, "y": 0.0, "z": 1.0},
                        {"t": 10.0, "x": 0.0, "y": 0.0, "z": 5.0},
                    ]
                },
                "fence",
            ),
            (
                {
                    "waypoints": [
                        {"t": 0.0, "x": 0.0, "y": 0.0, "z": 1.0},
                        {"t": 20.0, "x": -8.0, "y": 0.0, "z": 1.0},
                    ]
                },
                "fence",
            ),
        ]
        for body, named in refused:
            r = bus.command("trajectory", body)
            assert not r.ok, (body, r)
            assert named in r.error and one_line(r.error), (body, r.error)
        st = bus.next_status()
        assert st.trajectory is not None and st.trajectory.name == "waypoints", (
            "a refused trajectory replaced the loaded one"
        )
        r = bus.ok("trajectory", {"name": "circle", "params": {"laps": 1}})
        assert r.data["duration"] == pytest.approx(10.0)

    def test_malformed_requests_get_one_line_errors(self, disarmed: BusClient) -> None:
        bus = disarmed
        cases = [
            ("takeoff", b'{"height" "x"}', "not valid JSON"),
            ("trajectory", b'{"name" "circle"}', "not valid JSON"),
            ("arm", b"[]", "JSON object"),
            ("arm", b'"arm"', "JSON object"),
            ("arm", b"42", "JSON object"),
            ("arm", b"null", "JSON object"),
            ("arm", b"\xff\xfe\x00", "JSON"),
            ("arm", b'{"requester": 5}', "requester"),
            ("arm", b'{"force": true}', "force"),
            ("arm", b'{"schema": 2}', "schema"),
            ("takeoff", b'{"height": "high"}', "height"),
            ("takeoff", b'{"height": 1e999}', "height"),
            ("takeoff", b'{"height": [1]}', "height"),
            ("gains", b'{"gains": [1, 2]}', "gains"),
            ("gains", b'{"gains": {"lambda_x": {"v": 1}}}', "lambda_x"),
            ("trajectory", b'{"waypoints": "abc"}', "waypoints"),
            ("trajectory", b'{"name": 5}', "name"),
            ("trajectory", b'{"name": "circle", "params": [1]}', "params"),
            ("plant", b"{}", "plant"),
            ("plant", b'{"plant": 1}', "plant"),
            ("plant", b'{"plant": ""}', "plant"),
            ("disarm", b'{"a": 1, "a": 2}', "a"),
        ]
        for name, raw, named in cases:
            r = bus.command(name, raw=raw)
            assert not r.ok, (name, raw, r)
            assert one_line(r.error) and r.error.startswith(name), (name, raw, r.error)
            assert named in r.error, (name, raw, r.error)
        replies = bus.query_raw(f"gcs/{self.VID}/cmd/bogus", b"{}")
        assert len(replies) == 1 and isinstance(replies[0], bytes), replies
        r = decode_reply(replies[0])
        assert not r.ok and "bogus" in r.error and one_line(r.error)
        bus.wait_state("DISARMED", 3.0)

    def test_command_events_echo_requester(self, disarmed: BusClient) -> None:
        bus = disarmed
        n0 = len(bus.snapshot_events())
        refused = bus.command("start", {"requester": "e2e@test"})
        bad = bus.command("takeoff", raw=b'{"height": "high", "requester": "x"}')
        accepted = bus.ok("plant", {"plant": "sim", "requester": "e2e@ok"})

        def find() -> dict[str, Any]:
            found: dict[str, Any] = {}
            for e in bus.events[n0:]:
                if e.kind != "command":
                    continue
                if e.name == "start" and e.requester == "e2e@test":
                    found["start"] = e
                elif e.name == "takeoff" and e.detail == bad.error:
                    found["takeoff"] = e
                elif e.name == "plant" and e.requester == "e2e@ok":
                    found["plant"] = e
            return found if len(found) == 3 else {}

        by_name = bus.wait_for(find, 3.0)
        assert by_name, f"command events missing: {bus.snapshot_events()[n0:]}"
        ev = by_name["start"]
        assert ev.ok is False and ev.detail == refused.error
        assert ev.vehicle == self.VID and ev.schema == 1
        assert by_name["takeoff"].ok is False
        ev = by_name["plant"]
        assert ev.ok is True and ev.data == accepted.data

    def test_config_queryable(self, bus: BusClient) -> None:
        cfg = bus.config()
        assert cfg["schema"] == 1 and cfg["vehicle"] == self.VID
        assert cfg["rate_hz"] == RATE_HZ and cfg["controller"] == "smc"
        assert set(GAIN_NAMES) <= set(cfg["gains"])
        assert set(GAIN_NAMES) <= set(cfg["gain_limits"])
        lo, hi = cfg["gain_limits"]["lambda_x"]
        assert lo < cfg["gains"]["lambda_x"] < hi
        limits = cfg["limits"]
        assert len(limits["fence_min"]) == len(limits["fence_max"]) == 3
        assert all(a < b for a, b in zip(limits["fence_min"], limits["fence_max"], strict=True))
        assert limits["max_speed"] > 0 and limits["tilt_max_deg"] > 0
        assert cfg["operator"] == {"timeout_s": 0.0, "action": "hold"}
        assert cfg["gain_ramp_s"] == 0.5
        status = bus.next_status()
        assert cfg["gains"] == status.gains

    # ---- 3 a whole flight ---------------------------------------------------------------
    @pytest.mark.slow
    def test_full_flight_over_the_bus(self, disarmed: BusClient) -> None:
        bus = disarmed
        n0 = len(bus.snapshot_events())
        assert bus.ok("arm", {"requester": "e2e"}).data["flight_state"] == "ARMED"
        assert bus.ok("takeoff", {"height": 1.0}).data["flight_state"] == "TAKEOFF"
        bus.wait_state("TAKEOFF", 3.0)
        hover = bus.wait_state("HOVER", 20.0)
        pause(1.0)
        zs = [tel.state.pos[2] for tel in samples_between(bus, hover.t + 0.2, hover.t + 1.0)]
        assert mean(zs) == pytest.approx(1.0, abs=0.05), f"hover z {mean(zs):.3f} m"

        r = bus.ok("trajectory", {"name": "circle", "params": {"radius": 0.5, "laps": 1}})
        assert r.data["duration"] == pytest.approx(10.0)
        assert bus.ok("start", {}).data["flight_state"] == "TRACKING"
        bus.wait_state("TRACKING", 3.0)
        r = bus.command("trajectory", {"name": "circle"})
        assert not r.ok and "TRACKING" in r.error
        moving = bus.wait_status(
            lambda s: (
                s.flight_state == "TRACKING"
                and s.trajectory is not None
                and s.trajectory.progress > 0.05
            ),
            10.0,
        )
        assert moving is not None, "trajectory progress did not grow while TRACKING"
        assert bus.ok("hold", {}).data["flight_state"] == "HOVER"
        bus.wait_state("HOVER", 3.0)
        assert bus.ok("land", {}).data["flight_state"] == "LANDING"
        bus.wait_state("LANDING", 3.0)
        landed = bus.wait_state("DISARMED", 25.0)
        assert landed.armed is False

        flown = [tel for _, tel in bus.snapshot_telemetry() if tel.t >= hover.t - 5.0]
        assert max(tel.state.pos[2] for tel in flown) == pytest.approx(1.0, abs=0.1)
        assert flown[-1].state.pos[2] < 0.1
        xs = [tel.state.pos[0] for tel in flown if tel.flight_state == "TRACKING"]
        assert max(xs) > 0.3, "the vehicle did not fly towards the circle"

        def all_states() -> list[str]:
            names = state_names(bus.events[n0:])
            return names if names and names[-1] == "DISARMED" else []

        names = bus.wait_for(all_states, 3.0)
        assert names == ["ARMED", "TAKEOFF", "HOVER", "TRACKING", "HOVER", "LANDING", "DISARMED"]
        assert not bus.decode_errors

    def test_state_events_name_the_state_before(self, disarmed: BusClient) -> None:
        # Leaves the vehicle hovering (the fuzz test below flies from wherever it is).
        bus = disarmed
        n0 = len(bus.snapshot_events())
        bus.ok("arm", {})
        bus.ok("takeoff", {"height": 1.0})
        bus.wait_state("HOVER", 20.0)

        def hover_event() -> list[Any]:
            return [e for e in bus.events[n0:] if e.kind == "state" and e.name == "HOVER"]

        evs = bus.wait_for(hover_event, 3.0)
        assert evs, "no HOVER state event"
        states = [e for e in bus.snapshot_events()[n0:] if e.kind == "state"]
        assert [e.name for e in states] == ["ARMED", "TAKEOFF", "HOVER"]
        for prev, ev in itertools.pairwise(states):
            assert ev.data == {"from": prev.name}, ev

    # ---- 6 fuzz --------------------------------------------------------------------------
    @pytest.mark.slow
    def test_fuzz_commands_while_hovering(self, vehicle: Vehicle, bus: BusClient) -> None:
        fly_to_hover(bus)
        original = bus.config()["gains"]
        pause(0.5)
        before = bus.next_status()
        seq_before = bus.telemetry[-1][1].seq
        payloads = fuzz_cases(random.Random(20240611), 300)
        names = {c for c, _ in payloads}
        problems: list[str] = []
        answered = 0
        accepted: collections.Counter[str] = collections.Counter()
        for i in range(0, len(payloads), 10):  # ten queries in flight at a time
            batch = payloads[i : i + 10]
            handlers = []
            for name, payload in batch:
                key = f"gcs/{self.VID}/cmd/{name}"
                handlers.append(bus.session.get(key, payload=payload, timeout=5.0))
            for (name, payload), handler in zip(batch, handlers, strict=True):
                replies = list(handler)
                if len(replies) != 1 or replies[0].ok is None:
                    problems.append(f"{name} {payload[:80]!r}: {len(replies)} replies")
                    continue
                try:
                    reply = decode_reply(replies[0].ok.payload.to_bytes())
                except ValueError as exc:
                    problems.append(f"{name} {payload[:80]!r}: bad reply {exc}")
                    continue
                if not reply.ok and not one_line(reply.error):
                    problems.append(f"{name} {payload[:80]!r}: error {reply.error!r}")
                if reply.ok:
                    accepted[name] += 1
                answered += 1
        assert not problems, f"{len(problems)} bad answers, e.g. {problems[:5]}"
        assert answered == len(payloads)
        assert {"gains", "trajectory", "takeoff"} <= names

        assert vehicle.proc.alive(), vehicle.proc.stderr()[-2000:]
        pause(1.0)
        after = bus.next_status()
        assert bus.wait_for(
            lambda: bus.telemetry and bus.telemetry[-1][1].seq > seq_before + RATE_HZ, 5.0
        ), "telemetry stopped after the fuzz"
        overruns = after.loop.overruns - before.loop.overruns
        ticks = round((after.t - before.t) * RATE_HZ)
        print(
            f"\nfuzz: {len(payloads)} queries, accepted {dict(accepted)}, loop overruns "
            f"+{overruns} in {ticks} ticks"
        )
        # Commands are answered off the loop's thread, so the fuzz must not stall it; what a
        # shared 2-core machine adds on its own (a few per thousand ticks) is allowed.
        assert overruns <= max(3, 0.02 * ticks), f"loop overran {overruns} times in {ticks}"
        assert after.loop.rate_hz == pytest.approx(RATE_HZ, rel=0.10)
        r = bus.ok("gains", {"gains": original})
        assert r.ok
        final = bus.next_status()
        assert final.controller == "smc" and final.plant_options == [], final
        assert not bus.decode_errors, bus.decode_errors[:3]

    def test_deeply_nested_payloads_get_one_reply(self, bus: BusClient) -> None:
        payloads = [
            ("gains", b"[" * 10_000 + b"]" * 10_000),
            ("gains", b'{"gains": ' + b"[" * 1_500 + b"]" * 1_500 + b"}"),
            (
                "trajectory",
                b'{"name": "circle", "params": {"a": '
                + b'{"a": ' * 3_000
                + b"1"
                + b"}" * 3_001
                + b"}",
            ),
        ]
        for name, raw in payloads:
            replies = bus.query_raw(keys.cmd(self.VID, name), raw, timeout=5.0)
            assert len(replies) == 1 and isinstance(replies[0], bytes), (name, replies)
            assert decode_reply(replies[0]).ok is False

    def test_long_but_valid_trajectory_does_not_block_estop(self, bus: BusClient) -> None:
        # Last in this class: it ends the flight, and the process may stay busy after it.
        body = {"name": "circle", "params": {"period": 3600.0, "laps": 1000}}
        pending = bus.session.get(
            keys.cmd(self.VID, "trajectory"), payload=json.dumps(body).encode(), timeout=3.0
        )
        pause(0.2)
        replies = bus.query_raw(keys.cmd(self.VID, "estop"), b"{}", timeout=3.0)
        assert len(replies) == 1 and isinstance(replies[0], bytes), f"estop: {replies}"
        assert decode_reply(replies[0]).ok
        answers = list(pending)
        assert len(answers) == 1 and answers[0].ok is not None, "trajectory: no reply"


# --------------------------------------------------------------------------- fuzz cases

_REAL = ("gains", "trajectory", "takeoff", "hold", "start", "plant", "reset", "disarm",
         "controller", "plant_options")  # fmt: skip
_FIELDS = (
    "gains",
    "name",
    "params",
    "waypoints",
    "height",
    "plant",
    "requester",
    "schema",
    "t",
    "x",
    "y",
    "z",
    "yaw",
    *GAIN_NAMES,
    "radius",
    "period",
    "laps",
    "center",
    "duration",
    "offset",
)
_GENERATORS = ("circle", "helix", "figure8", "fig7", "hover", "step", "nope", "")


def _number(rng: random.Random) -> Any:
    pick = rng.randrange(9)
    if pick == 0:
        return rng.randint(-5, 20)
    if pick == 1:
        return rng.uniform(-10.0, 10.0)
    if pick == 2:
        return rng.choice([10**30, -(2**63), 2**64, 1e308, -1e308, 5e-324, -0.0])
    if pick == 3:
        return rng.uniform(-1e6, 1e6)
    if pick == 4:
        return rng.choice([0, 1, -1, 0.5, 3.0])
    if pick == 5:
        return rng.random()
    if pick == 6:
        return rng.choice([True, False, None])
    if pick == 7:
        return str(rng.uniform(-5, 5))
    return rng.randint(-(10**6), 10**6)


def _text(rng: random.Random) -> str:
    pick = rng.randrange(4)
    if pick == 0:
        return ""
    if pick == 1:
        return rng.choice(_FIELDS + _GENERATORS)
    if pick == 2:
        return "".join(chr(rng.randrange(0x20, 0x2FFF)) for _ in range(rng.randrange(1, 20)))
    return "x" * rng.choice([100, 10_000])


def _value(rng: random.Random, depth: int = 0) -> Any:
    pick = rng.randrange(6 if depth < 4 else 3)
    if pick == 0:
        return _number(rng)
    if pick == 1:
        return _text(rng)
    if pick == 2:
        return None
    if pick == 3:
        return [_value(rng, depth + 1) for _ in range(rng.randrange(5))]
    if pick == 4:
        return {
            rng.choice(_FIELDS) if rng.random() < 0.7 else _text(rng): _value(rng, depth + 1)
            for _ in range(rng.randrange(5))
        }
    return rng.choice([[], {}, [[[]]], {"": {}}])


def _structured(rng: random.Random, name: str) -> Any:
    """A request that is close to a real one, with one or more fields off."""
    if name == "gains":
        return {"gains": {rng.choice((*GAIN_NAMES, "bogus")): _number(rng)}}
    if name == "trajectory":
        if rng.random() < 0.5:
            params = {
                rng.choice(_FIELDS[-6:]): rng.choice([_number(rng), [_number(rng)] * 3])
                for _ in range(rng.randrange(4))
            }
            return {"name": rng.choice(_GENERATORS), "params": params}
        return {
            "waypoints": [
                {k: _number(rng) for k in ("t", "x", "y", "z") if rng.random() < 0.95}
                for _ in range(rng.randrange(5))
            ]
        }
    if name == "takeoff":
        return {"height": _number(rng)}
    if name == "plant":
        return {"plant": rng.choice(["sim", "mavlink", "", _text(rng)])}
    if name == "controller":  # in the air every switch is refused, a good name or not
        return {"name": rng.choice(["smc", "pid", "pd", "", _text(rng)]),
                "params": {rng.choice(("kp", "kd", "bogus")): _value(rng)}}  # fmt: skip
    if name == "plant_options":  # near misses only: a real gust would push the hover away
        bad = rng.choice([{"name": "nope"}, {"name": "gust", "params": {"peak": _text(rng)}},
                          {"name": "gust", "params": {"bogus": 1.0}}, {"name": ""}])  # fmt: skip
        return {"options": [bad] * rng.randrange(1, 12)}
    return {"requester": _value(rng)}


def fuzz_cases(rng: random.Random, count: int) -> list[tuple[str, bytes]]:
    """(command name, payload) pairs: structured near-misses, random JSON, random bytes,
    broken JSON text, deep (but not pathological) nesting and huge numbers. No arm, estop
    or land, so the hovering flight is not ended."""
    cases: list[tuple[str, bytes]] = []
    for _ in range(count):
        name = rng.choice(_REAL) if rng.random() < 0.95 else rng.choice(["bogus", "ARM", "x"])
        kind = rng.randrange(7)
        if kind == 0:
            payload = json.dumps(_structured(rng, name)).encode()
        elif kind == 1:
            payload = json.dumps(_value(rng)).encode()
        elif kind == 2:
            payload = rng.randbytes(rng.randrange(0, 64))
        elif kind == 3:
            text = json.dumps(_structured(rng, name))
            i = rng.randrange(len(text) + 1)
            payload = (
                text[:i] + rng.choice(['"', "{", "]", ",", ":", "", "\\"]) + text[i + 1 :]
            ).encode()
        elif kind == 4:
            depth = rng.randrange(20, 300)
            payload = (
                ("[" * depth + "]" * depth)
                if rng.random() < 0.5
                else ('{"gains": ' + '{"a": ' * depth + "1" + "}" * depth + "}")
            ).encode()
        elif kind == 5:
            payload = rng.choice(
                [
                    b'{"height": NaN}',
                    b'{"height": -Infinity}',
                    b'{"height": 1e99999}',
                    b'{"height": ' + b"9" * 5000 + b"}",
                    b'{"gains": {"lambda_x": 1' + b"0" * 400 + b"}}",
                    b"\x00" * 32,
                    b" ",
                ]
            )
        else:
            payload = json.dumps(
                {rng.choice(_FIELDS): _value(rng) for _ in range(rng.randrange(1, 4))}
            ).encode()
        cases.append((name, payload))
    return cases


# --------------------------------------------------------------------------- windy vehicle


class TestWindyVehicle:
    """One controller with a steady wind in x and a 1 s operator timeout."""

    VID = WIND_VID

    @pytest.fixture
    def vehicle(self, windy_vehicle: Vehicle) -> Vehicle:
        return windy_vehicle

    @pytest.fixture
    def bus(self, vehicle: Vehicle) -> BusClient:
        assert vehicle.proc.alive(), vehicle.proc.stderr()[-2000:]
        return vehicle.bus

    # ---- 5 a gain change shows in the flight ------------------------------------------
    @pytest.mark.slow
    def test_raising_sigma_x_shrinks_the_wind_offset(self, bus: BusClient) -> None:
        assert bus.ok("gains", {"gains": {"sigma_x": 1.5}}).ok
        fly_to_hover(bus)
        pause(2.5)
        now = bus.telemetry[-1][1].t

        def offset(t0: float, t1: float) -> float:
            return mean([tel.state.pos[0] - tel.ref.pos[0] for tel in samples_between(bus, t0, t1)])

        before = offset(now - 1.0, now)
        r = bus.ok("gains", {"gains": {"sigma_x": 6.0}})
        assert r.data["ramp_s"] == 0.5 and r.data["new"] == {"sigma_x": 6.0}
        st = bus.wait_status(lambda s: s.gains["sigma_x"] == 6.0, 3.0)
        assert st is not None
        changed = st.t
        assert bus.wait_for(
            lambda: bus.telemetry and bus.telemetry[-1][1].t > changed + 3.5, 10.0
        ), "telemetry did not go on after the gain change"
        after = offset(changed + 2.5, changed + 3.5)
        print(f"\nwind x offset: sigma_x 1.5 -> {before * 1e3:.2f} mm, 6 -> {after * 1e3:.2f} mm")
        assert before > 0.002, f"wind should push the vehicle off in +x, got {before * 1e3:.2f} mm"
        assert abs(after) < 0.6 * abs(before)
        st = bus.next_status()
        # loop_degraded says the machine is loaded, not that the flight went wrong.
        assert st.flight_state == "HOVER" and set(st.faults) <= {"loop_degraded"}

    # ---- 7 operator loss -----------------------------------------------------------------
    @pytest.mark.slow
    def test_operator_loss_while_tracking_holds(self, bus: BusClient) -> None:
        fly_to_hover(bus)
        bus.start_heartbeats(5.0)
        try:
            seen = bus.wait_status(
                lambda s: s.operator_age_s is not None and s.operator_age_s < 0.5, 3.0
            )
            assert seen is not None, "the controller did not see the heartbeats"
            assert bus.ok("trajectory", {"name": "circle", "params": {"laps": 1}}).ok
            n0 = len(bus.snapshot_events())
            assert bus.ok("start", {}).data["flight_state"] == "TRACKING"
            pause(1.5)  # heartbeats flowing: still tracking, no fault
            st = bus.next_status()
            assert st.flight_state == "TRACKING" and "operator_lost" not in st.faults
        finally:
            bus.stop_heartbeats()
        stopped = time.monotonic()
        lost = bus.wait_status(
            lambda s: "operator_lost" in s.faults and s.flight_state == "HOVER", 3.0
        )
        assert lost is not None, f"no operator_lost + HOVER within 3 s; last {bus.latest_status()}"
        print(f"\noperator loss seen {time.monotonic() - stopped:.2f} s after the last beat")

        def fault_events() -> list[Any]:
            return [e for e in bus.events[n0:] if e.kind == "fault" and e.name == "operator_lost"]

        faults = bus.wait_for(fault_events, 2.0)
        assert faults and faults[0].ok is False and one_line(faults[0].detail)

        def held() -> list[str]:
            names = state_names(bus.events[n0:])
            return names if names and names[-1] == "HOVER" else []

        names = bus.wait_for(held, 2.0)
        assert names and "TRACKING" in names, [
            (e.t, e.kind, e.name, e.data) for e in bus.snapshot_events()[n0:]
        ]


# --------------------------------------------------------------------------- 8 sim clock


def _run_parallel(
    commands: list[list[str]], reap: list[subprocess.Popen[Any]], timeout: float = 60.0
) -> list[tuple[int, str, str]]:
    """Runs the commands side by side; (exit code, stdout, stderr) of each."""
    procs = []
    for cmd in commands:
        procs.append(
            subprocess.Popen(
                cmd,
                cwd=REPO,
                env=child_env(),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
        reap.append(procs[-1])
    out: list[tuple[int, str, str]] = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=timeout)
        out.append((p.returncode, stdout, stderr))
    return out


@pytest.mark.slow  # four whole runs, 25 s alone and 90 s on a loaded machine
def test_sim_clock_controller_equals_gcs_sim(reap: list[subprocess.Popen[Any]]) -> None:
    commands = []
    for scenario in ("circle", "step"):
        commands.append(
            gcs_command(
                "controller",
                "--vehicle",
                "s1",
                "--no-bus",
                "--clock",
                "sim",
                "--scenario",
                scenario,
                "--duration",
                "6",
                "--json",
            )
        )
        commands.append(gcs_command("sim", scenario, "--duration", "6", "--json"))
    results = _run_parallel(commands, reap)
    for rc, _, stderr in results:
        assert rc == 0, stderr[-2000:]
    summaries = [json.loads(stdout) for _, stdout, _ in results]
    for ctrl, sim in (summaries[0:2], summaries[2:4]):
        assert ctrl["scenario"] == sim["scenario"]
        for axis in ("x", "y", "z"):
            assert ctrl["rmse_mm"][axis] == pytest.approx(sim["rmse_mm"][axis], rel=1e-9)
        assert ctrl["rmse_mm"]["x"] > 0
        assert ctrl["loop"] == {"overruns": 0, "clock": "sim"}


# --------------------------------------------------------------------------- 9 command lines


def test_bad_command_lines_exit_2_with_one_line(reap: list[subprocess.Popen[Any]]) -> None:
    free = f"tcp/127.0.0.1:{free_tcp_port()}"
    holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        holder.bind(("127.0.0.1", 0))
        holder.listen(1)
        busy = holder.getsockname()[1]
        cases = [
            (["controller"], "--vehicle"),
            (["controller", "--vehicle", "bad id!", "--listen", free], "bad id!"),
            (["controller", "--vehicle", "v1", "--rate", "0", "--listen", free], "--rate"),
            (["controller", "--vehicle", "v1", "--listen", "garbage"], "garbage"),
            (
                ["controller", "--vehicle", "v1", "--listen", f"tcp/127.0.0.1:{busy}"],
                str(busy),
            ),
        ]
        results = _run_parallel([gcs_command(*argv) for argv, _ in cases], reap)
    finally:
        holder.close()
    for (argv, named), (rc, stdout, stderr) in zip(cases, results, strict=True):
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert rc == 2, (argv, rc, stderr[-2000:])
        assert "Traceback" not in stderr, (argv, stderr[-2000:])
        assert len(lines) == 1, (argv, stderr[-2000:])
        assert named in lines[0], (argv, lines[0])
        assert stdout == "", (argv, stdout)
