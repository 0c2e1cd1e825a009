"""A real PX4 in the loop: its SITL with the SIH simulator, built from public source
(docs/hardware.md, "PX4 SITL"), flown by a real ``gcs controller`` over UDP on loopback.

Runs when ``PX4_SITL`` names the build: its ``build/px4_sitl_default`` directory, or the
``bin/px4`` binary inside it. Skips, saying so, otherwise. Each module starts one PX4
from stock parameters: ``rootfs/parameters.bson``, ``parameters_backup.bson`` (PX4
restores it at start) and ``dataman`` are deleted first; the controller sets
``COM_RCL_EXCEPT`` and ``COM_OF_LOSS_T`` itself.

PX4's origin is left as its estimator set it at boot (not on the floor: its ground reads
anywhere from z 0.1 m to 0.6 m): the ground is the controller's, recorded at arming from
the vehicle's own landed state.

Ports are PX4's own, fixed: the controller listens on ``udpin:127.0.0.1:14540`` (PX4's
offboard link sends there, and locks onto the first sender until it restarts, so a
restarted controller must come back on the same port). The test's own observer listens
on 14550, where PX4's GCS link sends: the vehicle's height, heartbeat and status texts
from the vehicle's side, also while no controller runs; and on SIH's display link (19410),
the true state, against which every figure is also measured, and which the last test
flies on as its mocap (the paper's Vicon). Every figure is printed (``-s``).

Every controller flies the gains the product chose for this vehicle, the shipped preset
``px4-sih`` (``--controller smc-i --gains px4-sih``: docs/hardware.md, "PX4 SIH tuned").
"""

from __future__ import annotations

import contextlib
import math
import os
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
import zenoh

from gcs.bus import keys
from gcs.bus.messages import Pose, encode
from gcs.bus.session import default_config
from gcs.core.frames import euler_ned_to_enu, euler_to_quat, quat_to_euler
from gcs.vehicles import _mav
from tests.e2e.conftest import BusClient, run_gcs, start_vehicle

OFFBOARD_PORT = 14540  # PX4's offboard link sends here (it listens on 14580)
GCS_PORT = 14550  # its GCS link sends here (it listens on 18570)
TRUTH_PORT = 19410  # with SIH, its display link sends the true state here
EARTH_RADIUS_M = 6_371_000.0
MAV_CMD_SET_MESSAGE_INTERVAL = 511
HIL_STATE_QUATERNION = 115
PX4_PORTS = (14580, 18570, 14280, 13030, 19450)  # what PX4 instance 0 listens on
HOVER_THROTTLE = "0.49"  # SIH's quad: 1 kg, 4 x 5 N (`gcs logs calibrate`: 0.492)
OFFBOARD = _mav.px4_custom_mode(6)
STALE_FILES = ("parameters.bson", "parameters_backup.bson", "dataman")
# The gains the product chose for this vehicle (docs/hardware.md, "PX4 SIH tuned"): the
# shipped preset, tuned by `gcs tune auto` on the model `gcs identify` fitted to SIH.
PRESET = ("--controller", "smc-i", "--gains", "px4-sih")


def _build() -> Path | None:
    """The build directory PX4_SITL names (the directory, or its bin/px4), or None."""
    given = os.environ.get("PX4_SITL", "")
    if not given:
        return None
    path = Path(given).resolve()
    build = path.parents[1] if path.is_file() else path
    binary = build / "bin" / "px4"
    if not (binary.is_file() and os.access(binary, os.X_OK) and (build / "etc").is_dir()):
        return None
    return build


BUILD = _build()
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        BUILD is None,
        reason="PX4_SITL does not name a PX4 SITL build (build/px4_sitl_default, or its "
        "bin/px4; build one: docs/hardware.md, 'PX4 SITL'); this test flies a real PX4 and "
        "skips without it",
    ),
]


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


