"""``gcs bench ui``: the browser ground station's latency, refresh rate, CPU and memory.

A controller (child process) flies the circle at 120 Hz; ``gcs ui`` runs as its own child
process; Debian's chromium (driven by Playwright) opens the page. Measured in one run:

- slider release in the browser → gain applied in the controller: the browser's own
  ``pointerup`` time against the ``stamp_ns`` of the controller's ``gains`` event (both
  read this machine's wall clock), beside the same change sent straight on the bus (the
  floor that Zenoh and the loop's tick boundary set);
- plot refresh: redraws of each uPlot canvas counted in the page (``clearRect`` calls);
- the UI process's CPU (utime + stime from /proc) and resident memory over the run.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

from gcs.bench._browser import CHROMIUM, CHROMIUM_FLAGS, dismiss_webgl_alert, wait_settled
from gcs.bench.bus import _ms, spawn_controller

__all__ = ["bench_ui", "format_ui"]

_COUNT_REDRAWS = """
(() => {
  // Keyed by the plot's title: the client may replace a plot's canvas while it lives.
  const counts = {};
  window.__redraws = () => counts;
  const clear = CanvasRenderingContext2D.prototype.clearRect;
  CanvasRenderingContext2D.prototype.clearRect = function (...a) {
    const plot = this.canvas.closest && this.canvas.closest('.uplot');
    const title = plot && plot.querySelector('.u-title');
    if (title) counts[title.textContent] = (counts[title.textContent] || 0) + 1;
    return clear.apply(this, a);
  };
  window.__raf = 0;
  (function tick() { window.__raf++; requestAnimationFrame(tick); })();
  window.__ups = [];
  document.addEventListener('pointerup', () =>
      window.__ups.push(performance.timeOrigin + performance.now()), true);
})();
"""


def _stats_ms(samples_ms: list[float]) -> dict[str, float]:
    return _ms([v / 1e3 for v in samples_ms])


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _written(pid: int) -> int:
    """Bytes the process has written to any descriptor (its sockets, here), from /proc."""
    for line in Path(f"/proc/{pid}/io").read_text().splitlines():
        if line.startswith("wchar:"):
            return int(line.split()[1])
    return 0


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class _Events:
    def __init__(self, session: Any, vehicle: str) -> None:
        from gcs.bus import keys
        from gcs.bus.messages import decode_event, decode_status

        self.lock = threading.Lock()
        self.gains: list[tuple[int, dict[str, Any], str | None]] = []
        self.revs: list[int] = []
        self.state: str | None = None
        self._decode_event, self._decode_status = decode_event, decode_status
        self.subs = [
            session.declare_subscriber(keys.events(vehicle), self._on_event),
            session.declare_subscriber(keys.status(vehicle), self._on_status),
        ]

    def _on_event(self, sample: Any) -> None:
        ev = self._decode_event(sample.payload)
        if ev.kind == "command" and ev.name == "gains" and ev.ok:
            with self.lock:
                self.gains.append((ev.stamp_ns, dict(ev.data.get("new", {})), ev.requester))
                self.revs.append(int(ev.data.get("gains_rev", -1)))

    def _on_status(self, sample: Any) -> None:
        self.state = self._decode_status(sample.payload).flight_state

    def wait_gain(self, value: float | None, after_ns: int, timeout: float = 3.0) -> int | None:
        """Stamp of the first lambda_x change applied after ``after_ns`` (to ``value``, or
        to anything when None: a click's value depends on the track's pixels)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                for stamp, new, _ in self.gains:
                    got = new.get("lambda_x")
                    matches = value is None or (got is not None and abs(got - value) < 1e-9)
                    if stamp >= after_ns and got is not None and matches:
                        return stamp
            time.sleep(0.002)
        return None


def _command(session: Any, vehicle: str, name: str, body: dict[str, Any]) -> None:
    from gcs.bus import keys
    from gcs.bus.messages import decode_reply

    replies = list(session.get(keys.cmd(vehicle, name), payload=json.dumps(body), timeout=5.0))
    reply = decode_reply(replies[0].ok.payload) if replies and replies[0].ok else None
    if reply is None or not reply.ok:
        raise RuntimeError(f"bench ui: {name} refused: {reply.error if reply else 'no reply'}")


