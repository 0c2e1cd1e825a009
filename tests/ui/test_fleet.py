"""The overlay plot of every vehicle's tracking error and the colours it shares with the
3D view's tags (a real viser server on loopback, no browser)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import viser

from gcs.bus.session import free_tcp_port
from gcs.ui._buffer import COL, COLUMNS
from gcs.ui.fleet import FLEET_COLOURS, POINTS, FleetPlot, tracking_error_mm


def _rows(seconds: float, error: tuple[float, float, float], t0: float = 0.0) -> np.ndarray:
    n = int(seconds * 120)
    rows = np.zeros((n, len(COLUMNS)))
    rows[:, COL["t"]] = t0 + np.arange(n) / 120.0
    rows[:, COL["xd"]], rows[:, COL["zd"]] = 0.5, 1.0
    rows[:, COL["x"]] = 0.5 + error[0]
    rows[:, COL["y"]] = error[1]
    rows[:, COL["z"]] = 1.0 + error[2]
    return rows


def test_tracking_error_is_the_distance_in_mm_and_nan_before_the_rows() -> None:
    rows = _rows(5.0, (0.003, 0.004, 0.0))  # a 3-4-5 triangle: 5 mm
    ago = np.array([-10.0, -4.0, -1.0, 0.0])
    err = tracking_error_mm(rows, ago)
    assert np.isnan(err[0])  # 10 s back: before the first row
    np.testing.assert_allclose(err[1:], 5.0, rtol=1e-9)
    assert np.isnan(tracking_error_mm(rows[:1], ago)).all()


@pytest.fixture
def plot() -> Iterator[FleetPlot]:
    server = viser.ViserServer(host="127.0.0.1", port=free_tcp_port(), verbose=False)
    try:
        yield FleetPlot(server.gui, container=server.gui.add_folder("Every vehicle"))
    finally:
        server.stop()


def test_shown_only_with_two_vehicles_each_in_its_own_lasting_colour(plot: FleetPlot) -> None:
    assert plot.update({"qd2": _rows(3.0, (0.01, 0, 0))}) is False
    assert not plot.handle.visible
    assert plot.update({"qd2": _rows(3.0, (0.01, 0, 0)), "qd3": _rows(3.0, (0, 0.02, 0))})
    assert plot.handle.visible
    labels = [s["label"] for s in plot.handle.series]
    assert labels == ["s ago", "qd2", "qd3"]
    data = plot.handle.data
    assert len(data) == 3 and all(len(a) == POINTS for a in data)
    np.testing.assert_allclose(data[1][-1], 10.0)
    np.testing.assert_allclose(data[2][-1], 20.0)
    # A vehicle that appears later, whatever its name, takes the next colour: none moves.
    before = {v: plot.colour_of(v) for v in ("qd2", "qd3")}
    plot.update({v: _rows(3.0, (0, 0, 0.001)) for v in ("qd1", "qd2", "qd3")})
    assert {v: plot.colour_of(v) for v in ("qd2", "qd3")} == before
    assert plot.colour_of("qd1") == FLEET_COLOURS[2]
    # Made again (three series now) in its folder, not wherever the caller's thread builds.
    assert plot.handle._impl.parent_container_id == plot._container._impl.uuid
    strokes = {s["label"]: s["stroke"] for s in plot.handle.series[1:4]}
    assert strokes["qd1"] == "#{:02x}{:02x}{:02x}".format(*FLEET_COLOURS[2])
