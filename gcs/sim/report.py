"""Printing and saving flown runs: the readable table, CSV and the plot."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from gcs.core import palette
from gcs.sim.runner import SimResult

__all__ = ["compare_table", "summary_table", "write_csv", "write_plot"]


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}" if math.isfinite(v) else str(v)
    return str(v)


def summary_table(summary: dict[str, Any]) -> str:
    """A readable report of one run's summary."""
    s = summary
    settings = s.get("settings", {})
    lines = [
        f"scenario {s['scenario']}: {settings.get('controller', '?')} on the "
        f"{settings.get('plant', '?')} plant, {_fmt(s['sim_seconds'], 1)} s simulated in "
        f"{_fmt(s['wall_seconds'], 3)} s "
        f"({_fmt(s['sim_seconds'] / max(s['wall_seconds'], 1e-9), 0)}x real time)",
        f"metrics from {100 * settings.get('eval_from', 0.2):.0f} % of the run:",
        f"  RMSE x / y / z        {_fmt(s['rmse_mm']['x'])} / {_fmt(s['rmse_mm']['y'])} / "
        f"{_fmt(s['rmse_mm']['z'])} mm",
        f"  yaw RMSE              {_fmt(s['yaw_rmse_deg'], 3)} deg",
        f"  max position error    {_fmt(s['max_error_mm'])} mm",
        f"  max tilt command      {_fmt(s['max_tilt_cmd_deg'])} deg",
        f"  chatter (mean |dθd|)  {_fmt(s['chatter_deg_per_tick'], 4)} deg/tick",
    ]
    if "rise_time_s" in s:
        r, st = s["rise_time_s"], s["settle_time_s"]
        lines.append(f"  rise time x / y       {_fmt(r['x'])} / {_fmt(r['y'])} s")
        lines.append(f"  settle time x / y     {_fmt(st['x'])} / {_fmt(st['y'])} s (2 %)")
    if s.get("guarded_ticks"):
        lines.append(f"  guarded ticks         {s['guarded_ticks']} (non-finite command replaced)")
    return "\n".join(lines)


def compare_table(rows: list[dict[str, Any]]) -> str:
    """The ``gcs sim compare`` table, one line per (case, controller)."""
    header = (
        f"{'case':<18} {'controller':<12} {'RMSE x':>7} {'RMSE y':>7} {'RMSE z':>7} "
        f"{'max err':>8} {'chatter':>8} {'recovery':>8}  paper"
    )
    units = f"{'':<18} {'':<12} {'mm':>7} {'mm':>7} {'mm':>7} {'mm':>8} {'°/tick':>8} {'s':>8}"
    out = [header, units, "-" * len(header)]
    for r in rows:
        m = r["rmse_mm"]
        rec = r.get("recovery_s")
        recovery = (
            ""
            if rec is None and "gust" not in r["case"]
            else ("never" if rec is None else f"{rec:.2f}")
        )
        out.append(
            f"{r['case']:<18} {r['controller']:<12} {m['x']:7.2f} {m['y']:7.2f} {m['z']:7.2f} "
            f"{r['max_error_mm']:8.2f} {r['chatter_deg_per_tick']:8.3f} {recovery:>8}  "
            f"{r['paper']}"
        )
    return "\n".join(out)


COLUMNS = (
    "t",
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "phi",
    "theta",
    "psi",
    "phi_dot",
    "theta_dot",
    "psi_dot",
    "x_d",
    "y_d",
    "z_d",
    "vx_d",
    "vy_d",
    "vz_d",
    "ax_d",
    "ay_d",
    "az_d",
    "psi_d",
    "psi_dot_d",
    "psi_ddot_d",
    "cmd_phi",
    "cmd_theta",
    "cmd_yaw_rate",
    "cmd_thrust_n",
    "cmd_yaw_torque",
    "s_x",
    "s_y",
    "s_z",
    "s_psi",
)


def csv_text(result: SimResult) -> str:
    """Every tick as CSV (SI units, radians), one column per quantity."""
    table = np.column_stack(
        [result.t, result.truth, result.reference, result.command, result.diagnostics[:, 0:4]]
    )
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(np.round(table, 9).tolist())
    return buf.getvalue()


def write_csv(result: SimResult, path: Path) -> None:
    """Writes :func:`csv_text` to ``path``."""
    path.write_text(csv_text(result), encoding="utf-8")


def write_plot(result: SimResult, path: Path) -> None:
    """Saves position against reference, sliding variables and commands as a PNG."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ValueError("--plot needs matplotlib: pip install 'smc-gcs[plot]'") from None
    t = result.t
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    for i, axis in enumerate("xy"):
        axes[i].plot(t, result.reference[:, i], color=palette.REFERENCE, lw=1.2, label=f"{axis}_d")
        axes[i].plot(t, result.truth[:, i], color=palette.MEASURED, lw=0.9, label=axis)
        axes[i].set_ylabel(f"{axis} [m]")
        axes[i].legend(loc="upper right", fontsize=8)
    for i, axis in enumerate("xyz"):
        error_mm = 1e3 * (result.truth[:, i] - result.reference[:, i])
        axes[2].plot(
            t, error_mm, color=palette.axis_colour(axis), lw=0.8, label=f"{axis} − {axis}_d"
        )
    axes[2].set_ylabel("error [mm]")
    axes[2].legend(loc="upper right", fontsize=8, ncol=3)
    for k, axis in enumerate(("x", "y", "z", "psi")):
        axes[3].plot(
            t, result.diagnostics[:, k], color=palette.axis_colour(axis), lw=0.8, label=f"s_{axis}"
        )
    axes[3].set_ylabel("s")
    axes[3].legend(loc="upper right", fontsize=8, ncol=4)
    axes[4].plot(t, np.degrees(result.command[:, 0]), color=palette.COMMAND[0], lw=0.8, label="φd")
    axes[4].plot(t, np.degrees(result.command[:, 1]), color=palette.COMMAND[1], lw=0.8, label="θd")
    axes[4].set_ylabel("command [deg]")
    axes[4].set_xlabel("t [s]")
    axes[4].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{result.scenario.name}: {result.scenario.settings()['controller']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
