"""The controller node without the bus: commands at tick boundaries, ramps, status."""

from __future__ import annotations

import json
from collections.abc import Iterator

import node_harness
import numpy as np
import pytest

from gcs.bus.messages import decode_reply
from gcs.controller import commands as commands_module
from gcs.controller.gains import GainRamp
from gcs.controller.node import ControllerNode, NodeConfig
from gcs.core.trajectories import Hover


@pytest.fixture
def running() -> Iterator[ControllerNode]:
    with node_harness.running() as n:
        yield n


_cmd = node_harness.command
_wait = node_harness.fly_for


def _hover(n: ControllerNode) -> None:
    assert _cmd(n, "arm")["ok"]
    assert _cmd(n, "takeoff", height=1.0)["ok"]
    _wait(n, 6.0)
    assert n.flight.state.value == "HOVER"


def test_gain_change_ramps_in_while_flying(running: ControllerNode) -> None:
    n = running
    _hover(n)
    seen: list[tuple[float, float]] = []  # (t, live lambda_x) at every tick, loop thread
    n.on_tick.append(lambda node: seen.append((node.t, float(node.ramps[0].current[0]))))
    reply = _cmd(n, "gains", gains={"lambda_x": 4.0}, requester="tuner")
    assert reply["ok"] and reply["ramp_s"] == 0.5 and reply["old"] == {"lambda_x": 2.0}
    _wait(n, 0.6)
    gains, _ = n.controller.live_gains()
    assert gains[0] == 4.0
    t0 = next(t for t, g in seen if g != 2.0) - n.dt  # the tick the change was applied at
    blend = [(t, g) for t, g in seen if t0 < t < t0 + 0.5 - 1e-9]
    # 60 ticks of a linear blend from 2 to 4: an instant change would give none.
    assert len(blend) >= 55
    for t, g in blend:
        assert g == pytest.approx(2.0 + 2.0 * (t - t0) / 0.5, abs=1e-9)
    assert all(g == 4.0 for t, g in seen if t >= t0 + 0.5)
    status = n.status()
    assert status.gains["lambda_x"] == 4.0 and status.gains_rev == 1


def test_gain_ramp_blends_linearly() -> None:
    live = np.array([2.0, 1.5])
    ramp = GainRamp.holding(live)
    ramp.retarget(np.array([4.0, 0.5]), t=10.0, duration=0.5)
    ramp.at(10.0)
    np.testing.assert_allclose(live, [2.0, 1.5])
    ramp.at(10.25)
    np.testing.assert_allclose(live, [3.0, 1.0])
    ramp.retarget(np.array([2.0, 1.5]), t=10.25, duration=0.5)  # a new target mid-ramp
    ramp.at(10.5)
    np.testing.assert_allclose(live, [2.5, 1.25])
    ramp.at(11.0)
    np.testing.assert_allclose(live, [2.0, 1.5])
    assert ramp.done


def test_gain_change_on_the_ground_is_immediate(running: ControllerNode) -> None:
    n = running
    assert _cmd(n, "gains", gains={"sigma_x": 3.0})["ramp_s"] == 0.0
    assert n.controller.live_gains()[0][4] == 3.0


@pytest.mark.parametrize(
    ("gains", "needle"),
    [
        ({"lambda_x": -1.0}, "lambda_x must be in [0.1, 20]"),
        ({"lambda_x": 3.0, "epsilon": 0.0}, "epsilon must be in [0.0001, 5]"),
        ({"k1": 1.0}, "unknown gain 'k1'"),
        ({"tilt_max_deg": 20.0}, "tilt_max_deg is a controller option"),
        ({}, "at least one gain"),
    ],
)
def test_refused_gains_change_nothing(
    running: ControllerNode, gains: dict[str, float], needle: str
) -> None:
    n = running
    before = n.controller.live_gains()[0].copy()
    reply = _cmd(n, "gains", gains=gains)
    assert reply["ok"] is False and needle in str(reply["error"])
    np.testing.assert_array_equal(n.controller.live_gains()[0], before)
    assert n.gains_rev == 0


def test_commands_that_do_not_fit_the_state(running: ControllerNode) -> None:
    n = running
    assert "start: not allowed in DISARMED" in str(_cmd(n, "start")["error"])
    assert "plant: 'mavlink' is not available" in str(_cmd(n, "plant", plant="mavlink")["error"])
    assert _cmd(n, "plant", plant="sim")["ok"]
    _hover(n)
    assert "plant: switch only while DISARMED" in str(_cmd(n, "plant", plant="sim")["error"])
    assert "disarm: vehicle is flying" in str(_cmd(n, "disarm")["error"])
    bad = _cmd(n, "trajectory", name="circle", params={"radius": 9.0, "period": 60.0})
    assert "leaves the fence" in str(bad["error"])
    assert n.flight.trajectory is None


