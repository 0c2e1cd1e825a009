"""A plugin's parameters, declared once as its constructor's keyword arguments.

A dataclass's fields are its constructor's arguments, so a dataclass and a plain class with
a typed ``__init__`` declare parameters the same way. Each parameter needs a default; its
kind (number, whole number, switch, text, 3-vector) is read from the default, so the UI and
``--set NAME=VALUE`` know how to take it without another declaration.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Iterable, Mapping
from typing import Any, Literal

__all__ = ["RESERVED", "Param", "coerce", "parameters_of", "parse_value"]

ParamKind = Literal["float", "int", "bool", "str", "vector3"]
# Constructor arguments the runner supplies itself; never shown as parameters.
RESERVED = frozenset({"dt", "vehicle", "rate_hz"})


@dataclasses.dataclass(frozen=True)
class Param:
    """One declared parameter.

    Attributes:
        name: The keyword argument's name.
        kind: How it is entered: ``float``, ``int``, ``bool``, ``str`` or ``vector3``.
        default: The declared default.
    """

    name: str
    kind: ParamKind
    default: Any

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (a vector as a list)."""
        d = self.default
        return {
            "name": self.name,
            "kind": self.kind,
            "default": list(d) if self.kind == "vector3" else d,
        }


def _kind_of(name: str, default: Any) -> ParamKind:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if (
        isinstance(default, tuple | list)
        and len(default) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in default)
    ):
        return "vector3"
    raise TypeError(
        f"parameter {name!r}: its default must be a number, a whole number, true/false, "
        f"text or 3 numbers, got {default!r}"
    )


def parameters_of(factory: Any) -> tuple[Param, ...]:
    """The parameters of a plugin's class (or function), in declaration order.

    Raises:
        TypeError: A parameter has no default or one of an unsupported kind, or the
            factory takes positional-only or ``*args`` parameters.
    """
    if dataclasses.is_dataclass(factory) and isinstance(factory, type):
        out = []
        for f in dataclasses.fields(factory):
            if not f.init or f.name in RESERVED:
                continue
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                raise TypeError(f"parameter {f.name!r} needs a default")
            out.append(Param(f.name, _kind_of(f.name, default), _normal(default)))
        return tuple(out)
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        raise TypeError("has no inspectable signature") from None
    params = []
    for p in sig.parameters.values():
        if p.name in RESERVED or p.name == "self":
            continue
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD, p.POSITIONAL_ONLY):
            raise TypeError(f"parameter {p.name!r}: plugins take keyword parameters only")
        if p.default is p.empty:
            raise TypeError(f"parameter {p.name!r} needs a default")
        params.append(Param(p.name, _kind_of(p.name, p.default), _normal(p.default)))
    return tuple(params)


def _normal(value: Any) -> Any:
    return tuple(float(v) for v in value) if isinstance(value, tuple | list) else value


def coerce(param: Param, value: Any) -> Any:
    """``value`` (from JSON, TOML or a UI input) as the parameter's kind.

    Raises:
        ValueError: "parameter NAME must be ..., got ...".
    """
    what = f"parameter {param.name}"
    if param.kind == "bool":
        if isinstance(value, bool):
            return value
        raise ValueError(f"{what} must be true or false, got {value!r}")
    if param.kind == "str":
        if isinstance(value, str) and len(value) <= 200:
            return value
        raise ValueError(f"{what} must be text of at most 200 characters, got {value!r}")
    if param.kind == "vector3":
        if isinstance(value, tuple | list) and len(value) == 3:
            vec = tuple(_number(what, v) for v in value)
            return vec
        raise ValueError(f"{what} must be 3 numbers X,Y,Z, got {value!r}")
    x = _number(what, value)
    if param.kind == "int":
        if not x.is_integer():
            raise ValueError(f"{what} must be a whole number, got {value!r}")
        return int(x)
    return x


def _number(what: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{what} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return x


def parse_value(param: Param, text: str) -> Any:
    """A ``--set NAME=VALUE`` text as the parameter's kind."""
    what = f"parameter {param.name}"
    if param.kind == "str":
        return coerce(param, text)
    if param.kind == "bool":
        lowered = text.strip().lower()
        if lowered in ("true", "1", "yes", "on"):
            return True
        if lowered in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"{what} must be true or false, got {text!r}")
    parts = text.split(",") if param.kind == "vector3" else [text]
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{what} must be {_shape(param)}, got {text!r}") from None
    return coerce(param, numbers if param.kind == "vector3" else numbers[0])


def _shape(param: Param) -> str:
    return {"vector3": "3 numbers X,Y,Z", "int": "a whole number"}.get(param.kind, "a number")


def check_params(owner: str, params: Iterable[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """Every value checked and converted; unknown names refused, naming what is allowed."""
    by_name = {p.name: p for p in params}
    out: dict[str, Any] = {}
    for key, value in values.items():
        param = by_name.get(key)
        if param is None:
            allowed = ", ".join(by_name) or "none"
            raise ValueError(f"{owner}: unknown parameter {key!r}; allowed: {allowed}")
        out[key] = coerce(param, value)
    return out
