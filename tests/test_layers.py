"""The layers of the package, held by a test: who may import whom, and what the core drags in.

The table is the architecture (docs/architecture.md): the pure core at the bottom, the sim
and the bus above it, the adapters (mocap, vehicles, logs), the controller, then the faces
(ui, bench, cli). An import that is not in the table fails here, with the file that made it.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "gcs"

# Each package (or top-level module) of gcs, and the packages it may import. Function-level
# and TYPE_CHECKING imports count too: a cycle through a lazy import is still a cycle.
ALLOWED: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "sim": frozenset({"core"}),
    "bus": frozenset({"core"}),
    "mocap": frozenset({"_cliutil", "core", "bus"}),
    "secure": frozenset({"_cliutil", "bus"}),
    "plugins": frozenset({"core", "sim"}),
    "lessons": frozenset({"core", "sim"}),
    "vehicles": frozenset({"_cliutil", "core", "sim", "mocap"}),
    "logs": frozenset({"_cliutil", "core", "bus", "vehicles"}),
    "controller": frozenset(
        {"_cliutil", "_simargs", "core", "sim", "bus", "mocap", "vehicles", "logs", "plugins"}
    ),
    "ui": frozenset({"_cliutil", "core", "sim", "bus", "lessons", "plugins"}),
    "tune": frozenset({"_cliutil", "_simargs", "core", "sim", "logs"}),
    "bench": frozenset(
        {"core", "sim", "bus", "mocap", "vehicles", "logs", "controller", "plugins", "ui", "tune"}
    ),
    "_cliutil": frozenset(),
    "_simargs": frozenset({"_cliutil", "core", "sim"}),
    "cli": frozenset(
        {
            "_cliutil",
            "_simargs",
            "core",
            "sim",
            "bus",
            "mocap",
            "vehicles",
            "logs",
            "controller",
            "plugins",
            "ui",
            "bench",
            "lessons",
            "secure",
            "tune",
        }
    ),
    "__main__": frozenset({"cli"}),
    "__init__": frozenset(),
}

# Module-level edges that the package table allows but the layering does not want: the
# controller's gains took the sim only for ControllerSettings, which lives in the core now.
# An entry in TEMPORARY allows one such edge while a move is under way.
TEMPORARY: frozenset[tuple[str, str]] = frozenset()
FORBIDDEN_MODULE_EDGES: dict[str, frozenset[str]] = {"gcs.controller.gains": frozenset({"sim"})}


def _imports() -> list[tuple[str, str, str]]:
    """(importing module, imported gcs module, file) for every import in the package."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        module = ".".join(rel.parts).removesuffix(".__init__")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            out += [(module, n, str(path.relative_to(PACKAGE.parent))) for n in names]
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_package_is_in_the_table() -> None:
    found = {_package(m) for m, _, _ in _imports()}
    assert found <= set(ALLOWED), f"add {sorted(found - set(ALLOWED))} to ALLOWED"


def test_imports_between_packages_follow_the_table() -> None:
    wrong = []
    for module, imported, path in _imports():
        if not imported.startswith("gcs."):
            continue
        src, dst = _package(module), imported.split(".")[1]
        if dst == src:
            continue
        if dst not in ALLOWED.get(src, frozenset()):
            wrong.append(f"{path}: {src} -> {dst} ({imported})")
        elif (
            dst in FORBIDDEN_MODULE_EDGES.get(module, frozenset())
            and (module, f"gcs.{dst}") not in TEMPORARY
        ):
            wrong.append(f"{path}: {module} -> {imported} (not in this layer)")
    assert not wrong, "imports outside the layer table:\n" + "\n".join(wrong)


def test_the_table_has_no_cycle() -> None:
    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        for nxt in ALLOWED.get(start, frozenset()):
            if nxt == goal or (nxt not in seen and reaches(nxt, goal, seen | {nxt})):
                return True
        return False

    cycles = [p for p in ALLOWED if reaches(p, p, {p})]
    assert not cycles, f"packages on a cycle: {cycles}"


def _loaded_after(code: str) -> list[str]:
    probe = f"import json, sys\n{code}\nprint(json.dumps(sorted(sys.modules)))\n"
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    loaded: list[str] = json.loads(done.stdout.strip().splitlines()[-1])
    return loaded


def _io_libraries(loaded: list[str], names: tuple[str, ...]) -> list[str]:
    return sorted({m.split(".")[0] for m in loaded if m.split(".")[0] in names})


def test_the_core_imports_no_io_library() -> None:
    # Every module of the core, not only its __init__: a new module must stay pure too.
    code = (
        "import importlib, pkgutil, gcs.core\n"
        "for m in pkgutil.walk_packages(gcs.core.__path__, 'gcs.core.'):\n"
        "    importlib.import_module(m.name)"
    )
    loaded = _loaded_after(code)
    assert "gcs.core.frames" in loaded  # the probe imported what it says
    assert _io_libraries(loaded, ("zenoh", "viser", "pymavlink", "mcap")) == []
    assert [m for m in loaded if m.startswith("gcs.") and not m.startswith("gcs.core")] == []


def test_the_bus_messages_import_no_ui_vehicle_or_log_library() -> None:
    loaded = _loaded_after("import gcs.bus.messages")
    assert "gcs.bus.messages" in loaded
    assert _io_libraries(loaded, ("viser", "pymavlink", "mcap")) == []
