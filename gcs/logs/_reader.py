"""Reading flight logs, whole or truncated, with the ``mcap`` library.

A file is scanned record by record (``mcap``'s :class:`~mcap.stream_reader.StreamReader`)
instead of through its summary section: that section is written only on close, and a file
whose recorder was killed has none. Whatever whole records the file holds are read; a file
that ends early gets a warning, not an error. Files that are empty, not MCAP, or MCAP but
not written by this recorder raise :class:`LogError` with one line.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import msgspec
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from gcs.bus.messages import Event, Status, Telemetry
from gcs.logs._schemas import (
    COMMANDS,
    EVENTS,
    MOCAP,
    STATUS,
    TELEMETRY,
    CommandRecord,
    MocapRecord,
)

__all__ = ["FlightLog", "LogError", "LogMessage", "read_log"]

MAGIC = b"\x89MCAP0\r\n"
_RECORD_LIMIT = 64 * 2**20  # no record of ours is near this; a garbled length is caught
_M = TypeVar("_M", bound=msgspec.Struct)


class LogError(ValueError):
    """A file that is not a readable flight log; the message is one line naming it."""


@dataclasses.dataclass(frozen=True, slots=True)
class LogMessage:
    """One message of a log, as stored.

    Attributes:
        topic: Channel topic, e.g. ``/telemetry``.
        log_time_ns: Its source's timestamp, ns since the Unix epoch.
        data: JSON bytes.
    """

    topic: str
    log_time_ns: int
    data: bytes


@dataclasses.dataclass
class FlightLog:
    """A flight log read into memory, messages in file order (the order they happened).

    Attributes:
        path: The file.
        meta: The ``gcs`` metadata record: ``vehicle``, ``kind`` (``flight`` or
            ``session``), ``flight``, ``started_ns``, ``config`` (JSON), ``format``.
        end: The ``gcs.end`` metadata written on close, or None (killed, or still being
            written).
        complete: Whether the file ends with its footer (closed cleanly).
        messages: Every message, in file order.
        schemas: JSON schema of each topic.
        bad: Messages that did not decode against their schema (skipped).
        warning: One line about a truncated or damaged file, or None.
    """

    path: Path
    meta: dict[str, str]
    end: dict[str, str] | None
    complete: bool
    messages: list[LogMessage]
    schemas: dict[str, dict[str, Any]]
    bad: int = 0
    warning: str | None = None

    @property
    def vehicle(self) -> str:
        return self.meta.get("vehicle", "?")

    @property
    def kind(self) -> str:
        return self.meta.get("kind", "?")

    @property
    def config(self) -> dict[str, Any]:
        """The controller's configuration when the file was opened (``gcs/ID/config``)."""
        try:
            value = json.loads(self.meta.get("config", "{}"))
        except ValueError:
            return {}
        return value if isinstance(value, dict) else {}

    def topics(self) -> list[str]:
        """Topics present, in order of first message."""
        return list(dict.fromkeys(m.topic for m in self.messages))

    def decoded(self, topic: str, cls: type[_M]) -> list[_M]:
        """The messages of ``topic`` decoded as ``cls`` (the ones that fail are skipped)."""
        return [msg for _, msg in self.decoded_with_index(topic, cls)]

    def decoded_with_index(self, topic: str, cls: type[_M]) -> list[tuple[int, _M]]:
        """(index into :attr:`messages`, message) for each message of ``topic``."""
        dec = msgspec.json.Decoder(cls)
        out: list[tuple[int, _M]] = []
        for i, m in enumerate(self.messages):
            if m.topic == topic:
                try:
                    out.append((i, dec.decode(m.data)))
                except (msgspec.DecodeError, msgspec.ValidationError):
                    continue
        return out

    def telemetry(self) -> list[Telemetry]:
        return self.decoded(TELEMETRY, Telemetry)

    def statuses(self) -> list[Status]:
        return self.decoded(STATUS, Status)

    def events(self) -> list[Event]:
        return self.decoded(EVENTS, Event)

    def commands(self) -> list[CommandRecord]:
        return self.decoded(COMMANDS, CommandRecord)

    def mocap(self) -> list[MocapRecord]:
        return self.decoded(MOCAP, MocapRecord)


_DECODERS: dict[str, Callable[[bytes], Any]] = {
    TELEMETRY: msgspec.json.Decoder(Telemetry).decode,
    STATUS: msgspec.json.Decoder(Status).decode,
    EVENTS: msgspec.json.Decoder(Event).decode,
    COMMANDS: msgspec.json.Decoder(CommandRecord).decode,
    MOCAP: msgspec.json.Decoder(MocapRecord).decode,
}


