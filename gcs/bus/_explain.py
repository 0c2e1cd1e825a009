"""One plain line out of msgspec's error text (private module of ``gcs.bus``).

msgspec says ``Expected `float`, got `str` - at `$.height```; a person reads
``height must be a number, got 'high'``. The wording of msgspec's errors is parsed here,
which is why ``pyproject.toml`` bounds msgspec below its next minor version (the tests of
``tests/bus/test_bus_messages.py`` pin each rewritten line). Every value or name taken from
the payload is clipped (:func:`show`, :func:`clip`), so a hostile payload is never echoed in
full into a reply, an event or the log.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Final

__all__ = ["clip", "explain_json", "explain_validation", "show"]

SHOWN_CHARS: Final = 40
"""Most characters of a value or a name taken from a payload into an error line."""

_TYPE_WORDS: Final = {
    "float": "a number",
    "int": "an integer",
    "str": "a string",
    "bool": "true or false",
    "null": "null",
    "object": "an object",
    "array": "an array",
}
_SEGMENT = re.compile(r"\.([^.\[]+)|\[(\d+)\]|\[(\.\.\.)\]")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, list):
        return "array"
    return "object"


def clip(text: str, limit: int = SHOWN_CHARS) -> str:
    """``text``, or its first ``limit - 3`` characters and ``...`` when it is longer."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def show(value: Any) -> str:
    """A payload's value for an error line: JSON (a string quoted), clipped."""
    if isinstance(value, str):
        return clip(repr(value[: SHOWN_CHARS + 1]))
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**SHOWN_CHARS:
        try:
            return f"a {len(str(abs(value)))}-digit integer"
        except ValueError:  # Python refuses str() of an int past 4300 digits
            return "an integer of more than 4300 digits"
    try:
        return clip(json.dumps(value))
    except (TypeError, ValueError):
        return clip(repr(value))


def _resolve(raw: Any, segments: list[tuple[str, str, str]], shown: str, want: Any) -> Any:
    """Finds (shown path, value) at ``segments`` in ``raw`` for which ``want(value)`` holds.

    A ``[...]`` segment (msgspec's "some key of a dict") tries each key in order.
    """
    if not segments:
        return (shown, raw) if want(raw) else None
    (name, index, anykey), rest = segments[0], segments[1:]
    if name:
        if isinstance(raw, dict) and name in raw:
            return _resolve(raw[name], rest, f"{shown}.{name}" if shown else name, want)
        return None
    if index:
        i = int(index)
        if isinstance(raw, list) and i < len(raw):
            return _resolve(raw[i], rest, f"{shown}[{i}]", want)
        return None
    if anykey and isinstance(raw, dict):
        for key, item in raw.items():
            sub = f"{shown}.{key}" if _IDENT.fullmatch(key) else f"{shown}[{key!r}]"
            found = _resolve(item, rest, sub, want)
            if found is not None:
                return found
    return None


def _out_of_range(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63


def explain_validation(text: str, data: bytes) -> str:
    """Turns msgspec's ``Expected `float`, got `str` - at `$.height``` into one plain line."""
    problem, _, at = text.partition(" - at `")
    path = at.rstrip("`") or "$"
    segments: list[tuple[str, str, str]] = [
        (m.group(1) or "", m.group(2) or "", m.group(3) or "") for m in _SEGMENT.finditer(path[1:])
    ]
    try:
        raw: Any = json.loads(data)
    except ValueError:
        raw = None

    def find(want: Any) -> tuple[str, Any] | None:
        found: tuple[str, Any] | None = _resolve(raw, segments, "", want)
        return found

    def fallback_path() -> str:
        return path[1:].lstrip(".").replace("[...]", ".<key>")

    m = re.fullmatch(r"Expected `([^`]+)`, got `([^`]+)`", problem)
    if m is not None:
        expected, got = m.groups()
        if not segments and expected == "object":
            return "payload must be a JSON object"
        words = " or ".join(_TYPE_WORDS.get(w, w) for w in expected.split(" | "))
        hit = find(lambda v: _json_type(v) == got)
        if hit is not None:
            return f"{hit[0]} must be {words}, got {show(hit[1])}"
        return f"{fallback_path()} must be {words}, got {_TYPE_WORDS.get(got, got)}"
    m = re.fullmatch(r"Expected `array` of length (\d+)", problem)
    if m is not None:
        hit = find(lambda v: True)
        got_text = f", got {show(hit[1])}" if hit is not None else ""
        where = hit[0] if hit is not None else fallback_path()
        return f"{where} must be an array of {m.group(1)} numbers{got_text}"
    if problem in ("Number out of range", "Integer value out of range"):
        hit = find(_out_of_range)
        return f"{hit[0] if hit is not None else fallback_path()} must be finite"
    m = re.fullmatch(r"Object contains unknown field `([^`]+)`", problem)
    if m is not None:
        prefix = fallback_path()
        field = f"{prefix}.{m.group(1)}" if prefix else m.group(1)
        return f"unknown field {clip(field)!r}"
    m = re.fullmatch(r"Object missing required field `([^`]+)`", problem)
    if m is not None:
        prefix = fallback_path()
        field = f"{prefix}.{m.group(1)}" if prefix else m.group(1)
        return f"missing required field {clip(field)!r}"
    m = re.fullmatch(r"Invalid enum value (.+)", problem)
    if m is not None:
        return f"{fallback_path() or 'value'} has an invalid value {clip(m.group(1))}"
    where = fallback_path()
    return clip(f"{where}: {problem}" if where else problem, 200)


def explain_json(text: str, data: bytes) -> str:
    """Turns msgspec's ``JSON is malformed: expected ':' (byte 5)`` into line and column."""
    m = re.fullmatch(r"JSON is malformed: (.*) \(byte (\d+)\)", text)
    if m is not None:
        reason, offset = m.group(1), int(m.group(2))
        if reason == "trailing characters":  # msgspec points one byte past the first one
            offset = max(offset - 1, 0)
    elif text == "Input data was truncated":
        reason, offset = "it ends too early", len(data)
    elif "UTF-8" in text:
        return "not valid JSON, it is not UTF-8 text"
    else:
        return f"not valid JSON, {text[:1].lower()}{text[1:]}"
    line = data.count(b"\n", 0, offset) + 1
    col = offset - (data.rfind(b"\n", 0, offset) + 1) + 1
    return f"not valid JSON, {reason} (line {line} col {col})"
