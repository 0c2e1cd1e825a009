"""The UI without a browser: ``gcs ui`` and ``gcs demo`` as real processes, and the ground
station's bus side against a real controller (vehicles found and lost, refusals shown)."""

from __future__ import annotations

import signal
import socket
import subprocess
import threading
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from gcs.bus.session import free_tcp_port

from .conftest import REPO, child_env, descendants, gcs_command, pid_alive, run_gcs
from .ui_harness import UiStack, wait_until


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[UiStack]:
    s = UiStack(tmp_path_factory.mktemp("ui-bus"), vehicle="bus1")
    try:
        yield s
    finally:
        s.close()


def test_busy_port_is_an_error_that_names_it() -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = run_gcs("ui", "--port", str(port), "--connect", "tcp/127.0.0.1:1", timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--port {port}" in lines[0] and "in use" in lines[0], res.stderr


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--port", "0"], "--port"),
        (["--port", "70000"], "--port"),
        (["--connect", "udp/nowhere"], "connect endpoint"),
        (["--zenoh", "/nonexistent.json5"], "no such file"),
        (["--bogus"], "--bogus"),
    ],
)
def test_bad_ui_arguments_get_one_line(args: list[str], needle: str) -> None:
    res = run_gcs("ui", *args, timeout=60)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and needle in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_demo_rejects_bad_vehicle_counts() -> None:
    res = run_gcs("demo", "--vehicles", "0", timeout=60)
    assert res.returncode == 2 and "--vehicles" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow  # real-clock controllers and a UI
def test_vehicle_lost_keeps_its_trail_and_comes_back(tmp_path: Path) -> None:
    s = UiStack(tmp_path, vehicle="lost1")
    try:
        wait_until(lambda: len(s.feed().ring.snapshot()) > 100, 10.0, "telemetry in the UI")
        s.controller.proc.kill()
        wait_until(lambda: not s.feed().alive, 5.0, "the vehicle marked lost")
        view = wait_until(lambda: s.station.views.get("lost1"), 2.0, "its view")
        wait_until(lambda: view.lost, 2.0, "the view marked lost")
        assert "LOST" in view.label.text
        assert len(s.feed().ring.snapshot()) > 100  # the last trail stays
        wait_until(lambda: "LOST" in s.station.status.text, 3.0, "LOST in the status panel")
    finally:
        s.close()


@pytest.mark.slow
def test_gain_refusal_from_the_controller_is_shown(stack: UiStack) -> None:
    gains = stack.station.gains
    assert not gains.send({"lambda_x": 500.0}, None)
    assert "refused" in gains.last_result and "lambda_x" in gains.last_result
    assert "[0.1, 20]" in gains.last_result
    assert gains.send({"lambda_y": 3.5}, None)
    wait_until(
        lambda: (st := stack.probe.latest_status()) and st.gains["lambda_y"] == 3.5, 5.0, "λy"
    )
    gains.send({"lambda_y": 2.0}, None)


@pytest.mark.slow
def test_trajectory_the_controller_refuses_shows_its_reason(stack: UiStack) -> None:
    editor = stack.station.editor
    editor.source.value = "circle"
    editor.preset_inputs["circle"]["radius"].value = 2.9
    editor.preset_inputs["circle"]["center"].value = (1.0, 0.0, 1.0)
    try:
        assert not editor.upload(None)
        assert "fence" in editor.last_result, editor.last_result
    finally:
        editor.preset_inputs["circle"]["radius"].value = 0.5
        editor.preset_inputs["circle"]["center"].value = (0.0, 0.0, 1.0)
        editor.source.value = "waypoints"


