"""Each lesson's claim, checked in the simulator (what the page says the student will see)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.controller.flight import Flight, FlightLimits
from gcs.lessons import LESSONS, check_lesson, get_lesson
from gcs.plugins import discover

ASSETS = Path(__file__).resolve().parents[2] / "web_assets" / "lessons"


@pytest.mark.slow  # each flies its lesson's variants whole, in the simulator
@pytest.mark.parametrize("name", list(LESSONS))
def test_the_lesson_s_claim_holds_in_simulation(name: str) -> None:
    finding = check_lesson(name)
    assert finding.holds, finding.measured


def test_chatter_rises_as_epsilon_falls() -> None:
    m = check_lesson("chattering").measured
    chatter = [m[f"chatter_deg_per_tick_eps_{e}"] for e in ("0.5", "0.2", "0.1", "0.05")]
    assert chatter == sorted(chatter)
    assert m["chatter_deg_per_tick_eps_0.001"] > 3 * m["chatter_deg_per_tick_eps_0.5"]


def test_the_wind_offset_is_the_boundary_layer_s() -> None:
    m = check_lesson("wind").measured
    assert m["offset_x_mm_eps_0.5"] == pytest.approx(m["predicted_mm_eps_0.5"], rel=0.02)
    assert 130.0 < m["offset_x_mm_eps_0.5"] < 160.0  # "about 144 mm", as the page says


def test_beyond_the_boundary_layer_removes_the_wind_offset() -> None:
    m = check_lesson("beyond").measured
    assert 130.0 < m["offset_x_mm_smc"] < 160.0  # the boundary layer's offset, as in `wind`
    assert abs(m["offset_x_mm_smc-i"]) < 5.0 and abs(m["offset_x_mm_stsmc"]) < 5.0
    assert m["chatter_deg_per_tick_smc-i"] <= 1.0 and m["chatter_deg_per_tick_stsmc"] <= 1.0
    lesson = get_lesson("beyond")
    assert [v.controller for v in lesson.vehicles] == ["smc", "smc-i", "stsmc"]
    assert all(v.wind == (0.2, 0.0, 0.0) for v in lesson.vehicles)


@pytest.mark.parametrize("name", list(LESSONS))
def test_every_lesson_has_its_page_and_a_trajectory_the_vehicle_knows(name: str) -> None:
    lesson = get_lesson(name)
    page = ASSETS / lesson.page
    assert page.is_file(), page
    text = page.read_text(encoding="utf-8")
    assert "What you should see" in text
    for line in text.splitlines():
        if line.startswith("![") and "](" in line:
            picture = line.split("](", 1)[1].rstrip(")")
            assert (ASSETS / picture).is_file(), picture
    registry = discover(entry_points=False)
    traj = registry.make_trajectory(lesson.trajectory["name"], **lesson.trajectory["params"])
    assert traj.duration > 60.0  # long enough to watch
    Flight(FlightLimits()).check_trajectory(traj)  # and one the controller accepts


def test_an_unknown_lesson_names_the_lessons_there_are() -> None:
    with pytest.raises(ValueError, match="lesson must be one of surface, chattering"):
        get_lesson("nope")


def test_each_lesson_vehicle_wants_its_own_controller_unless_started_with_another() -> None:
    from gcs.ui.lessons import lesson_controller

    versus = get_lesson("smc-vs-pid")
    assert [lesson_controller(versus, i, None) for i in (0, 1)] == ["smc", "pid"]
    # `gcs demo --lesson NAME --controller pd` replaces the lesson's SMC, not its PID.
    assert [lesson_controller(versus, i, "pd") for i in (0, 1)] == ["pd", "pid"]
    assert lesson_controller(get_lesson("chattering"), 0, None) == "smc"
    assert lesson_controller(get_lesson("chattering"), 5, None) == "smc"  # extra vehicles
