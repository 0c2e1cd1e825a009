"""Helpers for tests that drive a :class:`~gcs.controller.node.ControllerNode` in-process,
without the bus: send a command as a Zenoh query would, and wait (bounded) for controller
time to pass. Real processes over loopback have theirs in :mod:`e2e.harness`.

Importable as ``node_harness`` (``tests`` is on pytest's ``pythonpath``).
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from gcs.bus.messages import decode_reply
from gcs.controller.node import ControllerNode, NodeConfig

__all__ = ["command", "fly_for", "running", "wait_state"]

_POLLS = 200_000  # 1 ms polls: at most ~200 s of wall time, whatever the loop does


def command(n: ControllerNode, name: str, /, **payload: Any) -> dict[str, Any]:
    """Sends command ``name`` with ``payload`` (as JSON); returns the reply's ``ok``,
    ``error`` and data in one dict."""
    reply = decode_reply(n.submit(name, json.dumps(payload).encode()))
    return {"ok": reply.ok, "error": reply.error, **reply.data}


def fly_for(n: ControllerNode, seconds: float) -> None:
    """Waits for the running node to fly ``seconds`` of controller time."""
    t_end = n.t + seconds
    for _ in range(_POLLS):
        if n.t >= t_end:
            return
        threading.Event().wait(0.001)
    raise AssertionError("the loop did not advance")


def wait_state(n: ControllerNode, state: str, seconds: float = 60.0) -> None:
    """Waits, for at most ``seconds`` of controller time, for flight state ``state``."""
    t_end = n.t + seconds
    for _ in range(_POLLS):
        if n.flight.state.value == state:
            return
        if n.t > t_end:
            break
        threading.Event().wait(0.001)
    raise AssertionError(f"{state} not reached (now {n.flight.state.value})")


@contextmanager
def running(config: NodeConfig | None = None, **node_args: Any) -> Iterator[ControllerNode]:
    """A node (default: sim clock) whose loop runs on a thread until the block ends."""
    n = ControllerNode(config or NodeConfig(clock="sim"), **node_args)
    stop = threading.Event()
    thread = threading.Thread(target=n.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    try:
        yield n
    finally:
        stop.set()
        thread.join(5)
        n.close()
