"""The flight recorder: MCAP files written on a thread of their own, fed by the loop.

The loop thread only copies what it has (one array of the tick's vectors and a few
numbers; 3 µs on a warm cache, about 15 µs between sleeping ticks) into a bounded queue; a
writer thread wakes every :attr:`FlightRecorder.poll_s`, encodes and writes what
is queued, and flushes the file at least every :attr:`FlightRecorder.flush_s`. On the real
clock it writes only in the quiet part of each period (from 2 ms after a tick started to
2 ms before the next one), so that the loop never waits for the GIL behind it. So:

- a tick never waits for the disk: when the queue is full (a disk slower than 120 Hz of
  samples), samples are dropped and counted, and the recorder raises the fault
  ``log_dropping`` once through the node;
- a write that fails (a full disk) stops the recording and raises the fault
  ``log_failed``; the loop goes on;
- a process killed with SIGKILL leaves a file whose chunks up to the last flush are
  whole: records go into small zstd chunks of about 0.25 s of samples each, and a reader
  that scans the file (:func:`gcs.logs.read_log`) recovers every whole chunk. What is lost
  is the open chunk and what came after the last flush: 0.25 s + ``flush_s`` + ``poll_s``
  at most (0.4 s by default; measured 0.08 to 0.17 s). Only the summary section (the index
  written on close) is missing.

One file per flight (from arming to disarming, or to an emergency stop) and a session
file for the time between; see ``docs/logs.md``.
"""

from __future__ import annotations

import collections
import contextlib
import datetime
import json
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, Final

import msgspec
import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, IndexType, Writer

from gcs.bus.messages import Event, Status, encode, encode_telemetry
from gcs.core import layout
from gcs.logs import _foxglove
from gcs.logs._schemas import (
    CHANNELS,
    COMMANDS,
    EVENTS,
    LOG_FORMAT,
    MOCAP,
    STATUS,
    TELEMETRY,
    VEHICLE_PREFIX,
    CommandRecord,
    MocapRecord,
    VehicleRecord,
    schema_bytes,
)

__all__ = ["DEFAULT_LOG_DIR_ENV", "FlightRecorder", "default_log_dir"]

_log = logging.getLogger(__name__)

DEFAULT_LOG_DIR_ENV: Final = "GCS_LOG_DIR"
"""Environment variable that overrides the default log folder."""

_UNARMED: Final = ("DISARMED", "ESTOP")  # as Status.armed: a flight ends at either
_YIELD_EVERY: Final = 4  # records written between two GIL hand-backs to the loop
_CHUNK_S: Final = 0.25  # samples per chunk, s of flight (what a SIGKILL may cost at most)
_TICK_BYTES: Final = 650  # a tick's telemetry and mocap records, uncompressed, bytes
_SPLITS: Final = (12, 24, 28, 33)  # estimate | reference | s | command | pose
_QUIET_MARGIN_NS: Final = 2_000_000  # the writer keeps this far from a tick's start, ns

Opener = Callable[[Path], IO[bytes]]


def default_log_dir() -> Path:
    """Where ``gcs controller`` records unless told: ``$GCS_LOG_DIR`` if set, else
    ``$XDG_DATA_HOME/smc-gcs/logs`` (``~/.local/share/smc-gcs/logs``)."""
    override = os.environ.get(DEFAULT_LOG_DIR_ENV)
    if override:
        return Path(override)
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "smc-gcs" / "logs"


def _exclusive(path: Path) -> IO[bytes]:
    return open(path, "xb", buffering=256 * 1024)


def _json(value: Any) -> bytes:
    return msgspec.json.encode(value, enc_hook=_fallback)


