"""The ground station in a real browser (Debian chromium, Playwright) against a real
controller over loopback Zenoh. Screenshots go to ``test-output/ui/`` for people to look at.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.core.smc import SlidingModeGains

from .harness import fly_to_hover
from .ui_harness import (
    CHROMIUM,
    CHROMIUM_FLAGS,
    UiStack,
    browser,
    nonblank,
    open_page,
    overflowing,
    save,
    slider_number_box,
    slider_root,
    wait_until,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[UiStack]:
    # A 4 s horizon, not the product's 10: the predict test waits for it to fly.
    s = UiStack(tmp_path_factory.mktemp("ui"), predict_horizon_s=4.0)
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope="module")
def chrome() -> Iterator[Any]:
    with browser() as b:
        yield b


@pytest.fixture
def page(chrome: Any, stack: UiStack) -> Iterator[Any]:
    p = open_page(chrome, stack.url)
    try:
        yield p
    finally:
        p.close()


def _tab(page: Any, name: str) -> None:
    page.get_by_role("tab", name=name).first.click()


def _choose(page: Any, label: str, option: str) -> None:
    page.get_by_label(label, exact=True).first.click()
    page.get_by_role("option", name=option, exact=True).first.click()


def _choose_shown(page: Any, label: str, option: str) -> None:
    """:func:`_choose` on the one control of that label that is shown (another tab or a
    hidden folder may hold one of the same name)."""
    shown = [c for c in page.get_by_label(label, exact=True).all() if c.is_visible()]
    assert shown, f"no visible control labelled {label!r}"
    shown[0].click()
    page.get_by_role("option", name=option, exact=True).first.click()


def _ground(stack: UiStack) -> None:
    """Back to DISARMED on the ground, whatever the last test left."""
    state = stack.state()
    if state not in ("DISARMED", None):
        stack.probe.ok("estop")
        stack.probe.ok("disarm")
    wait_until(lambda: stack.state() == "DISARMED", 10.0, "DISARMED")
    stack.probe.command("reset")


def test_page_renders_the_scene(page: Any, stack: UiStack) -> None:
    wait_until(lambda: page.locator("canvas").count() > 0, 10.0, "the 3D canvas")
    time.sleep(2.0)  # a few frames of the scene, plots and panels
    shot = save(page, "01-overview")
    assert nonblank(shot) > 0.15, "the page looks blank"
    assert page.get_by_text("Flight state").count() >= 1
    status = page.get_by_test_id("status")
    assert stack.vehicle in status.inner_text()
    # Buttons that do not fit DISARMED are disabled; E-STOP never is.
    assert page.get_by_role("button", name="Takeoff").is_disabled()
    assert page.get_by_role("button", name="Arm…").is_enabled()
    assert page.get_by_role("button", name="E-STOP").is_enabled()
    # Chromium here has no GPU: the page offers to pause the 3D view, and says where.
    if page.evaluate("!!window.__gcsSoftwareWebgl"):
        hint = page.get_by_test_id("software-webgl-hint")
        assert hint.is_visible() and "3D view updates" in hint.inner_text()


def test_moving_lambda_x_slider_changes_the_controller(
    calm: None, page: Any, stack: UiStack
) -> None:
    _tab(page, "Gains")
    before = stack.probe.latest_status()
    assert before is not None
    track = slider_root(page, "λx")
    track.scroll_into_view_if_needed()  # below the fold of a 1280x720 page
    box = track.bounding_box()
    assert box is not None
    # A real drag: press on the thumb's side of the track, move slowly, release at 40 %
    # (at software WebGL's few frames/s, a fast drag's moves arrive as one).
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.10 * box["width"], y)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(box["x"] + (0.10 + 0.03 * k) * box["width"], y, steps=2)
        time.sleep(0.08)
    page.mouse.up()
    lo, hi = 0.1, 20.0
    expected = lo + 0.40 * (hi - lo)

    def changed() -> Any:
        st = stack.probe.latest_status()
        return st if st and abs(st.gains["lambda_x"] - before.gains["lambda_x"]) > 0.5 else None

    # The value is committed on release; at software WebGL's 3-5 frames/s the drag's last
    # steps and the release take a few frames to leave the page.
    st = wait_until(changed, 15.0, "lambda_x to change in the controller's status")
    assert st.gains["lambda_x"] == pytest.approx(expected, abs=0.6)
    assert st.gains_rev > before.gains_rev
    events = [e for e in stack.probe.snapshot_events() if e.kind == "command" and e.name == "gains"]
    assert events and events[-1].requester == "ui-test" and events[-1].ok
    wait_until(
        lambda: "applied" in page.get_by_text(re.compile("applied λx")).first.inner_text(),
        5.0,
        "the ack",
    )
    save(page, "02-gains-applied")
    # Back to Table I through the panel's own reset.
    page.get_by_role("button", name="Table I").click()
    wait_until(
        lambda: (s := stack.probe.latest_status()) and s.gains["lambda_x"] == pytest.approx(2.0),
        5.0,
        "reset to Table I",
    )


def test_out_of_range_values_are_refused_with_a_reason(page: Any, stack: UiStack) -> None:
    _tab(page, "Trajectory")
    plan_before = stack.station.editor.history.plan
    pos = page.get_by_text("Position (m)").first.locator("xpath=ancestor::div[2]").locator("input")
    x_box = pos.first
    x_box.fill("10")
    x_box.press("Enter")
    wait_until(lambda: page.get_by_text("outside the geofence").count() > 0, 5.0, "the refusal")
    assert stack.station.editor.history.plan == plan_before
    save(page, "03-refused-outside-fence")


def _camera(stack: UiStack, page: Any) -> Any:
    """Puts the browser's camera where :func:`_project` assumes it, and waits until the
    browser itself reports it there and has drawn a frame from it."""
    clients = list(stack.station.server.get_clients().values())
    assert clients
    cam = clients[-1].camera
    target = np.array([0.5, -3.0, 2.6])
    reported: list[np.ndarray] = []
    if np.allclose(cam.position, target, atol=1e-3):  # already there: no message, no report
        reported.append(np.array(cam.position, dtype=float))
    cam.on_update(lambda c: reported.append(np.array(c.position, dtype=float)))
    cam.up = (0.0, 0.0, 1.0)
    cam.position = tuple(target)
    cam.look_at = (0.5, 0.5, 1.0)
    wait_until(
        lambda: any(np.allclose(p, target, atol=1e-3) for p in reported[-5:]),
        10.0,
        "the browser to report the camera",
    )
    page.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    return cam


def _project(cam: Any, point: np.ndarray, box: dict[str, float]) -> tuple[float, float]:
    pos = np.array(cam.position, dtype=float)
    forward = np.array(cam.look_at, dtype=float) - pos
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = point - pos
    z = d @ forward
    f = 1.0 / math.tan(cam.fov / 2.0)
    aspect = box["width"] / box["height"]
    ndc_x = (d @ right) * f / (z * aspect)
    ndc_y = (d @ up) * f / z
    return (box["x"] + (ndc_x + 1) / 2 * box["width"], box["y"] + (1 - ndc_y) / 2 * box["height"])


def test_dragging_a_waypoint_changes_the_uploaded_trajectory(page: Any, stack: UiStack) -> None:
    _ground(stack)
    _tab(page, "Trajectory")
    _choose(page, "Source", "waypoints")
    editor = stack.station.editor
    start = editor.history.plan
    cam = _camera(stack, page)
    canvas = page.locator("canvas").first.bounding_box()
    assert canvas is not None
    p1 = np.array(start.points[1])
    # Grab the gizmo's z arrow part-way up and pull it upward on screen.
    grab = _project(cam, p1 + np.array([0.0, 0.0, 0.2]), canvas)
    page.mouse.move(*grab)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(grab[0], grab[1] - 6 * k)
        time.sleep(0.03)
    page.mouse.up()
    moved = wait_until(
        lambda: (
            editor.history.plan.points[1][2] > start.points[1][2] + 0.05 and editor.history.plan
        ),
        5.0,
        "waypoint 1 to rise",
    )
    save(page, "04-waypoint-dragged")
    assert moved.points[0] == start.points[0] and moved.points[2] == start.points[2]
    editor.last_result = ""
    page.get_by_role("button", name="Upload to vehicle").click()
    said = wait_until(lambda: editor.last_result, 10.0, "the upload's answer")
    assert "accepted the waypoints trajectory" in said, said
    st = wait_until(
        lambda: (
            (s := stack.probe.latest_status())
            and s.trajectory
            and s.trajectory.name == "waypoints"
            and s
        ),
        5.0,
        "the controller to report the waypoint trajectory",
    )
    assert st.trajectory.duration == pytest.approx(moved.duration)
    events = [e for e in stack.probe.snapshot_events() if e.name == "trajectory" and e.ok]
    assert events and events[-1].requester == "ui-test"
    # Undo puts the waypoint back where it was.
    page.get_by_role("button", name="Undo").click()
    wait_until(lambda: editor.history.plan == start, 5.0, "undo")


def test_arm_takeoff_start_follows_the_circle_then_estop(page: Any, stack: UiStack) -> None:
    _ground(stack)
    _tab(page, "Trajectory")
    _choose(page, "Source", "circle")
    page.get_by_role("button", name="Upload to vehicle").click()
    wait_until(
        lambda: (
            (s := stack.probe.latest_status()) and s.trajectory and s.trajectory.name == "circle"
        ),
        5.0,
        "the circle to load",
    )
    page.get_by_role("button", name="Arm…").click()
    page.get_by_role("button", name="Arm now").click()
    wait_until(lambda: stack.state() == "ARMED", 5.0, "ARMED")
    wait_until(
        lambda: page.get_by_role("button", name="Takeoff").is_enabled(), 5.0, "Takeoff enabled"
    )
    page.get_by_role("button", name="Takeoff").click()
    wait_until(lambda: stack.state() == "HOVER", 20.0, "HOVER after takeoff")
    wait_until(
        lambda: page.get_by_role("button", name="Start trajectory").is_enabled(),
        5.0,
        "Start enabled",
    )
    page.get_by_role("button", name="Start trajectory").click()
    wait_until(lambda: stack.state() == "TRACKING", 5.0, "TRACKING")
    # After the approach leg the vehicle follows the 0.5 m circle about (0, 0, 1).
    seq0 = stack.probe.snapshot_telemetry()[-1][1].seq
    time.sleep(9.0)
    tel = [t for _, t in stack.probe.snapshot_telemetry() if t.seq > seq0 + 600]
    assert len(tel) > 300
    radius = np.array([math.hypot(t.state.pos[0], t.state.pos[1]) for t in tel])
    heights = np.array([t.state.pos[2] for t in tel])
    angles = np.unwrap([math.atan2(t.state.pos[1], t.state.pos[0]) for t in tel])
    assert np.all(np.abs(radius - 0.5) < 0.06), (radius.min(), radius.max())
    assert np.all(np.abs(heights - 1.0) < 0.05)
    assert abs(angles[-1] - angles[0]) > 1.0  # going round, not hovering
    save(page, "05-flying-circle")

    # The RMSE panel shows what the telemetry gives.
    page.get_by_role("button", name="E-STOP").click()
    wait_until(lambda: stack.state() == "ESTOP", 2.0, "ESTOP at once")
    estop_t = next(e.t for e in reversed(stack.probe.snapshot_events()) if e.name == "ESTOP")
    time.sleep(0.6)
    after = [t for _, t in stack.probe.snapshot_telemetry() if t.t > estop_t + 0.1]
    assert after and all(t.cmd.thrust_n == 0.0 for t in after)
    save(page, "06-estop")
    _check_rmse_panel(page, stack)


def _check_rmse_panel(page: Any, stack: UiStack) -> None:
    _tab(page, "RMSE")
    row = page.get_by_test_id("rmse-since-start")
    wait_until(lambda: row.count() > 0, 5.0, "the RMSE row")
    cells = [c.strip() for c in row.locator("td").all_inner_texts()]
    shown = [float(v) for v in cells[1:5]]
    n = int(cells[5])
    assert n > 300
    tracker = stack.station.rmse.tracker
    first_t, last_t = tracker.started_t, tracker.last_t
    assert first_t is not None and last_t is not None
    # The panel counted the TRACKING samples it received from the start of the circle to
    # the E-STOP. The probe is another subscriber: on a loaded machine Zenoh may drop a
    # sample for one and not the other, so the probe's samples are taken by time (the
    # same span), and the two RMSEs agree to 2 %, not to the sample.
    last = [
        t
        for _, t in stack.probe.snapshot_telemetry()
        if t.flight_state == "TRACKING" and first_t <= t.t <= last_t
    ]
    assert abs(len(last) - n) <= 0.02 * n + 2, (len(last), n)
    err = np.array([[a - b for a, b in zip(t.state.pos, t.ref.pos, strict=True)] for t in last])
    rmse = np.sqrt((err**2).mean(axis=0)) * 1e3
    assert shown[0:3] == pytest.approx(rmse, rel=0.02, abs=0.011)
    yaw = np.degrees(
        [(t.state.rpy[2] - t.ref.yaw + math.pi) % (2 * math.pi) - math.pi for t in last]
    )
    assert shown[3] == pytest.approx(math.sqrt(float(np.mean(yaw**2))), rel=0.02, abs=0.011)
    # The whole table, sample counts included, fits inside the panel.
    table = page.get_by_test_id("rmse").bounding_box()
    button = page.get_by_role("button", name="Reset RMSE").bounding_box()
    assert table is not None and button is not None
    assert table["x"] + table["width"] <= button["x"] + button["width"] + 1.0, (table, button)
    save(page, "06b-rmse")


def test_two_browsers_see_the_same_vehicle_and_changes(chrome: Any, stack: UiStack) -> None:
    # Two software-rendered pages on two shared cores can starve the clicks; the 3D view is
    # not what this test is about (the View tab's control, as an operator would use it).
    stack.station.scene_rate.value = "paused"
    # Two browsers, as two people would have: a headless page behind another in the same
    # browser draws nothing and can hold a click for ever.
    other = chrome.browser_type.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
    try:
        a = open_page(chrome, stack.url, width=1200, height=800)
        b = open_page(other, stack.url, width=1200, height=800)
        for p in (a, b):  # two software-rendered pages share the two cores
            p.set_default_timeout(60_000)
        try:
            _tab(b, "Gains")
            _tab(a, "Gains")
            box = slider_number_box(a, "σx")
            box.fill("0.7")
            box.press("Enter")
            wait_until(
                lambda: (
                    (s := stack.probe.latest_status()) and s.gains["sigma_x"] == pytest.approx(0.7)
                ),
                10.0,
                "σx = 0.7 in the controller",
            )
            thumb_b = slider_root(b, "σx").get_by_role("slider")
            wait_until(
                lambda: thumb_b.get_attribute("aria-valuenow") == "0.7", 10.0, "the other browser"
            )
            assert stack.feed().status.flight_state in b.get_by_test_id("status").inner_text()
            save(b, "07-second-browser")
        finally:
            a.close()
            b.close()
            stack.station.scene_rate.value = "live"
            stack.probe.command("gains", {"gains": {"sigma_x": 0.5}})
    finally:
        other.close()


def test_typed_gains_are_refused_out_of_range_and_applied_in_range(
    page: Any, stack: UiStack
) -> None:
    _tab(page, "Gains")
    before = stack.probe.latest_status()
    assert before is not None
    # A viser text box's <label> names no input: find the input beside it.
    label = page.locator("label", has_text="Type gains").first
    typed = label.locator("xpath=ancestor::div[2]").locator("input").first
    send = page.get_by_role("button", name="Send typed")
    try:
        typed.fill("λx=50")
        send.click()
        refusal = re.compile(r"λx \(lambda_x\) must be in \[0\.1, 20\], got 50")
        wait_until(lambda: page.get_by_text(refusal).count() > 0, 5.0, "the refusal")
        save(page, "09-typed-gain-refused")
        time.sleep(0.3)  # nothing may reach the controller
        st = stack.probe.latest_status()
        assert st is not None and st.gains_rev == before.gains_rev
        typed.fill("λx=2.75, σz: 0.35")
        send.click()
        wait_until(
            lambda: (
                (s := stack.probe.latest_status())
                and s.gains["lambda_x"] == pytest.approx(2.75)
                and s.gains["sigma_z"] == pytest.approx(0.35)
            ),
            5.0,
            "the typed gains in the controller",
        )
        thumb = slider_root(page, "λx").get_by_role("slider")
        wait_until(lambda: thumb.get_attribute("aria-valuenow") == "2.75", 5.0, "the slider")
    finally:
        table = SlidingModeGains()
        stack.probe.command(
            "gains", {"gains": {"lambda_x": table.lambda_x, "sigma_z": table.sigma_z}}
        )


def test_an_unreadable_upload_is_refused(page: Any, stack: UiStack, tmp_path: Path) -> None:
    _tab(page, "Trajectory")
    _choose(page, "Source", "waypoints")
    page.get_by_text("Import / export").first.click()
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"t,x,y\n0,zero,1\n\xff\xfe")
    before = stack.station.editor.history.plan
    page.locator("input[type='file']").first.set_input_files(str(bad))
    wait_until(
        lambda: page.get_by_text(re.compile(r"import 'bad\.csv'")).count() > 0, 5.0, "the refusal"
    )
    assert stack.station.editor.history.plan == before
    save(page, "08-bad-upload")


def test_shift_click_in_the_scene_adds_a_waypoint(page: Any, stack: UiStack) -> None:
    _tab(page, "Trajectory")
    _choose(page, "Source", "waypoints")
    editor = stack.station.editor
    before = editor.history.plan
    cam = _camera(stack, page)
    canvas = page.locator("canvas").first.bounding_box()
    assert canvas is not None
    z = before.points[-1][2]
    target = np.array([-0.5, 0.0, z])
    x, y = _project(cam, target, canvas)
    page.keyboard.down("Shift")
    page.mouse.click(x, y)
    page.keyboard.up("Shift")
    plan = wait_until(
        lambda: editor.history.plan.count == before.count + 1 and editor.history.plan,
        5.0,
        "a waypoint added by shift-click",
    )
    assert plan.points[-1] == pytest.approx(tuple(target), abs=0.1)
    page.get_by_role("button", name="Undo").click()
    wait_until(lambda: editor.history.plan == before, 5.0, "undo of the click")


@pytest.fixture
def calm(stack: UiStack) -> Iterator[None]:
    """The 3D view paused: these tests are about fields, and software WebGL on a loaded
    2-core machine can hold a keystroke for seconds."""
    stack.station.scene_rate.value = "paused"
    try:
        yield
    finally:
        stack.station.scene_rate.value = "live"


def _gain_commands(stack: UiStack) -> list[Any]:
    return [e for e in stack.probe.snapshot_events() if e.kind == "command" and e.name == "gains"]


def _settle_new(stack: UiStack, before: int, what: str) -> list[Any]:
    """The gains commands after the first ``before``, once one came and 0.6 s passed with
    no other (so a second, wrong one would be seen)."""
    wait_until(lambda: len(_gain_commands(stack)) > before, 5.0, what)
    time.sleep(0.6)
    return _gain_commands(stack)[before:]


def test_a_value_typed_key_by_key_is_sent_once_and_exactly(
    calm: None, page: Any, stack: UiStack
) -> None:
    _tab(page, "Gains")
    for label, name, typed in (("λx", "lambda_x", "15"), ("ε", "epsilon", "0.002")):
        before = len(_gain_commands(stack))
        box = slider_number_box(page, label)
        box.click()
        box.press("Control+a")
        box.press_sequentially(typed, delay=90)  # a person's pace, one key at a time
        time.sleep(0.4)
        assert len(_gain_commands(stack)) == before, "a keystroke was sent before Enter"
        box.press("Enter")
        new = _settle_new(stack, before, f"the {label} command")
        assert [(e.ok, e.data["new"]) for e in new] == [(True, {name: float(typed)})]
        st = wait_until(
            lambda n=name, v=float(typed): (
                (s := stack.probe.latest_status()) and s.gains[n] == v and s
            ),
            5.0,
            f"{label} = {typed} in the status",
        )
        assert st.gains[name] == float(typed)
        # Blur after Enter commits nothing more: the value is already the flying one.
        page.get_by_role("tab", name="Gains").first.click()
        time.sleep(0.5)
        assert len(_gain_commands(stack)) == before + 1
        # The box shows what the controller acknowledged.
        assert float(box.input_value()) == float(typed)
    # Out of range, left by clicking elsewhere (blur): refused with the range, not clamped.
    before = len(_gain_commands(stack))
    box = slider_number_box(page, "λx")
    box.click()
    box.press("Control+a")
    box.press_sequentially("25", delay=90)
    page.get_by_text("Type gains").first.click()
    wait_until(
        lambda: (
            page.get_by_text(re.compile(r"λx \(lambda_x\) must be in \[0\.1, 20\], got 25")).count()
            > 0
        ),
        5.0,
        "the one-line refusal",
    )
    time.sleep(0.5)
    assert len(_gain_commands(stack)) == before, "an out-of-range value reached the controller"
    wait_until(lambda: float(box.input_value()) == 15.0, 5.0, "the box back at the flying 15")
    save(page, "11-typed-gain-exact")
    stack.probe.ok("gains", {"gains": {"lambda_x": 2.0, "epsilon": 0.5}})


def test_one_slider_drag_is_one_gain_revision(calm: None, page: Any, stack: UiStack) -> None:
    _tab(page, "Gains")
    before = len(_gain_commands(stack))
    rev = stack.probe.latest_status().gains_rev  # type: ignore[union-attr]
    slider_root(page, "λy").scroll_into_view_if_needed()
    box = slider_root(page, "λy").bounding_box()
    assert box is not None
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.10 * box["width"], y)
    page.mouse.down()
    for k in range(12):  # a slow drag: 12 steps over about a second
        page.mouse.move(box["x"] + (0.12 + 0.02 * k) * box["width"], y, steps=2)
        time.sleep(0.08)
    page.mouse.up()
    new = _settle_new(stack, before, "the drag's one command")
    assert len(new) == 1, [e.data for e in new]
    st = stack.probe.latest_status()
    assert st is not None and st.gains_rev == rev + 1
    stack.probe.ok("gains", {"gains": {"lambda_y": 2.0}})


def test_a_typed_waypoint_coordinate_is_applied_once(calm: None, page: Any, stack: UiStack) -> None:
    _tab(page, "Trajectory")
    editor = stack.station.editor
    depth = len(editor.history._undo)
    # The box edits the selected waypoint: the tests before may have left any selected.
    i = int(editor.selected.value)
    pos = page.get_by_text("Position (m)").first.locator("xpath=ancestor::div[2]").locator("input")
    z_box = pos.nth(2)
    z_box.click()
    z_box.press("Control+a")
    z_box.press_sequentially("1.75", delay=90)
    time.sleep(0.4)
    assert editor.history.plan.points[i][2] != pytest.approx(1.75), "applied per keystroke"
    z_box.press("Enter")
    wait_until(
        lambda: editor.history.plan.points[i][2] == pytest.approx(1.75), 5.0, "z = 1.75 applied"
    )
    time.sleep(0.5)
    assert len(editor.history._undo) == depth + 1, "one edit, one undo step"


def test_the_tuning_view_puts_one_axis_gains_rmse_and_plots_together(
    calm: None, page: Any, stack: UiStack
) -> None:
    _choose(page, "Show", "tune x")
    try:
        line = page.get_by_test_id("tune-line")
        wait_until(lambda: "RMSE x (mm)" in line.inner_text(), 30.0, "the tuning view's RMSE")
        titles = page.locator(".u-title").all_inner_texts()
        assert "x / xd (m)" in titles and "sliding variable s_x" in titles, titles
        assert "thrust u1 (N)" not in titles  # the six-plot column is hidden, not sent
        # At 1280x720 the λx box, the RMSE line and both plots are in view together.
        box = page.locator("label", has_text="λx").filter(visible=True).first
        box_input = page.locator(f"[id='{box.get_attribute('for')}']").locator(
            "xpath=..").locator("input[inputmode='decimal']")  # fmt: skip
        for el in (box_input, line, page.locator(".uplot").filter(visible=True).last):
            r = el.bounding_box()
            assert r is not None and 0 <= r["y"] and r["y"] + r["height"] <= 720, r
        save(page, "12-tuning-view")
        before = len(_gain_commands(stack))
        box_input.click()
        box_input.press("Control+a")
        box_input.press_sequentially("3.25", delay=60)
        box_input.press("Enter")
        new = _settle_new(stack, before, "the λx command from the tuning view")
        assert [(e.ok, e.data["new"]) for e in new] == [(True, {"lambda_x": 3.25})]
        # The Gains tab's own slider follows what is flying.
        wait_until(
            lambda: stack.station.gains.sliders["lambda_x"].value == 3.25, 10.0, "the Gains slider"
        )
    finally:
        _choose(page, "Show", "all plots")
        stack.probe.ok("gains", {"gains": {"lambda_x": 2.0}})


def test_nothing_is_cut_off_at_laptop_and_projector_widths(
    calm: None, chrome: Any, stack: UiStack
) -> None:
    """Every tab of a page in flight (status, RMSE rows, events filled), at 1280, 1366, 1536
    and 1920 px: one page, resized (a fresh page a width took 45-100 s here)."""
    if stack.state() != "TRACKING":
        _ground(stack)
        fly_to_hover(stack.probe)
        stack.probe.ok("trajectory", {"name": "circle", "params": {"laps": 1}})
        stack.probe.ok("start", {"repeat": True})
        wait_until(lambda: stack.state() == "TRACKING", 10.0, "TRACKING")
    page = open_page(chrome, stack.url, width=1280, height=720)
    try:
        wait_until(lambda: "overruns" in page.get_by_test_id("status").inner_text(), 20.0, "status")
        # The check sees a cut line (a box too narrow for its text, as the 1536 px status
        # panel's "overruns" was before).
        page.evaluate(
            "() => { const d = document.createElement('div'); d.id = 'gcs-cut-probe';"
            " d.style.cssText = 'width:40px;overflow:hidden;white-space:nowrap';"
            " d.textContent = 'a line much wider than forty pixels';"
            " document.body.appendChild(d); }"
        )
        assert any("a line much wider" in c for c in overflowing(page))
        page.evaluate("() => document.getElementById('gcs-cut-probe').remove()")
        found: dict[str, list[str]] = {}
        for width, height in ((1280, 720), (1366, 768), (1536, 864), (1920, 1080)):
            page.set_viewport_size({"width": width, "height": height})
            for tab in ("RMSE", "Gains", "Trajectory", "Lessons"):
                # A DOM click: Playwright's own waits for two still frames of a page that
                # draws in software (SwiftShader) and that cost seconds a click.
                page.evaluate(
                    "(name) => [...document.querySelectorAll('[role=tab]')]"
                    ".find((t) => t.innerText.trim() === name).click()",
                    tab,
                )
                time.sleep(0.6)
                if cut := overflowing(page):
                    found[f"{width}px {tab}"] = cut
            if width == 1536:  # the width the overflow was reported at (4-10 s a shot)
                save(page, f"13-width-{width}")
        assert not found, found
    finally:
        page.close()


def test_a_notification_never_covers_the_safety_panel(page: Any, stack: UiStack) -> None:
    """At 1280 px viser's top-left notifications overlapped the floating Safety panel."""
    for client in stack.station.server.get_clients().values():
        stack.station.notify(client, "a result line, as after every command", True)
    toast = page.locator(".mantine-Notification-root").first
    toast.wait_for()
    estop = page.get_by_role("button", name="E-STOP").first
    panel = estop.locator("xpath=ancestor::*[contains(@class, 'mantine-Paper-root')][1]")
    a = toast.bounding_box()
    b = panel.bounding_box() if panel.count() else estop.bounding_box()
    assert a is not None and b is not None
    apart = (
        a["x"] + a["width"] <= b["x"]
        or b["x"] + b["width"] <= a["x"]
        or a["y"] + a["height"] <= b["y"]
        or b["y"] + b["height"] <= a["y"]
    )
    save(page, "14-notification-clear-of-safety")
    assert apart, (a, b)


