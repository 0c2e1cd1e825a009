"""What a flight log says: tracking RMSE per run, the gain history, listings and CSV.

RMSE here is the controller's own view, as on the live panel: the estimated position
(telemetry ``state.pos``) against the reference (``ref.pos``), per axis, in mm. Two
figures:

- per run (a ``start`` until the vehicle leaves TRACKING): over the whole run and over its
  last 80 % (the convention of ``gcs sim``);
- the live window, computed exactly as the controller computes ``status.rmse_mm``: the
  last 10 s of HOVER and TRACKING samples since the last accepted ``start``. Messages are
  in the file in the order they happened, so replaying them gives the controller's number
  at every status.
"""

from __future__ import annotations

import collections
import csv
import datetime
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import msgspec
import numpy as np

from gcs.bus.messages import Event, Status, Telemetry
from gcs.logs._reader import FlightLog, LogError, read_log
from gcs.logs._schemas import COMMANDS, EVENTS, STATUS, TELEMETRY, CommandRecord

__all__ = [
    "export_csv",
    "format_list",
    "format_summary",
    "list_logs",
    "live_rmse_at_statuses",
    "summarize",
]

RMSE_WINDOW_S: Final = 10.0  # as gcs.controller.node.RMSE_WINDOW_S
_RMSE_STATES: Final = ("TRACKING", "HOVER")

_TEL = msgspec.json.Decoder(Telemetry)
_STATUS = msgspec.json.Decoder(Status)
_EVENT = msgspec.json.Decoder(Event)
_COMMAND = msgspec.json.Decoder(CommandRecord)


def _rmse_mm(errors: list[tuple[float, float, float]]) -> dict[str, float] | None:
    if not errors:
        return None
    sq = np.square(np.asarray(errors, dtype=np.float64))
    r = np.sqrt(sq.mean(axis=0)) * 1e3
    return {"x": float(r[0]), "y": float(r[1]), "z": float(r[2])}


def _window_ticks(log: FlightLog) -> int:
    rate = log.config.get("rate_hz", 120.0)
    rate = float(rate) if isinstance(rate, int | float) and rate > 0 else 120.0
    return max(1, round(RMSE_WINDOW_S * rate))


class _Walk:
    """Replays a log's messages in file order, keeping the controller's RMSE state."""

    def __init__(self, log: FlightLog) -> None:
        self.window: collections.deque[tuple[float, float, float]] = collections.deque(
            maxlen=_window_ticks(log)
        )
        self.since_start = 0  # samples in the window since the last start

    def live(self) -> dict[str, float]:
        return _rmse_mm(list(self.window)) or {"x": 0.0, "y": 0.0, "z": 0.0}


def _messages(log: FlightLog) -> Iterator[tuple[str, Any]]:
    """(topic, decoded message) in file order; undecodable ones are skipped."""
    decoders: dict[str, msgspec.json.Decoder[Any]] = {
        TELEMETRY: _TEL,
        STATUS: _STATUS,
        EVENTS: _EVENT,
        COMMANDS: _COMMAND,
    }
    for m in log.messages:
        dec = decoders.get(m.topic)
        if dec is None:
            continue
        try:
            yield m.topic, dec.decode(m.data)
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue


def _error(tel: Telemetry) -> tuple[float, float, float]:
    p, r = tel.state.pos, tel.ref.pos
    return (p[0] - r[0], p[1] - r[1], p[2] - r[2])


def live_rmse_at_statuses(log: FlightLog) -> list[tuple[Status, dict[str, float], int]]:
    """For each status in the log: the status, the live-window RMSE recomputed from the
    telemetry before it, and how many samples that window holds since the last start
    (a window that began before this file cannot be recomputed from it)."""
    walk = _Walk(log)
    out: list[tuple[Status, dict[str, float], int]] = []
    for topic, msg in _messages(log):
        if topic == EVENTS and msg.kind == "command" and msg.name == "start" and msg.ok:
            walk.window.clear()
            walk.since_start = 0
        elif topic == TELEMETRY and msg.flight_state in _RMSE_STATES:
            walk.window.append(_error(msg))
            walk.since_start += 1
        elif topic == STATUS:
            out.append((msg, walk.live(), walk.since_start))
    return out


