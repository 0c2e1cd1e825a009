"""`gcs mocap --system optitrack` against a NatNet server on loopback.

The server (natnet_server.py) is written from NatNet's public packet format; the bridge
reads it through libmotioncapture's own NatNet parser, so this is the protocol a lab's
Motive speaks: connect and data descriptions on the command port, frames on the data port,
unicast (NatNet 4.1, Motive 3.x) or multicast on the loopback interface (NatNet 3.1,
Motive 2.x).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import pytest
from natnet_server import NAT_CONNECT, NAT_REQUEST_MODELDEF, NatNetServer

from gcs.bus.messages import Pose, decode_pose
from gcs.bus.session import default_config, free_tcp_port, open_session

H = math.sqrt(0.5)
C10, S10 = math.cos(math.radians(10)), math.sin(math.radians(10))
SENTINEL = (7.0, 7.0, 7.0)  # streamed for a body whose tracking is lost: never published


def _wait(what: str, ok: Callable[[], bool], seconds: float = 20.0) -> None:
    deadline = time.monotonic() + seconds
    while not ok():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _close(a: Any, b: Any, tol: float = 1e-6) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


# Each case: the stream's NatNet version, multicast or not, the bridge's axes flag, and for
# each body what Motive streams (position m, quaternion w x y z) and what must come back
# on the bus (z up). Worked by hand: y-up turns +90 deg about x, so Motive's (x, y, z) is our
# (x, -z, y); a turn about Motive's y (up) is one about our z, one about Motive's z is one
# about our -y.
CASES = {
    "natnet4.1-unicast-y-up": (
        (4, 1, 0, 0),
        None,
        [],
        {
            "cf1": (((1.0, 1.5, -2.0), (H, 0.0, H, 0.0)), ((1.0, 2.0, 1.5), (H, 0.0, 0.0, H))),
            "cf2": (
                ((-0.5, 0.8, 0.25), (C10, 0.0, 0.0, S10)),
                ((-0.5, -0.25, 0.8), (C10, 0.0, -S10, 0.0)),
            ),
        },
    ),
    "natnet3.1-multicast-z-up": (
        (3, 1, 0, 0),
        "239.255.42.99",
        ["--axes", "z-up", "--interface", "127.0.0.1"],
        {
            "cf1": (((1.0, 1.5, -2.0), (H, 0.0, 0.0, H)), ((1.0, 1.5, -2.0), (H, 0.0, 0.0, H))),
            "cf2": (
                ((-0.5, 0.8, 0.25), (C10, 0.0, S10, 0.0)),
                ((-0.5, 0.8, 0.25), (C10, 0.0, S10, 0.0)),
            ),
        },
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_optitrack_stream_gives_the_poses_back_and_a_lost_body_is_published_invalid(
    case: str,
) -> None:
    version, multicast, flags, bodies = CASES[case]
    port = free_tcp_port()
    session = open_session(default_config(listen=[f"tcp/127.0.0.1:{port}"]))
    poses: dict[str, list[Pose]] = {"qd1": [], "qd2": []}
    status: list[dict[str, Any]] = []
    for vehicle, out in poses.items():
        session.declare_subscriber(
            f"gcs/{vehicle}/mocap",
            lambda s, out=out: out.append(decode_pose(s.payload.to_bytes())),
        )
    session.declare_subscriber(
        "gcs/mocap/motive-1/status", lambda s: status.append(json.loads(s.payload.to_bytes()))
    )
    server = NatNetServer(["cf1", "cf2"], version=version, multicast=multicast, max_seconds=90)
    for name, ((pos, quat), _) in bodies.items():
        server.set(name, pos, quat)
    server.start()
    cmd = [
        *(sys.executable, "-m", "gcs", "mocap", "--system", "optitrack"),
        *("--host", "127.0.0.1", "--port", str(server.command_port)),
        *("--body", "cf1=qd1", "--body", "cf2=qd2", "--bridge-id", "motive-1"),
        *("--connect", f"tcp/127.0.0.1:{port}", "--frames", "20000", *flags),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:

        def running(what: str, ok: Callable[[], bool]) -> None:
            _wait(what, lambda: ok() or proc.poll() is not None)
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""

        running("poses of both bodies", lambda: min(map(len, poses.values())) >= 30)
        assert server.requests[:2] == [NAT_CONNECT, NAT_REQUEST_MODELDEF]
        for name, vehicle in (("cf1", "qd1"), ("cf2", "qd2")):
            want_pos, want_quat = bodies[name][1]
            got = poses[vehicle][-1]
            assert got.source == "motive-1"
            assert _close(got.pos, want_pos), (name, got.pos, want_pos)
            assert _close(got.quat, want_quat), (name, got.quat, want_quat)
        stamps = [p.stamp_ns for p in poses["qd1"]]
        assert stamps == sorted(stamps)

        # Motive still streams cf1, somewhere else, with "tracking valid" cleared.
        server.set("cf1", SENTINEL, (1.0, 0.0, 0.0, 0.0), tracked=False)

        def lost() -> bool:
            return bool(status) and not status[-1]["bodies"]["cf1"]["tracked"]

        running("the status to say cf1 is lost", lost)
        missing = status[-1]["bodies"]["cf1"]["missing"]
        n2 = len(poses["qd2"])
        running("cf2 to go on", lambda: len(poses["qd2"]) >= n2 + 30)
        running(
            "more frames without cf1",
            lambda: lost() and status[-1]["bodies"]["cf1"]["missing"] > missing,
        )
        running("cf1 published as lost", lambda: not poses["qd1"][-1].valid)

        server.set("cf1", (0.25, 1.0, 0.5), (1.0, 0.0, 0.0, 0.0))
        back = (0.25, -0.5, 1.0) if not flags else (0.25, 1.0, 0.5)
        running("cf1 back", lambda: bool(poses["qd1"]) and _close(poses["qd1"][-1].pos, back))
        running("the status to say cf1 is tracked", lambda: status[-1]["bodies"]["cf1"]["tracked"])
        assert status[-1]["system"] == "optitrack" and status[-1]["rate_hz"] > 0
        seen = [p.pos for p in poses["qd1"]]
        assert not any(math.dist(p, (0.0, 0.0, 0.0)) > 8.0 for p in seen)  # never SENTINEL
        invalid = [p for p in poses["qd1"] if not p.valid]
        assert invalid and all(p.pos == (0.0, 0.0, 0.0) for p in invalid)  # not its last pose
        assert all(p.valid for p in poses["qd2"])
    finally:
        proc.kill()
        proc.wait(10)
        server.stop()
        session.close()


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--system", "vicon", "--port", "801"], "--port"),
        (["--system", "optitrack", "--port", "70000"], "--port"),
        (["--system", "qualisys", "--interface", "10.0.0.1"], "--interface"),
        (["--system", "optitrack", "--interface", "eth0"], "--interface"),
    ],
)
def test_port_and_interface_errors_name_the_flag(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from gcs.cli import main as gcs_main

    assert gcs_main(["mocap", *argv, "--body", "cf1=qd1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and flag in err and "Traceback" not in err


def test_optitrack_host_name_is_resolved_before_libmotioncapture(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """libmotioncapture takes a numeric address only; a name that does not resolve is one
    line naming --host, not a C++ exception."""
    from gcs.cli import main as gcs_main

    argv = ["mocap", "--system", "optitrack", "--host", "no-such-host.invalid", "--body", "a=qd1"]
    assert gcs_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "--host" in err.splitlines()[-1] and "Traceback" not in err
