"""Roles on the bus, enforced by Zenoh itself (``gcs secure init``), with real processes.

A real ``gcs controller`` listens with the lab's ``controller.json5`` (TLS with client
certificates, user/password, ``access_control``) on a loopback port; each role connects
with its own file. Nothing here filters anything itself: every refusal is Zenoh's.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from e2e.conftest import REPO, child_env, gcs_command, stop_process
from gcs.bus import keys
from gcs.bus.messages import Heartbeat, decode_reply, decode_status, encode
from gcs.bus.session import free_tcp_port, load_config
from gcs.secure import init_lab

VID = "sec1"


def _wait(predicate: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / 0.05) + 1):
        if predicate():
            return True
        if time.monotonic() > deadline:
            break
        time.sleep(0.05)
    return predicate()


class Peer:
    """A Zenoh session of one role that records what it sees of the vehicle."""

    def __init__(self, config: zenoh.Config) -> None:
        self.session = zenoh.open(config)
        self.lock = threading.Lock()
        self.telemetry = 0
        self.status: list[Any] = []
        self.alive = threading.Event()
        self._subs = [
            self.session.declare_subscriber(keys.telemetry(VID), self._on_telemetry),
            self.session.declare_subscriber(keys.status(VID), self._on_status),
            self.session.liveliness().declare_subscriber(
                keys.alive(VID), lambda _: self.alive.set(), history=True
            ),
        ]

    def _on_telemetry(self, sample: Any) -> None:
        with self.lock:
            self.telemetry += 1

    def _on_status(self, sample: Any) -> None:
        with self.lock:
            self.status.append(decode_status(sample.payload))

    def latest(self) -> Any:
        with self.lock:
            return self.status[-1] if self.status else None

    def command(self, name: str, body: dict[str, Any] | None = None) -> bool | None:
        """True/False: the controller's answer; None: no answer at all (refused by Zenoh)."""
        data = json.dumps({**(body or {}), "requester": "test"}).encode()
        replies = list(self.session.get(keys.cmd(VID, name), payload=data, timeout=1.5))
        for reply in replies:
            if reply.ok is not None:
                return decode_reply(reply.ok.payload).ok
        return None

    def heartbeat(self) -> None:
        beat = Heartbeat(operator="test", stamp_ns=time.time_ns())
        self.session.put(keys.heartbeat(VID), encode(beat))

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()  # type: ignore[no-untyped-call]


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, str]]:
    directory = tmp_path_factory.mktemp("lab")
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    init_lab(directory, listen=endpoint)
    err = (directory / "controller.err").open("wb")
    argv = gcs_command("controller", "--vehicle", VID, "--operator-timeout", "0", "--no-log")
    argv += ["--zenoh", str(directory / "controller.json5")]
    proc = subprocess.Popen(argv, cwd=REPO, env=child_env(), stdout=subprocess.DEVNULL, stderr=err)
    try:
        yield directory, endpoint
    finally:
        stop_process(proc)
        err.close()


def _peer(lab: tuple[Path, str], role: str) -> Peer:
    peer = Peer(load_config(lab[0] / f"{role}.json5"))
    if not peer.alive.wait(60.0):
        peer.close()
        raise AssertionError(f"{role}: the controller's liveliness token never came")
    return peer


