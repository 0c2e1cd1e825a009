"""A plugin that raises, returns non-finite values or runs slow is stopped; the built-in
takes over and the vehicle holds. The controller never goes down."""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import node_harness
import numpy as np
import pytest

from gcs.bus.messages import decode_reply
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.core.controller import KernelController
from gcs.core.trajectories import Hover
from gcs.plugins import GuardedController, GuardedPlantOption, GuardedTrajectory, discover
from gcs.plugins._guard import PluginFault
from gcs.plugins._node import PluginWatch
from gcs.sim.runner import Scenario, simulate


class Flaky:
    """Flies level hover thrust, then fails at tick ``after`` in the way ``how`` says."""

    def __init__(self, how: str, after: int = 5) -> None:
        self.how, self.after, self.k = how, after, 0

    def step(self, est: np.ndarray, ref: np.ndarray) -> np.ndarray:
        self.k += 1
        if self.k > self.after:
            if self.how == "raise":
                raise ZeroDivisionError("student bug")
            if self.how == "nan":
                return np.array([np.nan, 0.0, 0.0, 4.9, 0.0])
            if self.how == "endless":
                while True:  # a student's loop that never ends
                    self.k += 1
        return np.array([0.0, 0.0, 0.0, 4.9, 0.0])


def _state() -> tuple[np.ndarray, np.ndarray]:
    est, ref = np.zeros(12), np.zeros(12)
    est[2] = ref[2] = 1.0
    return est, ref


@pytest.mark.parametrize(
    ("how", "words"),
    [
        ("raise", "raised ZeroDivisionError: student bug"),
        ("nan", "non-finite"),
        ("endless", "step did not return within 100 ms and was stopped"),
    ],
)
def test_a_raising_or_non_finite_plugin_is_stopped_and_the_fallback_flies(
    how: str, words: str
) -> None:
    fallback = KernelController("smc")
    guard = GuardedController("flaky", Flaky(how), fallback=fallback)
    est, ref = _state()
    for _ in range(5):
        cmd, _ = guard.step(est, ref)
        assert guard.fault is None and cmd[3] == 4.9
    cmd, _ = guard.step(est, ref)
    assert guard.fault is not None and words in guard.fault and "flaky" in guard.fault
    assert np.all(np.isfinite(cmd)) and cmd[3] == pytest.approx(0.5 * 9.8, rel=1e-3)
    assert guard.name == "smc"


def test_a_plugin_over_its_time_budget_three_ticks_running_is_stopped() -> None:
    now = [0.0]

    class Slow:
        def step(self, est: np.ndarray, ref: np.ndarray) -> np.ndarray:
            now[0] += 0.005  # 5 ms a tick on the injected clock
            return np.array([0.0, 0.0, 0.0, 4.9, 0.0])

    guard = GuardedController("slow", Slow(), fallback=KernelController(), clock=lambda: now[0])
    est, ref = _state()
    guard.step(est, ref)
    guard.step(est, ref)
    assert guard.fault is None  # one or two slow ticks may be the host, not the plugin
    guard.step(est, ref)
    assert guard.fault is not None and "3 ticks in a row" in guard.fault


def test_on_the_cpu_clock_time_off_the_cpu_is_not_the_plugins() -> None:
    """``gcs sim`` times plugins by their thread's CPU time: a step that waits 5 ms (as a
    step does while a loaded machine runs something else) is not over budget, one that
    computes for 5 ms is, and the wall clock stops both."""
    import time

    class Waits:
        def step(self, est: np.ndarray, ref: np.ndarray) -> np.ndarray:
            time.sleep(0.005)
            return np.array([0.0, 0.0, 0.0, 4.9, 0.0])

    class Computes:
        def step(self, est: np.ndarray, ref: np.ndarray) -> np.ndarray:
            end = time.thread_time() + 0.005
            for _ in range(10_000_000):
                if time.thread_time() >= end:
                    break
            return np.array([0.0, 0.0, 0.0, 4.9, 0.0])

    est, ref = _state()
    for law, clock, stopped in (
        (Waits(), time.thread_time, False),
        (Computes(), time.thread_time, True),
        (Waits(), time.perf_counter, True),
    ):
        guard = GuardedController("p", law, fallback=KernelController(), clock=clock)
        for _ in range(3):
            guard.step(est, ref)
        assert (guard.fault is not None) == stopped, (type(law).__name__, clock, guard.fault)