def test_staged_gains_are_predicted_as_ghosts_then_flown_against_the_prediction(
    page: Any, stack: UiStack
) -> None:
    """Stage λx while the circle flies: the page shows both predicted paths and their
    figures, nothing reaches the controller until Apply, then "predicted / flew"."""
    fly_to_hover(stack.probe)
    station = stack.station
    # The UI too sees the hover, so that it takes what follows for a new run.
    wait_until(lambda: station._last_state.get(stack.vehicle) == "HOVER", 10.0, "HOVER in the UI")
    stack.probe.ok("trajectory", {"name": "circle", "params": {"laps": 20}})
    stack.probe.ok("start")
    wait_until(lambda: stack.state() == "TRACKING", 5.0, "TRACKING")
    # Past the approach leg: the UI has seen this run begin (it forgets the last run's start
    # when it sees TRACKING), then the circle's start (its status says so at 2 Hz).
    wait_until(lambda: station._last_state.get(stack.vehicle) == "TRACKING", 10.0, "TRACKING")
    wait_until(lambda: stack.vehicle in station._lap_origin, 20.0, "the circle begun in the UI")
    time.sleep(0.5)
    before = stack.probe.latest_status()
    assert before is not None
    view = stack.station.predict_view
    shown0 = view.shown
    try:
        _tab(page, "Gains")
        _choose_shown(page, "Mode", "apply")
        box = slider_number_box(page, "λx")
        box.fill("5")
        box.press("Enter")
        wait_until(
            lambda: view.shown > shown0,
            10.0,
            lambda: f"a prediction drawn (error {view.last_error!r}, note {view.html.content!r})",
        )
        table = page.get_by_test_id("predict")
        wait_until(lambda: "staged" in table.inner_text(), 5.0, "the predicted figures")
        text = table.inner_text()
        assert "flying" in text and "from the live state" in text
        last = view.last
        assert last is not None and last.request.staged == {"lambda_x": 5.0}
        assert last.request.start.t > 0.0  # from where the vehicle is on the circle
        staged_row = page.get_by_test_id("predict-staged").locator("td").all_inner_texts()
        predicted_x = last.runs["staged"].figures()["rmse_x_mm"]
        assert float(staged_row[1]) == pytest.approx(predicted_x, abs=0.051)
        flying_x = last.runs["flying"].figures()["rmse_x_mm"]
        assert predicted_x != pytest.approx(flying_x, rel=1e-6)  # the gains made a difference
        # Both ghosts are in the scene, and nothing reached the controller.
        assert set(view._ghosts) == {"flying", "staged"}
        st = stack.probe.latest_status()
        assert st is not None and st.gains_rev == before.gains_rev
        table.scroll_into_view_if_needed()
        save(page, "20-predicted-ghosts")
        page.get_by_role("button", name="Apply staged").dispatch_event("click")
        wait_until(
            lambda: (s := stack.probe.latest_status()) and s.gains["lambda_x"] == 5.0,
            5.0,
            "λx applied",
        )
        _tab(page, "RMSE")
        promise = page.get_by_test_id("predicted-flew")
        wait_until(lambda: promise.count() > 0, 5.0, "the predicted / flew line")
        wait_until(lambda: "so far" not in promise.inner_text(), 15.0, "the horizon flown")
        words = promise.inner_text()
        found = re.search(r"predicted ([\d.]+) / ([\d.]+) mm, flew ([\d.]+) / ([\d.]+)", words)
        assert found is not None, words
        px, py, fx, fy = (float(v) for v in found.groups())
        # "predicted" is the prediction made at Apply, from the moment the gains flew.
        made = stack.station.predict_view._promise
        assert made is not None and made.request.staged == {"lambda_x": 5.0}
        promised = made.runs["staged"].figures()
        assert (px, py) == (round(promised["rmse_x_mm"], 1), round(promised["rmse_y_mm"], 1))
        # "flew" is what the telemetry says flew in the horizon after it, as another
        # subscriber sees it (which may miss a sample the UI got, or the reverse). How close
        # the two are is gcs bench predict's figure (within 10 % on a quiet machine): here the
        # software-drawn page takes a core, and a starved loop tracks worse than any model.
        t0 = made.request.start_row_t
        flown = [
            t for _, t in stack.probe.snapshot_telemetry()
            if t0 < t.t <= t0 + 4.0 and t.flight_state == "TRACKING"
        ]  # fmt: skip
        assert len(flown) > 300
        err = np.array(
            [[a - b for a, b in zip(t.state.pos, t.ref.pos, strict=True)] for t in flown]
        )
        rmse = np.sqrt((err**2).mean(axis=0)) * 1e3
        assert fx == pytest.approx(rmse[0], rel=0.03, abs=0.15), (words, rmse)
        assert fy == pytest.approx(rmse[1], rel=0.03, abs=0.15), (words, rmse)
        save(page, "21-predicted-flew")
    finally:
        _tab(page, "Gains")
        _choose_shown(page, "Mode", "live")
        stack.probe.command("gains", {"gains": {"lambda_x": SlidingModeGains().lambda_x}})
        stack.probe.command("hold")