class TruthFusion:
    """SIH's true position, refined to what a Vicon gives.

    HIL_STATE_QUATERNION carries the position as latitude and longitude in 1e-7 degree
    (11 mm north, about 9 mm east here) and the velocity in whole cm/s, truncated toward
    zero. Flown on as it comes, the 11 mm steps were the hover's error (each step a
    velocity spike, a roll spike). A complementary filter integrates the velocity (half a
    step added back to the truncated value) and pulls the result toward the quantized
    position with a time constant ``TAU_S``: sub-millimetre steps, no lag.
    """

    TAU_S = 0.3

    def __init__(self) -> None:
        self._t: float | None = None
        self._p = np.zeros(3)
        self.velocity = np.zeros(3)  # m/s, the last sample's (half a step added back)

    def update(
        self, t: float, position: tuple[float, float, float], velocity_cm: tuple[float, ...]
    ) -> tuple[float, float, float]:
        """The fused position (m), from the arrival time (s; the message's own time_usec
        is 0), the position (m) and the velocity (cm/s)."""
        p = np.asarray(position, dtype=float)
        if self._t is None or not 0.0 < t - self._t < 0.5:
            self._t, self._p = t, p.copy()
            return position
        dt, self._t = t - self._t, t
        v = np.asarray(velocity_cm, dtype=float)
        v = self.velocity = (v + 0.5 * np.sign(v)) * 1e-2
        self._p += v * dt
        self._p += min(dt / self.TAU_S, 1.0) * (p - self._p)
        return float(self._p[0]), float(self._p[1]), float(self._p[2])


