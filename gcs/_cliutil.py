"""Argument types and errors shared by the ``gcs`` sub-commands."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final, Literal, NoReturn

EXIT_USAGE = 2


class UsageError(Exception):
    """A mistake in what the user asked for; printed as one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose mistakes are :class:`UsageError` (one line, exit 2)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def finite_float(text: str) -> float:
    """A finite float, or an argparse error."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def whole(lo: int, hi: int) -> Any:
    """An argparse type for whole numbers in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be a whole number in [{lo}, {hi}], got {text!r}"
            ) from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}], got {value}")
        return value

    return parse


def vector3(text: str) -> tuple[float, float, float]:
    """Three comma-separated finite numbers."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"must be X,Y,Z (three numbers), got {text!r}")
    x, y, z = (finite_float(p) for p in parts)
    return (x, y, z)


def flag_range(flag: str, value: float, lo: float, hi: float, unit: str) -> None:
    """Raises a :class:`UsageError` naming ``flag`` unless lo <= value <= hi."""
    if not lo <= value <= hi:
        shown = f" {unit}" if unit else ""
        raise UsageError(f"{flag} must be in [{lo:g}, {hi:g}]{shown}, got {value:g}")


PRESET_DIR: Final = Path(__file__).resolve().parent / "data"
"""Per-vehicle presets shipped with the package: ``NAME.gains.toml`` (gains and options,
as ``gcs tune auto --out`` writes them; its header names the ``--controller``) and
``NAME.model.toml`` (a model, as ``gcs identify --out`` writes it). docs/hardware.md says
how each was made and what it flew."""


def preset_names(kind: Literal["gains", "model"]) -> list[str]:
    """The shipped presets of one kind, by name (``px4-sih`` …)."""
    suffix = f".{kind}.toml"
    return sorted(p.name[: -len(suffix)] for p in PRESET_DIR.glob(f"*{suffix}"))


def resolve_preset(given: str, kind: Literal["gains", "model"]) -> str:
    """``given`` itself when it names a file or is no preset's name; else the shipped
    preset's path (``--gains px4-sih``). A file of that name in the working folder wins."""
    if Path(given).exists() or given not in preset_names(kind):
        return given
    return str(PRESET_DIR / f"{given}.{kind}.toml")


def read_text(path: str, what: str) -> str:
    """A file's text, or a :class:`UsageError` naming ``what`` and the path."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"{what} {path!r}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{what} {path!r}: cannot read ({exc.__class__.__name__})") from None


def progress_printer() -> Callable[[float], None] | None:
    """A progress bar on stderr for a long run (None when stderr is not a terminal)."""
    if not sys.stderr.isatty():
        return None

    def show(fraction: float) -> None:
        bar = "#" * int(30 * fraction)
        end = "\n" if fraction >= 1.0 else ""
        sys.stderr.write(f"\r[{bar:<30}] {100 * fraction:5.1f} %{end}")
        sys.stderr.flush()

    return show