def _fallback(obj: Any) -> Any:
    if isinstance(obj, bytes | bytearray):
        return list(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return str(obj)


class _LogFile:
    """One open MCAP file (writer thread only)."""

    def __init__(
        self, path: Path, stream: IO[bytes], meta: dict[str, str], *, chunk_bytes: int
    ) -> None:
        self.path = path
        self.stream = stream
        # Small zstd chunks: one closes every ~0.25 s of samples, so a killed process loses
        # at most the open chunk and the unflushed tail (< 1 s together), while the file
        # is ~3.5x smaller than unchunked JSON and indexed for seeking tools. The summary
        # (schemas, channels, chunk and metadata indexes, statistics) comes on close.
        self.writer = Writer(
            stream,
            chunk_size=chunk_bytes,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
        )
        self.writer.start(profile="", library=f"smc-gcs (format {LOG_FORMAT})")
        self.channels: dict[str, int] = {}
        for topic, cls in CHANNELS.items():
            self.channels[topic] = self._channel(topic, cls)
        foxglove = {
            name: self.writer.register_schema(
                name=name, encoding=SchemaEncoding.JSONSchema, data=_json(body)
            )
            for name, body in _foxglove.SCHEMAS.items()
        }
        for topic, name in _foxglove.CHANNEL_SCHEMAS.items():
            self.channels[topic] = self.writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.JSON, schema_id=foxglove[name]
            )
        self.writer.add_metadata("gcs", meta)
        self.messages = 0
        self.first_ns: int | None = None
        self.last_ns = 0

    def _channel(self, topic: str, cls: type[msgspec.Struct]) -> int:
        schema = self.writer.register_schema(
            name=cls.__name__, encoding=SchemaEncoding.JSONSchema, data=schema_bytes(cls)
        )
        return self.writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.JSON, schema_id=schema
        )

    def write(self, topic: str, stamp_ns: int, data: bytes, seq: int = 0) -> None:
        channel = self.channels.get(topic)
        if channel is None:  # a vehicle message seen for the first time
            channel = self.channels[topic] = self._channel(topic, VehicleRecord)
        self.writer.add_message(
            channel_id=channel, log_time=stamp_ns, publish_time=stamp_ns, data=data, sequence=seq
        )
        self.messages += 1
        if self.first_ns is None:
            self.first_ns = stamp_ns
        self.last_ns = max(self.last_ns, stamp_ns)

    def finish(self, end: dict[str, str]) -> None:
        self.writer.add_metadata("gcs.end", end)
        self.writer.finish()  # type: ignore[no-untyped-call]
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()

    def abandon(self) -> None:
        with contextlib.suppress(OSError):  # the disk that failed the write may fail this
            self.stream.close()