def summarize(log: FlightLog) -> dict[str, Any]:
    """The summary of one log (what ``gcs logs summary`` prints), JSON-ready."""
    walk = _Walk(log)
    runs: list[dict[str, Any]] = []
    run_errors: list[tuple[float, float, float]] = []
    run: dict[str, Any] | None = None
    trajectory: str | None = None
    trajectories: list[str] = []
    gains: list[dict[str, Any]] = []
    last_status: Status | None = None
    first_t = last_t = None
    samples = 0
    controller = log.config.get("controller")
    options: list[str] = []
    battery: list[tuple[float, float | None]] = []  # (V, V a cell) from each status
    battery_faults: list[dict[str, Any]] = []
    health = _Health()

    def close_run() -> None:
        nonlocal run, run_errors
        if run is not None and run_errors:
            cut = len(run_errors) // 5
            run["samples"] = len(run_errors)
            run["rmse_mm"] = _rmse_mm(run_errors)
            run["rmse_last80_mm"] = _rmse_mm(run_errors[cut:])
            runs.append(run)
        run, run_errors = None, []

    for topic, msg in _messages(log):
        if topic == TELEMETRY:
            samples += 1
            first_t = msg.t if first_t is None else first_t
            last_t = msg.t
            if msg.flight_state in _RMSE_STATES:
                walk.window.append(_error(msg))
            if msg.flight_state == "TRACKING":
                if run is None:
                    # What flew it: the controller (switched only on the ground) and every
                    # disturbance on at some time in the run (one may come mid-run).
                    run = {
                        "trajectory": trajectory,
                        "t_start": msg.t,
                        "controller": controller,
                        "plant_options": list(options),
                    }
                if run is not None:
                    run_errors.append(_error(msg))
                    run["t_end"] = msg.t
            elif run is not None:
                close_run()
        elif topic == EVENTS:
            if msg.kind == "fault" and msg.name.startswith("battery_"):
                battery_faults.append({"t": msg.t, "name": msg.name, "detail": msg.detail})
            health.event(msg)
            if msg.kind == "command" and msg.name == "start" and msg.ok:
                walk.window.clear()
                close_run()
        elif topic == STATUS:
            last_status = msg
            volts = getattr(msg, "battery_v", None)
            if volts is not None:
                battery.append((volts, getattr(msg, "battery_cell_v", None)))
            health.status(msg)
            controller, options = msg.controller, list(msg.plant_options)
            if run is not None:
                seen = run["plant_options"]
                seen += [o for o in options if o not in seen]
            if msg.trajectory is not None:
                trajectory = msg.trajectory.name
                if not trajectories or trajectories[-1] != trajectory:
                    trajectories.append(trajectory)
        elif topic == COMMANDS and msg.command == "gains":
            gains.append(
                {
                    "t": msg.t,
                    "stamp_ns": msg.stamp_ns,
                    "requester": msg.requester,
                    "ok": msg.ok,
                    "old": msg.old,
                    "new": msg.new,
                    "detail": msg.detail,
                }
            )
    close_run()
    stamps = [m.log_time_ns for m in log.messages]
    started = int(log.meta.get("started_ns", "0") or 0) or (min(stamps) if stamps else 0)
    counts = collections.Counter(m.topic for m in log.messages)
    return {
        "file": str(log.path),
        "vehicle": log.vehicle,
        "kind": log.kind,
        "flight": log.meta.get("flight", ""),
        "started": _iso(started),
        "started_ns": started,
        # The controller's clock: a sim-clock run flies minutes in seconds of wall time.
        "duration_s": (last_t - first_t) if first_t is not None and last_t is not None else 0.0,
        "t_first": first_t,
        "t_last": last_t,
        "controller": log.config.get("controller"),
        "plant": (log.config.get("plant") or {}).get("kind"),
        "trajectories": trajectories,
        "runs": runs,
        "live_rmse_mm": walk.live(),
        "last_status_rmse_mm": (
            msgspec.to_builtins(last_status.rmse_mm) if last_status is not None else None
        ),
        "gain_changes": gains,
        "battery": None
        if not battery
        else {
            "first_v": battery[0][0],
            "last_v": battery[-1][0],
            "min_v": min(v for v, _ in battery),
            "min_cell_v": min((c for _, c in battery if c is not None), default=None),
            "faults": battery_faults,
        },
        "health": health.summary(),
        "messages": dict(counts),
        "telemetry_samples": samples,
        "complete": log.complete,
        "dropped": int((log.end or {}).get("dropped_so_far", "0") or 0),
        "warning": log.warning,
    }


WARNING_SEVERITY = 4  # MAV_SEVERITY_WARNING: this and the more severe are worth reading


