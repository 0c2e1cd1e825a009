"""The 3D scene: floor grid, geofence, vehicles posed from telemetry, trails, setpoints.

z is up, as in the paper; the grid is in metres.
"""

from __future__ import annotations

import dataclasses
import math
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from gcs.ui._buffer import COL
from gcs.ui._geometry import error_colors, quat_from_euler

__all__ = ["VEHICLE_MODEL", "Stage", "VehicleModelPart", "VehicleView", "load_vehicle_model"]

FloatArray = npt.NDArray[np.float64]
WEB_ASSETS = Path(__file__).resolve().parents[2] / "web_assets"
VEHICLE_MODEL = WEB_ASSETS / "vehicle" / "hummingbird.toml"
TRAIL_S = 8.0
TRAIL_POINTS = 240  # 30 per second over the trail: smooth, and cheap to resend
TRAIL_INTERVAL_S = 0.1


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleModelPart:
    """One primitive of the vehicle model (body frame, m, degrees, RGB 0–255)."""

    kind: str
    name: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[int, int, int] = (128, 128, 128)
    opacity: float | None = None
    dimensions: tuple[float, float, float] = (0.1, 0.1, 0.1)
    radius: float = 0.05
    height: float = 0.01


def _vec(part: dict[str, Any], key: str, default: tuple[float, ...], n: int) -> tuple[float, ...]:
    value = part.get(key, default)
    if not (isinstance(value, list | tuple) and len(value) == n):
        raise ValueError(f"vehicle model part {part.get('name')!r}: {key} needs {n} numbers")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"vehicle model part {part.get('name')!r}: {key} must be finite")
    return out


def load_vehicle_model(path: Path = VEHICLE_MODEL) -> list[VehicleModelPart]:
    """Reads the primitives of a vehicle model file (``web_assets/vehicle/*.toml``).

    Raises:
        ValueError: One line naming the part and the field.
    """
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"vehicle model {path}: {exc}") from None
    parts = []
    for raw in doc.get("part", []):
        kind = raw.get("kind")
        if kind not in ("box", "cylinder", "sphere"):
            raise ValueError(f"vehicle model part {raw.get('name')!r}: unknown kind {kind!r}")
        color = _vec(raw, "color", (128, 128, 128), 3)
        parts.append(
            VehicleModelPart(
                kind=kind,
                name=str(raw.get("name", kind)),
                position=_vec(raw, "position", (0.0, 0.0, 0.0), 3),  # type: ignore[arg-type]
                rpy_deg=(
                    float(raw.get("roll_deg", 0.0)),
                    float(raw.get("pitch_deg", 0.0)),
                    float(raw.get("yaw_deg", 0.0)),
                ),
                color=(int(color[0]), int(color[1]), int(color[2])),
                opacity=raw.get("opacity"),
                dimensions=_vec(raw, "dimensions", (0.1, 0.1, 0.1), 3),  # type: ignore[arg-type]
                radius=float(raw.get("radius", 0.05)),
                height=float(raw.get("height", 0.01)),
            )
        )
    if not parts:
        raise ValueError(f"vehicle model {path}: no parts")
    return parts


