"""Reading logs: truncated files give their whole records and a warning; bad files a line."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.writer import Writer

from gcs.logs import LogError, read_log

from .conftest import Running


def test_a_file_cut_anywhere_reads_its_whole_records_or_fails_in_one_line(
    recorded: tuple[Running, list[Path]], tmp_path: Path
) -> None:
    _, files = recorded
    data = files[1].read_bytes()
    full = read_log(files[1])
    n_full = len(full.messages)
    cuts = sorted({8, 9, 30, 200, 2_000, 50_000, len(data) // 3, len(data) // 2, len(data) - 9})
    # Through records' middles and their headers (each field of a chunk's header).
    cuts += [len(data) - 1, *range(100_001, 100_400, 37), *range(60_000, 61_500, 3)]
    last_count = -1
    for cut in sorted(cuts):
        path = tmp_path / f"cut{cut}.mcap"
        path.write_bytes(data[:cut])
        try:
            log = read_log(path)
        except LogError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc)
            assert cut < 5_000, f"cut at {cut}: {exc}"  # only before the metadata
            continue
        assert not log.complete
        assert log.warning is not None and "ends early" in log.warning, log.warning
        assert log.bad == 0  # a partial record is never handed out
        assert log.messages == full.messages[: len(log.messages)]
        assert len(log.messages) >= last_count
        last_count = len(log.messages)
    assert 0 < last_count <= n_full


def test_empty_foreign_and_missing_files_are_one_line_errors(tmp_path: Path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a flight log\n")
    cases = {
        empty: "empty file",
        text: "not an MCAP file",
        tmp_path / "missing.mcap": "no such file",
        tmp_path: "is a folder",
    }
    for path, words in cases.items():
        with pytest.raises(LogError) as info:
            read_log(path)
        assert words in str(info.value) and "\n" not in str(info.value)


def test_an_mcap_file_from_elsewhere_is_not_a_flight_log(tmp_path: Path) -> None:
    buf = io.BytesIO()
    w = Writer(buf)
    w.start()
    schema = w.register_schema("Foo", "jsonschema", json.dumps({"type": "object"}).encode())
    channel = w.register_channel("/foo", "json", schema)
    w.add_message(channel, log_time=1, publish_time=1, data=b"{}")
    w.finish()
    path = tmp_path / "other.mcap"
    path.write_bytes(buf.getvalue())
    with pytest.raises(LogError, match="not a gcs flight log"):
        read_log(path)


def test_a_damaged_file_is_read_up_to_the_damage_never_a_traceback(
    recorded: tuple[Running, list[Path]], tmp_path: Path
) -> None:
    _, files = recorded
    data = files[1].read_bytes()
    full = read_log(files[1])
    for offset in range(30_000, len(data) - 100, len(data) // 40):
        damaged = bytearray(data)
        damaged[offset : offset + 16] = b"\xff" * 16  # garbage over a record
        path = tmp_path / f"damaged{offset}.mcap"
        path.write_bytes(bytes(damaged))
        try:
            log = read_log(path)
        except LogError as exc:
            assert "\n" not in str(exc)
            continue
        if log.warning is None:  # the garbage fell in an index the scan does not need
            assert log.messages == full.messages
            continue
        assert not log.complete
        assert log.messages == full.messages[: len(log.messages)]  # up to the damage


def test_a_damaged_chunk_opcode_stops_the_read_instead_of_dropping_the_chunk(
    recorded: tuple[Running, list[Path]], tmp_path: Path
) -> None:
    # MCAP skips records it does not know; a byte flipped over a chunk's opcode once made
    # the reader skip that chunk's samples and read the rest as if the file were whole.
    _, files = recorded
    data = files[1].read_bytes()
    full = read_log(files[1])
    with files[1].open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 10
    chunk = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)[5]
    assert data[chunk.chunk_start_offset] == Opcode.CHUNK
    damaged = bytearray(data)
    damaged[chunk.chunk_start_offset] = 0xFF
    path = tmp_path / "opcode.mcap"
    path.write_bytes(bytes(damaged))
    log = read_log(path)
    assert not log.complete
    assert log.warning is not None and "damaged record (unknown opcode 0xff)" in log.warning
    assert 0 < len(log.messages) < len(full.messages)
    assert log.messages == full.messages[: len(log.messages)]
    # Exactly what came before the damaged chunk: the same as a file cut there.
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: chunk.chunk_start_offset])
    assert log.messages == read_log(cut).messages