@pytest.mark.slow
def test_gcs_ui_process_serves_the_page_for_a_controller(stack: UiStack) -> None:
    port = free_tcp_port()
    proc = subprocess.Popen(
        gcs_command("ui", "--port", str(port), "--connect", stack.controller.endpoint),
        cwd=REPO, env=child_env(), stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:

        def page() -> bytes | None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1) as r:
                    return bytes(r.read())
            except OSError:
                return None

        body = wait_until(page, 30.0, "the UI's page")
        assert b"<html" in body.lower() or b"<!doctype" in body.lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_demo_starts_controllers_and_ctrl_c_stops_everything() -> None:
    port = free_tcp_port()
    proc = subprocess.Popen(
        gcs_command("demo", "--port", str(port), "--vehicles", "2", "--autostart"),
        cwd=REPO, env=child_env(), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        lines = _StderrLines(proc)
        seen = lines.wait_for(lambda line: "open http://" in line, 60.0)
        assert f"open http://127.0.0.1:{port}" in seen, seen
        wait_until(lambda: len(descendants(proc.pid)) >= 2, 20.0, "two controller processes")
        children = descendants(proc.pid)
        time.sleep(3.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        wait_until(lambda: not any(pid_alive(p) for p in children), 10.0, "controllers to exit")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.slow
def test_demo_mavlink_flies_an_emulated_vehicle_through_the_ui_bus(tmp_path: Path) -> None:
    """``gcs demo --mavlink``: controller, emulator and UI; the vehicle reports the MAVLink
    plant and takes off through the UI's own bus client."""
    from gcs.bus.session import default_config, open_session
    from gcs.ui._bus import BusClient as UiBus

    port = free_tcp_port()
    proc = subprocess.Popen(
        gcs_command("demo", "--port", str(port), "--mavlink", "px4"),
        cwd=REPO, env=child_env(), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    session = None
    bus = None
    try:
        lines = _StderrLines(proc)
        seen = lines.wait_for(lambda line: "open http://" in line, 60.0)
        assert "MAVLink (px4 emulator)" in seen and "mav1" in seen, seen
        # The controller's line may come before the page's or after it.
        mav1 = "gcs controller: vehicle mav1 on "
        seen = lines.wait_for(lambda line: line.startswith(mav1), 30.0)
        hub = next(
            line.split(" on ")[-1].strip() for line in seen.splitlines() if line.startswith(mav1)
        )
        # The demo's hub is a router: a client session reaches every vehicle through it.
        session = open_session(default_config(connect=[hub], mode="client"))
        bus = UiBus(session, operator="e2e")
        feed = wait_until(
            lambda: (
                (f := bus.vehicles.get("mav1")) and f.status and f.status.plant == "mavlink" and f
            ),
            30.0,
            "mav1 on the MAVLink plant",
        )
        # The first status can come before the emulator's first message.
        wait_until(lambda: feed.status.link_age_s is not None, 10.0, "the MAVLink link's age")
        # Arming waits for the emulator's heartbeat and the offboard parameter checks.
        wait_until(lambda: bus.command("mav1", "arm").ok, 20.0, "arm over MAVLink", step=0.5)
        wait_until(
            lambda: bus.command("mav1", "takeoff", {"height": 0.8}).ok,
            20.0,
            "takeoff once the vehicle is armed in OFFBOARD",
            step=0.5,
        )
        wait_until(lambda: feed.status.flight_state == "HOVER", 40.0, "HOVER over MAVLink")
        bus.command("mav1", "land")
    finally:
        if bus is not None:
            bus.close()
        if session is not None:
            session.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


class _StderrLines:
    """A child's stderr, read on a thread: a blocking readline can never hold a test (the
    child may have printed everything it will print before the test looks)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stderr is not None
        self._stream = proc.stderr
        self._lines: list[str] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self._stream:
            with self._lock:
                self._lines.append(line)

    def wait_for(self, wanted: Callable[[str], bool], timeout: float) -> str:
        """Everything read so far, once a line matches ``wanted`` (bounded in time)."""

        def matched() -> str | None:
            with self._lock:
                text = "".join(self._lines)
                return text if any(wanted(line) for line in self._lines) else None

        found = wait_until(matched, timeout, "a line of the child's stderr")
        return str(found)