def test_events_record_refusals_with_the_requester(running: ControllerNode) -> None:
    n = running
    _cmd(n, "start", requester="alice")
    events = list(n._outbox)
    refused = [e for e in events if e.kind == "command" and not e.ok]
    assert refused and refused[-1].requester == "alice" and "DISARMED" in refused[-1].detail


def test_a_command_never_lands_after_its_requester_gave_up(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(commands_module, "REPLY_TIMEOUT_S", 0.05)
    n = ControllerNode(NodeConfig(clock="sim"))
    reply = decode_reply(n.submit("arm", b"{}"))  # the loop is not running
    assert not reply.ok and "did not answer" in str(reply.error)
    n.run(ticks=3)
    assert n.flight.state.value == "DISARMED"


def test_estop_then_reset_then_fly_again(running: ControllerNode) -> None:
    n = running
    _hover(n)
    assert _cmd(n, "estop")["ok"]
    _wait(n, 2.0)
    assert n.plant.state[2] == 0.0
    assert "needs a reset" not in str(_cmd(n, "disarm").get("error"))
    assert "needs a reset" in str(_cmd(n, "arm")["error"])
    assert _cmd(n, "reset")["ok"]
    _hover(n)


def test_status_reflects_the_flight(running: ControllerNode) -> None:
    n = running
    _hover(n)
    assert _cmd(n, "trajectory", name="circle", params={"laps": 1})["ok"]
    assert _cmd(n, "start")["ok"]
    _wait(n, 8.0)  # 1.9 s approach, then 6 s of the 10 s circle
    s = n.status()
    # The sim clock races ahead of this thread (~270x): a stall here of 15 ms is 4 s of
    # flight, and the circle may have ended into HOVER.
    assert s.flight_state in ("TRACKING", "HOVER") and s.armed
    assert s.trajectory is not None and 0.5 < s.trajectory.progress <= 1.0
    assert 1.0 < s.rmse_mm.x < 40.0 and s.rmse_mm.z < 5.0
    assert s.loop.overruns == 0
    config = json.loads(n.config_bytes)
    assert config["gain_limits"]["lambda_x"] == [0.1, 20.0]


def _tracking_on_the_real_clock(action: str, *, timeout_s: float = 0.3) -> ControllerNode:
    """A vehicle already TRACKING a circle (placed on it), operator timeout ``timeout_s``."""
    from gcs.core.trajectories import Circle

    n = ControllerNode(
        NodeConfig(clock="real", operator_timeout_s=timeout_s, operator_action=action)  # type: ignore[arg-type]
    )
    circle = Circle()
    n.place(circle.initial_state())
    n.flight.begin_scenario(0.0, circle)
    return n


@pytest.mark.slow  # wall-clock timeouts: 1.3 s of real-clock flight
@pytest.mark.parametrize(("action", "state"), [("hold", "HOVER"), ("land", "LANDING")])
def test_operator_loss_acts_once_after_the_timeout(action: str, state: str) -> None:
    # The timeout is on the wall clock: 1 s leaves a loaded machine 0.8 s of stalls.
    n = _tracking_on_the_real_clock(action, timeout_s=1.0)
    n.run(ticks=24)  # 0.2 s: within the timeout, no heartbeat yet
    assert n.flight.state.value == "TRACKING" and "operator_lost" not in n.faults
    n.run(ticks=132)  # 1.3 s in all
    assert n.flight.state.value == state
    faults = [e for e in n._outbox if e.kind == "fault" and e.name == "operator_lost"]
    assert len(faults) == 1


@pytest.mark.slow  # real clock
def test_operator_loss_with_action_none_raises_one_fault_and_clears_it() -> None:
    n = _tracking_on_the_real_clock("none")
    n.run(ticks=72)  # 0.6 s without a heartbeat
    assert n.flight.state.value == "TRACKING" and n.faults.active() == ["operator_lost"]
    n.safety.on_heartbeat(b'{"operator": "t", "stamp_ns": 1}')
    n.run(ticks=2)
    assert "operator_lost" not in n.faults
    faults = [e for e in n._outbox if e.kind == "fault" and e.name == "operator_lost"]
    assert len(faults) == 1
    assert any(e.name == "operator_back" for e in n._outbox)


@pytest.mark.slow  # real clock
def test_heartbeats_keep_tracking_and_the_sim_clock_has_no_operator() -> None:
    n = _tracking_on_the_real_clock("hold")
    beat = b'{"operator": "t", "stamp_ns": 1}'
    for _ in range(12):
        n.safety.on_heartbeat(beat)
        n.run(ticks=6)  # 50 ms per beat, 0.6 s in all
    assert n.flight.state.value == "TRACKING" and not n.faults
    sim = ControllerNode(NodeConfig(clock="sim", operator_timeout_s=0.01))
    sim.place(Hover().initial_state())
    sim.flight.begin_scenario(0.0, Hover())
    sim.run(ticks=240)
    assert sim.flight.state.value == "TRACKING" and not sim.faults


def test_an_unexpected_error_in_a_command_replies_and_keeps_ticking(
    running: ControllerNode, monkeypatch: pytest.MonkeyPatch
) -> None:
    n = running

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(n.flight, "arm", broken)
    reply = _cmd(n, "arm")
    assert reply["ok"] is False and "internal error (RuntimeError)" in str(reply["error"])
    t = n.t
    _wait(n, 0.5)
    assert n.t > t and "command_error" in n.faults


def test_a_status_every_period_even_when_overruns_skip_its_deadline() -> None:
    n = ControllerNode(NodeConfig(clock="sim", rate_hz=120.0, status_hz=2.0))
    n.throttle.dirty = False
    # Deadlines as a loaded real-clock loop meets them: 60 and 180 are skipped.
    ks = [k for k in range(0, 300) if k not in (59, 60, 61, 180)]
    due = [k for k in ks if n.throttle.due(k)]
    assert due == [0, 62, 120, 181, 240]
    assert n.throttle.due(0)  # a new run counts from 0 again
    assert not n.throttle.due(1)
    assert [k for k in range(5) if n.throttle.due(k)] == [0]  # a run of 5 ticks
    assert n.throttle.due(0)  # and the next run still gets its first status at once
    n.throttle.dirty = True
    assert n.throttle.due(2)  # a change is published at once


def test_smc_i_forgets_its_integral_on_a_new_trajectory(running: ControllerNode) -> None:
    n = running
    assert _cmd(n, "controller", name="smc-i")["ok"]
    cleared: list[float] = []
    real = n.controller.new_reference

    def spy() -> None:  # runs on the loop's thread, inside the command
        cleared.append(n.t)
        real()

    n.controller.new_reference = spy  # type: ignore[method-assign]
    _hover(n)
    assert cleared == []  # flying alone does not clear it
    assert _cmd(n, "trajectory", name="circle", params={"laps": 1})["ok"]
    assert len(cleared) == 1


def test_in_flight_a_gain_change_outside_the_envelope_is_refused(running: ControllerNode) -> None:
    n = running
    _hover(n)
    before = n.controller.live_gains()[0].copy()
    for gains, needle in (
        ({"sigma_x": 0.0}, "sigma_x=0 removes control of x in flight"),
        ({"sigma_y": 1e-320}, "sigma_y=9.99989e-321 removes control of y in flight"),
        ({"lambda_x": 0.5}, "lambda_x=0.5, sigma_x=1.5, epsilon=0.5 let x settle 0.25 m off"),
        ({"epsilon": 0.001}, "the command would chatter"),
    ):
        reply = _cmd(n, "gains", gains=gains)
        assert reply["ok"] is False and needle in str(reply["error"]), reply
        assert str(reply["error"]).endswith("refused while airborne")
    np.testing.assert_array_equal(n.controller.live_gains()[0], before)
    assert n.gains_rev == 0
    assert _cmd(n, "gains", gains={"sigma_x": 3.0, "lambda_x": 1.0})["ok"]  # inside: flies


def test_on_the_ground_or_with_the_envelope_off_any_range_value_goes() -> None:
    with node_harness.running() as n:
        assert _cmd(n, "gains", gains={"sigma_x": 0.0})["ok"]  # DISARMED: the ranges only
    with node_harness.running(NodeConfig(clock="sim", envelope=None)) as n:
        _hover(n)
        assert _cmd(n, "gains", gains={"epsilon": 0.001})["ok"]


def test_start_with_repeat_and_resume_after_hold_over_the_command_path(
    running: ControllerNode,
) -> None:
    n = running
    _hover(n)
    circle = {"laps": 1, "period": 3.0, "radius": 0.3}
    assert _cmd(n, "trajectory", name="circle", params=circle)["ok"]
    reply = _cmd(n, "start", repeat=True)
    assert reply["ok"] and reply["repeat"] is True
    _wait(n, 10.0)  # an approach leg, then laps of 3 s
    s = n.status()
    assert s.flight_state == "TRACKING" and s.trajectory is not None
    assert s.trajectory.repeat and s.trajectory.laps_flown >= 2
    assert _cmd(n, "hold")["ok"]
    s = n.status()
    assert s.trajectory is not None and s.trajectory.resume_at_s is not None
    assert _cmd(n, "resume")["ok"]
    assert n.status().flight_state == "TRACKING"
    bad = _cmd(n, "start", repeat="yes")
    assert not bad["ok"] and "repeat" in str(bad["error"])
