"""What a page tool that finds gains (the landscape, autotune) needs from the page."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from gcs.core.trajectories import Trajectory
from gcs.core.vehicle_model import VehicleModel

__all__ = ["StagingHooks"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class StagingHooks:
    """The page's side of a tool that stages gains for the predictor.

    Attributes:
        context: Returns (trajectory, controller, flying gains) of the selected vehicle,
            or a one-line reason there is none.
        stage: Stages gains (the gain panel's apply mode), so the predictor previews them.
        model: The UI's vehicle model (None: the paper's).
        notify: Shows a one-line result to the client that acted.
    """

    context: Callable[[], tuple[Trajectory, str, dict[str, float]] | str]
    stage: Callable[[dict[str, float], Any], None]
    model: VehicleModel | None
    notify: Callable[[Any, str, bool], None]
