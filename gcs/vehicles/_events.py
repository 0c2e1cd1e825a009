"""What the link reports to the loop."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

__all__ = ["LinkEvent"]


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """Something the loop should publish as an event.

    Attributes:
        kind: ``fault`` (raise it), ``clear`` (the fault ``name`` is over) or ``info``.
        name: The event or fault name.
        detail: One line for the operator.
        data: Figures that go with it.
    """

    kind: Literal["fault", "info", "clear"]
    name: str
    detail: str
    data: dict[str, Any] = dataclasses.field(default_factory=dict)
