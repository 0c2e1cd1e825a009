"""The end-to-end tests' shared helpers: a ``gcs controller`` child process, a Zenoh client
that sends commands and waits for state, and process bookkeeping.

Every wait here is bounded; every process is stopped (terminate, wait 5 s, kill) and every
session closed by whoever started it, also when a test fails.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import zenoh

from gcs.bus import declare_event_subscriber, keys
from gcs.bus.messages import (
    Event,
    Heartbeat,
    Reply,
    Status,
    Telemetry,
    decode_event,
    decode_reply,
    decode_status,
    decode_telemetry,
    encode,
)
from gcs.bus.session import default_config, free_tcp_port

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 30.0  # the first start may load (or compile) the numba cache
QUERY_TIMEOUT_S = 5.0


def child_env() -> dict[str, str]:
    """The environment of a child ``gcs`` process: this repository first on the path."""
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=str(REPO) + (os.pathsep + path if path else ""))


def gcs_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "gcs.cli", *args]


def run_gcs(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Runs ``gcs ARGS`` to completion (bounded), capturing its output."""
    return subprocess.run(
        gcs_command(*args),
        cwd=REPO,
        env=child_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def descendants(pid: int) -> set[int]:
    """Pids of every live descendant of ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = collections.defaultdict(list)
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        # pid (comm) state ppid ...; comm may hold spaces and parentheses
        fields = stat[stat.rfind(")") + 2 :].split()
        parents[int(fields[1])].append(int(entry.name))
    found: set[int] = set()
    todo = [pid]
    for _ in range(10_000):
        if not todo:
            break
        for child in parents.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def pid_alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rfind(")") + 2 :].split()[0] != "Z"


class ControllerProcess:
    """A ``gcs controller`` child listening on its own loopback port."""

    def __init__(self, vehicle: str, *args: str, log_dir: Path) -> None:
        self.vehicle = vehicle
        self.port = free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.argv = gcs_command(
            "controller", "--vehicle", vehicle, "--listen", self.endpoint, *args
        )
        log_dir.mkdir(parents=True, exist_ok=True)
        self.stdout_path = log_dir / f"{vehicle}-{self.port}.out"
        self.stderr_path = log_dir / f"{vehicle}-{self.port}.err"
        self._out = self.stdout_path.open("wb")
        self._err = self.stderr_path.open("wb")
        self.proc = subprocess.Popen(
            self.argv, cwd=REPO, env=child_env(), stdout=self._out, stderr=self._err
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def stderr(self) -> str:
        self._err.flush()
        return self.stderr_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_listening(self, timeout: float = START_TIMEOUT_S) -> None:
        """Waits until the controller's port accepts TCP connections (or it died)."""
        deadline = time.monotonic() + timeout
        for _ in range(int(timeout / 0.05) + 1):
            if not self.alive():
                pytest.fail(
                    f"controller exited with {self.proc.returncode} before listening:\n"
                    f"{self.stderr()[-2000:]}"
                )
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5) as probe:
                    # The port is in the ephemeral range: a probe can connect to itself.
                    if probe.getsockname() != probe.getpeername():
                        return
            except OSError:
                pass
            if time.monotonic() > deadline:
                break
            time.sleep(0.05)
        pytest.fail(f"controller did not listen on {self.endpoint} within {timeout:g} s")

    def stop(self) -> int | None:
        """Terminates (then kills) the process; returns its exit code."""
        try:
            stop_process(self.proc)
        finally:
            self._out.close()
            self._err.close()
        return self.proc.returncode

    def signal(self, signum: int = signal.SIGTERM) -> None:
        self.proc.send_signal(signum)


