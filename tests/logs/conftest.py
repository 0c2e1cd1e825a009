"""A recorded flight, flown once per module on the sim clock, and helpers."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.bus.messages import decode_reply
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.logs import FlightRecorder


def command(n: ControllerNode, name: str, /, **payload: Any) -> dict[str, Any]:
    reply = decode_reply(n.submit(name, json.dumps(payload).encode()))
    return {"ok": reply.ok, "error": reply.error, **reply.data}


def fly_for(n: ControllerNode, seconds: float) -> None:
    """Waits (bounded) for the sim-clock node to fly ``seconds`` of controller time."""
    t_end = n.t + seconds
    for _ in range(200_000):
        if n.t >= t_end:
            return
        threading.Event().wait(0.001)
    raise AssertionError("the loop did not advance")


def wait_state(n: ControllerNode, state: str, seconds: float = 60.0) -> None:
    t_end = n.t + seconds
    for _ in range(200_000):
        if n.flight.state.value == state:
            return
        if n.t > t_end:
            break
        threading.Event().wait(0.001)
    raise AssertionError(f"{state} not reached (now {n.flight.state.value})")


class Running:
    """A sim-clock node with a recorder, its loop on a thread."""

    def __init__(self, folder: Path, *, clock: str = "sim", **recorder: Any) -> None:
        config = NodeConfig(vehicle_id="rec1", clock=clock)  # type: ignore[arg-type]
        self.node = ControllerNode(config)
        self.recorder = FlightRecorder(folder, **recorder)
        self.recorder.attach(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.node.run, kwargs={"stop": self.stop})
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)
        self.recorder.close()
        self.node.close()


def fly_script(n: ControllerNode) -> None:
    """Arm, take off, fly a circle for 13 s (the RMSE window fills), change gains (one
    accepted, one refused), hold, land, disarm."""
    assert command(n, "arm")["ok"]
    assert command(n, "takeoff", height=1.0)["ok"]
    fly_for(n, 6.0)
    assert command(n, "trajectory", name="circle", requester="tuner")["ok"]
    assert command(n, "start")["ok"]
    fly_for(n, 4.0)
    assert command(n, "gains", gains={"lambda_x": 3.0}, requester="tuner@lab")["ok"]
    refused = command(n, "gains", gains={"lambda_y": 300.0}, requester="tuner@lab")
    assert not refused["ok"]
    fly_for(n, 9.0)
    assert command(n, "hold")["ok"]
    fly_for(n, 1.0)
    assert command(n, "land")["ok"]
    wait_state(n, "DISARMED")
    fly_for(n, 0.5)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Running, list[Path]]]:
    folder = tmp_path_factory.mktemp("recorded")
    run = Running(folder)
    try:
        fly_script(run.node)
    finally:
        run.close()
    yield run, list(run.recorder.files)