def _wait(predicate: Any, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise RuntimeError(f"bench ui: timed out waiting for {what}")


def bench_ui(*, seconds: float = 30.0, releases: int = 40, render_hz: int = 40) -> dict[str, Any]:
    """Runs the stack and returns the figures (see the module docstring).

    Args:
        seconds: Length of the steady-state part, s.
        releases: Slider clicks per 3D setting.
        render_hz: The UI's redraw rate (``gcs ui --render-hz``), Hz.
    """
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise RuntimeError("bench ui: needs playwright (pip install playwright)") from None
    if not Path(CHROMIUM).exists():
        raise RuntimeError(f"bench ui: needs {CHROMIUM} (apt-get install -y chromium)")
    import zenoh

    from gcs.bus.session import default_config, free_tcp_port

    vehicle = "bench-ui"
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    controller = spawn_controller(vehicle, endpoint)
    port = free_tcp_port()
    repo = str(Path(__file__).resolve().parents[2])
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join(p for p in (repo, os.environ.get("PYTHONPATH")) if p)
    )
    ui = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "ui", "--port", str(port), "--connect", endpoint,
         "--render-hz", str(render_hz)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    session = zenoh.open(default_config(connect=[endpoint]))
    events = _Events(session, vehicle)
    out: dict[str, Any] = {"render_hz": render_hz}
    failure_shot = [""]
    try:
        _wait(lambda: events.state is not None, 60.0, "the controller")

        def page_up() -> bool:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=1):
                    return True
            except OSError:
                return False

        _wait(page_up, 30.0, "the UI's page")
        _command(session, vehicle, "trajectory", {"name": "circle", "params": {"laps": 1}})
        _command(session, vehicle, "arm", {})
        _command(session, vehicle, "takeoff", {"height": 1.0})
        _wait(lambda: events.state == "HOVER", 30.0, "HOVER")
        _command(session, vehicle, "start", {"repeat": True})  # the circle until the end
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM, args=CHROMIUM_FLAGS, headless=True
            )
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            page.add_init_script(_COUNT_REDRAWS)
            try:
                page.set_default_timeout(60_000)
                page.goto(f"http://127.0.0.1:{port}/")
                page.get_by_role("button", name="E-STOP").wait_for(timeout=90_000)
                dismiss_webgl_alert(page)
                wait_settled(page)
                _measure(page, session, vehicle, events, ui.pid, out, seconds, releases)
            except PlaywrightError:
                shot = Path(tempfile.gettempdir()) / "gcs-bench-ui-failure.png"
                with contextlib.suppress(PlaywrightError):
                    page.screenshot(path=str(shot))
                    failure_shot[0] = str(shot)
                raise
            finally:
                browser.close()
    except PlaywrightError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        where = f" (screenshot: {failure_shot[0]})" if failure_shot[0] else ""
        raise RuntimeError(
            f"bench ui: the page did not answer: {first}{where}; without a GPU (software "
            f"WebGL) try a lower --render-hz than {render_hz}"
        ) from None
    finally:
        for sub in events.subs:
            sub.undeclare()
        session.close()  # type: ignore[no-untyped-call]
        for proc in (ui, controller):
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return out


def _measure(
    page: Any,
    session: Any,
    vehicle: str,
    events: _Events,
    ui_pid: int,
    out: dict[str, Any],
    seconds: float,
    releases: int,
) -> None:
    out["bus_to_applied"] = _bus_latency(session, vehicle, events, releases)
    # With the 3D view paused (the browser left to the panels and plots), then
    # live; both in this run, because software WebGL makes the 3D view the cost.
    for rate in ("paused", "live"):
        key = "3d_" + rate
        out[f"plot_refresh_hz_{key}"] = _refresh(page, rate, min(10.0, seconds))
        applied, shown = _slider_latency(page, events, releases)
        out[f"slider_to_applied_{key}"] = applied
        out[f"click_to_shown_{key}"] = shown
    # Steady state with the browser attached: CPU, memory, bytes to the page.
    redraws0 = page.evaluate("window.__redraws()")
    cpu0, t0 = _cpu_s(ui_pid), time.monotonic()
    bytes0 = _written(ui_pid)
    rss = [_rss_mb(ui_pid)]
    end = t0 + seconds
    while time.monotonic() < end:
        time.sleep(min(5.0, max(0.0, end - time.monotonic())))
        rss.append(_rss_mb(ui_pid))
    wall = time.monotonic() - t0
    cpu = _cpu_s(ui_pid) - cpu0
    out["ui_kbytes_per_s"] = (_written(ui_pid) - bytes0) / wall / 1e3
    redraws = page.evaluate("window.__redraws()")
    rates = [(redraws[k] - redraws0.get(k, 0)) / wall for k in redraws]
    out["plot_refresh_hz_session"] = float(np.median(rates)) if rates else 0.0
    out["ui_cpu_percent"] = 100.0 * cpu / wall
    out["ui_rss_mb"] = {"start": rss[0], "end": rss[-1], "max": max(rss)}
    out["ui_rss_growth_percent"] = 100.0 * (rss[-1] - rss[0]) / rss[0]
    out["seconds"] = wall


def _refresh(page: Any, rate: str, seconds: float) -> dict[str, float]:
    page.get_by_role("tab", name="View").first.click()
    page.get_by_label("3D view updates", exact=True).first.click()
    page.get_by_role("option", name=rate, exact=True).first.click()
    time.sleep(1.0)
    r0, t0 = page.evaluate("window.__redraws()"), time.monotonic()
    f0 = page.evaluate("window.__raf")
    time.sleep(seconds)
    r1, wall = page.evaluate("window.__redraws()"), time.monotonic() - t0
    f1 = page.evaluate("window.__raf")
    rates = [(r1[k] - r0.get(k, 0)) / wall for k in r1]
    return {
        "plots": len(rates),
        "min": float(min(rates)) if rates else 0.0,
        "median": float(np.median(rates)) if rates else 0.0,
        "browser_fps": (f1 - f0) / wall,
    }