class _Health:
    """The vehicle's health over a log: the battery's extremes, each change of the
    estimator away from ok, and the autopilot's STATUSTEXT warnings."""

    def __init__(self) -> None:
        self.remaining: list[int] = []
        self.current: list[float] = []
        self.levels: list[str] = []
        self.estimator: list[dict[str, Any]] = []
        self.texts: list[dict[str, Any]] = []

    def status(self, msg: Any) -> None:
        remaining = getattr(msg, "battery_remaining_pct", None)
        current = getattr(msg, "battery_current_a", None)
        level = getattr(msg, "estimator", None)
        if remaining is not None:
            self.remaining.append(remaining)
        if current is not None:
            self.current.append(current)
        if level is not None:
            self.levels.append(level)

    def event(self, msg: Any) -> None:
        data = msg.data or {}
        if msg.name in ("estimator", "estimator_bad") and msg.kind in ("fault", "info"):
            if data.get("level", "ok") != "ok":
                self.estimator.append(
                    {"t": msg.t, "level": data.get("level"), "reason": data.get("reason", "")}
                )
        elif msg.name == "statustext" and _severe(data.get("severity")):
            self.texts.append(
                {
                    "t": msg.t,
                    "severity": data["severity"],
                    "severity_name": data.get("severity_name", str(data["severity"])),
                    "text": msg.detail,
                }
            )

    def summary(self) -> dict[str, Any] | None:
        if not (self.remaining or self.current or self.levels or self.estimator or self.texts):
            return None
        return {
            "min_battery_remaining_pct": min(self.remaining, default=None),
            "max_current_a": max(self.current, default=None),
            "estimator_last": self.levels[-1] if self.levels else None,
            "estimator_problems": self.estimator,
            "statustext_warnings": self.texts,
        }


def _severe(severity: Any) -> bool:
    return isinstance(severity, int) and severity <= WARNING_SEVERITY


def _health_lines(h: dict[str, Any] | None) -> list[str]:
    if h is None:
        return []
    parts = []
    if h["min_battery_remaining_pct"] is not None:
        parts.append(f"battery lowest {h['min_battery_remaining_pct']} %")
    if h["max_current_a"] is not None:
        parts.append(f"current up to {h['max_current_a']:.1f} A")
    if h["estimator_last"] is not None:
        problems = len(h["estimator_problems"])
        parts.append(
            f"estimator {h['estimator_last']} at the end"
            + (f", {problems} problem{'s' if problems != 1 else ''}" if problems else "")
        )
    lines = ["  health: " + ", ".join(parts)] if parts else []
    for p in h["estimator_problems"][:10]:
        lines.append(f"    t={p['t']:.1f} s estimator {p['level']}: {p['reason']}")
    for w in h["statustext_warnings"][:10]:
        lines.append(f"    t={w['t']:.1f} s {w['severity_name']}: {w['text']}")
    more = len(h["estimator_problems"][10:]) + len(h["statustext_warnings"][10:])
    if more:
        lines.append(f"    … and {more} more (--json lists them all)")
    return lines


def _iso(ns: int) -> str:
    if ns <= 0:
        return "?"
    when = datetime.datetime.fromtimestamp(ns / 1e9, datetime.UTC)
    return when.strftime("%Y-%m-%d %H:%M:%S UTC")


def _xyz(r: dict[str, float] | None) -> str:
    if r is None:
        return "-"
    return f"{r['x']:7.2f} {r['y']:7.2f} {r['z']:7.2f}"


def _num(v: Any) -> str:
    return "-" if v is None else f"{v:g}"


def _battery_lines(b: dict[str, Any] | None) -> list[str]:
    if b is None:
        return []
    cell = "" if b["min_cell_v"] is None else f" ({b['min_cell_v']:.2f} V a cell)"
    faults = "; ".join(f"{f['name']} at t={f['t']:.1f} s" for f in b["faults"])
    return [
        f"  battery {b['first_v']:.2f} → {b['last_v']:.2f} V, lowest {b['min_v']:.2f} V{cell}"
        + (f"; {faults}" if faults else "")
    ]