class BusClient:
    """The test's own Zenoh session: collects telemetry, status, events and liveliness of
    one vehicle and sends commands to it."""

    def __init__(self, endpoint: str, vehicle: str) -> None:
        self.vehicle = vehicle
        self.session = zenoh.open(default_config(connect=[endpoint]))
        self._cond = threading.Condition()
        self.telemetry: collections.deque[tuple[int, Telemetry]] = collections.deque(maxlen=20_000)
        self.statuses: collections.deque[Status] = collections.deque(maxlen=5_000)
        self.status_count = 0  # statuses received so far (the deque forgets old ones)
        self.events: list[Event] = []
        self.alive: list[tuple[str, str, int]] = []  # (kind, key, monotonic ns)
        self.decode_errors: list[str] = []
        self._entities: list[Any] = []
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None
        try:
            v = vehicle
            self._entities.append(
                self.session.declare_subscriber(keys.telemetry(v), self._on_telemetry)
            )
            self._entities.append(self.session.declare_subscriber(keys.status(v), self._on_status))
            # As the UI does: a controller's events published before this client joined
            # (its parameter sync, say, on a loaded machine) still arrive, from its cache.
            self._entities.append(
                declare_event_subscriber(self.session, keys.events(v), self._on_event)
            )
            self._entities.append(
                self.session.liveliness().declare_subscriber(
                    keys.ALIVE_ANY, self._on_alive, history=True
                )
            )
        except BaseException:
            self.close()
            raise

    # ---- callbacks (Zenoh threads) -----------------------------------------------------
    def _store(self, fn: Callable[[], None]) -> None:
        with self._cond:
            fn()
            self._cond.notify_all()

    def _bad(self, exc: Exception) -> None:
        text = str(exc)
        self._store(lambda: self.decode_errors.append(text))

    def _on_telemetry(self, sample: Any) -> None:
        now = time.time_ns()
        try:
            tel = decode_telemetry(sample.payload.to_bytes())
        except ValueError as exc:
            self._bad(exc)
            return
        self._store(lambda: self.telemetry.append((now, tel)))

    def _on_status(self, sample: Any) -> None:
        try:
            st = decode_status(sample.payload.to_bytes())
        except ValueError as exc:
            self._bad(exc)
            return

        def add() -> None:
            self.statuses.append(st)
            self.status_count += 1

        self._store(add)

    def _on_event(self, sample: Any) -> None:
        try:
            ev = decode_event(sample.payload.to_bytes())
        except ValueError as exc:
            self._bad(exc)
            return
        self._store(lambda: self.events.append(ev))

    def _on_alive(self, sample: Any) -> None:
        kind = "PUT" if sample.kind == zenoh.SampleKind.PUT else "DELETE"
        entry = (kind, str(sample.key_expr), time.monotonic_ns())
        self._store(lambda: self.alive.append(entry))

    # ---- waiting -----------------------------------------------------------------------
    def wait_for(self, predicate: Callable[[], Any], timeout: float) -> Any:
        """Waits (bounded) until ``predicate()`` (called under the lock) is truthy; returns
        its last value."""
        deadline = time.monotonic() + timeout
        with self._cond:
            for _ in range(100_000):
                value = predicate()
                left = deadline - time.monotonic()
                if value or left <= 0:
                    return value
                self._cond.wait(min(left, 0.1))
            return predicate()

    def snapshot_telemetry(self) -> list[tuple[int, Telemetry]]:
        with self._cond:
            return list(self.telemetry)

    def snapshot_events(self) -> list[Event]:
        with self._cond:
            return list(self.events)

    def snapshot_alive(self) -> list[tuple[str, str, int]]:
        with self._cond:
            return list(self.alive)

    def latest_status(self) -> Status | None:
        with self._cond:
            return self.statuses[-1] if self.statuses else None

    def wait_alive(self, timeout: float = START_TIMEOUT_S) -> None:
        key = keys.alive(self.vehicle)
        assert self.wait_for(
            lambda: any(k == "PUT" and e == key for k, e, _ in self.alive), timeout
        ), f"liveliness token {key} not seen within {timeout:g} s"

    def wait_status(self, predicate: Callable[[Status], bool], timeout: float) -> Status | None:
        """The first status that fits among the latest one and those arriving from now on."""
        with self._cond:
            first = max(self.status_count - 1, 0)

        def check() -> Status | None:
            fresh = self.status_count - first
            recent = list(self.statuses)[-fresh:] if fresh > 0 else []
            for st in recent:
                if predicate(st):
                    return st
            return None

        result: Status | None = self.wait_for(check, timeout)
        return result

    def wait_state(self, state: str, timeout: float) -> Status:
        st = self.wait_status(lambda s: s.flight_state == state, timeout)
        last = self.latest_status()
        assert st is not None, (
            f"flight state {state} not reached within {timeout:g} s "
            f"(last: {last.flight_state if last else None})"
        )
        return st

    def next_status(self, timeout: float = 3.0) -> Status:
        """A status published after this call."""
        with self._cond:
            n0 = self.status_count
        st = self.wait_for(
            lambda: self.statuses[-1] if self.status_count > n0 else None,
            timeout,
        )
        assert st is not None, f"no status within {timeout:g} s"
        return st  # type: ignore[no-any-return]

    # ---- commands ----------------------------------------------------------------------
    def query_raw(
        self, key: str, payload: bytes | None, timeout: float = QUERY_TIMEOUT_S
    ) -> list[bytes | str]:
        """Every reply to one query: bytes for an ok reply, ``"ERR: ..."`` for an error."""
        kwargs: dict[str, Any] = {"timeout": timeout}
        if payload is not None:
            kwargs["payload"] = payload
        out: list[bytes | str] = []
        for reply in self.session.get(key, **kwargs):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
            else:
                out.append(f"ERR: {reply.err.payload.to_string()}")
        return out

    def command(
        self,
        name: str,
        body: Any = None,
        *,
        raw: bytes | None = None,
        timeout: float = QUERY_TIMEOUT_S,
    ) -> Reply:
        """Sends one command; asserts exactly one well-formed reply and returns it."""
        payload = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        replies = self.query_raw(keys.cmd(self.vehicle, name), payload, timeout)
        assert len(replies) == 1, f"{name}: expected one reply, got {replies!r}"
        assert isinstance(replies[0], bytes), f"{name}: error reply {replies[0]!r}"
        return decode_reply(replies[0])

    def ok(self, name: str, body: Any = None) -> Reply:
        reply = self.command(name, body)
        assert reply.ok, f"{name} {body!r} refused: {reply.error}"
        return reply

    def config(self) -> dict[str, Any]:
        replies = self.query_raw(keys.config(self.vehicle), None)
        assert len(replies) == 1 and isinstance(replies[0], bytes), replies
        data: dict[str, Any] = json.loads(replies[0])
        return data

    # ---- operator heartbeat ------------------------------------------------------------
    def heartbeat(self) -> None:
        self.session.put(
            keys.heartbeat(self.vehicle),
            encode(Heartbeat(operator="test", stamp_ns=time.time_ns())),
        )

    def start_heartbeats(self, hz: float = 5.0) -> None:
        self.stop_heartbeats()
        self._hb_stop = stop = threading.Event()

        def beat() -> None:
            for _ in range(1_000_000):
                if stop.is_set():
                    return
                try:
                    self.heartbeat()
                except Exception:  # the session is closing
                    return
                stop.wait(1.0 / hz)

        self._hb_thread = threading.Thread(target=beat, name="heartbeat", daemon=True)
        self._hb_thread.start()

    def stop_heartbeats(self) -> None:
        self._hb_stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2.0)
            self._hb_thread = None

    def close(self) -> None:
        self.stop_heartbeats()
        for entity in reversed(self._entities):
            with contextlib.suppress(Exception):
                entity.undeclare()
        self._entities.clear()
        self.session.close()


