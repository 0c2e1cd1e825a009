"""A recorded flight, flown once per module on the sim clock, and helpers."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from node_harness import command as command
from node_harness import fly_for as fly_for
from node_harness import wait_state as wait_state

from gcs.controller.node import ControllerNode, NodeConfig
from gcs.logs import FlightRecorder


class Running:
    """A sim-clock node with a recorder, its loop on a thread."""

    def __init__(self, folder: Path, *, clock: str = "sim", **recorder: Any) -> None:
        config = NodeConfig(vehicle_id="rec1", clock=clock)  # type: ignore[arg-type]
        self.node = ControllerNode(config)
        self.recorder = FlightRecorder(folder, **recorder)
        self.recorder.attach(self.node)
        self.stop = threading.Event()
        self.times: dict[str, float] = {}  # controller time after each scripted command, s
        self.thread = threading.Thread(target=self.node.run, kwargs={"stop": self.stop})
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(10)
        self.recorder.close()
        self.node.close()


def fly_script(n: ControllerNode) -> dict[str, float]:
    """Arm, take off, fly a circle for 13 s (the RMSE window fills), change gains (one
    accepted, one refused), hold, land, disarm.

    Returns:
        The controller's time just after the ``start`` and ``hold`` replies, s: on the sim
        clock a stalled test thread lets the loop fly on, so the run is as long as these
        say, not exactly 13 s.
    """
    times: dict[str, float] = {}
    assert command(n, "arm")["ok"]
    assert command(n, "takeoff", height=1.0)["ok"]
    fly_for(n, 6.0)
    assert command(n, "trajectory", name="circle", requester="tuner")["ok"]
    assert command(n, "start")["ok"]
    times["start"] = n.t
    fly_for(n, 4.0)
    assert command(n, "gains", gains={"lambda_x": 3.0}, requester="tuner@lab")["ok"]
    refused = command(n, "gains", gains={"lambda_y": 300.0}, requester="tuner@lab")
    assert not refused["ok"]
    fly_for(n, 9.0)
    assert command(n, "hold")["ok"]
    times["hold"] = n.t
    fly_for(n, 1.0)
    assert command(n, "land")["ok"]
    wait_state(n, "DISARMED")
    fly_for(n, 0.5)
    return times


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Running, list[Path]]]:
    folder = tmp_path_factory.mktemp("recorded")
    run = Running(folder)
    try:
        run.times = fly_script(run.node)
    finally:
        run.close()
    yield run, list(run.recorder.files)
