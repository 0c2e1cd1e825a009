"""Waypoint lists as text (TOML, JSON, CSV), to and from :class:`WaypointSpline`.

The functions take and return ``str``; reading and writing files is the caller's job, so
the core stays free of I/O. Every waypoint has ``t`` (s), ``x``, ``y``, ``z`` (m, world
frame, z up) and optionally ``yaw_deg`` (degrees, because people write these files).
Waypoints are numbered from 0 in messages, as are the segments between them.

TOML::

    [[waypoint]]
    t = 0.0
    x = 0.0
    y = 0.0
    z = 1.0
    yaw_deg = 0.0

JSON: ``{"waypoints": [{"t": 0.0, "x": 0.0, "y": 0.0, "z": 1.0, "yaw_deg": 0.0}, ...]}``.

CSV: a header ``t,x,y,z[,yaw_deg]`` (columns in any order), then one row per waypoint;
blank lines and lines starting with ``#`` are skipped.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import tomllib
from typing import Literal

import numpy as np

from ._base import COORDINATE_LIMIT_M, DURATION_LIMIT_S, show
from ._spline import MIN_SEGMENT_TIME_S, WaypointSpline

Format = Literal["toml", "json", "csv"]
FORMATS: tuple[Format, ...] = ("csv", "json", "toml")

_REQUIRED = ("t", "x", "y", "z")
_OPTIONAL = ("yaw_deg",)
_FIELDS = _REQUIRED + _OPTIONAL

Record = dict[str, object]


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise ValueError(f"waypoints: unknown format {fmt!r}; choose from {', '.join(FORMATS)}")


def _fail(index: int, detail: str) -> ValueError:
    return ValueError(f"waypoint {index}: {detail}")


def _records_from_toml(text: str) -> list[object]:
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ValueError("waypoints: TOML nests too deep") from None
    except tomllib.TOMLDecodeError as error:
        # tomllib puts the position at the end: "Invalid value (at line 3, column 5)".
        match = re.fullmatch(r"(.*) \(at line (\d+), column \d+\)", str(error))
        where = f"line {match[2]}: {match[1]}" if match else str(error)
        raise ValueError(f"waypoints: not valid TOML ({where})") from None
    for key in data:
        if key != "waypoint":
            raise ValueError(f"waypoints: unknown TOML key {key!r}; expected [[waypoint]] tables")
    tables = data.get("waypoint", [])
    if not isinstance(tables, list):
        raise ValueError("waypoints: 'waypoint' must be an array of tables ([[waypoint]])")
    return list(tables)


def _records_from_json(text: str) -> list[object]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"waypoints: not valid JSON (line {error.lineno}: {error.msg})") from None
    except RecursionError:
        raise ValueError("waypoints: JSON nests too deep") from None
    if not isinstance(data, dict) or set(data) != {"waypoints"}:
        raise ValueError('waypoints: JSON must be an object {"waypoints": [...]}')
    items = data["waypoints"]
    if not isinstance(items, list):
        raise ValueError('waypoints: JSON "waypoints" must be a list of objects')
    return list(items)


def _records_from_csv(text: str) -> list[object]:
    header: list[str] | None = None
    records: list[object] = []
    reader = csv.reader(io.StringIO(text))
    try:
        for row in reader:
            cells = [cell.strip() for cell in row]
            if not any(cells) or cells[0].startswith("#"):
                continue
            if header is None:
                header = _csv_header(cells)
                continue
            index = len(records)
            if len(cells) != len(header):
                raise _fail(
                    index,
                    f"expected {len(header)} values ({','.join(header)}) on line "
                    f"{reader.line_num}, got {len(cells)}",
                )
            record: Record = {}
            for name, cell in zip(header, cells, strict=True):
                if cell:  # an empty cell counts as a missing field
                    try:
                        record[name] = float(cell)
                    except ValueError:
                        raise _fail(index, f"{name} must be a number, got {cell!r}") from None
            records.append(record)
    except csv.Error as error:
        raise ValueError(f"waypoints: not valid CSV (line {reader.line_num}: {error})") from None
    return records


def _csv_header(cells: list[str]) -> list[str]:
    expected = "t,x,y,z[,yaw_deg]"
    for cell in cells:
        if cell not in _FIELDS:
            raise ValueError(
                f"waypoints: unknown CSV column {cell!r}; allowed: {', '.join(_FIELDS)} "
                f"(header {expected})"
            )
        if cells.count(cell) > 1:
            raise ValueError(f"waypoints: CSV column {cell!r} appears twice")
    for name in _REQUIRED:
        if name not in cells:
            raise ValueError(f"waypoints: CSV header is missing column {name!r} ({expected})")
    return cells


def _number(index: int, record: Record, name: str, low: float, high: float, unit: str) -> float:
    value = record[name]
    message = f"{name} must be a finite number in [{low:g}, {high:g}] {unit}, got {show(value)}"
    # bool is an int to Python, but `x = true` is a mistake, not 1 m.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(index, message)
    x = float(value)
    if not (math.isfinite(x) and low <= x <= high):
        raise _fail(index, message)
    return x


def _spline_from_records(records: list[object]) -> WaypointSpline:
    if len(records) < 2:
        raise ValueError(f"waypoints: need at least 2, got {len(records)}")
    has_yaw = isinstance(records[0], dict) and "yaw_deg" in records[0]
    rows: list[tuple[float, float, float, float, float]] = []
    for index, record in enumerate(records):
        if not isinstance(record, dict):
            raise _fail(index, f"must be a table with fields {', '.join(_FIELDS)}")
        for name in record:
            if name not in _FIELDS:
                raise _fail(index, f"unknown field {name!r}; allowed: {', '.join(_FIELDS)}")
        for name in _REQUIRED:
            if name not in record:
                raise _fail(index, f"missing field {name!r}")
        if ("yaw_deg" in record) != has_yaw:
            raise _fail(
                index,
                "missing field 'yaw_deg' (give it for every waypoint or none)"
                if has_yaw
                else "yaw_deg given, but not for waypoint 0 (give it for every waypoint or none)",
            )
        t = _number(index, record, "t", 0.0, DURATION_LIMIT_S, "s")
        if index == 0 and t != 0.0:
            raise _fail(
                index, f"t must be 0 s (the first waypoint starts the trajectory), got {t!r}"
            )
        if index > 0:
            previous = rows[-1][0]
            if t <= previous:
                raise _fail(
                    index,
                    f"t must be greater than the previous waypoint's {previous!r} s, got {t!r}",
                )
            if t - previous < MIN_SEGMENT_TIME_S:
                raise _fail(
                    index,
                    f"t must be at least {MIN_SEGMENT_TIME_S:g} s after the previous "
                    f"waypoint's {previous!r} s, got {t!r}",
                )
        x, y, z = (
            _number(index, record, name, -COORDINATE_LIMIT_M, COORDINATE_LIMIT_M, "m")
            for name in ("x", "y", "z")
        )
        yaw = _number(index, record, "yaw_deg", -36000.0, 36000.0, "°") if has_yaw else 0.0
        rows.append((t, x, y, z, yaw))
    table = np.array(rows)
    return WaypointSpline(table[:, 1:4], table[:, 0], np.radians(table[:, 4]))


def parse_waypoints(text: str, *, fmt: Format) -> WaypointSpline:
    """Build a :class:`WaypointSpline` from waypoint text.

    Args:
        text: The document.
        fmt: ``"toml"``, ``"json"`` or ``"csv"``.

    Returns:
        The spline through the waypoints.

    Raises:
        ValueError: One line naming the waypoint (from 0) and the field, e.g.
            ``waypoint 1: missing field 'z'``, or ``waypoints: not valid TOML (line 3:
            ...)`` for a syntax error.
    """
    _check_format(fmt)
    if fmt == "toml":
        records = _records_from_toml(text)
    elif fmt == "json":
        records = _records_from_json(text)
    else:
        records = _records_from_csv(text)
    return _spline_from_records(records)


def format_waypoints(spline: WaypointSpline, fmt: Format) -> str:
    """Waypoint text for ``spline`` that :func:`parse_waypoints` reads back.

    Numbers are written with full precision (``repr``), so positions and times round
    trip exactly; yaw goes through degrees and back, so it round trips to within 1e-15
    rad. Yaw is written after unwrapping (see :class:`WaypointSpline`).
    """
    _check_format(fmt)
    table = np.column_stack([spline.knots, spline.points, np.degrees(spline.yaws)]).tolist()
    if fmt == "json":
        items = [dict(zip(_FIELDS, row, strict=True)) for row in table]
        return json.dumps({"waypoints": items}, indent=2) + "\n"
    if fmt == "csv":
        lines = [",".join(_FIELDS)]
        lines += [",".join(repr(float(v)) for v in row) for row in table]
        return "\n".join(lines) + "\n"
    blocks = ["# Waypoints: t in s; x, y, z in m (world frame, z up); yaw_deg in degrees."]
    for row in table:
        body = "\n".join(f"{name} = {float(v)!r}" for name, v in zip(_FIELDS, row, strict=True))
        blocks.append(f"[[waypoint]]\n{body}")
    return "\n\n".join(blocks) + "\n"
