"""``gcs bench ui``'s printout: every latency row's figures line up under their headings,
however long the row's label (one used to run into its figure)."""

from __future__ import annotations

from gcs.bench.ui import format_ui


def test_each_latency_figure_sits_under_its_heading() -> None:
    def lat(p50: float) -> dict[str, float]:
        return {"p50_ms": p50, "p99_ms": 2 * p50, "max_ms": 3 * p50, "n": 40}

    figures = {
        "seconds": 20, "render_hz": 15,
        "slider_to_applied_3d_paused": lat(117.9), "slider_to_applied_3d_live": lat(269.7),
        "click_to_shown_3d_paused": lat(253.1), "click_to_shown_3d_live": lat(539.95),
        "bus_to_applied": lat(1.75),
        "plot_refresh_hz_3d_paused": {"median": 14.9, "min": 14.9, "plots": 6, "browser_fps": 49},
        "plot_refresh_hz_3d_live": {"median": 7.6, "min": 7.6, "browser_fps": 8},
        "ui_rss_mb": {"start": 203, "end": 203, "max": 203},
        "ui_cpu_percent": 11.2, "ui_kbytes_per_s": 1, "ui_rss_growth_percent": 0.0,
    }  # fmt: skip
    lines = format_ui(figures).splitlines()
    header = lines[1]
    end_p50 = header.index("p50 ms") + len("p50 ms")
    rows = {line.split("  ")[1].strip(): line for line in lines[2:7]}
    assert rows["click→page shows, 3D live"][end_p50 - 6 : end_p50] == "539.95"
    for line in rows.values():
        assert line[end_p50 - 8 : end_p50].strip().replace(".", "").isdigit(), line
        assert line[end_p50 - 9] == " ", line  # a space between the label and its figure
