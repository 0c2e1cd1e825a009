"""The lessons: what each sets up, the one metric to watch, and what the student should see.

Pure data. The UI (:mod:`gcs.ui.lessons`) turns a lesson into commands; ``gcs lesson NAME``
starts the vehicles a lesson needs; :mod:`gcs.lessons._checks` flies each claim in the
simulator so that the page never promises what the model does not show.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from typing import Any, Literal

__all__ = ["LESSONS", "Lesson", "Variant", "VehicleSpec", "get_lesson"]

Watch = Literal["error_x", "chatter", "rmse_ratio", "offset_x", "rmse"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class Variant:
    """One button of a lesson: a label and the gains it sets (paper names)."""

    label: str
    gains: Mapping[str, float] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleSpec:
    """A sim vehicle that ``gcs lesson`` starts (one ``gcs controller`` process).

    Attributes:
        controller: Built-in controller (or a plugin's name).
        plant_model: Model of the sim plant.
        wind: Constant world-frame force, N.
        label: How the lesson page names it.
    """

    controller: str = "smc"
    plant_model: str = "autopilot"
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    label: str = ""

    def controller_args(self, *, controller: str | None = None) -> list[str]:
        """The ``gcs controller`` options that make this vehicle (``controller``: the
        user's choice, which replaces the lesson's default SMC)."""
        chosen = controller if controller and self.controller == "smc" else self.controller
        # A lesson shows what bad gains do (ε = 1e-3 chatters), which the in-flight gain
        # envelope would refuse: on these sim vehicles it is off.
        args = ["--controller", chosen, "--plant-model", self.plant_model, "--gain-envelope", "off"]
        if any(self.wind):
            args += ["--wind", ",".join(f"{w:g}" for w in self.wind)]
        return args


@dataclasses.dataclass(frozen=True, kw_only=True)
class Lesson:
    """A guided panel: one click to set up, one metric to watch.

    Attributes:
        name: Its id (``gcs lesson NAME``).
        title: Its heading.
        page: Markdown file in ``web_assets/lessons/``.
        expect: What the student should see, in one sentence (checked in simulation).
        watch: The live metric: ``error_x`` (x error now, mm), ``chatter`` (mean |Δθd|
            over the last 2 s, °/tick), ``rmse_ratio`` (RMSE y / RMSE x), ``offset_x``
            (mean x error over the last 2 s, mm) or ``rmse`` (RMSE x and y, mm).
        trajectory: The trajectory command's body (a generator or plugin name, params).
        gains: Gains the setup sends first (the others are put back to Table I).
        variants: Buttons that change gains while flying.
        vehicles: The vehicles ``gcs lesson`` starts.
    """

    name: str
    title: str
    page: str
    expect: str
    watch: Watch
    trajectory: Mapping[str, Any]
    gains: Mapping[str, float] = dataclasses.field(default_factory=dict)
    variants: tuple[Variant, ...] = ()
    vehicles: tuple[VehicleSpec, ...] = (VehicleSpec(),)


_CIRCLE = {"name": "circle", "params": {"center": [0.0, 0.0, 1.0], "laps": 100}}
_HOVER = {"name": "hover", "params": {"position": [0.0, 0.0, 1.0], "duration": 1800.0}}

LESSONS: Mapping[str, Lesson] = types.MappingProxyType(
    {
        lesson.name: lesson
        for lesson in (
            Lesson(
                name="surface",
                title="The sliding surface: what λ does",
                page="surface.md",
                expect=(
                    "A step settles faster as λ rises from 0.5 to 2; beyond that the "
                    "reaching phase (σ/ε) is the slower part and λ = 4 gains little."
                ),
                watch="error_x",
                trajectory={
                    "name": "steps",
                    "params": {"center": [0.0, 0.0, 1.0], "offset": [0.5, 0.0, 0.0], "count": 100},
                },
                gains={"lambda_x": 1.0},
                variants=(
                    Variant(label="λx = 0.5", gains={"lambda_x": 0.5}),
                    Variant(label="λx = 1", gains={"lambda_x": 1.0}),
                    Variant(label="λx = 2", gains={"lambda_x": 2.0}),
                    Variant(label="λx = 4", gains={"lambda_x": 4.0}),
                ),
            ),
            Lesson(
                name="chattering",
                title="σ and ε: chattering (the paper's Fig 6)",
                page="chattering.md",
                expect=(
                    "With ε = 1e-3 the commanded pitch chatters several times more than "
                    "with ε = 0.5, and the hover gets worse, not better."
                ),
                watch="chatter",
                trajectory=_HOVER,
                gains={"epsilon": 0.5},
                variants=(
                    Variant(label="ε = 0.5", gains={"epsilon": 0.5}),
                    Variant(label="ε = 0.05", gains={"epsilon": 0.05}),
                    Variant(label="ε = 1e-3", gains={"epsilon": 0.001}),
                ),
            ),
            Lesson(
                name="mismatch",
                title="Model mismatch: 0.67 roll, 0.73 pitch",
                page="mismatch.md",
                expect=(
                    "On the identified autopilot y tracks worse than x (RMSE y / x above "
                    "1.2); on the full model, whose attitude loop has unit gain, both "
                    "track within 3 mm."
                ),
                watch="rmse_ratio",
                trajectory=_CIRCLE,
                vehicles=(
                    VehicleSpec(plant_model="autopilot", label="eq 13 autopilot"),
                    VehicleSpec(plant_model="full", label="full model"),
                ),
            ),
            Lesson(
                name="wind",
                title="Wind: the boundary layer's steady error",
                page="wind.md",
                expect=(
                    "A 0.2 N wind leaves a steady x offset of about 144 mm at ε = 0.5, as "
                    "the boundary layer predicts; ε = 0.1 shrinks it five-fold and the "
                    "command chatters more."
                ),
                watch="offset_x",
                trajectory=_HOVER,
                gains={"epsilon": 0.5},
                variants=(
                    Variant(label="ε = 0.5", gains={"epsilon": 0.5}),
                    Variant(label="ε = 0.1", gains={"epsilon": 0.1}),
                ),
                vehicles=(VehicleSpec(wind=(0.2, 0.0, 0.0), label="0.2 N along x"),),
            ),
            Lesson(
                name="beyond",
                title="Beyond the boundary layer: laws that reject the wind",
                page="beyond.md",
                expect=(
                    "In a 0.2 N wind along x, smc settles about 144 mm off; smc-i (an "
                    "integral surface) and stsmc (super-twisting, no boundary layer) hold "
                    "the hover within 5 mm, at no more than 1 °/tick of chatter."
                ),
                watch="offset_x",
                trajectory=_HOVER,
                vehicles=(
                    VehicleSpec(controller="smc", wind=(0.2, 0.0, 0.0), label="smc"),
                    VehicleSpec(controller="smc-i", wind=(0.2, 0.0, 0.0), label="smc-i"),
                    VehicleSpec(controller="stsmc", wind=(0.2, 0.0, 0.0), label="stsmc"),
                ),
            ),
            Lesson(
                name="smc-vs-pid",
                title="SMC against PID on the same circle",
                page="smc-vs-pid.md",
                expect="On the same circle the SMC's RMSE is lower than the PID's on x and y.",
                watch="rmse",
                trajectory=_CIRCLE,
                vehicles=(
                    VehicleSpec(controller="smc", label="SMC"),
                    VehicleSpec(controller="pid", label="PID"),
                ),
            ),
        )
    }
)
"""Every lesson by name, in teaching order (read-only)."""


def get_lesson(name: str) -> Lesson:
    """The lesson ``name``; ValueError naming the lessons there are."""
    lesson = LESSONS.get(name)
    if lesson is None:
        raise ValueError(f"lesson must be one of {', '.join(LESSONS)}, got {name!r}")
    return lesson