def test_the_gain_landscape_is_flown_and_a_cell_staged_for_the_predictor(
    page: Any, stack: UiStack
) -> None:
    """Fly a landscape of the loaded circle, stage its best cell: the predictor previews it
    and nothing is sent until Apply."""
    _ground(stack)
    stack.probe.ok("trajectory", {"name": "circle", "params": {"laps": 2}})
    wait_until(lambda: stack.ui_trajectory() is not None, 10.0, "the circle in the UI")
    before = stack.probe.latest_status()
    assert before is not None
    land_view = stack.station.landscape
    view = stack.station.predict_view
    flown0, shown0 = land_view.flown, view.shown
    try:
        _tab(page, "Gains")
        page.get_by_text("Landscape", exact=True).first.click()
        page.get_by_role("button", name="Fly landscape").dispatch_event("click")
        wait_until(lambda: land_view.flown > flown0, 60.0, "the landscape flown")
        heatmap = page.get_by_test_id("landscape")
        wait_until(lambda: heatmap.count() > 0, 10.0, "the heatmap on the page")
        assert heatmap.locator("td").count() == 64
        land = land_view.landscape
        assert land is not None
        best = land.best()
        assert (
            best is not None
            and "○" in page.get_by_test_id(f"cell-{best[0]}-{best[1]}").inner_text()
        )
        heatmap.scroll_into_view_if_needed()
        save(page, "22-gain-landscape")
        page.get_by_role("button", name="Stage this cell").dispatch_event("click")  # the best
        wait_until(lambda: view.shown > shown0, 15.0, "the staged cell predicted")
        last = view.last
        assert last is not None
        i, j = best
        assert last.request.staged == {"lambda_x": land.xs[j], "sigma_x": land.ys[i]}
        wait_until(
            lambda: "staged" in page.get_by_test_id("predict").inner_text(), 5.0, "the figures"
        )
        time.sleep(0.3)
        st = stack.probe.latest_status()
        assert st is not None and st.gains_rev == before.gains_rev  # staged, not sent
    finally:
        page.get_by_role("button", name="Discard staged").dispatch_event("click")
        _choose_shown(page, "Mode", "live")