class Observer:
    """The test's own MAVLink link to PX4 (its GCS link): height, heartbeat, landed state
    and status texts, as the vehicle says them. It sends only its own heartbeat."""

    def __init__(self, port: int) -> None:
        mavutil = _mav.mavutil()
        self.conn: Any = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=250, source_component=190
        )
        # SIH's ground truth (HIL_STATE_QUATERNION at 25 Hz, on PX4's display link).
        self.truth_conn: Any = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{TRUTH_PORT}", source_system=250, source_component=191
        )
        self.truth: list[tuple[float, float, float, float]] = []  # (s, north, east, up), m
        self.truth_q: list[tuple[float, float, float, float, float]] = []  # (s, ENU/FLU quat)
        self.z: list[tuple[float, float]] = []  # (monotonic s, height up in its frame, m)
        self.enu: list[tuple[float, float, float, float]] = []  # (s, east, north, up), m
        self.beats: list[tuple[float, bool, int]] = []  # (monotonic s, armed, custom mode)
        self.landed: list[tuple[float, int]] = []  # (monotonic s, MAV_LANDED_STATE)
        self.att: list[tuple[float, float, float, float]] = []  # (s, its roll, pitch, yaw; NED)
        self.texts: list[tuple[float, str]] = []
        self.fused: list[tuple[float, float, float, float]] = []  # (s, east, north, up), m
        # The last sample for the bridge: (arrival s, fused ENU m, velocity ENU m/s,
        # roll pitch yaw NED rad, body rates FRD rad/s).
        self.latest: tuple[float, Any, Any, tuple[float, ...], tuple[float, ...]] | None = None
        self._truth0: tuple[float, float, float] | None = None
        self._fusion = TruthFusion()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        self._truth_thread = threading.Thread(target=self._run_truth, daemon=True)
        self._truth_thread.start()

    def _run(self) -> None:
        beat = 0.0
        for _ in range(100_000_000):
            if self._stop.is_set():
                return
            now = time.monotonic()
            if now - beat >= 1.0 and self.z:  # heard it: udpin answers where it came from
                beat = now
                # PX4 sends STATUSTEXT only to a link with a ground station on it.
                with contextlib.suppress(Exception):
                    self.conn.mav.heartbeat_send(6, 8, 0, 0, 4)
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except Exception:
                time.sleep(0.05)
                continue
            if msg is None or msg.get_srcSystem() != 1:
                continue
            now, kind = time.monotonic(), msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.z.append((now, -float(msg.z)))
                self.enu.append((now, float(msg.y), float(msg.x), -float(msg.z)))
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.beats.append((now, bool(msg.base_mode & 128), int(msg.custom_mode)))
            elif kind == "ATTITUDE":
                self.att.append((now, float(msg.roll), float(msg.pitch), float(msg.yaw)))
            elif kind == "EXTENDED_SYS_STATE":
                self.landed.append((now, int(msg.landed_state)))
            elif kind == "STATUSTEXT":
                self.texts.append((now, str(msg.text)))

    def _run_truth(self) -> None:
        """SIH's truth on its own thread, each message as it arrives: read between the
        GCS link's messages, it came in bursts (up to tens of ms late)."""
        for _ in range(100_000_000):
            if self._stop.is_set():
                return
            try:
                msg = self.truth_conn.recv_match(
                    type="HIL_STATE_QUATERNION", blocking=True, timeout=0.1
                )
            except Exception:
                time.sleep(0.05)
                continue
            if msg is None:
                continue
            lat, lon = math.radians(msg.lat * 1e-7), math.radians(msg.lon * 1e-7)
            if self._truth0 is None:
                self._truth0 = (lat, lon, msg.alt * 1e-3)
            lat0, lon0, alt0 = self._truth0
            north = (lat - lat0) * EARTH_RADIUS_M
            east = (lon - lon0) * EARTH_RADIUS_M * math.cos(lat0)
            up = msg.alt * 1e-3 - alt0
            now = time.monotonic()
            self.truth.append((now, north, east, up))
            roll, pitch, yaw = quat_to_euler(*msg.attitude_quaternion)
            quat = euler_to_quat(*euler_ned_to_enu(roll, pitch, yaw))
            self.truth_q.append((now, *quat))
            velocity = (float(msg.vy), float(msg.vx), -float(msg.vz))  # cm/s, ENU
            fe, fn, fu = self._fusion.update(now, (east, north, up), velocity)
            self.fused.append((now, fe, fn, fu))
            rates = (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed))
            self.latest = (now, (fe, fn, fu), self._fusion.velocity, (roll, pitch, yaw), rates)

    def ask_truth_hz(self, hz: float) -> None:
        """Asks SIH's display link for the true state at ``hz`` (it sends 25 Hz)."""
        with contextlib.suppress(Exception):  # udpin: answers where its stream comes from
            self.truth_conn.mav.command_long_send(
                1, 1, MAV_CMD_SET_MESSAGE_INTERVAL, 0, HIL_STATE_QUATERNION, 1e6 / hz,
                0, 0, 0, 0, 0,
            )  # fmt: skip

    def true_heights(self, since: float, until: float | None = None) -> np.ndarray:
        """SIH's true height above where it started (on the ground), m."""
        end = until if until is not None else time.monotonic()
        return np.array([u for t, _, _, u in list(self.truth) if since <= t <= end])

    def heights(self, since: float, until: float | None = None) -> np.ndarray:
        end = until if until is not None else time.monotonic()
        return np.array([z for t, z in list(self.z) if since <= t <= end])

    def armed_at(self, since: float, *, in_mode: int | None = None) -> float | None:
        return next(
            (
                t
                for t, a, m in list(self.beats)
                if t >= since and a and (in_mode is None or m == in_mode)
            ),
            None,
        )

    def disarmed_at(self, since: float) -> float | None:
        return next((t for t, a, _ in list(self.beats) if t >= since and not a), None)

    def said(self, since: float, text: str) -> float | None:
        return next((t for t, s in list(self.texts) if t >= since and text in s), None)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._truth_thread.join(2.0)
        for conn in (self.conn, self.truth_conn):
            with contextlib.suppress(Exception):
                conn.close()