def _slider_latency(
    page: Any, events: _Events, releases: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Per click on the λx track: release → applied in the controller, and release → the
    page showing the new revision (what the operator sees)."""
    page.get_by_role("tab", name="Gains").first.click()
    wait_settled(page)
    label = page.locator("label", has_text="λx").first
    track = page.locator(f"[id='{label.get_attribute('for')}']")
    track.scroll_into_view_if_needed()  # below the fold of a 1280x720 page
    wait_settled(page)
    box = track.bounding_box()
    samples: list[float] = []
    shown: list[float] = []
    for i in range(releases):
        fraction = 0.08 + 0.03 * (i % 2) + 0.002 * i  # a new value every time, near Table I
        before = time.time_ns()
        page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
        stamp = events.wait_gain(None, before)
        ups = page.evaluate("window.__ups")
        if stamp is not None and ups:
            samples.append(stamp / 1e6 - ups[-1])
            with events.lock:
                rev = events.revs[-1]
            seen = _wait_shown(page, rev, 10.0)
            if seen is not None:
                shown.append(seen - ups[-1])
        time.sleep(0.15)  # past the panel's 50 ms throttle: each release is sent alone
    return _stats_ms(samples), _stats_ms(shown)


# Checked once per frame the page draws: what a person sees changes only with a frame.
_SHOWN_JS = """(rev) => {
  const want = "(rev " + rev + ",";
  for (const el of document.querySelectorAll("p"))
    if (el.textContent.includes(want)) return performance.timeOrigin + performance.now();
  return false;
}"""


def _wait_shown(page: Any, rev: int, timeout: float) -> float | None:
    """When the page first showed gains revision ``rev`` (epoch ms), or None."""
    from playwright.sync_api import Error as PlaywrightError

    try:
        handle = page.wait_for_function(_SHOWN_JS, arg=rev, polling="raf", timeout=timeout * 1e3)
    except PlaywrightError:
        return None
    return float(handle.json_value())


def _bus_latency(session: Any, vehicle: str, events: _Events, n: int) -> dict[str, float]:
    samples: list[float] = []
    for i in range(n):
        value = round(2.0 + 0.01 * (i % 7) + 0.1, 2)
        t0 = time.time_ns()
        _command(session, vehicle, "gains", {"gains": {"lambda_x": value}})
        stamp = events.wait_gain(value, t0)
        if stamp is not None:
            samples.append((stamp - t0) / 1e6)
        time.sleep(0.05)
    return _stats_ms(samples)


def format_ui(f: dict[str, Any]) -> str:
    s, b = f["slider_to_applied_3d_paused"], f["bus_to_applied"]
    sl = f["slider_to_applied_3d_live"]
    cs, cl = f["click_to_shown_3d_paused"], f["click_to_shown_3d_live"]
    r, m = f["plot_refresh_hz_3d_live"], f["ui_rss_mb"]
    p = f["plot_refresh_hz_3d_paused"]

    def row(label: str, d: dict[str, Any], tail: str = "") -> str:
        # One label column wide enough for the longest, so no figure runs into its label.
        return (
            f"  {label:<27}{d.get('p50_ms', 0):8.2f} {d.get('p99_ms', 0):8.2f}"
            f" {d.get('max_ms', 0):8.2f}   ({d['n']}){tail}"
        )

    return "\n".join(
        [
            f"gcs bench ui ({f['seconds']:.0f} s, one browser, telemetry at 120 Hz, page redrawn"
            f" at {f['render_hz']} Hz)",
            f"  {'':<27}{'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}   (n)",
            row("slider→applied, 3D off", s, "   target p99 <= 50"),
            row("slider→applied, 3D live", sl),
            row("click→page shows, 3D off", cs),
            row("click→page shows, 3D live", cl),
            row("bus command→applied", b, "   the floor"),
            f"  plot refresh, 3D paused {p['median']:.1f} Hz median, {p['min']:.1f} Hz slowest of"
            f" {p['plots']} plots (browser {p['browser_fps']:.0f} fps)   target >= 30",
            f"  plot refresh, 3D live   {r['median']:.1f} Hz median, {r['min']:.1f} Hz slowest"
            f" (browser {r['browser_fps']:.0f} fps; software WebGL here)",
            f"  UI process CPU          {f['ui_cpu_percent']:.1f} % of one core   target <= 15",
            f"  UI process sends        {f['ui_kbytes_per_s']:.0f} kB/s (the page's websocket,"
            " 3D live; viser's socket lives in a worker, out of the page's sight)",
            f"  UI resident memory      {m['start']:.0f} → {m['end']:.0f} MB (max {m['max']:.0f},"
            f" {f['ui_rss_growth_percent']:+.1f} %)   target <= 300, flat",
        ]
    )
