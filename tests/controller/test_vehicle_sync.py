"""Takeover, armed watch and the hover-thrust learner: the decisions, from snapshots."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs.controller.vehicle_sync import ArmedWatch, HoverThrustLearner, Start, Takeover


@dataclasses.dataclass(frozen=True)
class Seen:
    heartbeat_age_s: float | None = 0.2
    armed: bool | None = True
    in_attitude_mode: bool = True
    landed_state: int | None = 2  # MAV_LANDED_STATE_IN_AIR
    in_loss_failsafe: bool = False


def test_a_vehicle_never_heard_gets_nothing() -> None:
    t = Takeover()
    for k in range(10):
        assert t.decide(k * 1.0, Seen(None, None), pose_fresh=True, height_m=1.0) == Start.WAIT
    assert t.decide(0.0, Seen(heartbeat_age_s=5.0), pose_fresh=True, height_m=1.0) == Start.WAIT


def test_a_disarmed_vehicle_is_released_for_good() -> None:
    t = Takeover()
    assert t.decide(0.0, Seen(armed=False), pose_fresh=False, height_m=0.0) == Start.RELEASE
    assert t.decide(1.0, Seen(armed=True), pose_fresh=True, height_m=1.0) == Start.RELEASE


def test_flying_in_our_mode_is_adopted_once_the_pose_is_fresh() -> None:
    t = Takeover(pose_wait_s=2.0)
    assert t.decide(0.0, Seen(), pose_fresh=False, height_m=math.nan) == Start.WAIT
    assert t.decide(0.5, Seen(), pose_fresh=True, height_m=1.0) == Start.ADOPT
    assert t.done


def test_no_fresh_pose_in_time_is_a_fault_once_and_nothing_sent() -> None:
    t = Takeover(pose_wait_s=2.0)
    got = [t.decide(k * 0.5, Seen(), pose_fresh=False, height_m=1.0) for k in range(10)]
    assert got.count(Start.FAIL) == 1
    assert got[:4] == [Start.WAIT] * 4 and got[4] == Start.FAIL
    assert not t.done
    assert t.decide(6.0, Seen(), pose_fresh=True, height_m=1.0) == Start.ADOPT  # late, but ok


def test_armed_on_the_ground_is_disarmed() -> None:
    t = Takeover()
    on_ground = Seen(landed_state=1)
    assert t.decide(0.0, on_ground, pose_fresh=True, height_m=1.0) == Start.DISARM
    # Without a landed state, the height decides.
    assert Takeover().decide(0.0, Seen(landed_state=None), pose_fresh=True, height_m=0.03) == (
        Start.DISARM
    )
    assert Takeover().decide(0.0, Seen(landed_state=None), pose_fresh=True, height_m=0.5) == (
        Start.ADOPT
    )


def test_armed_in_another_mode_is_someone_elses() -> None:
    t = Takeover()
    other = Seen(in_attitude_mode=False)
    assert t.decide(0.0, other, pose_fresh=True, height_m=1.0) == Start.FOREIGN
    assert t.decide(1.0, other, pose_fresh=True, height_m=1.0) == Start.WAIT


def test_armed_watch_raises_after_the_grace_and_clears() -> None:
    w = ArmedWatch(grace_s=3.0)
    assert w.update(0.0, ours=True, vehicle=False, fresh=True) is None
    assert w.update(2.9, ours=True, vehicle=False, fresh=True) is None
    assert w.update(3.0, ours=True, vehicle=False, fresh=True) == "raise"
    assert w.update(4.0, ours=True, vehicle=False, fresh=True) is None
    assert w.active
    assert w.update(5.0, ours=True, vehicle=True, fresh=True) == "clear"
    assert not w.active
    # A stale heartbeat is the link's fault, not a mismatch.
    assert w.update(10.0, ours=False, vehicle=True, fresh=False) is None
    assert w.update(20.0, ours=False, vehicle=True, fresh=False) is None
    # A short disagreement (an arm in flight) is not a fault.
    assert w.update(30.0, ours=True, vehicle=False, fresh=True) is None
    assert w.update(31.0, ours=True, vehicle=True, fresh=True) is None
    assert w.update(40.0, ours=True, vehicle=False, fresh=True) is None


def _hover(z: float = 1.0, vz: float = 0.0) -> np.ndarray:
    est = np.zeros(12)
    est[2], est[5] = z, vz
    return est


def test_learner_learns_only_while_flying_clear_of_the_ground() -> None:
    dt = 1.0 / 120.0
    learner = HoverThrustLearner(0.5, dt=dt, gravity=9.8)
    # On the ground and spooling: 0.55 is sent, nothing moves, the vehicle is not in the air.
    for _ in range(240):
        learner.step(_hover(0.0), 0.55, flying=True, height_m=0.0, vehicle_in_air=False)
    assert learner.hover_throttle == 0.5
    # In the air, still, at 0.45: the truth is 0.45.
    notes = []
    for _ in range(600):
        note = learner.step(_hover(), 0.45, flying=True, height_m=1.0, vehicle_in_air=True)
        if note:
            notes.append(note)
    assert learner.hover_throttle == pytest.approx(0.45, abs=2e-3)
    assert any("learned in flight" in n for n in notes)
    # Motors off: nothing changes.
    before = learner.hover_throttle
    for _ in range(60):
        learner.step(_hover(), 0.0, flying=False, height_m=1.0, vehicle_in_air=True)
    assert learner.hover_throttle == before
    learner.restart(0.37)
    assert learner.hover_throttle == 0.37


def test_flying_in_its_own_loss_failsafe_is_taken_back() -> None:
    """PX4 left OFFBOARD for its offboard-loss Hold when the last controller stopped: that
    vehicle was ours; it is adopted and the mode asked for again (RECLAIM)."""
    t = Takeover(pose_wait_s=2.0)
    held = Seen(in_attitude_mode=False, in_loss_failsafe=True)
    assert t.decide(0.0, held, pose_fresh=False, height_m=1.0) == Start.WAIT
    assert t.decide(0.5, held, pose_fresh=True, height_m=1.0) == Start.RECLAIM
    assert t.done
    # On the ground in it (its Land finished, not yet disarmed): disarm, as any other.
    down = Seen(in_attitude_mode=False, in_loss_failsafe=True, landed_state=1)
    assert Takeover().decide(0.0, down, pose_fresh=True, height_m=0.0) == Start.DISARM