def test_a_faulty_trajectory_holds_its_last_good_point() -> None:
    class Bad(Hover):
        def sample(self, t):  # type: ignore[no-untyped-def]
            times = np.asarray(t, dtype=float).reshape(-1)
            if np.any(times > 2.0):
                raise RuntimeError("off the end")
            return super().sample(times)

    traj = GuardedTrajectory("bad", Bad(position=(1.0, 0.0, 1.0), duration=1.0))
    ok = traj.sample(np.array([1.5]))
    rows = traj.sample(np.array([3.0]))
    assert traj.fault is not None and "off the end" in traj.fault
    np.testing.assert_allclose(rows[0, 0:3], ok[0, 0:3])


def test_endless_trajectory_and_plant_calls_are_stopped_from_outside() -> None:
    from gcs.plugins._hang import HangWatch

    class Endless(Hover):
        def sample(self, t):  # type: ignore[no-untyped-def]
            times = np.asarray(t, dtype=float).reshape(-1)
            while np.any(times > 2.0):  # never changes: a student's bug
                pass
            return super().sample(times)

    quick = HangWatch(limit_s=0.05)
    traj = GuardedTrajectory("endless", Endless(position=(1.0, 0.0, 1.0), duration=1.0), hang=quick)
    rows = traj.sample(np.array([3.0]))
    assert (
        traj.fault
        == "trajectory plugin endless: sample did not return within 50 ms and was stopped"
    )
    np.testing.assert_allclose(rows[0, 0:3], (1.0, 0.0, 1.0))
    with pytest.raises(PluginFault, match="trajectory late: did not return within 50 ms"):
        GuardedTrajectory("late", Endless(position=(1.0, 0.0, 1.0), duration=3.0), hang=quick)

    class Stuck:
        def force(self, t: float, state: np.ndarray, command: np.ndarray) -> list[float]:
            while t >= 0.0:
                pass
            return [0.0, 0.0, 0.0]

    option = GuardedPlantOption("stuck", Stuck(), hang=quick)
    f = option.force(0.0, np.zeros(12), np.zeros(5))
    assert option.fault is not None and "force did not return within 50 ms" in option.fault
    assert f.tolist() == [0.0, 0.0, 0.0]


def test_a_faulty_plant_option_is_switched_off() -> None:
    class Bad:
        def force(self, t: float, state: np.ndarray, command: np.ndarray) -> list[float]:
            return [np.inf, 0.0, 0.0]

    option = GuardedPlantOption("bad", Bad())
    assert np.all(option.force(0.0, np.zeros(12), np.zeros(5)) == 0.0)
    assert option.fault is not None and "finite" in option.fault


def test_a_plugin_failing_mid_simulation_leaves_a_finite_flight() -> None:
    guard = GuardedController("flaky", Flaky("raise", after=120), fallback=KernelController())
    res = simulate(Scenario(name="h", trajectory=Hover(duration=3.0), controller=guard))
    assert guard.fault is not None and np.all(np.isfinite(res.truth))
    assert res.summary()["max_error_mm"] < 50.0