def _wait(predicate: Any, timeout: float, step: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout
    for _ in range(int(timeout / step) + 2):
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(step)
    return predicate()


def _stop(proc: subprocess.Popen[Any]) -> None:
    """SIGINT (PX4's own shutdown), then SIGKILL after 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)


@pytest.fixture(scope="module")
def px4(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Observer]:
    """One PX4 SIH for the module, from stock parameters; stopped at the end."""
    assert BUILD is not None
    busy = [p for p in (*PX4_PORTS, OFFBOARD_PORT, GCS_PORT, TRUTH_PORT) if not _udp_free(p)]
    assert not busy, f"UDP ports {busy} are in use (another PX4 SITL or ground station?)"
    rootfs = BUILD / "rootfs"
    rootfs.mkdir(exist_ok=True)
    for name in STALE_FILES:
        with contextlib.suppress(FileNotFoundError):
            (rootfs / name).unlink()
    out_path = tmp_path_factory.mktemp("px4") / "px4.out"
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
    observer: Observer | None = None
    with out_path.open("wb") as out:
        proc = subprocess.Popen(
            [str(BUILD / "bin" / "px4"), "-d"],
            cwd=rootfs,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        try:
            observer = Observer(GCS_PORT)
            ready = _wait(
                lambda: proc.poll() is not None or "Ready for takeoff" in out_path.read_text(),
                90.0,
            )
            log = out_path.read_text(errors="replace")
            assert ready and proc.poll() is None, f"PX4 did not get ready:\n{log[-3000:]}"
            yield observer
        finally:
            if observer is not None:
                observer.close()
            _stop(proc)


def _controller(log_dir: Path, mocap: str = "mavlink") -> Iterator[Any]:
    args = [
        "--plant", "mavlink", "--mavlink", f"udpin:127.0.0.1:{OFFBOARD_PORT}",
        "--autopilot", "px4", "--mocap", mocap, "--hover-throttle", HOVER_THROTTLE,
        "--operator-timeout", "0", "--mocap-hold", "0.25",
        "--log-dir", str(log_dir / "flight-logs"), *PRESET,
    ]  # fmt: skip
    return start_vehicle("px4", args, log_dir)


def _arm(bus: BusClient, obs: Observer, timeout: float) -> tuple[float, float, float]:
    """Arms as soon as the controller allows it: (seconds it refused, seconds from the
    accepted arm command to armed in OFFBOARD by PX4's heartbeat, when it was accepted)."""
    up = bus.wait_status(lambda s: s.link_age_s is not None and s.link_age_s < 1.0, 30.0)
    assert up is not None, "no link to PX4"
    t0 = time.monotonic()
    error = ""
    for _ in range(int(timeout * 2)):
        reply = bus.command("arm")
        if reply.ok:
            break
        error = reply.error or ""
        time.sleep(0.5)
    else:
        pytest.fail(f"arm refused for {timeout:g} s: {error}")
    sent = time.monotonic()
    armed = _wait(lambda: obs.armed_at(sent, in_mode=OFFBOARD), 15.0)
    assert armed is not None, [(e.name, e.detail) for e in bus.snapshot_events()][-20:]
    assert bus.wait_status(lambda s: s.armed, 5.0) is not None, "status never said armed"
    return sent - t0, armed - sent, sent


def _rmse_mm(bus: BusClient, seconds: float, state: str) -> np.ndarray:
    tel = [t for _, t in bus.snapshot_telemetry()[-round(seconds * 120) :]]
    tel = [t for t in tel if t.flight_state == state]
    err = np.array([np.subtract(t.state.pos, t.ref.pos) for t in tel])
    return np.asarray(np.sqrt((err**2).mean(axis=0)) * 1e3)


def _true_rmse_mm(
    bus: BusClient, obs: Observer, seconds: float, state: str
) -> tuple[np.ndarray, np.ndarray]:
    """RMSE against SIH's truth, mm (x east, y north, z up), with the mean offset between
    PX4's frame and the truth's taken out; and that offset, mm."""
    wall_minus_mono = time.time() - time.monotonic()
    tel = [(ns, t) for ns, t in bus.snapshot_telemetry()[-round(seconds * 120) :]]
    tel = [(ns, t) for ns, t in tel if t.flight_state == state]
    truth = np.array(obs.truth)
    at = np.array([ns / 1e9 - wall_minus_mono for ns, _ in tel])
    true = np.column_stack([np.interp(at, truth[:, 0], truth[:, k]) for k in (2, 1, 3)])
    ref = np.array([t.ref.pos for _, t in tel])
    err = true - ref
    offset = err.mean(axis=0)
    rmse = np.sqrt(((err - offset) ** 2).mean(axis=0))
    return np.asarray(rmse * 1e3), np.asarray(offset * 1e3)


def _estimate_error_mm(obs: Observer, since: float, until: float) -> np.ndarray:
    """PX4's own estimate against SIH's truth, RMS per axis (east, north, up) about its
    mean offset, mm: what the controller cannot see and so cannot correct."""
    est = np.array([r for r in list(obs.enu) if since <= r[0] <= until])
    truth = np.array(obs.truth)
    true = np.column_stack([np.interp(est[:, 0], truth[:, 0], truth[:, k]) for k in (2, 1, 3)])
    err = est[:, 1:] - true
    return np.asarray(np.sqrt(((err - err.mean(axis=0)) ** 2).mean(axis=0)) * 1e3)


def _estimate_lag_ms(obs: Observer, since: float, until: float) -> float:
    """How far PX4's own position estimate lags SIH's truth, ms: the lag that best lines
    up their horizontal velocities (5 ms steps, 0-300 ms), on arrival times."""
    est = np.array([r for r in list(obs.enu) if since <= r[0] <= until])
    fused = np.array(obs.fused)
    grid = np.arange(est[0, 0] + 0.5, est[-1, 0] - 0.5, 0.005)
    lags = np.arange(0, 61)
    score = np.zeros(lags.size)
    for k in (1, 2):
        v_est = np.gradient(np.interp(grid, est[:, 0], est[:, k]), 0.005)
        v_true = np.gradient(np.interp(grid, fused[:, 0], fused[:, k]), 0.005)
        for i, lag in enumerate(lags):
            a, b = v_est[lag + 60 : -60], v_true[60 : v_true.size - 60 - lag]
            score[i] += float(np.dot(a - a.mean(), b - b.mean()))
    return float(lags[int(np.argmax(score))] * 5.0)


def _sim_circle_rmse() -> list[float]:
    import json

    out = run_gcs("sim", "circle", "--json", timeout=120.0)
    assert out.returncode == 0, out.stderr
    rmse = json.loads(out.stdout)["rmse_mm"]
    return [float(rmse[axis]) for axis in "xyz"]


def _events(bus: BusClient) -> list[tuple[str, str]]:
    return [(e.name, e.detail) for e in bus.snapshot_events()][-30:]


def _keep(log_dir: Path, obs: Observer, bus: BusClient, **marks: float) -> None:
    """What the observer and the (last) controller saw, for a look afterwards."""
    tel = [
        (t.t, *t.state.pos, *t.ref.pos) for _, t in bus.snapshot_telemetry()
    ]  # controller clock, estimate x y z, reference x y z
    np.savez(
        log_dir / "px4-flight.npz",
        z=np.array(obs.z),
        enu=np.array(obs.enu),
        truth=np.array(obs.truth),
        beats=np.array(obs.beats, dtype=float),
        tel=np.array(tel),
        **{k: np.array(v) for k, v in marks.items()},
    )


def test_stock_px4_arm_takeoff_hover_circle_restart_land(px4: Observer, log_dir: Path) -> None:
    obs = px4
    gen = _controller(log_dir)
    v = next(gen)
    bus = v.bus
    marks: dict[str, float] = {}
    try:
        refused_s, to_arm, accepted = _arm(bus, obs, 60.0)
        sent = time.monotonic()
        # The ground as PX4 read it when the controller recorded it, at arming (its origin
        # is not on the floor, and is never moved).
        ground0 = float(np.mean(obs.heights(accepted - 0.5, accepted)))
        bus.ok("takeoff", {"height": 1.0})
        bus.wait_state("HOVER", 20.0)
        time.sleep(12.0)
        rise = [(t, z) for t, z in list(obs.z) if t >= sent and z >= ground0 + 0.95]
        takeoff_s = rise[0][0] - sent if rise else float("inf")
        hover = _rmse_mm(bus, 10.0, "HOVER")
        hover_true, _ = _true_rmse_mm(bus, obs, 10.0, "HOVER")
        hover_est = _estimate_error_mm(obs, time.monotonic() - 10.0, time.monotonic())
        top = float(np.mean(obs.heights(time.monotonic() - 5.0)))
        true_top = float(np.mean(obs.true_heights(time.monotonic() - 5.0)))
        assert top - ground0 == pytest.approx(1.0, abs=0.1), (ground0, top)
        # PX4's estimate is 0.2-0.45 m off SIH's truth, and that moves (GPS and baro).
        assert true_top == pytest.approx(1.0, abs=0.4), true_top
        # Table I's circle about where it hovers (its frame's z = 0 is not the floor).
        centre = [float(c) for c in bus.snapshot_telemetry()[-1][1].ref.pos]
        circle_params = {"radius": 0.5, "period": 10.0, "laps": 3, "center": centre}
        bus.ok("trajectory", {"name": "circle", "params": circle_params})
        bus.ok("start")
        bus.wait_state("TRACKING", 3.0)
        done = bus.wait_state("HOVER", 60.0)
        assert done.trajectory is None or done.trajectory.progress >= 0.99, _events(bus)
        circle = _rmse_mm(bus, 28.0, "TRACKING")
        circle_true, circle_offset = _true_rmse_mm(bus, obs, 28.0, "TRACKING")
        circle_est = _estimate_error_mm(obs, time.monotonic() - 28.0, time.monotonic())
        time.sleep(4.0)
        # Restart mid-hover: SIGKILL, a new controller on the same port takes it back.
        before = float(np.mean(obs.heights(time.monotonic() - 1.0)))
        true_before = float(np.mean(obs.true_heights(time.monotonic() - 1.0)))
        killed = marks["killed"] = time.monotonic()
        v.proc.signal(signal.SIGKILL)
        v.proc.proc.wait(5.0)
        with contextlib.suppress(StopIteration):
            next(gen)
        gen = _controller(log_dir)
        v = next(gen)
        bus = v.bus
        adopted = bus.wait_for(
            lambda: next((e for e in bus.snapshot_events() if e.name == "adopted"), None), 30.0
        )
        assert adopted is not None, (_events(bus), obs.texts[-10:])
        adopted_s = time.monotonic() - killed  # within a status period of it
        time.sleep(5.0)
        lost = before - float(np.min(obs.heights(killed)))
        true_lost = true_before - float(np.min(obs.true_heights(killed)))
        back = _wait(lambda: obs.armed_at(time.monotonic() - 1.5, in_mode=OFFBOARD), 5.0)
        assert back is not None, "PX4 is not armed in OFFBOARD after the takeover"
        # Land: ends on PX4's disarm (ours, or its own "Disarmed by landing").
        landing = time.monotonic()
        bus.ok("land")
        landed = bus.wait_state("DISARMED", 40.0)
        assert landed.armed is False
        heights = [(t, z) for t, z in list(obs.z) if t >= landing]
        ground = min(z for _, z in heights)
        # Touchdown by SIH's truth (PX4's estimate of its height drifts: see below).
        touchdown = next(t for t, _, _, up in list(obs.truth) if t >= landing and up <= 0.03)
        disarmed = obs.disarmed_at(touchdown)
        assert disarmed is not None
        by_landing = obs.said(landing, "Disarmed by landing")
        # Our status follows the vehicle's heartbeat, and no disarm fault stays behind.
        st = bus.wait_status(lambda s: not s.armed and "disarm_failed" not in s.faults, 5.0)
        assert st is not None, (bus.latest_status(), _events(bus))
        sim = _sim_circle_rmse()
        print(
            f"\nPX4 SIH: arm refused for {refused_s:.1f} s after link-up; arm to armed in "
            f"OFFBOARD {to_arm:.2f} s; ground at z {ground0 * 100:.1f} cm (PX4's origin, "
            f"untouched); takeoff to 0.95 m above it {takeoff_s:.2f} s; hover "
            f"{(top - ground0) * 100:.1f} cm above it ({true_top * 100:.1f} cm true); "
            f"hover RMSE {hover.round(1).tolist()} mm (true {hover_true.round(1).tolist()}); "
            f"circle RMSE {circle.round(1).tolist()} mm (true {circle_true.round(1).tolist()}, "
            f"PX4's frame off by {circle_offset.round(0).tolist()} mm; PX4's estimate against "
            f"the truth: hover {hover_est.round(1).tolist()}, circle "
            f"{circle_est.round(1).tolist()} mm RMS; gcs sim "
            f"{np.round(sim, 1).tolist()}); restart: adopted {adopted_s:.1f} s after the "
            f"kill, height lost {lost * 100:.1f} cm ({true_lost * 100:.1f} cm true); "
            f"touchdown to disarmed {disarmed - touchdown:.2f} s "
            f"({'PX4: Disarmed by landing' if by_landing is not None else 'our disarm'}); "
            f"faults at the end {st.faults}; PX4's estimate of the ground moved "
            f"{(ground - ground0) * 100:+.1f} cm during the flight"
        )
        assert takeoff_s <= 6.0
        # PX4's own Hold, between its offboard-loss timeout and the new controller's
        # stream, sags 15-30 cm (SIH); the controller holds where it finds the vehicle.
        assert true_lost <= 0.5
        # After the restart the ground is not known (assumed at z 0, PX4's at 0.2-0.6 m) and
        # PX4's estimate drifts: the touchdown is seen once still above the sinking
        # reference, and the forced disarm follows 2 s later. Measured 0.25-7.2 s.
        assert disarmed - touchdown <= 10.0
        assert np.all(hover < 60.0) and np.all(circle[:2] < 150.0)
    finally:
        with contextlib.suppress(Exception):
            _keep(log_dir, obs, bus, **marks)
        with contextlib.suppress(StopIteration):
            next(gen)


def test_estop_on_px4_disarms_at_once(px4: Observer, log_dir: Path) -> None:
    obs = px4
    gen = _controller(log_dir)
    v = next(gen)
    try:
        bus = v.bus
        _arm(bus, obs, 60.0)
        bus.ok("takeoff", {"height": 0.6})
        bus.wait_state("HOVER", 20.0)
        sent = time.monotonic()
        bus.ok("estop")
        st = bus.wait_status(lambda s: s.flight_state == "ESTOP" and not s.armed, 5.0)
        assert st is not None, (bus.latest_status(), _events(bus))
        disarmed = _wait(lambda: obs.disarmed_at(sent), 3.0, 0.05)
        assert disarmed is not None and disarmed - sent <= 1.5
        print(f"\nPX4 E-STOP: disarmed (heartbeat) {disarmed - sent:.2f} s after the command")
    finally:
        with contextlib.suppress(StopIteration):
            next(gen)


class TruthBridge:
    """A mocap bridge that publishes SIH's true pose on ``gcs/ID/mocap`` at a steady
    ``RATE_HZ``, as a Vicon would (the paper's setup): the position refined by
    :class:`TruthFusion`; the controller flies on it, PX4 keeps its own estimate.

    SIH's samples do not arrive evenly: about every 13th comes late and the next right
    after it, so a tick saw the vehicle jump two samples' worth (6 mm in 8 ms at the
    circle's speed), a velocity spike, and a roll or pitch command spike of 0.1-0.25 rad
    (126 in 44 s). Each pose published here is the last sample carried forward to the
    moment it is sent, by the truth's velocity and body rates (at most 50 ms; a silent
    stream is held, not extrapolated further), at twice the loop's rate, so every tick
    finds a fresh pose."""

    RATE_HZ = 240.0
    HORIZON_S = 0.05

    def __init__(self, obs: Observer, endpoint: str, vehicle: str) -> None:
        self.obs = obs
        self.sent = 0
        self.session = zenoh.open(default_config(connect=[endpoint]))
        self.key = keys.mocap(vehicle)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.RATE_HZ
        nxt = time.monotonic()
        for _ in range(100_000_000):
            nxt += period
            if self._stop.wait(max(0.0, nxt - time.monotonic())):
                return
            latest = self.obs.latest
            if latest is None:
                continue
            at, pos, vel, rpy, rates = latest
            ahead = min(max(time.monotonic() - at, 0.0), self.HORIZON_S)
            e, n, u = (float(pos[k] + vel[k] * ahead) for k in range(3))
            roll, pitch, yaw = (rpy[k] + rates[k] * ahead for k in range(3))
            quat = euler_to_quat(*euler_ned_to_enu(roll, pitch, yaw))
            pose = Pose(stamp_ns=time.time_ns(), pos=(e, n, u), quat=quat, source="sih-truth")
            with contextlib.suppress(Exception):
                self.session.put(self.key, encode(pose))
                self.sent += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        with contextlib.suppress(Exception):
            self.session.close()


def test_px4_flown_on_sihs_truth_as_the_mocap(px4: Observer, log_dir: Path) -> None:
    """Where the tracking error comes from: the same flight with SIH's truth as the mocap
    (120 Hz), instead of PX4's own estimate."""
    obs = px4
    obs.ask_truth_hz(120.0)
    gen = _controller(log_dir, mocap="zenoh")
    v = next(gen)
    bus = v.bus
    bridge = TruthBridge(obs, v.proc.endpoint, v.vehicle)
    try:
        t0, n0 = time.monotonic(), len(obs.truth)
        time.sleep(2.0)
        truth_hz = (len(obs.truth) - n0) / (time.monotonic() - t0)
        _arm(bus, obs, 60.0)
        bus.ok("takeoff", {"height": 1.0})
        bus.wait_state("HOVER", 20.0)
        time.sleep(12.0)
        hover = _rmse_mm(bus, 10.0, "HOVER")
        centre = [float(c) for c in bus.snapshot_telemetry()[-1][1].ref.pos]
        circle_params = {"radius": 0.5, "period": 10.0, "laps": 3, "center": centre}
        bus.ok("trajectory", {"name": "circle", "params": circle_params})
        bus.ok("start")
        bus.wait_state("TRACKING", 3.0)
        bus.wait_state("HOVER", 60.0)
        circle = _rmse_mm(bus, 28.0, "TRACKING")
        circle_est = _estimate_error_mm(obs, time.monotonic() - 28.0, time.monotonic())
        lag_ms = _estimate_lag_ms(obs, time.monotonic() - 28.0, time.monotonic())
        bus.ok("land")
        bus.wait_state("DISARMED", 40.0)
        print(
            f"\nPX4 SIH on its truth as the mocap ({truth_hz:.0f} Hz), {' '.join(PRESET)}: "
            f"hover RMSE {hover.round(1).tolist()} mm, circle RMSE {circle.round(1).tolist()} "
            f"mm; PX4's own estimate meanwhile {circle_est.round(1).tolist()} mm RMS off the "
            f"truth, {lag_ms:.0f} ms behind it"
        )
        # Measured 5.0 / 11.4 mm hover, 6.8 / 9.2 mm circle (docs/hardware.md); the bounds
        # leave room for a loaded machine and another boot's estimate drift.
        assert np.all(hover[:2] < 30.0) and np.all(circle[:2] < 40.0)
    finally:
        bridge.close()
        with contextlib.suppress(StopIteration):
            next(gen)
