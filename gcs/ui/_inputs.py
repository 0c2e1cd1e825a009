"""One GUI input for one declared plugin parameter (a trajectory's, a controller's, a
plant's), whether the parameter comes from this process's registry or a vehicle's config."""

from __future__ import annotations

from typing import Any

__all__ = ["add_param_input"]


def add_param_input(gui: Any, *, name: str, kind: Any, default: Any) -> Any:
    """Adds the viser input that fits ``kind`` (``float``, ``int``, ``bool``, ``str`` or
    ``vector3``) with ``default`` in it; an unreadable default gives 0 (or empty)."""
    if kind == "vector3":
        try:
            x, y, z = (float(v) for v in default)
        except (TypeError, ValueError):
            x = y = z = 0.0
        return gui.add_vector3(name, initial_value=(x, y, z), step=0.01)
    if kind == "bool":
        return gui.add_checkbox(name, initial_value=bool(default))
    if kind == "str":
        return gui.add_text(name, initial_value=str(default))
    number = float(default) if isinstance(default, int | float) else 0.0
    if kind == "int":
        return gui.add_number(name, initial_value=int(number), step=1)
    return gui.add_number(name, initial_value=number, step=0.01)