class _UnknownRecord(McapError):
    """A record whose opcode this recorder never writes: damage, not a newer format."""


class _StrictStreamReader(StreamReader):
    """A stream reader that stops at a record it does not know.

    MCAP readers skip unknown opcodes so that newer files stay readable. For a file from
    :class:`~gcs.logs.FlightRecorder`, which writes only known records, an unknown opcode
    means damage: a byte flipped over a chunk's opcode would otherwise drop its 0.25 s of
    samples silently, with the rest of the file read as if whole.
    """

    def _read_record(self, opcode: int, length: int) -> Any:
        record = super()._read_record(opcode, length)
        if record is None:
            raise _UnknownRecord(f"damaged record (unknown opcode 0x{opcode:02x})")
        return record


def _records(stream: Any) -> Iterator[Any]:
    # CRCs on: a damaged chunk stops the scan there instead of handing out garbage.
    reader = _StrictStreamReader(stream, validate_crcs=True, record_size_limit=_RECORD_LIMIT)
    yield from reader.records


def read_log(path: Path | str) -> FlightLog:
    """Reads a flight log, tolerating a missing end.

    Args:
        path: An ``.mcap`` file written by :class:`~gcs.logs.FlightRecorder`.

    Raises:
        LogError: One line: no such file, empty, not MCAP, not a gcs flight log, or
            nothing readable in it.
    """
    path = Path(path)
    try:
        f = path.open("rb")
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a folder, not a flight log") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read ({exc.strerror})") from None
    with f:
        head = f.read(len(MAGIC))
        if not head:
            raise LogError(f"{path}: empty file, not a flight log")
        if head != MAGIC[: len(head)] or len(head) < len(MAGIC):
            if head == MAGIC[: len(head)]:
                raise LogError(f"{path}: truncated before its first record")
            raise LogError(f"{path}: not an MCAP file")
        f.seek(0)
        return _scan(path, f)


def _scan(path: Path, f: Any) -> FlightLog:
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    meta: dict[str, str] | None = None
    end: dict[str, str] | None = None
    messages: list[LogMessage] = []
    complete = False
    broke: str | None = None
    try:
        for record in _records(f):
            if isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None:
                    messages.append(LogMessage(channel.topic, record.log_time, record.data))
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                if record.name == "gcs" and meta is None:
                    meta = dict(record.metadata)
                elif record.name == "gcs.end":
                    end = dict(record.metadata)
            elif isinstance(record, Footer):
                complete = True
    except Exception as exc:  # whatever a damaged file makes the parser raise: one line
        if _at_end(f):
            broke = "end"  # a record cut short, whichever field the cut fell in
        elif isinstance(exc, McapError):
            broke = str(exc).splitlines()[0]
        else:
            broke = f"damaged record ({type(exc).__name__})"
    if complete and broke is not None:
        complete, broke = False, "end"  # the footer is there, the closing magic is not
    if meta is None:
        if not channels and broke is not None:
            raise LogError(f"{path}: truncated before any data")
        raise LogError(f"{path}: an MCAP file, but not a gcs flight log (no gcs metadata)")
    topic_schema: dict[str, dict[str, Any]] = {}
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        if schema is not None:
            try:
                topic_schema[channel.topic] = json.loads(schema.data)
            except ValueError:
                topic_schema[channel.topic] = {}
    log = FlightLog(
        path=path,
        meta=meta,
        end=end,
        complete=complete,
        messages=messages,
        schemas=topic_schema,
    )
    log.bad = _count_bad(messages)
    if not complete:
        span = (messages[-1].log_time_ns - messages[0].log_time_ns) / 1e9 if messages else 0.0
        why = "it ends early" if broke in (None, "end") else f"it ends in a {broke}"
        log.warning = (
            f"{path}: {why} (the recorder was killed or is still writing); "
            f"read the {len(messages)} whole messages, {span:.1f} s"
        )
    elif log.bad:
        log.warning = f"{path}: {log.bad} messages did not match their schema and were skipped"
    return log


def _at_end(f: Any) -> bool:
    try:
        here = f.tell()
        f.seek(0, 2)
        return bool(here >= f.tell())
    except OSError:
        return False


def _count_bad(messages: list[LogMessage]) -> int:
    bad = 0
    for m in messages:
        decode = _DECODERS.get(m.topic)
        if decode is None:
            continue
        try:
            decode(m.data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            bad += 1
    return bad