def test_autotune_runs_with_progress_and_stages_its_gains(page: Any, stack: UiStack) -> None:
    """The smallest budget: `gcs tune auto` runs as a child, the page shows its progress
    and result, and the gains it found are staged and predicted, not sent."""
    _ground(stack)
    stack.probe.ok("trajectory", {"name": "circle", "params": {"laps": 2}})
    wait_until(
        lambda: getattr(stack.ui_trajectory(), "laps", None) == 2, 10.0, "the circle in the UI"
    )
    before = stack.probe.latest_status()
    assert before is not None
    tune, view = stack.station.autotune, stack.station.predict_view
    finished0, shown0 = tune.finished, view.shown
    try:
        _tab(page, "Gains")
        page.get_by_text("Autotune", exact=True).first.click()
        for label in ("Generations", "Population"):
            box = slider_number_box(page, label)
            box.fill("1")
            box.press("Enter")
        wait_until(
            lambda: int(tune.maxiter.value) == 1 and int(tune.popsize.value) == 1, 5.0, "budget"
        )
        page.get_by_role("button", name="Autotune", exact=True).dispatch_event("click")
        wait_until(lambda: tune.finished > finished0, 120.0, "autotune to finish")
        result = page.get_by_test_id("autotune-result")
        wait_until(lambda: result.count() > 0, 10.0, "the result on the page")
        assert tune.result is not None
        gains = tune.result["gains"]
        assert set(gains) == {"lambda_x", "lambda_y", "sigma_x", "sigma_y", "epsilon"}
        wait_until(lambda: view.shown > shown0, 15.0, "the tuned gains predicted")
        last = view.last
        assert last is not None and last.request.staged == pytest.approx(gains)
        result.scroll_into_view_if_needed()
        save(page, "23-autotune")
        st = stack.probe.latest_status()
        assert st is not None and st.gains_rev == before.gains_rev  # staged, not sent
    finally:
        page.get_by_role("button", name="Discard staged").dispatch_event("click")
        _choose_shown(page, "Mode", "live")


def test_a_law_chosen_on_the_ground_is_predicted_beside_the_one_flying(
    page: Any, stack: UiStack
) -> None:
    _ground(stack)
    stack.probe.ok("trajectory", {"name": "circle", "params": {"laps": 2}})
    wait_until(lambda: stack.ui_trajectory() is not None, 10.0, "the circle in the UI")
    view = stack.station.predict_view
    shown0 = view.shown
    try:
        _tab(page, "Gains")
        _choose_shown(page, "Controller", "stsmc")
        wait_until(lambda: view.shown > shown0, 15.0, "the chosen law predicted")
        table = page.get_by_test_id("predict")
        wait_until(lambda: "(stsmc)" in table.inner_text(), 5.0, "the law in the table")
        assert "(smc)" in table.inner_text()
        last = view.last
        assert last is not None and last.request.staged_controller == "stsmc"
        st = stack.probe.latest_status()
        assert st is not None and st.controller == "smc"  # chosen, not switched
    finally:
        _choose_shown(page, "Controller", "smc")
