"""One colour convention for every plot the product draws: the browser's live plots, the
tuning view, and ``gcs sim --plot``'s PNG. A person who learned "red is the vehicle, blue is
where it should be" in one place reads the other the same way.

Colours are CSS hex strings (matplotlib takes them too).
"""

from __future__ import annotations

__all__ = [
    "COMMAND",
    "MEASURED",
    "PREDICTED_FLYING",
    "PREDICTED_STAGED",
    "REFERENCE",
    "SLIDING",
    "THRUST",
    "axis_colour",
]

MEASURED = "#d62728"
"""The vehicle's own value (mocap or the plant's truth): red."""

REFERENCE = "#1f77b4"
"""The reference it should follow (x_d, y_d, …): blue."""

SLIDING = "#9467bd"
"""A single sliding variable shown on its own (the tuning view's s_x): purple."""

THRUST = "#ff7f0e"
"""Collective thrust u1: orange."""

COMMAND = ("#d62728", "#1f77b4")
"""The commanded roll φd and pitch θd, in that order (the x and y channels)."""

PREDICTED_FLYING = "#969696"
"""A path predicted with the gains flying now (the tuning view's ghost): grey."""

PREDICTED_STAGED = "#ff8c00"
"""A path predicted with the gains staged, not yet applied: dark orange."""

_AXES = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4", "psi": "#9467bd"}


def axis_colour(axis: str) -> str:
    """The colour of one axis where several axes share a plot (errors, sliding variables).

    Args:
        axis: ``x``, ``y``, ``z`` or ``psi``.
    """
    try:
        return _AXES[axis]
    except KeyError:
        raise ValueError(f"axis must be one of x, y, z, psi; got {axis!r}") from None