class Vehicle:
    """A running controller and a client connected to it."""

    def __init__(self, proc: ControllerProcess, bus: BusClient) -> None:
        self.proc = proc
        self.bus = bus
        self.vehicle = proc.vehicle


def start_vehicle(vehicle: str, args: Sequence[str], log_dir: Path) -> Iterator[Vehicle]:
    """Generator for fixtures: starts a controller, connects, waits for its token; always
    closes the session and stops the process."""
    proc = ControllerProcess(vehicle, *args, log_dir=log_dir)
    bus: BusClient | None = None
    try:
        proc.wait_listening()
        bus = BusClient(proc.endpoint, vehicle)
        bus.wait_alive()
        assert bus.wait_for(lambda: len(bus.statuses) > 0, 10.0), "no status after start"
        yield Vehicle(proc, bus)
    finally:
        try:
            if bus is not None:
                bus.close()
        finally:
            proc.stop()


def fly_to_hover(bus: BusClient, height: float = 1.0, timeout: float = 20.0) -> Status:
    """Brings the vehicle to HOVER from wherever it is (bounded)."""
    st = bus.latest_status()
    state = st.flight_state if st else "DISARMED"
    if state == "HOVER":
        return bus.wait_state("HOVER", 1.0)
    if state == "TRACKING":
        bus.ok("hold")
        return bus.wait_state("HOVER", 5.0)
    if state == "LANDING":
        bus.wait_state("DISARMED", timeout)
        state = "DISARMED"
    if state == "ESTOP":
        bus.ok("reset")
        bus.ok("disarm")
        state = "DISARMED"
    if state == "DISARMED":
        bus.ok("arm")
        state = "ARMED"
    if state == "ARMED":
        bus.ok("takeoff", {"height": height})
    return bus.wait_state("HOVER", timeout)


def stop_process(proc: subprocess.Popen[Any]) -> None:
    """Terminate, wait 5 s, kill."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)
