"""``gcs lesson NAME``: the demo's processes, straight into a set-up lesson."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest

from gcs.bus.session import free_tcp_port

from .conftest import REPO, child_env, gcs_command

pytestmark = pytest.mark.slow


def test_gcs_lesson_starts_its_vehicles_and_sets_the_lesson_up(tmp_path) -> None:  # type: ignore[no-untyped-def]
    port = free_tcp_port()
    err = tmp_path / "lesson.err"
    with err.open("wb") as f:
        proc = subprocess.Popen(
            gcs_command("lesson", "smc-vs-pid", "--port", str(port)),
            cwd=REPO, env=child_env(), stdout=subprocess.DEVNULL, stderr=f,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 120.0
            text = ""
            while time.monotonic() < deadline and proc.poll() is None:
                text = err.read_text(errors="replace")
                if "sim1: smc-vs-pid set up" in text and "sim2: smc-vs-pid set up" in text:
                    break
                time.sleep(0.2)
            assert "sim1: smc-vs-pid set up" in text and "sim2: smc-vs-pid set up" in text, text
            assert f"open http://127.0.0.1:{port}" in text
            assert "starting 2 sim vehicle(s)" in text
        finally:
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=30.0)
    assert code == 0, err.read_text(errors="replace")
    assert "Traceback" not in err.read_text(errors="replace")
