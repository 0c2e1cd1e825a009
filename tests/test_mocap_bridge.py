"""gcs mocap: axis and unit conventions, offsets, health, the CLI's errors and a real run."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.bus.messages import decode_pose
from gcs.cli import main as gcs_main
from gcs.mocap._convention import BodyOffset, Convention, Health, circle_pose, to_project
from gcs.mocap.bridge import Bridge, BridgeConfig, Frame

H = math.sqrt(0.5)
ZUP_M = Convention()


def close(a: tuple[float, ...], b: tuple[float, ...], tol: float = 1e-9) -> bool:
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_mm_becomes_m() -> None:
    p, q = to_project((1000.0, -250.0, 1500.0), (1, 0, 0, 0), Convention(unit="mm"))
    assert close(p, (1.0, -0.25, 1.5)) and close(q, (1, 0, 0, 0))


def test_y_up_height_becomes_z_and_z_becomes_minus_y() -> None:
    # Motive: x right, y up, z toward the viewer; here x stays, up is z, Motive's z is -y.
    p, _ = to_project((0.5, 2.0, 0.25), (1, 0, 0, 0), Convention(axes="y-up"))
    assert close(p, (0.5, -0.25, 2.0))


def test_y_up_yaw_about_vertical_is_yaw_about_z() -> None:
    # 90 deg about Motive's y (its vertical) must read as 90 deg about our z.
    _p, q = to_project((0, 0, 0), (H, 0, H, 0), Convention(axes="y-up"))
    assert close(q, (H, 0, 0, H), 1e-12)


def test_offset_is_in_the_body_frame_and_yaw_turns_the_nose() -> None:
    # Body yawed 90 deg: its x is the world's y, so a 0.1 m offset along body x goes to +y.
    off = BodyOffset(pos=(0.1, 0.0, -0.05), yaw=math.pi / 2)
    p, q = to_project((1.0, 1.0, 1.0), (H, 0, 0, H), ZUP_M, off)
    assert close(p, (1.0, 1.1, 0.95), 1e-12)
    assert close(q, (0.0, 0.0, 0.0, 1.0), 1e-12)  # 180 deg yaw in all


def test_nonfinite_and_zero_quaternion_refused() -> None:
    with pytest.raises(ValueError):
        to_project((math.nan, 0, 0), (1, 0, 0, 0), ZUP_M)
    with pytest.raises(ValueError):
        to_project((0, 0, 0), (0, 0, 0, 0), ZUP_M)


finite = st.floats(-100, 100, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(lambda q: sum(v * v for v in q) > 1e-3)


@given(st.tuples(finite, finite, finite), quats, st.sampled_from(["z-up", "y-up"]))
def test_distance_and_unit_norm_are_kept(
    pos: tuple[float, float, float], quat: tuple[float, float, float, float], axes: str
) -> None:
    p, q = to_project(pos, quat, Convention(axes=axes))  # type: ignore[arg-type]
    assert math.isclose(math.dist(p, (0, 0, 0)), math.dist(pos, (0, 0, 0)), abs_tol=1e-9)
    assert math.isclose(sum(v * v for v in q), 1.0, abs_tol=1e-9) and q[0] >= 0


@given(st.floats(0, 1000), st.floats(0, 3), st.floats(1, 100))
def test_circle_stays_on_its_radius(t: float, radius: float, period: float) -> None:
    p, _q = circle_pose(t, center=(1.0, 2.0, 1.0), radius=radius, period=period)
    assert math.isclose(math.dist(p[:2], (1.0, 2.0)), radius, abs_tol=1e-9) and p[2] == 1.0


def test_health_rate_latency_missing_jumps() -> None:
    h = Health(window_s=10.0, jump_m=0.3)
    for i in range(121):
        h.frame(i / 120)
        h.latency(i / 120, 0.0001 if i < 120 else 0.005)
    assert math.isclose(h.rate_hz(), 120.0)
    p50, p99 = h.latency_ms()
    assert math.isclose(p50, 0.1) and math.isclose(p99, 0.1)  # 1 slow frame of 121 < 1 %
    h.seen("cf1", (0, 0, 1))
    h.seen("cf1", (0.5, 0, 1))  # 0.5 m in a frame: a jump
    h.lost("cf1")
    h.seen("cf1", (5, 0, 1))  # after a loss: not a jump
    b = h.summary()["bodies"]["cf1"]  # type: ignore[index]
    assert b == {"frames": 3, "missing": 1, "jumps": 1, "tracked": True}


def _config(**kw: object) -> BridgeConfig:
    base: dict[str, object] = {
        "system": "mock",
        "bodies": {"cf1": "qd1", "cf2": "qd2"},
        "convention": Convention(axes="y-up", unit="mm"),
        "bridge_id": "motive-1",
    }
    base.update(kw)
    return BridgeConfig(**base)  # type: ignore[arg-type]


def test_bridge_publishes_converted_pose_and_a_lost_body_as_invalid() -> None:
    out: list[tuple[str, bytes]] = []
    bridge = Bridge(_config(), lambda k, v: out.append((k, v)))
    frame = Frame(5, 1_700_000_000_000_000_000, {"cf1": ((100.0, 1000.0, 0.0), (1, 0, 0, 0))})
    assert bridge.handle(frame) == 2  # cf1's pose, and cf2 (not in the frame) as lost
    poses = {key: decode_pose(payload) for key, payload in out}
    pose = poses["gcs/qd1/mocap"]
    assert pose.valid and pose.source == "motive-1"
    assert pose.stamp_ns == 1_700_000_000_000_000_000
    assert close(tuple(pose.pos), (0.1, 0.0, 1.0), 1e-12)
    assert not poses["gcs/qd2/mocap"].valid
    out.clear()
    bridge.handle(Frame(6, 1, {"cf1": ((math.nan, 0.0, 0.0), (1, 0, 0, 0))}))
    lost = [decode_pose(payload) for _, payload in out]
    assert len(lost) == 2 and not any(p.valid for p in lost)  # invalid, not the last pose
    assert all(p.pos == (0.0, 0.0, 0.0) for p in lost)
    s = bridge.health.summary()["bodies"]
    assert s["cf1"]["missing"] == 1 and s["cf2"]["missing"] == 2  # type: ignore[index]


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--system", "nope", "--body", "a=qd1"], "--system"),
        (["--body", "a"], "--body"),
        (["--body", "a=bad/id"], "--body"),
        (["--body", "a=qd1", "--rate", "5000"], "--rate"),
        (["--body", "a=qd1", "--radius", "-1"], "--radius"),
        (["--body", "a=qd1", "--axes", "x-up"], "--axes"),
        (["--body", "a=qd1", "--config", "/nonexistent.toml"], "--config"),
        ([], "--body"),
    ],
)
def test_bad_flags_one_line_naming_the_flag(
    argv: list[str], flag: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert gcs_main(["mocap", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and flag in err and "Traceback" not in err


def test_toml_config(tmp_path: object) -> None:
    from pathlib import Path

    from gcs.mocap.cli import config_from_args

    f = Path(str(tmp_path)) / "lab.toml"
    f.write_text(
        'system = "optitrack"\nhost = "10.0.0.2"\nbridge_id = "motive-1"\nunit = "mm"\n'
        '[bodies]\ncf1 = "qd1"\n[offsets.cf1]\npos = [0.0, 0.0, -0.03]\nyaw_deg = 90\n'
    )
    cfg, _ = config_from_args(["--config", str(f), "--body", "cf2=qd2"])
    assert cfg.system == "optitrack" and cfg.host == "10.0.0.2"
    assert cfg.convention == Convention(axes="y-up", unit="mm")
    assert dict(cfg.bodies) == {"cf1": "qd1", "cf2": "qd2"}
    assert cfg.offsets["cf1"] == BodyOffset(pos=(0.0, 0.0, -0.03), yaw=math.pi / 2)
    f.write_text('[offsets.cfX]\npos = [0, 0, 0]\n[bodies]\ncf1 = "qd1"\n')
    from gcs._cliutil import UsageError

    with pytest.raises(UsageError, match=r"offsets\.cfX"):
        config_from_args(["--config", str(f)])


@pytest.mark.parametrize("system", ["mock", "sim-mock"])
def test_real_bridge_process_over_loopback(system: str) -> None:
    """A real `gcs mocap` process; a Zenoh peer on loopback gets poses and the status."""
    import json

    from gcs.bus.session import default_config, open_session

    with socket.socket() as probe:  # a free loopback port, so parallel runs do not collide
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    session = open_session(default_config(listen=[f"tcp/127.0.0.1:{port}"]))
    poses: list[bytes] = []
    status: list[bytes] = []
    session.declare_subscriber("gcs/qd7/mocap", lambda s: poses.append(s.payload.to_bytes()))
    session.declare_subscriber(
        "gcs/mocap/lab-1/status", lambda s: status.append(s.payload.to_bytes())
    )
    cmd = [
        sys.executable,
        "-m",
        "gcs",
        "mocap",
        "--system",
        system,
        "--body",
        "cf=qd7",
        "--rate",
        "240",
        "--radius",
        "0.5",
        "--bridge-id",
        "lab-1",
        "--connect",
        f"tcp/127.0.0.1:{port}",
        "--frames",
        "2000",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 20
        while len(poses) < 300 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(poses) >= 300, proc.stderr.read().decode() if proc.poll() else "no poses"
        first = [decode_pose(p) for p in poses[:300]]
        assert all(p.source == "lab-1" for p in first)
        stamps = [p.stamp_ns for p in first]
        assert stamps == sorted(stamps)
        r = math.dist(first[-1].pos[:2], (0.0, 0.0))
        assert math.isclose(r, 0.5 if system == "sim-mock" else 0.0, abs_tol=1e-6)
        while not status and time.monotonic() < deadline:
            time.sleep(0.05)
        doc = json.loads(status[-1])
        assert doc["bridge"] == "lab-1" and doc["vehicles"] == {"cf": "qd7"}
    finally:
        proc.kill()
        proc.wait(5)
        session.close()


def test_bench_mocap_quick_measures_both_figures(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    assert gcs_main(["bench", "mocap", "--quick", "--seconds", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for run in figures["runs"]:
        assert run["frames"] > 100 and run["delivered"] > 50
        assert 0 < run["put_p50_ms"] <= run["put_p99_ms"]
        assert run["put_p50_ms"] <= run["delivered_p50_ms"]


@pytest.mark.parametrize("rate", [100.0, 120.0, 240.0])
def test_sim_mock_keeps_its_frame_rate(rate: float) -> None:
    """Absolute deadlines: N frames take N / rate s (a late frame is caught up, not lost)."""
    import itertools

    from gcs.mocap.bridge import sim_frames

    config = _config(
        system="sim-mock", bodies={"cf": "qd1"}, convention=ZUP_M, rate_hz=rate, radius=0.5
    )
    out: list[tuple[str, bytes]] = []
    bridge = Bridge(config, lambda k, v: out.append((k, v)))
    n = int(rate // 2)
    t0 = time.monotonic()
    for frame in itertools.islice(sim_frames(config), n):
        bridge.handle(frame)
    elapsed = time.monotonic() - t0
    assert len(out) == n
    assert n / rate <= elapsed + 1e-3 and elapsed < n / rate + 0.25
    stamps = [decode_pose(p).stamp_ns for _, p in out]
    assert stamps == sorted(stamps) and len(set(stamps)) == n