def _stranger(lab: tuple[Path, str], **extra: Any) -> Peer:
    """A peer that trusts the lab's CA (so TLS can start) but has no role's credentials."""
    tls: dict[str, Any] = {"root_ca_certificate": str(lab[0] / "ca.pem"), **extra}
    cfg = {
        "mode": "peer",
        "listen": {"endpoints": []},
        "connect": {"endpoints": [lab[1]]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": tls}},
    }
    return Peer(zenoh.Config.from_json5(json.dumps(cfg)))


@pytest.mark.slow
def test_observer_sees_telemetry_and_can_command_nothing(lab: tuple[Path, str]) -> None:
    observer = _peer(lab, "observer")
    try:
        assert _wait(lambda: observer.telemetry > 60 and observer.latest() is not None, 10.0)
        config = list(observer.session.get(keys.config(VID), timeout=2.0))
        assert config and config[0].ok is not None
        assert json.loads(config[0].ok.payload.to_bytes())["vehicle"] == VID
        for name, body in (("arm", None), ("estop", None), ("gains", {"gains": {"lambda_x": 3.0}})):
            assert observer.command(name, body) is None, f"observer got an answer to {name}"
        for _ in range(10):
            observer.heartbeat()
            time.sleep(0.05)
        time.sleep(1.0)
        status = observer.latest()
        assert status.armed is False and status.gains["lambda_x"] == 2.0
        assert status.operator_age_s is None, "an observer's heartbeat reached the controller"
    finally:
        observer.close()


@pytest.mark.slow
def test_a_peer_without_credentials_gets_nothing(lab: tuple[Path, str]) -> None:
    stranger = _stranger(lab)
    # The operator's certificate without the operator's password is not enough either.
    half = _stranger(
        lab,
        connect_certificate=str(lab[0] / "operator.pem"),
        connect_private_key=str(lab[0] / "operator.key"),
        enable_mtls=True,
    )
    try:
        for peer in (stranger, half):
            assert not peer.alive.wait(3.0)
            assert peer.telemetry == 0
            assert peer.command("arm") is None and peer.command("estop") is None
    finally:
        stranger.close()
        half.close()


@pytest.mark.slow
def test_operator_commands_and_heartbeats(lab: tuple[Path, str]) -> None:
    operator = _peer(lab, "operator")
    try:
        assert _wait(lambda: operator.latest() is not None, 10.0)
        assert operator.command("gains", {"gains": {"lambda_x": 2.5}}) is True
        operator.heartbeat()
        assert _wait(lambda: operator.latest().operator_age_s is not None, 5.0)
        assert operator.command("arm") is True
        assert _wait(lambda: operator.latest().armed, 5.0)
        assert operator.command("estop") is True
        assert _wait(lambda: not operator.latest().armed, 5.0)
        assert operator.command("reset") is True
        assert operator.command("gains", {"gains": {"lambda_x": 2.0}}) is True
    finally:
        operator.close()


@pytest.mark.slow
def test_only_the_mocap_role_reaches_the_mocap_topic(tmp_path: Path) -> None:
    """A listener with the lab's controller config (the same access control as the
    controller) counts the poses and commands that each role gets through."""
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    init_lab(tmp_path, listen=endpoint)
    listener = zenoh.open(load_config(tmp_path / "controller.json5"))
    got: dict[str, int] = {"mocap": 0, "cmd": 0}
    lock = threading.Lock()

    def count(what: str) -> Callable[[Any], None]:
        def on(item: Any) -> None:
            with lock:
                got[what] += 1

        return on

    sub = listener.declare_subscriber(keys.mocap(VID), count("mocap"))
    queryable = listener.declare_queryable(keys.cmd_all(VID), count("cmd"))
    peers = {
        role: Peer(load_config(tmp_path / f"{role}.json5"))
        for role in ("observer", "operator", "mocap")
    }
    try:
        time.sleep(1.5)  # sessions up, declarations exchanged
        for role in ("observer", "operator"):
            for _ in range(5):
                peers[role].session.put(
                    keys.mocap(VID), b'{"stamp_ns": 1, "pos": [0,0,0], "quat": [1,0,0,0]}'
                )
        time.sleep(0.5)
        assert got["mocap"] == 0, "a pose from the observer or the operator got through"
        for _ in range(5):
            peers["mocap"].session.put(
                keys.mocap(VID), b'{"stamp_ns": 1, "pos": [0,0,0], "quat": [1,0,0,0]}'
            )
        assert _wait(lambda: got["mocap"] == 5, 3.0), got
        list(peers["mocap"].session.get(keys.cmd(VID, "arm"), timeout=1.0))
        list(peers["observer"].session.get(keys.cmd(VID, "arm"), timeout=1.0))
        assert got["cmd"] == 0, "the mocap or the observer role reached a command"
        list(peers["operator"].session.get(keys.cmd(VID, "arm"), timeout=1.0))
        assert _wait(lambda: got["cmd"] == 1, 3.0), got
    finally:
        for peer in peers.values():
            peer.close()
        sub.undeclare()
        queryable.undeclare()
        listener.close()  # type: ignore[no-untyped-call]


def test_a_lan_endpoint_without_authentication_is_refused_at_start() -> None:
    # 192.0.2.1 is TEST-NET-1: the refusal comes before any socket is opened.
    out = subprocess.run(
        gcs_command("controller", "--vehicle", "x", "--connect", "tcp/192.0.2.1:7447"),
        cwd=REPO, env=child_env(), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--insecure" in lines[0], out.stderr
    assert "connect endpoint tcp/192.0.2.1:7447" in lines[0]


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


@pytest.mark.slow
def test_mocap_cannot_be_hijacked(tmp_path: Path) -> None:
    """A real controller on the MAVLink emulator with ``--mocap zenoh``: a second publisher
    with stamps an hour ahead, or with another bridge id, neither moves the estimate nor
    locks out the live bridge; a 1 m jump after a gap is not taken as a fresh fix; each
    raises a fault and an event."""
    from e2e.conftest import start_vehicle
    from gcs.bus.messages import Pose
    from gcs.bus.session import default_config

    port = _free_udp_port()
    emu = subprocess.Popen(
        gcs_command("vehicle-emulator", "--listen", f"udpin:127.0.0.1:{port}"),
        cwd=REPO, env=child_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    args = ["--plant", "mavlink", "--mavlink", f"udpout:127.0.0.1:{port}", "--mocap", "zenoh",
            "--mocap-bridge", "vicon-1", "--operator-timeout", "0", "--no-log"]  # fmt: skip
    gen = start_vehicle("hijack", args, tmp_path)
    v = next(gen)
    key = keys.mocap("hijack")
    live = threading.Event()
    live.set()
    stop = threading.Event()
    honest_x = [0.0]

    def honest(session: Any) -> None:
        for _ in range(6000):  # 100 Hz, bounded (60 s)
            if stop.is_set():
                return
            if live.is_set():
                pose = Pose(stamp_ns=time.time_ns(), pos=(honest_x[0], 0.0, 0.0),
                            quat=(1, 0, 0, 0), source="vicon-1")  # fmt: skip
                session.put(key, encode(pose))
            time.sleep(0.01)

    bridge = zenoh.open(default_config(connect=[v.proc.endpoint]))
    intruder = zenoh.open(default_config(connect=[v.proc.endpoint]))
    thread = threading.Thread(target=honest, args=(bridge,), daemon=True)
    try:
        bus = v.bus
        # Before the live bridge: another id, even first, is not the configured bridge.
        for _ in range(400):  # until the peers have met, then 20 more (bounded: 4 s)
            pose = Pose(stamp_ns=time.time_ns(), pos=(1.0, 0.0, 0.0), quat=(1, 0, 0, 0),
                        source="intruder")  # fmt: skip
            intruder.put(key, encode(pose))
            time.sleep(0.01)
            if "mocap_source" in bus.latest_status().faults:
                break
        assert "mocap_source" in bus.latest_status().faults
        assert bus.latest_status().mocap_age_s is None, "an unconfigured bridge was acquired"
        thread.start()

        def fresh() -> bool:
            st = bus.latest_status()
            return st is not None and st.mocap_age_s is not None and st.mocap_age_s < 0.1

        assert bus.wait_for(fresh, 20.0), "the live bridge was never acquired"
        # An hour ahead, with the live bridge's own id: refused, and the live bridge stays.
        for k in range(100):
            ahead = time.time_ns() + 3600 * 10**9
            pose = Pose(stamp_ns=ahead + k, pos=(0.6, 0.0, 0.0), quat=(1, 0, 0, 0),
                        source="vicon-1")  # fmt: skip
            intruder.put(key, encode(pose))
            time.sleep(0.005)
        # Another bridge id with good stamps: refused as a source change.
        for _ in range(20):
            pose = Pose(stamp_ns=time.time_ns(), pos=(0.0, 0.0, 0.0), quat=(1, 0, 0, 0),
                        source="intruder")  # fmt: skip
            intruder.put(key, encode(pose))
            time.sleep(0.005)
        assert bus.wait_for(
            lambda: "mocap_rejects" in bus.latest_status().faults, 5.0
        )  # 100 future stamps in 0.5 s
        assert fresh(), "the live bridge was locked out"
        assert abs(bus.telemetry[-1][1].state.pos[0]) < 0.05, "the estimate moved"
        # A gap, then the live bridge (or anyone) 1 m away: not a fresh fix.
        live.clear()
        time.sleep(0.8)
        honest_x[0] = 1.0
        live.set()
        assert bus.wait_for(lambda: "mocap_step" in bus.latest_status().faults, 5.0)

        def unseen() -> bool:  # the 1 m poses keep coming, and none of them is taken
            age = bus.latest_status().mocap_age_s
            return age is not None and age > 1.5

        assert bus.wait_for(unseen, 5.0), "a 1 m jump was taken"
        names = {e.name for e in bus.events if e.kind == "fault"}
        assert {"mocap_source", "mocap_rejects", "mocap_step"} <= names
        honest_x[0] = 0.0  # back where it was predicted: reacquired after 3 agreeing fixes
        assert bus.wait_for(fresh, 5.0), "never reacquired"
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(5.0)
        bridge.close()  # type: ignore[no-untyped-call]
        intruder.close()  # type: ignore[no-untyped-call]
        with contextlib.suppress(StopIteration):
            next(gen)
        stop_process(emu)


@pytest.mark.slow
def test_an_operator_for_named_vehicles_commands_only_those(tmp_path: Path) -> None:
    """``gcs secure init --vehicle qd9``: the operator reaches qd9's commands, not sec1's."""
    endpoint = f"tls/127.0.0.1:{free_tcp_port()}"
    init_lab(tmp_path, listen=endpoint, vehicles=["qd9"])
    listener = zenoh.open(load_config(tmp_path / "controller.json5"))
    got: list[str] = []
    lock = threading.Lock()

    def on_query(query: Any) -> None:
        with lock:
            got.append(str(query.key_expr))
        query.reply(query.key_expr, b'{"ok": true}')

    queryables = [listener.declare_queryable(keys.cmd_all(v), on_query) for v in ("qd9", VID)]
    operator = zenoh.open(load_config(tmp_path / "operator.json5"))
    try:
        assert _wait(lambda: bool(list(operator.get(keys.cmd("qd9", "arm"), timeout=0.5))), 10.0)
        assert not list(operator.get(keys.cmd(VID, "arm"), timeout=1.0))
        with lock:
            assert set(got) == {"gcs/qd9/cmd/arm"}
    finally:
        operator.close()  # type: ignore[no-untyped-call]
        for q in queryables:
            q.undeclare()
        listener.close()  # type: ignore[no-untyped-call]
