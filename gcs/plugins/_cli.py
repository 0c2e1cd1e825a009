"""The plugin options shared by ``gcs sim``, ``gcs controller`` and ``gcs demo``."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from gcs.core.controller import CONTROLLER_KINDS
from gcs.plugins._registry import Plugin, Registry, discover
from gcs.plugins._sim import split_assignments

__all__ = ["Chosen", "add_plugin_arguments", "choose_plugins", "report_problems"]

BUILT_IN_CONTROLLERS = tuple(CONTROLLER_KINDS)


def add_plugin_arguments(p: argparse.ArgumentParser, *, trajectory: bool = True) -> None:
    """``--plugins DIR``, ``--plant-option NAME`` and (for ``gcs sim``) ``--trajectory NAME``."""
    p.add_argument(
        "--plugins", action="append", default=[], metavar="DIR",
        help="a folder of plugin files (plugins/ of the checkout is always read)",
    )  # fmt: skip
    p.add_argument(
        "--plant-option", action="append", default=[], metavar="NAME",
        help="a plant plugin (a force such as a gust) on the sim vehicle; repeatable",
    )  # fmt: skip
    if trajectory:
        p.add_argument(
            "--trajectory", metavar="NAME", help="a trajectory plugin (scenario: plugin)"
        )


@dataclasses.dataclass
class Chosen:
    """The plugins a command line picked, with their ``--set`` values."""

    registry: Registry
    controller: Plugin | None = None
    trajectory: Plugin | None = None
    plant_options: list[Plugin] = dataclasses.field(default_factory=list)
    values: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)

    def of(self, plugin: Plugin) -> dict[str, Any]:
        """The ``--set`` values given to ``plugin``."""
        return self.values.get(plugin.name, {})


def report_problems(registry: Registry) -> None:
    """One warning line per plugin skipped (the rest start)."""
    for problem in registry.problems:
        print(f"gcs: warning: {problem}", file=sys.stderr)


def choose_plugins(args: Any, *, core_names: tuple[str, ...] = ()) -> Chosen:
    """Discovers plugins and resolves ``--controller``, ``--trajectory``, ``--plant-option``;
    moves the plugins' ``--set`` pairs out of ``args.set``.

    Raises:
        ValueError: An unknown controller or plugin name (naming those there are), or a
            bad plugin parameter.
    """
    from gcs.sim.settings import ALL_NAMES

    registry = discover(args.plugins)
    report_problems(registry)
    chosen = Chosen(registry)
    if args.controller not in BUILT_IN_CONTROLLERS:
        if args.controller not in registry.of("controller"):
            have = ", ".join((*BUILT_IN_CONTROLLERS, *registry.of("controller")))
            raise ValueError(f"--controller must be one of {have}, got {args.controller!r}")
        chosen.controller = registry.get("controller", args.controller)
    name = getattr(args, "trajectory", None)
    if name:
        try:
            chosen.trajectory = registry.get("trajectory", name)
        except ValueError as exc:
            raise ValueError(f"--trajectory: {exc}") from None
    for option in args.plant_option:
        try:
            chosen.plant_options.append(registry.get("plant", option))
        except ValueError as exc:
            raise ValueError(f"--plant-option: {exc}") from None
    picked = [p for p in (chosen.controller, chosen.trajectory, *chosen.plant_options) if p]
    args.set, chosen.values = split_assignments(
        args.set, picked, core_names=(*ALL_NAMES, *core_names)
    )
    return chosen