def format_summary(s: dict[str, Any]) -> str:
    """A summary as text: the file, the RMSE table and the gain history."""
    lines = [
        f"{s['file']}",
        f"  vehicle {s['vehicle']}  {s['kind']}{' ' + s['flight'] if s['flight'] else ''}  "
        f"started {s['started']}  {s['duration_s']:.1f} s  controller {s['controller']}  "
        f"plant {s['plant']}",
        f"  {s['telemetry_samples']} telemetry samples"
        + ("" if s["complete"] else "  (file ends early: recorder killed or still writing)")
        + (f"  {s['dropped']} records dropped" if s["dropped"] else ""),
        *_battery_lines(s.get("battery")),
        *_health_lines(s.get("health")),
        "",
        "RMSE of the estimate against the reference, mm:",
        f"  {'run':<4} {'trajectory':<12} {'t start':>8} {'length':>7}   "
        f"{'x':>7} {'y':>7} {'z':>7}   {'last 80 %: x':>12} {'y':>7} {'z':>7}   flown by",
    ]
    if not s["runs"]:
        lines.append("  (no trajectory was flown)")
    for i, r in enumerate(s["runs"], 1):
        length = r["t_end"] - r["t_start"]
        by = str(r.get("controller") or "?")
        if r.get("plant_options"):
            by += " + " + ", ".join(r["plant_options"])
        lines.append(
            f"  {i:<4} {r['trajectory'] or '?':<12} {r['t_start']:7.2f}s {length:6.2f}s   "
            f"{_xyz(r['rmse_mm'])}   {'':5}{_xyz(r['rmse_last80_mm'])}   {by}"
        )
    lines.append(
        f"  live window (last {RMSE_WINDOW_S:g} s of HOVER/TRACKING): {_xyz(s['live_rmse_mm'])}"
    )
    lines += ["", "Gain changes:"]
    if not s["gain_changes"]:
        lines.append("  (none)")
    for g in s["gain_changes"]:
        new = g["new"] or {}
        old = g["old"] or {}
        change = ", ".join(f"{k} {_num(old.get(k))} → {_num(v)}" for k, v in new.items())
        verdict = "accepted" if g["ok"] else f"refused: {g['detail']}"
        lines.append(
            f"  t={g['t']:8.2f} s  {g['requester'] or '?'}: {change or '(no values)'}  {verdict}"
        )
    if s["warning"]:
        lines += ["", f"warning: {s['warning']}"]
    return "\n".join(lines)


def list_logs(folder: Path | str) -> tuple[list[dict[str, Any]], list[str]]:
    """Summaries of every ``*.mcap`` in ``folder`` (oldest first) and a warning line for
    each file that could not be read or ends early.

    Raises:
        LogError: If ``folder`` is not a folder.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LogError(f"{folder}: no such folder")
    rows: list[dict[str, Any]] = []
    warnings: list[str] = []
    for path in sorted(folder.glob("*.mcap")):
        try:
            log = read_log(path)
        except LogError as exc:
            warnings.append(str(exc))
            continue
        s = summarize(log)
        if log.warning:
            warnings.append(log.warning)
        rows.append(s)
    rows.sort(key=lambda s: (s["started_ns"], s["file"]))
    return rows, warnings


def format_list(rows: list[dict[str, Any]]) -> str:
    """Listing rows as a table: date, vehicle, kind, duration, trajectory, RMSE."""
    lines = [
        f"{'started (UTC)':<19}  {'vehicle':<10} {'kind':<9} {'length':>8}  "
        f"{'trajectory':<16} {'RMSE x/y/z mm (last run)':<26} file"
    ]
    for s in rows:
        runs = s["runs"]
        rmse = runs[-1]["rmse_mm"] if runs else None
        shown = "-" if rmse is None else f"{rmse['x']:.1f}/{rmse['y']:.1f}/{rmse['z']:.1f}"
        kind = s["kind"] + (f" {s['flight']}" if s["flight"] else "")
        traj = ",".join(s["trajectories"]) or "-"
        end = "" if s["complete"] else "  (ends early)"
        lines.append(
            f"{s['started'].removesuffix(' UTC'):<19}  {s['vehicle']:<10} {kind:<9} "
            f"{s['duration_s']:7.1f}s  {traj:<16} {shown:<26} {Path(s['file']).name}{end}"
        )
    if not rows:
        lines.append("(no flight logs)")
    return "\n".join(lines)


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        if not value and prefix:
            out[prefix] = ""
        for k, v in value.items():
            _flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}.{i}", out)
    elif isinstance(value, float) and not math.isfinite(value):
        out[prefix] = ""
    else:
        out[prefix] = "" if value is None else value


def export_csv(log: FlightLog, folder: Path | str) -> list[Path]:
    """Writes one CSV per channel into ``folder`` (``telemetry.csv``, ``status.csv`` …):
    a ``log_time_ns`` column, then every field flattened (``state.pos.0`` is x).

    Returns:
        The files written.

    Raises:
        OSError: If the folder cannot be made or a file written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict[str, Any]]] = {}
    for m in log.messages:
        try:
            body = msgspec.json.decode(m.data)
        except msgspec.DecodeError:
            continue
        row: dict[str, Any] = {"log_time_ns": m.log_time_ns}
        _flatten(body, "", row)
        rows.setdefault(m.topic, []).append(row)
    written: list[Path] = []
    for topic, table in rows.items():
        columns: dict[str, None] = {}
        for row in table:
            columns.update(dict.fromkeys(row))
        name = topic.strip("/").replace("/", "_") or "root"
        path = folder / f"{name}.csv"
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=list(columns), restval="")
            writer.writeheader()
            writer.writerows(table)
        written.append(path)
    return written
