"""Finding plugins in folders and entry points; a broken one is named and skipped."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from gcs.plugins import discover, parameters_of, split_assignments
from gcs.plugins._params import parse_value

GOOD = '''
import dataclasses
import numpy as np
from gcs.core.trajectories import TrajectoryBase

@dataclasses.dataclass(frozen=True, kw_only=True)
class Line(TrajectoryBase):
    """A line along x."""
    length: float = 1.0
    duration: float = 5.0
    def sample(self, t):
        t = np.clip(np.asarray(t, float).reshape(-1), 0, self.duration)
        out = np.zeros((t.size, 12)); out[:, 0] = self.length * t / self.duration
        out[:, 2] = 1.0; out[:, 3] = self.length / self.duration
        return out

class Hold:
    """Level hover thrust, nothing else."""
    def __init__(self, *, thrust: float = 4.9) -> None:
        self.thrust = thrust
    def step(self, est, ref):
        return np.array([0.0, 0.0, 0.0, self.thrust, 0.0])

class Push:
    def __init__(self, *, force: tuple = (0.1, 0.0, 0.0)) -> None:
        self.f = force
    def force(self, t, state, command):
        return self.f

TRAJECTORIES = {"line": Line}
CONTROLLERS = {"hold": Hold}
PLANTS = {"push": Push}
'''


def _write(folder: Path, name: str, text: str) -> None:
    (folder / name).write_text(textwrap.dedent(text), encoding="utf-8")


def test_a_folder_of_plugin_files_loads_each_kind(tmp_path: Path) -> None:
    _write(tmp_path, "mine.py", GOOD)
    reg = discover([tmp_path], entry_points=False, checkout=False)
    assert reg.problems == []
    assert set(reg.of("trajectory")) == {"line"}
    assert set(reg.of("controller")) == {"hold"}
    assert set(reg.of("plant")) == {"push"}
    line = reg.get("trajectory", "line")
    assert [(p.name, p.kind, p.default) for p in line.params] == [
        ("length", "float", 1.0),
        ("duration", "float", 5.0),
    ]
    assert line.summary == "A line along x."
    assert reg.get("plant", "push").params[0].kind == "vector3"
    traj = reg.make_trajectory("line", length=2.0)
    assert traj.sample(5.0)[0, 0] == pytest.approx(2.0)
    assert reg.make_trajectory("circle").duration == pytest.approx(30.0)  # built-ins still


def test_the_checkout_plugins_folder_has_the_four_examples() -> None:
    reg = discover(entry_points=False)
    assert reg.problems == []
    assert {"lissajous"} <= set(reg.of("trajectory"))
    assert {"pd"} <= set(reg.of("controller"))
    assert {"gust", "ground_effect"} <= set(reg.of("plant"))


BROKEN = {
    "syntax.py": "def (:\n",
    "imports.py": "import not_a_module_anywhere\n",
    "nothing.py": "x = 1\n",
    "notable.py": "CONTROLLERS = [1, 2]\n",
    "nostep.py": "class C:\n    pass\nCONTROLLERS = {'nostep': C}\n",
    "raises.py": "class C:\n    def __init__(self):\n        raise RuntimeError('boom')\n"
    "    def step(self, e, r):\n        return [0]*5\nCONTROLLERS = {'raises': C}\n",
    "shape.py": "class C:\n    def step(self, e, r):\n        return [0.0, 1.0]\n"
    "CONTROLLERS = {'shape': C}\n",
    "nodefault.py": "class C:\n    def __init__(self, *, k: float):\n        self.k = k\n"
    "    def step(self, e, r):\n        return [0.0]*5\nCONTROLLERS = {'nodefault': C}\n",
    "clash.py": "class C:\n    def step(self, e, r):\n        return [0.0]*5\n"
    "CONTROLLERS = {'smc': C}\n",
    "badtraj.py": "class T:\n    duration = 1.0\n    def sample(self, t):\n        return None\n"
    "    def initial_state(self):\n        return [0.0]*12\nTRAJECTORIES = {'badtraj': T}\n",
}


def test_broken_plugins_are_reported_by_name_and_the_rest_load(tmp_path: Path) -> None:
    _write(tmp_path, "mine.py", GOOD)
    for name, text in BROKEN.items():
        _write(tmp_path, name, text)
    _write(tmp_path, "_private.py", "raise SystemExit('never imported')\n")
    reg = discover([tmp_path], entry_points=False, checkout=False)
    assert set(reg.of("controller")) == {"hold"}
    assert set(reg.of("trajectory")) == {"line"}
    text = "\n".join(reg.problems)
    assert len(reg.problems) == len(BROKEN), text
    for expected in (
        "syntax.py",
        "imports.py (",
        "ModuleNotFoundError",
        "nothing.py",
        "defines none of",
        "'nostep'",
        "no step(",
        "'raises'",
        "constructor raised RuntimeError",
        "'shape'",
        "5 command values",
        "'nodefault'",
        "needs a default",
        "'smc'",
        "built-in",
        "'badtraj'",
    ):
        assert expected in text, (expected, text)


def test_an_installed_entry_point_is_found(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A real distribution on sys.path: its dist-info's entry_points.txt is what
    # importlib.metadata reads for an installed package.
    pkg = tmp_path / "student_pkg"
    pkg.mkdir()
    _write(pkg, "__init__.py", GOOD)
    dist = tmp_path / "student_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: student-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[smc_gcs.trajectories]\nline2 = student_pkg:Line\n\n"
        "[smc_gcs.controllers]\nhold2 = student_pkg:Hold\nbroken = student_pkg:Missing\n\n"
        "[smc_gcs.plants]\npush2 = student_pkg:Push\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = discover(checkout=False)
    assert "line2" in reg.of("trajectory") and "push2" in reg.of("plant")
    assert "hold2" in reg.of("controller")
    assert (
        reg.get("controller", "hold2").source == "entry point smc_gcs.controllers: student_pkg:Hold"
    )
    assert any("'broken'" in p and "AttributeError" in p for p in reg.problems)
    sys.modules.pop("student_pkg", None)


def test_parameters_from_a_typed_signature_and_a_dataclass() -> None:
    class F:
        def __init__(self, *, gain: float = 1.0, n: int = 3, on: bool = True, dt: float = 0.1):
            pass

    params = parameters_of(F)
    assert [(p.name, p.kind) for p in params] == [("gain", "float"), ("n", "int"), ("on", "bool")]
    assert parse_value(params[1], "4") == 4
    with pytest.raises(ValueError, match="parameter n must be a whole number"):
        parse_value(params[1], "4.5")
    with pytest.raises(ValueError, match="parameter on must be true or false"):
        parse_value(params[2], "maybe")


def test_set_pairs_go_to_the_plugin_that_declares_them(tmp_path: Path) -> None:
    _write(tmp_path, "mine.py", GOOD)
    reg = discover([tmp_path], entry_points=False, checkout=False)
    line, push = reg.get("trajectory", "line"), reg.get("plant", "push")
    rest, values = split_assignments(
        ["lambda_x=3", "length=2.5", "push.force=0,0.1,0"],
        [line, push],
        core_names=("lambda_x",),
    )
    assert rest == ["lambda_x=3"]
    assert values == {"line": {"length": 2.5}, "push": {"force": (0.0, 0.1, 0.0)}}
    with pytest.raises(ValueError, match="push has no parameter 'mass'; allowed: force"):
        split_assignments(["push.mass=1"], [line, push])