@pytest.fixture
def flaky_node() -> Iterator[tuple[ControllerNode, GuardedController]]:
    guard = GuardedController("flaky", Flaky("nan", after=10**9), fallback=KernelController())
    watch = PluginWatch(law=guard)
    n = ControllerNode(NodeConfig(clock="sim"), law=guard)
    guard.fallback = n.controller
    n.on_tick.insert(0, watch)
    stop = threading.Event()
    thread = threading.Thread(target=n.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    try:
        yield n, guard
    finally:
        stop.set()
        thread.join(5)


def _cmd(n: ControllerNode, command: str, /, **payload: object) -> bool:
    return bool(node_harness.command(n, command, **payload)["ok"])


_wait_for = node_harness.fly_for


@pytest.mark.parametrize("how", ["nan", "endless"])
def test_in_the_node_a_faulty_controller_plugin_sends_the_vehicle_to_hold(
    flaky_node: tuple[ControllerNode, GuardedController], how: str
) -> None:
    n, guard = flaky_node
    guard.law.how = how
    assert n.status().controller == "flaky"
    assert _cmd(n, "arm") and _cmd(n, "takeoff", height=1.0)
    # Fail 0.5 s into the 3.75 s climb, counted in the plugin's own ticks: the sim clock
    # races ahead of this thread, so the thread's timing must not choose the moment.
    guard.law.after = guard.law.k + 60
    _wait_for(n, 1.5)
    assert n.flight.state.value == "HOVER"
    events = list(n._outbox)
    fault = next(e for e in events if e.kind == "fault" and e.name == "plugin")
    to_hover = next(e for e in events if e.kind == "state" and e.name == "HOVER")
    assert to_hover.data == {"from": "TAKEOFF"} and to_hover.t >= fault.t
    status = n.status()
    assert "plugin" in status.faults and status.controller == "smc"
    assert n.loop.stats().rate_hz > 0 and np.all(np.isfinite(n.plant.state))
    # The built-in brings it to its hover point. How far it has to come depends on when the
    # fault struck (the sim clock races ahead of this thread): up to 0.4 m behind the climb,
    # which takes it about 9 s; allow 20 s of flight, checked every 0.25 s.
    for _ in range(80):
        if abs(n.plant.state[2] - n.reference[2]) < 0.05:
            break
        _wait_for(n, 0.25)
    assert abs(n.plant.state[2] - n.reference[2]) < 0.05
    assert n.flight.state.value == "HOVER"


def test_the_controller_command_flies_a_plugin_and_reports_its_name(tmp_path: Path) -> None:
    from gcs.cli import main

    # The checkout's pd controller, in the controller process's own scenario mode.
    assert main(["controller", "--vehicle", "v1", "--clock", "sim", "--no-bus", "--no-log",
                 "--scenario", "hover", "--duration", "2", "--controller", "pd",
                 "--set", "kp=5", "--json"]) == 0  # fmt: skip


def test_plant_forces_reach_the_node_s_vehicle() -> None:
    reg = discover(entry_points=False)
    gust = reg.get("plant", "gust").plant_option({"peak": 0.5, "start": 0.0, "length": 2.0})
    n = ControllerNode(NodeConfig(clock="sim"))
    watch = PluginWatch(plant_options=[gust])
    n.on_tick.insert(0, watch)
    n.t = 1.0
    watch(n)
    np.testing.assert_allclose(n.plant.wind, [0.5, 0.0, 0.0])


LATE_FAILURE = '''
import dataclasses
from gcs.core.trajectories import Hover


@dataclasses.dataclass(frozen=True, kw_only=True)
class Fragile(Hover):
    """Hovers, but its sample raises once asked about times after ``fail_after``."""

    fail_after: float = 1e9

    def sample(self, t):
        import numpy as np

        times = np.asarray(t, dtype=float).reshape(-1)
        if np.any(times > self.fail_after):
            raise RuntimeError("student bug")
        return super().sample(times)


TRAJECTORIES = {"fragile": Fragile}
'''


def test_in_the_node_a_plugin_trajectory_is_refused_at_upload_or_held_in_flight(
    tmp_path: Path,
) -> None:
    (tmp_path / "fragile.py").write_text(LATE_FAILURE)
    registry = discover([tmp_path], entry_points=False, checkout=False)
    watch = PluginWatch()
    n = ControllerNode(NodeConfig(clock="sim"), make_trajectory=watch.make_trajectory(registry))
    n.on_tick.insert(0, watch)
    stop = threading.Event()
    thread = threading.Thread(target=n.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    try:
        body = {"name": "fragile", "params": {"fail_after": 5.0, "duration": 20.0}}
        bad = decode_reply(n.submit("trajectory", json.dumps(body).encode()))
        assert not bad.ok and "fragile" in (bad.error or "") and "student bug" in (bad.error or "")
        assert _cmd(n, "trajectory", name="fragile", params={"position": [0.0, 0.0, 1.0]})
        assert _cmd(n, "arm") and _cmd(n, "takeoff", height=1.0)
        _wait_for(n, 6.0)
        assert _cmd(n, "start")
        _wait_for(n, 1.0)
        assert n.flight.state.value == "TRACKING"
        # The plugin breaks in flight (as a student's edit might, were it live code).
        traj = watch.trajectories[-1]
        object.__setattr__(traj.inner, "fail_after", 0.0)
        _wait_for(n, 1.0)
        assert n.flight.state.value == "HOVER" and "plugin" in n.status().faults
        assert np.all(np.isfinite(n.reference)) and np.all(np.isfinite(n.plant.state))
    finally:
        stop.set()
        thread.join(5)


def _switchable_node() -> tuple[ControllerNode, threading.Event, threading.Thread]:
    """A sim node built as `gcs controller` builds it, with the checkout's plugins."""
    import argparse

    from gcs.controller.cli import _plugin_node
    from gcs.plugins._cli import choose_plugins

    args = argparse.Namespace(
        plugins=[], controller="smc", trajectory=None, plant_option=[], set=[]
    )
    n = _plugin_node(ControllerNode, NodeConfig(clock="sim"), None, choose_plugins(args))
    stop = threading.Event()
    thread = threading.Thread(target=n.run, kwargs={"stop": stop}, daemon=True)
    thread.start()
    return n, stop, thread


def _reply(n: ControllerNode, command: str, /, **payload: object) -> dict[str, object]:
    reply = decode_reply(n.submit(command, json.dumps(payload).encode()))
    return {"ok": reply.ok, "error": reply.error, **reply.data}


def test_the_controller_command_switches_built_ins_and_plugins_while_disarmed() -> None:
    n, stop, thread = _switchable_node()
    try:
        names = [c["name"] for c in n.config_snapshot()["controllers"]]
        assert names[:3] == ["smc", "smc-pid", "pid"] and "pd" in names
        pd = next(c for c in n.config_snapshot()["controllers"] if c["name"] == "pd")
        assert {"name": "kp", "kind": "float", "default": 4.0} in pd["params"]
        r = _reply(n, "controller", name="smc-pid")
        assert r["ok"] and r["controller"] == "smc-pid" and n.status().controller == "smc-pid"
        assert n.controller.name == "smc-pid" and n.law is n.controller
        # Gains stay attached across a switch: the panel still drives the live arrays.
        assert _reply(n, "gains", gains={"lambda_x": 3.0})["ok"]
        assert n.controller.live_gains()[0][0] == 3.0
        assert _reply(n, "controller", name="pid")["ok"]
        r = _reply(n, "controller", name="pd", params={"kp": 6.0})
        assert r["ok"] and n.status().controller == "pd"
        assert isinstance(n.law, GuardedController) and n.law.fallback is n.controller
        assert n.controller.name == "smc"  # a plugin's fallback is the paper's SMC
        assert n.config_snapshot()["controller"] == "pd"
        assert n.config_snapshot()["started_with"] == "smc"
        # Refusals, one line each, and nothing changes.
        bad = [
            ({"name": "lqr"}, "controller: name must be one of smc, smc-pid, pid,"),
            ({"name": "pd", "params": {"kp": "fast"}}, "kp"),
            ({"name": "pd", "params": {"gain": 1.0}}, "gain"),
            ({"name": "smc", "params": {"lambda_x": 2.0}}, "takes no params"),
        ]
        for payload, words in bad:
            r = _reply(n, "controller", **payload)
            assert not r["ok"] and words in str(r["error"]), (payload, r)
            assert "\n" not in str(r["error"])
        assert n.status().controller == "pd"
        # It flies: the plugin's law, to a hover.
        assert _reply(n, "arm")["ok"] and _reply(n, "takeoff", height=1.0)["ok"]
        r = _reply(n, "controller", name="smc")
        assert not r["ok"] and r["error"] == "controller: switch only while DISARMED, now TAKEOFF"
        _wait_for(n, 8.0)
        assert n.flight.state.value == "HOVER" and "plugin" not in n.faults
        assert abs(n.plant.state[2] - 1.0) < 0.05
    finally:
        stop.set()
        thread.join(5)


def test_plant_options_switched_on_and_off_at_run_time_push_the_sim_vehicle() -> None:
    n, stop, thread = _switchable_node()
    try:
        catalog = n.config_snapshot()["plant_options"]
        assert {"gust", "ground_effect"} <= {c["name"] for c in catalog}
        assert n.status().plant_options == []
        # A steady push: a gust 4 s long, starting when it is switched on, peak 0.4 N.
        body = {"name": "gust", "params": {"peak": 0.4, "start": 0.0, "length": 4.0}}
        seen: list[tuple[float, float]] = []  # (t, the force along x), on the loop's thread
        n.on_tick.append(lambda node: seen.append((node.t, float(node.plant.wind[0]))))
        r = _reply(n, "plant_options", options=[body])
        assert r["ok"] and r["plant_options"] == ["gust"]
        t_on = n.plant_options[0][0]
        assert n.status().plant_options == ["gust"]
        _wait_for(n, 3.0)
        pushed = {round((t - t_on) * 120): f for t, f in list(seen) if t >= t_on}
        assert pushed[0] == pytest.approx(0.0, abs=1e-9)  # its clock starts at switch-on
        assert pushed[240] == pytest.approx(0.4, abs=1e-9)  # the peak, 2 s later
        assert pushed[120] == pytest.approx(0.2, abs=1e-9)
        assert _reply(n, "plant_options", options=[])["ok"]
        _wait_for(n, 0.1)
        np.testing.assert_allclose(n.plant.wind, [0.0, 0.0, 0.0])  # the base wind is back
        assert n.status().plant_options == []
        for options, words in (
            ([{"name": "tornado"}], "plant_options: name must be one of"),
            ([{"name": "gust", "params": {"peak": "big"}}], "peak"),
        ):
            r = _reply(n, "plant_options", options=options)
            assert not r["ok"] and words in str(r["error"]), r
        r = _reply(n, "plant_options", options=[{"name": "gust"}] * 9)
        assert not r["ok"] and "at most 8" in str(r["error"])
    finally:
        stop.set()
        thread.join(5)


class _FakeNode:
    """What PluginWatch touches of a node."""

    def __init__(self, law: Any) -> None:
        self.law = law
        self.faults: list[str] = []
        self.t = 0.0
        self.plant_options: list[Any] = []

    def raise_fault(self, name: str, detail: str) -> None:
        self.faults.append(detail)

    def hold(self) -> bool:
        return False


def test_each_faulting_plugin_instance_is_reported_even_with_the_same_fault_text() -> None:
    watch = PluginWatch()
    node = _FakeNode(None)
    for _ in range(4):  # choose it, it faults, switch away (freed), choose it again …
        guard = GuardedController("flaky", Flaky("raise", after=0), fallback=KernelController())
        guard.step(*_state())
        assert guard.fault is not None
        node.law = guard
        watch(node)
        watch(node)  # once per instance
        node.law = None
        del guard
    assert len(node.faults) == 4, node.faults


def test_a_plugin_constructor_over_budget_is_refused_and_changes_nothing() -> None:
    import time

    def slow(name: str, params: dict[str, Any], fallback: Any) -> Any:
        time.sleep(1.2)
        return GuardedController(name, Flaky("nan"), fallback=fallback)

    n = ControllerNode(
        NodeConfig(clock="sim"),
        make_law=slow,
        law_catalog=[{"name": "slow", "kind": "controller", "params": []}],
    )
    r = _reply(n, "controller", name="slow")
    assert not r["ok"] and "took 1.2 s to build (at most 1 s); nothing changed" in str(r["error"])
    assert n.law is n.controller and n.status().controller == "smc"


def test_hold_stops_a_climb_but_not_the_ground_a_hover_or_a_landing() -> None:
    n = ControllerNode(NodeConfig(clock="sim"))
    assert not n.hold() and n.flight.state.value == "DISARMED"
    n.flight.arm(n.t, n.estimate)
    n.flight.takeoff(n.t, n.estimate, height=1.0)
    assert n.hold() and n.flight.state.value == "HOVER"
    assert [e.name for e in n._outbox if e.kind == "state"][-1] == "HOVER"
    assert not n.hold()  # already hovering: nothing re-planned
    n.flight.land(n.t)
    assert not n.hold() and n.flight.state.value == "LANDING"  # a landing goes on
