"""Finding plugins: installed packages' entry points and Python files in plugin folders.

Three kinds, each with its entry-point group and its table in a plugin file:

=============  =======================  ===================
kind           entry-point group        table in a file
=============  =======================  ===================
trajectory     ``smc_gcs.trajectories``  ``TRAJECTORIES``
controller     ``smc_gcs.controllers``   ``CONTROLLERS``
plant          ``smc_gcs.plants``        ``PLANTS``
=============  =======================  ===================

Every plugin is built once with its defaults and probed when found, so a wrong interface
is reported at start, by name, and that plugin is skipped; the others load.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import importlib.util
import inspect
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from gcs.core.controller import CONTROLLER_KINDS, Controller
from gcs.core.layout import REF_SIZE, STATE_SIZE
from gcs.core.params import VehicleParams
from gcs.core.trajectories import GENERATORS
from gcs.plugins._guard import (
    GuardedController,
    GuardedPlantOption,
    GuardedTrajectory,
    PluginFault,
    as_command,
)
from gcs.plugins._params import Param, check_params, parameters_of

__all__ = [
    "GROUPS",
    "KINDS",
    "TABLES",
    "Plugin",
    "Registry",
    "checkout_plugin_dir",
    "discover",
]

Kind = Literal["trajectory", "controller", "plant"]
KINDS: Final[tuple[Kind, ...]] = ("trajectory", "controller", "plant")
GROUPS: Final[dict[Kind, str]] = {
    "trajectory": "smc_gcs.trajectories",
    "controller": "smc_gcs.controllers",
    "plant": "smc_gcs.plants",
}
TABLES: Final[dict[Kind, str]] = {
    "trajectory": "TRAJECTORIES",
    "controller": "CONTROLLERS",
    "plant": "PLANTS",
}
BUILT_IN: Final[dict[Kind, frozenset[str]]] = {
    "trajectory": frozenset(GENERATORS) | {"waypoints"},
    "controller": frozenset(CONTROLLER_KINDS),
    "plant": frozenset({"autopilot", "identified", "full", "wind"}),
}


def checkout_plugin_dir() -> Path | None:
    """``plugins/`` beside the ``gcs`` package in a source checkout, if there is one."""
    folder = Path(__file__).resolve().parents[2] / "plugins"
    return folder if folder.is_dir() else None


@dataclasses.dataclass(frozen=True)
class Plugin:
    """A found plugin.

    Attributes:
        kind: ``trajectory``, ``controller`` or ``plant``.
        name: Its name (the table key or the entry point's name).
        factory: The class (or function) that builds it from its parameters.
        params: Its declared parameters.
        source: Where it came from, for messages (a file or an entry point).
        summary: The first line of its docstring.
    """

    kind: Kind
    name: str
    factory: Any
    params: tuple[Param, ...]
    source: str
    summary: str = ""

    def param(self, name: str) -> Param | None:
        """The parameter ``name``, if declared."""
        return next((p for p in self.params if p.name == name), None)

    def instance(self, values: Mapping[str, Any] | None = None, *, rate_hz: float = 120.0) -> Any:
        """The plugin built with ``values`` over its defaults (each checked).

        Raises:
            ValueError: A bad value (naming the parameter) or a constructor that raised
                (naming the plugin).
        """
        kwargs = check_params(f"{self.kind} {self.name}", self.params, values or {})
        accepted = _accepted(self.factory)
        extra = {"dt": 1.0 / rate_hz, "rate_hz": rate_hz, "vehicle": VehicleParams()}
        kwargs.update({k: v for k, v in extra.items() if k in accepted})
        try:
            return self.factory(**kwargs)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{self.kind} {self.name}: {str(exc).splitlines()[0]}") from None
        except Exception as exc:
            raise ValueError(
                f"{self.kind} {self.name}: constructor raised {type(exc).__name__}"
            ) from None

    def trajectory(self, values: Mapping[str, Any] | None = None) -> GuardedTrajectory:
        """A trajectory plugin, built and guarded (:class:`GuardedTrajectory`)."""
        try:
            return GuardedTrajectory(self.name, self.instance(values))
        except PluginFault as exc:
            raise ValueError(str(exc)) from None

    def controller(
        self,
        values: Mapping[str, Any] | None = None,
        *,
        fallback: Controller,
        rate_hz: float = 120.0,
        budget_s: float | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ) -> GuardedController:
        """A controller plugin, built and guarded, with ``fallback`` to take over.

        ``clock`` times each step against the budget, s: the wall clock for a real-time
        loop; :func:`time.thread_time` (this thread's CPU time) for a simulation that runs
        ticks back to back, where other processes' load says nothing of the plugin's cost.
        """
        budget = 0.25 / rate_hz if budget_s is None else budget_s
        return GuardedController(
            self.name, self.instance(values, rate_hz=rate_hz), fallback=fallback,
            budget_s=budget, clock=clock,
        )  # fmt: skip

    def plant_option(self, values: Mapping[str, Any] | None = None) -> GuardedPlantOption:
        """A plant plugin, built and guarded."""
        return GuardedPlantOption(self.name, self.instance(values))

    def describe(self) -> dict[str, Any]:
        """JSON-ready: kind, name, source, summary and parameters."""
        return {
            "kind": self.kind,
            "name": self.name,
            "source": self.source,
            "summary": self.summary,
            "params": [p.as_dict() for p in self.params],
        }


def _accepted(factory: Any) -> set[str]:
    try:
        return set(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        return set()


@dataclasses.dataclass
class Registry:
    """The plugins found, by kind and name, and the problems with the ones skipped."""

    plugins: dict[tuple[Kind, str], Plugin] = dataclasses.field(default_factory=dict)
    problems: list[str] = dataclasses.field(default_factory=list)

    def of(self, kind: Kind) -> dict[str, Plugin]:
        """Plugins of one kind by name."""
        return {n: p for (k, n), p in sorted(self.plugins.items()) if k == kind}

    def get(self, kind: Kind, name: str) -> Plugin:
        """The plugin ``name`` of ``kind``; ValueError naming those there are."""
        plugin = self.plugins.get((kind, name))
        if plugin is None:
            have = ", ".join(self.of(kind)) or "none"
            raise ValueError(f"{kind} plugin {name!r} is not loaded; loaded: {have}")
        return plugin

    def make_trajectory(self, name: str, **params: object) -> Any:
        """A built-in generator or a plugin trajectory by name (the node's and UI's hook)."""
        if (("trajectory", name)) in self.plugins:
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
            return self.plugins[("trajectory", name)].trajectory(values)
        from gcs.core.trajectories import make_trajectory

        return make_trajectory(name, **params)

    def add(self, plugin: Plugin) -> None:
        """Adds a probed plugin, refusing a clash with a built-in or an earlier plugin."""
        key = (plugin.kind, plugin.name)
        if plugin.name in BUILT_IN[plugin.kind]:
            self.problems.append(
                f"{plugin.kind} plugin {plugin.name!r} ({plugin.source}): skipped, the name "
                "is a built-in's"
            )
        elif key in self.plugins:
            self.problems.append(
                f"{plugin.kind} plugin {plugin.name!r} ({plugin.source}): skipped, already "
                f"loaded from {self.plugins[key].source}"
            )
        else:
            self.plugins[key] = plugin


def _probe(plugin: Plugin) -> None:
    """Builds the plugin with its defaults and calls it once, as the loop would."""
    if plugin.kind == "trajectory":
        plugin.trajectory()
        return
    obj = plugin.instance()
    state = np.zeros(STATE_SIZE)
    state[2] = 1.0
    if plugin.kind == "controller":
        if not callable(getattr(obj, "step", None)):
            raise PluginFault("has no step(estimate, reference) method")
        ref = np.zeros(REF_SIZE)
        ref[2] = 1.0
        as_command(plugin.name, obj.step(state, ref))
        reset = getattr(obj, "reset", None)
        if reset is not None:
            reset()
    else:
        if not callable(getattr(obj, "force", None)):
            raise PluginFault("has no force(t, state, command) method")
        option = GuardedPlantOption(plugin.name, obj)
        option.force(0.0, state, np.zeros(5))
        if option.fault is not None:
            raise PluginFault(option.fault.split(": ", 1)[1])


def _summary(obj: Any) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def _consider(registry: Registry, kind: Kind, name: Any, obj: Any, source: str) -> None:
    label = f"{kind} plugin {name!r} ({source})"
    if not isinstance(name, str) or not name.replace("-", "").replace("_", "").isalnum():
        registry.problems.append(f"{label}: skipped, a name is letters, digits, - and _")
        return
    try:
        params = parameters_of(obj)
        plugin = Plugin(kind, name, obj, params, source, _summary(obj))
        _probe(plugin)
    except Exception as exc:  # any failure of the student's code skips that plugin only
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        registry.problems.append(f"{label}: skipped, {text}")
        return
    registry.add(plugin)


def _load_file(registry: Registry, path: Path) -> None:
    module_name = f"gcs_plugin_{path.stem}_{abs(hash(str(path.resolve()))):x}"
    try:
        spec = importlib.util.spec_from_file_location(module_name, path)
        if spec is None or spec.loader is None:
            raise ImportError("not a Python module")
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module  # dataclasses look their module up by name
        spec.loader.exec_module(module)
    except Exception as exc:
        sys.modules.pop(module_name, None)
        text = str(exc).splitlines()[0] if str(exc) else ""
        registry.problems.append(
            f"plugin file {path.name} ({path}): skipped, {type(exc).__name__}"
            + (f": {text}" if text else "")
        )
        return
    found = False
    for kind in KINDS:
        table = getattr(module, TABLES[kind], None)
        if table is None:
            continue
        found = True
        if not isinstance(table, Mapping):
            registry.problems.append(
                f"plugin file {path.name}: skipped {TABLES[kind]}, it must map names to classes"
            )
            continue
        for name, obj in table.items():
            _consider(registry, kind, name, obj, f"file {path}")
    if not found:
        tables = ", ".join(TABLES.values())
        registry.problems.append(
            f"plugin file {path.name} ({path}): skipped, defines none of {tables}"
        )


def _load_entry_points(registry: Registry) -> None:
    for kind in KINDS:
        for ep in importlib.metadata.entry_points(group=GROUPS[kind]):
            source = f"entry point {ep.group}: {ep.value}"
            try:
                obj = ep.load()
            except Exception as exc:
                text = str(exc).splitlines()[0] if str(exc) else ""
                registry.problems.append(
                    f"{kind} plugin {ep.name!r} ({source}): skipped, {type(exc).__name__}"
                    + (f": {text}" if text else "")
                )
                continue
            _consider(registry, kind, ep.name, obj, source)


def discover(
    folders: Iterable[str | Path] = (),
    *,
    entry_points: bool = True,
    checkout: bool = True,
) -> Registry:
    """Finds every plugin.

    Args:
        folders: Plugin folders (``--plugins DIR``); each ``*.py`` not starting with ``_``
            is loaded.
        entry_points: Whether to load installed packages' entry points.
        checkout: Whether to load ``plugins/`` of the source checkout.

    Returns:
        The registry; problems lists each plugin skipped, by name, with the reason.
    """
    registry = Registry()
    if entry_points:
        _load_entry_points(registry)
    dirs = [Path(f) for f in folders]
    here = checkout_plugin_dir() if checkout else None
    if here is not None and all(here.resolve() != d.resolve() for d in dirs if d.is_dir()):
        dirs.insert(0, here)
    for folder in dirs:
        if not folder.is_dir():
            registry.problems.append(f"plugin folder {str(folder)!r}: not a folder")
            continue
        for path in sorted(folder.glob("*.py")):
            if not path.name.startswith("_"):
                _load_file(registry, path)
    return registry