class Stage:
    """What does not move: the floor grid and the geofence box."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.scene = server.scene
        server.scene.set_up_direction("+z")
        server.scene.add_grid(
            "/stage/grid",
            width=8.0,
            height=8.0,
            cell_size=0.5,
            section_size=1.0,
            plane="xy",
            shadow_opacity=0.0,
        )
        server.scene.add_frame("/stage/origin", axes_length=0.3, axes_radius=0.008)
        self.fence: Any = None
        self.set_fence((-3.0, -3.0, 0.0), (3.0, 3.0, 3.0))

    def set_fence(self, lo: tuple[float, ...], hi: tuple[float, ...]) -> None:
        dims = tuple(float(h - lo_) for lo_, h in zip(lo, hi, strict=True))
        centre = tuple(float((lo_ + h) / 2.0) for lo_, h in zip(lo, hi, strict=True))
        self.fence = self.scene.add_box(
            "/stage/fence",
            color=(255, 140, 0),
            dimensions=dims,  # type: ignore[arg-type]
            wireframe=True,
            cast_shadow=False,
            receive_shadow=False,
            position=centre,  # type: ignore[arg-type]
        )


class VehicleView:
    """One vehicle in the scene: its model, label, setpoint, reference curve and trail."""

    def __init__(
        self,
        server: viser.ViserServer,
        vehicle: str,
        parts: list[VehicleModelPart],
        *,
        tag_colour: tuple[int, int, int] | None = None,
    ) -> None:
        self.scene = server.scene
        self.vehicle = vehicle
        root = f"/vehicles/{vehicle}"
        self.root = root
        self.body = self.scene.add_frame(root + "/body", show_axes=False)
        for part in parts:
            name = f"{root}/body/{part.name}"
            wxyz = quat_from_euler(*(math.radians(a) for a in part.rpy_deg))
            if part.kind == "box":
                self.scene.add_box(
                    name, color=part.color, dimensions=part.dimensions, opacity=part.opacity,
                    position=part.position, wxyz=wxyz, cast_shadow=False, receive_shadow=False,
                )  # fmt: skip
            elif part.kind == "cylinder":
                self.scene.add_cylinder(
                    name, radius=part.radius, height=part.height, color=part.color,
                    opacity=part.opacity, position=part.position, wxyz=wxyz,
                    cast_shadow=False, receive_shadow=False, radial_segments=16,
                )  # fmt: skip
            else:
                self.scene.add_icosphere(
                    name, radius=part.radius, color=part.color, opacity=part.opacity,
                    position=part.position, cast_shadow=False, receive_shadow=False,
                )  # fmt: skip
        self.label = self.scene.add_label(root + "/body/label", vehicle, position=(0.0, 0.0, 0.15))
        if tag_colour is not None:
            # The vehicle's colour in the overlay plot of every vehicle (gcs.ui.fleet).
            self.scene.add_icosphere(
                root + "/body/tag", radius=0.05, color=tag_colour, position=(0.0, 0.0, 0.1),
                cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
        self.setpoint = self.scene.add_icosphere(
            root + "/setpoint", radius=0.025, color=(0, 170, 255), opacity=0.8,
            cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        self.trail: Any = None
        self._trail_drawn = 0.0
        self.reference: Any = None
        self.lost = False

    def set_lost(self, lost: bool) -> None:
        if lost == self.lost:
            return
        self.lost = lost
        self.label.text = f"{self.vehicle} (LOST)" if lost else self.vehicle
        self.setpoint.visible = not lost

    def show_reference(self, points: FloatArray | None, *, color: tuple[int, int, int]) -> None:
        """Draws the loaded trajectory as a smooth curve (None hides it)."""
        if self.reference is not None:
            self.reference.remove()
            self.reference = None
        if points is None or len(points) < 2:
            return
        self.reference = self.scene.add_spline_catmull_rom(
            self.root + "/reference", points, color=color, thickness=2.0, thickness_units="screen"
        )

    def update(self, rows: FloatArray) -> None:
        """Poses the model from the newest row and redraws the trail (rows oldest first)."""
        if len(rows) == 0:
            return
        last = rows[-1]
        self.body.position = (last[COL["x"]], last[COL["y"]], last[COL["z"]])
        self.body.wxyz = quat_from_euler(last[COL["phi"]], last[COL["theta"]], last[COL["psi"]])
        self.setpoint.position = (last[COL["xd"]], last[COL["yd"]], last[COL["zd"]])
        # The trail is 8 s of history: redrawn at 10 Hz it looks the same and costs a
        # quarter of the serialising (measured with gcs bench ui).
        now = time.monotonic()
        if now - self._trail_drawn < TRAIL_INTERVAL_S:
            return
        self._trail_drawn = now
        recent = rows[rows[:, COL["t"]] >= last[COL["t"]] - TRAIL_S]
        if len(recent) < 3:
            return
        step = max(1, len(recent) // TRAIL_POINTS)
        pts = recent[::step]
        xyz = pts[:, [COL["x"], COL["y"], COL["z"]]]
        err = np.linalg.norm(xyz - pts[:, [COL["xd"], COL["yd"], COL["zd"]]], axis=1) * 1e3
        segments = np.stack([xyz[:-1], xyz[1:]], axis=1).astype(np.float32)
        rgb = error_colors(err)
        colors = np.stack([rgb[:-1], rgb[1:]], axis=1)
        if self.trail is None:
            self.trail = self.scene.add_line_segments(
                self.root + "/trail", segments, colors, thickness=3.0, thickness_units="screen"
            )
        else:
            self.trail.points = segments
            self.trail.colors = colors
