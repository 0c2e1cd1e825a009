"""Lecture-hall mode (``--present`` and the View tab's toggle) and the tuning view, on a
real ground station (viser server and Zenoh session on loopback, no browser)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from gcs.bus.session import default_config, free_tcp_port, open_session
from gcs.ui._page import set_value
from gcs.ui.app import PRESENT_CSS, GroundStation, UiConfig
from gcs.ui.tuning import SHOW_ALL


@pytest.fixture
def station(tmp_path: Path) -> Iterator[GroundStation]:
    session = open_session(default_config(listen=[f"tcp/127.0.0.1:{free_tcp_port()}"]))
    gs = GroundStation(
        session,
        config=UiConfig(port=free_tcp_port(), preset_dir=tmp_path, present=True),
    )
    try:
        yield gs
    finally:
        gs.close()
        session.close()


def test_present_starts_large_with_the_tuning_view_and_no_gizmos(station: GroundStation) -> None:
    assert station.present_style.content == PRESENT_CSS
    assert station.editor.gizmos_hidden
    assert station.editor.source.value == "waypoints"
    assert all(not g.visible for g in station.editor._gizmos)
    assert station.tune.axis == "x" and not station.plots.visible
    assert station.tune.plots["x"].visible and station.tune.folders["x"].visible


def test_the_toggle_turns_it_off_and_on_again(station: GroundStation) -> None:
    set_value(station.present, False)
    station.apply_present()
    assert station.present_style.content == ""
    assert all(g.visible for g in station.editor._gizmos)  # the waypoints source shows them
    assert station.tune.axis is None and station.tune.show.value == SHOW_ALL
    assert station.plots.visible and not station.tune.plots["x"].visible
    set_value(station.present, True)
    station.apply_present()
    assert station.present_style.content == PRESENT_CSS and station.editor.gizmos_hidden


def test_each_axis_of_the_tuning_view_mirrors_its_own_gains(station: GroundStation) -> None:
    for axis in ("x", "y", "z", "psi"):
        set_value(station.tune.show, f"tune {'ψ' if axis == 'psi' else axis}")
        station.tune.apply()
        assert station.tune.axis == axis
        shown = [a for a, f in station.tune.folders.items() if f.visible]
        assert shown == [axis]
    mirrored = {name for m in station.gains.mirrors for name in m}
    assert mirrored == {f"{k}_{a}" for k in ("lambda", "sigma") for a in ("x", "y", "z", "psi")} | {
        "epsilon"
    }
    # The controller's status moves every copy of a gain.
    station.gains.sync({"lambda_y": 4.5})
    assert station.gains.sliders["lambda_y"].value == 4.5
    assert [m["lambda_y"].value for m in station.gains.mirrors if "lambda_y" in m] == [4.5]