class FlightRecorder:
    """Records one controller's flights into a folder of MCAP files.

    Attach it to a node (:meth:`attach`) before the loop runs, and :meth:`close` it after.

    Args:
        folder: Where the files go (created if missing).
        capacity: Most queued ticks (each becomes a telemetry and a mocap record) and
            vehicle messages; beyond it they are dropped and counted. 600 holds 5 s of
            ticks at 120 Hz.
        poll_s: How often the writer thread wakes, s.
        flush_s: Longest time between two flushes of the file, s.
        opener: Opens a new file for writing (tests inject failing files here).
    """

    def __init__(
        self,
        folder: Path | str,
        *,
        capacity: int = 600,
        poll_s: float = 0.05,
        flush_s: float = 0.1,
        opener: Opener = _exclusive,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"recorder capacity must be >= 1, got {capacity}")
        if not 0.0 < poll_s <= flush_s <= 1.0:
            raise ValueError("recorder: need 0 < poll_s <= flush_s <= 1 s")
        self.folder = Path(folder)
        self.capacity = capacity
        self.poll_s = poll_s
        self.flush_s = flush_s
        self._opener = opener
        self._queue: collections.deque[tuple[Any, ...]] = collections.deque()
        self._events: collections.deque[tuple[Event, dict[str, float] | None]] = collections.deque()
        self.dropped = 0
        """Records dropped because the queue was full."""
        self.written = 0
        """Records written to files."""
        self.files: list[Path] = []
        """Files this recorder opened, oldest first."""
        self.failed: str | None = None
        """Why recording stopped (a failed write), or None."""
        self._node: Any = None
        self._vehicle = ""
        self._armed = False
        self._flights = 0
        self._faults_raised: set[str] = set()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._file: _LogFile | None = None
        self._period_ns = 0  # the loop's period on the real clock (0: write at any time)
        self._lossless = False  # sim clock: the loop waits for the writer instead of dropping
        self._chunk_bytes = 20_000

    # ---- wiring ----------------------------------------------------------------------
    def attach(self, node: Any) -> None:
        """Hooks into ``node`` (a :class:`~gcs.controller.node.ControllerNode`) and starts
        the writer thread with a session file."""
        if self._node is not None:
            raise RuntimeError("a recorder records one node")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._node = node
        self._vehicle = node.vehicle
        self._armed = node.flight.state.value not in _UNARMED
        period = round(node.dt * 1e9)
        real = node.config.clock == "real" and period > 2 * _QUIET_MARGIN_NS + 1_000_000
        self._period_ns = period if real else 0
        self._lossless = node.config.clock == "sim"
        self._chunk_bytes = max(2048, round(_CHUNK_S * _TICK_BYTES / node.dt))
        node.on_tick.append(self._on_tick)
        node.on_event.append(self._on_event)
        node.on_status.append(self._on_status)
        node.on_vehicle_message.append(self.record_vehicle_message)
        self._queue.append(("open", "flight" if self._armed else "session", self._meta_config()))
        self._thread = threading.Thread(
            target=self._run, name=f"gcs-log-{self._vehicle}", daemon=True
        )
        self._thread.start()

    def close(self, *, timeout: float = 5.0) -> None:
        """Writes what is queued, closes the file with its summary, stops the thread."""
        node = self._node
        if node is not None:
            for hooks, fn in (
                (node.on_tick, self._on_tick),
                (node.on_event, self._on_event),
                (node.on_status, self._on_status),
                (node.on_vehicle_message, self.record_vehicle_message),
            ):
                if fn in hooks:
                    hooks.remove(fn)
            self._drain_events()
        self._closing.set()
        if self._thread is not None:
            self._thread.join(timeout)

    def record_vehicle_message(
        self, name: str, fields: dict[str, Any], stamp_ns: int | None = None
    ) -> None:
        """Records one message of the vehicle (MAVLink) on ``/vehicle/NAME``.

        Thread-safe and never blocks; dropped and counted when the queue is full. An
        attached recorder is one of the node's ``on_vehicle_message`` observers, so a
        plant calls ``for f in node.on_vehicle_message: f(name, fields, stamp_ns)``.

        Args:
            name: Message name, e.g. ``"ATTITUDE"`` (letters, digits, ``_``).
            fields: Its fields (``msg.to_dict()`` of pymavlink, without ``mavpackettype``).
            stamp_ns: When it was received, wall clock ns; None takes now.
        """
        stamp = time.time_ns() if stamp_ns is None else stamp_ns
        # No lock: the loop thread never waits for one; a race can overfill by a record.
        self._put(("vehicle", name, dict(fields), stamp), droppable=True)

    # ---- loop side (cheap) -----------------------------------------------------------
    def _put(self, item: tuple[Any, ...], *, droppable: bool) -> None:
        if self.failed is not None or self._closing.is_set():
            return
        # A tick is one queued item. Status, events and file boundaries may use twice the
        # room that samples may: they are few, and worth more.
        room = self.capacity * (1 if droppable else 2)
        if len(self._queue) >= room:
            self.dropped += 1
            return
        self._queue.append(item)

    def _wait_for_room(self) -> None:
        """On the sim clock nothing is real time: the loop (which would run ahead of any
        disk) waits for room in the queue, for up to 10 s, instead of dropping."""
        for _ in range(10_000):
            if len(self._queue) < self.capacity or self.failed or not self._writer_alive():
                return
            time.sleep(0.001)

    def _writer_alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _on_event(self, event: Event) -> None:
        old = None
        if event.kind == "command" and event.name == "gains" and not event.ok:
            node = self._node  # what the refused change would have replaced
            old = {**node.settings.gains.as_dict(), **node.settings.pid_gains.as_dict()}
        self._events.append((event, old))  # thread-safe: refusals come from Zenoh threads

    def _on_status(self, status: Status) -> None:
        self._put(("status", status), droppable=False)

    def _drain_events(self) -> None:
        while self._events:
            event, old = self._events.popleft()
            self._put(("event", event, old), droppable=False)

    def _on_tick(self, node: Any) -> None:
        if self.failed is not None or self.dropped:
            self._report(node)
        state = node.flight.state.value
        armed = state not in _UNARMED
        if armed and not self._armed:
            self._put(("open", "flight", self._meta_config()), droppable=False)
        # A tick's events go with its sample, in the order they happened, so a reader sees
        # a command take effect at the sample it did.
        if self._events:
            self._drain_events()
        # One copy of everything (a numpy call costs microseconds on a cold cache, between
        # ticks that sleep); the writer thread takes it apart.
        arrays = np.concatenate(
            (node.estimate, node.reference, node.diag[0:4], node.command, node.last_pose)
        )
        if self._lossless:
            self._wait_for_room()
        self._put(
            (
                "tick",
                node.k,
                node.t,
                node.stamp_ns,
                arrays,
                state,
                node.gains_rev,
                node.last_pose_valid,
            ),
            droppable=True,
        )
        if self._armed and not armed:
            self._put(("open", "session", self._meta_config()), droppable=False)
        self._armed = armed

    def _report(self, node: Any) -> None:
        if self.failed is not None and "log_failed" not in self._faults_raised:
            self._faults_raised.add("log_failed")
            node.raise_fault("log_failed", self.failed)
        if self.dropped and "log_dropping" not in self._faults_raised:
            self._faults_raised.add("log_dropping")
            detail = "flight log: the disk is too slow; samples are dropped and counted"
            _log.warning("%s", detail)
            node.raise_fault("log_dropping", detail)

    def _meta_config(self) -> str:
        return json.dumps(self._node.config_snapshot(), allow_nan=False)

    # ---- writer thread ---------------------------------------------------------------
    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            closing = self._closing.wait(self.poll_s)
            try:
                self._write_queued()
                now = time.monotonic()
                if self._file is not None and (closing or now - last_flush >= self.flush_s):
                    self._file.stream.flush()
                    last_flush = now
                if closing and not self._queue:
                    self._finish_file()
                    return
            except OSError as exc:
                self._fail(exc)
                if closing:
                    return

    def _wait_quiet(self) -> None:
        """Sleeps until the quiet part of the loop's period (real clock only)."""
        period = self._period_ns
        if not period or self._closing.is_set():
            return
        since = time.time_ns() - self._node.stamp_ns
        if not 0 <= since < 2 * period:
            return  # the loop is not running (or is far behind): nothing to keep clear of
        phase = since % period
        if phase < _QUIET_MARGIN_NS:
            time.sleep((_QUIET_MARGIN_NS - phase) / 1e9)
        elif phase > period - _QUIET_MARGIN_NS:
            time.sleep((period - phase + _QUIET_MARGIN_NS) / 1e9)

    def _write_queued(self) -> None:
        n = 0
        while self._queue:
            if n % _YIELD_EVERY == 0:
                self._wait_quiet()
            item = self._queue.popleft()
            if self.failed is not None:
                continue
            self._write(item)
            n += 1

    def _fail(self, exc: OSError) -> None:
        where = self._file.path if self._file is not None else self.folder
        reason = exc.strerror or type(exc).__name__
        self.failed = f"flight log: cannot write {where} ({reason}); recording stopped"
        _log.error("%s", self.failed)
        if self._file is not None:
            self._file.abandon()
            self._file = None
        self._queue.clear()

    def _write(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        f = self._file
        if kind == "open":
            self._finish_file()
            self._open(item[1], item[2])
            return
        if f is None:
            return
        if kind == "tick":
            _, k, t, stamp, arrays, state, rev, valid = item
            est, ref, s, cmd, pose = np.split(arrays, _SPLITS)
            f.write(
                TELEMETRY,
                stamp,
                encode_telemetry(
                    vehicle=self._vehicle,
                    seq=k,
                    t=t,
                    state=est,
                    ref=ref,
                    s=s,
                    cmd=cmd,
                    flight_state=state,
                    gains_rev=rev,
                    stamp_ns=stamp,
                ),
                k,
            )
            p = pose.tolist()
            mocap = MocapRecord(
                seq=k,
                t=t,
                stamp_ns=stamp,
                pos=(p[0], p[1], p[2]),
                rpy=(p[3], p[4], p[5]),
                valid=bool(valid),
            )
            f.write(MOCAP, stamp, _json(mocap), k)
            self.written += 2
            if k % _foxglove.EVERY == 0:
                self._write_foxglove(f, k, stamp, est, ref)
        elif kind == "status":
            status: Status = item[1]
            f.write(STATUS, status.stamp_ns, encode(status))
            self.written += 1
        elif kind == "event":
            event: Event = item[1]
            f.write(EVENTS, event.stamp_ns, encode(event))
            self.written += 1
            if event.kind == "command":
                f.write(COMMANDS, event.stamp_ns, _json(_command_record(event, item[2])))
                self.written += 1
        elif kind == "vehicle":
            _, name, fields, stamp = item
            record = VehicleRecord(name=name, stamp_ns=stamp, fields=fields)
            f.write(VEHICLE_PREFIX + name, stamp, _json(record))
            self.written += 1

    def _write_foxglove(self, f: _LogFile, k: int, stamp: int, est: Any, ref: Any) -> None:
        """The pose, reference and transform for Foxglove's 3D panel (see _foxglove)."""
        e, r = est.tolist(), ref.tolist()
        position = (e[layout.X], e[layout.Y], e[layout.Z])
        euler = (e[layout.PHI], e[layout.THETA], e[layout.PSI])
        f.write(_foxglove.VEHICLE, stamp, _foxglove.pose_in_frame(stamp, position, euler), k)
        target = (r[0], r[1], r[2])
        f.write(
            _foxglove.REFERENCE,
            stamp,
            _foxglove.pose_in_frame(stamp, target, (0.0, 0.0, r[layout.REF_PSI])),
            k,
        )
        f.write(
            _foxglove.TF,
            stamp,
            _foxglove.frame_transform(stamp, self._vehicle, position, euler),
            k,
        )
        self.written += 3

    def _open(self, kind: str, config: str) -> None:
        if kind == "flight":
            self._flights += 1
        now = datetime.datetime.now(datetime.UTC)
        # The count keeps the files of one process in order when two open in one second.
        base = f"{self._vehicle}-{now:%Y%m%dT%H%M%SZ}-{len(self.files) + 1:02d}-{kind}"
        for n in range(1, 1000):
            path = self.folder / (f"{base}.mcap" if n == 1 else f"{base}-{n}.mcap")
            try:
                stream = self._opener(path)
                break
            except FileExistsError:
                continue
        else:
            raise FileExistsError(f"{base}: too many files with this name")
        meta = {
            "format": LOG_FORMAT,
            "vehicle": self._vehicle,
            "kind": kind,
            "flight": str(self._flights) if kind == "flight" else "",
            "started_ns": str(time.time_ns()),
            "config": config,
        }
        self.files.append(path)
        try:
            self._file = _LogFile(path, stream, meta, chunk_bytes=self._chunk_bytes)
        except BaseException:
            stream.close()
            raise

    def _finish_file(self) -> None:
        f, self._file = self._file, None
        if f is None:
            return
        try:
            f.finish(
                {
                    "ended_ns": str(time.time_ns()),
                    "messages": str(f.messages),
                    "dropped_so_far": str(self.dropped),
                }
            )
        except OSError:
            f.abandon()
            raise


def _command_record(event: Event, before: dict[str, float] | None) -> CommandRecord:
    data = dict(event.data)
    old: dict[str, float | None] | None = None
    new: dict[str, float] | None = None
    if event.name == "gains":
        if event.ok:
            old = data.pop("old", None)
            new = data.pop("new", None)
        else:
            new = data.pop("new", None)
            if new is not None and before is not None:
                old = {k: before.get(k) for k in new}
    return CommandRecord(
        vehicle=event.vehicle,
        stamp_ns=event.stamp_ns,
        t=event.t,
        command=event.name,
        ok=event.ok,
        requester=event.requester,
        detail=event.detail,
        old=old,
        new=new,
        data=data,
    )
