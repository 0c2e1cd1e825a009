"""Trajectory generators by name, for the command line, scenarios and the UI."""

from __future__ import annotations

import inspect
import types
from collections.abc import Mapping

from ._analytic import Circle, Fig7Tour, Figure8, Helix, Hover, Step
from ._base import Trajectory, TrajectoryBase
from ._ident import Identification

GENERATORS: Mapping[str, type[TrajectoryBase]] = types.MappingProxyType(
    {
        "hover": Hover,
        "step": Step,
        "circle": Circle,
        "helix": Helix,
        "figure8": Figure8,
        "fig7": Fig7Tour,
        # On the bus too: the manoeuvre is flown from HOVER on a real vehicle.
        "ident": Identification,
    }
)
"""Built-in generator classes by name (read-only)."""


def make_trajectory(name: str, **params: object) -> Trajectory:
    """Build a generator by name from keyword parameters.

    Lists are turned into tuples, so parameters can come straight from TOML or JSON.

    Args:
        name: A key of :data:`GENERATORS`.
        **params: The generator's keyword parameters; missing ones take defaults.

    Raises:
        ValueError: For an unknown name (``trajectory: unknown name 'x'; choose from
            ...``), an unknown parameter (``circle: unknown parameter 'radiuss';
            allowed: ...``) or a value out of range.
    """
    cls = GENERATORS.get(name)
    if cls is None:
        raise ValueError(
            f"trajectory: unknown name {name!r}; choose from {', '.join(sorted(GENERATORS))}"
        )
    allowed = sorted(
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
    )
    for key in params:
        if key not in allowed:
            raise ValueError(f"{name}: unknown parameter {key!r}; allowed: {', '.join(allowed)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
    return cls(**values)
