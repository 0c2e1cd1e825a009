"""The lessons' pictures, drawn from the simulator: ``python -m gcs.lessons.figures DIR``.

Needs matplotlib (the ``plot`` extra). The committed PNGs in web_assets/lessons/ came from
this module, so a page's picture and its checked claim show the same model.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from gcs.core.estimator import MocapNoise
from gcs.core.smc import SlidingModeGains
from gcs.core.trajectories import Circle, Hover, Step
from gcs.sim.runner import Scenario, SimResult, simulate

__all__ = ["write_figures"]


def _fly(**kwargs: Any) -> SimResult:
    return simulate(Scenario(name="lesson", **kwargs))


def write_figures(folder: Path) -> list[Path]:
    """Draws every lesson's picture into ``folder``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    out: list[Path] = []

    def save(fig: Any, name: str) -> None:
        fig.tight_layout()
        path = folder / name
        # 200 dpi: sharp when opened full size on a projector (the panel scales it down).
        fig.savefig(path, dpi=200)
        plt.close(fig)
        out.append(path)

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for lam in (0.5, 1.0, 2.0, 4.0):
        r = _fly(
            trajectory=Step(offset=(0.5, 0.0, 0.0), duration=10.0),
            gains=SlidingModeGains(lambda_x=lam),
        )
        ax.plot(r.t, 1e3 * (r.truth[:, 0] - r.reference[:, 0]), label=f"λx = {lam:g}")
    ax.set(
        xlabel="time (s)", ylabel="x error (mm)", title="Step of 0.5 m: λ sets the slide to zero"
    )
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, "surface.png")

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for eps in (0.5, 0.001):
        r = _fly(trajectory=Hover(duration=4.0), gains=SlidingModeGains(epsilon=eps))
        ax.plot(r.t, np.degrees(r.command[:, 1]), label=f"ε = {eps:g}", lw=0.8)
    ax.set(
        xlabel="time (s)",
        ylabel="commanded pitch θd (deg)",
        title="Hover: chattering with a small ε (Fig 6)",
    )
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, "chattering.png")

    fig, axes = plt.subplots(1, 2, figsize=(7, 3.2), sharey=True)
    circle = Circle(center=(0.0, 0.0, 1.0), laps=1)
    for ax, plant in zip(axes, ("autopilot", "full"), strict=True):
        r = _fly(trajectory=circle, plant=plant)
        for i, axis in enumerate("xy"):
            ax.plot(r.t, 1e3 * (r.truth[:, i] - r.reference[:, i]), label=f"{axis} error")
        ax.set(xlabel="time (s)", title=f"{plant} plant")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("error (mm)")
    axes[0].legend()
    save(fig, "mismatch.png")

    fig, ax = plt.subplots(figsize=(6, 3.2))
    quiet = MocapNoise(position_mm=0.0, angle_mrad=0.0)
    for eps in (0.5, 0.1):
        r = _fly(
            trajectory=Hover(duration=15.0),
            wind=(0.2, 0.0, 0.0),
            gains=SlidingModeGains(epsilon=eps),
            mocap=quiet,
        )
        ax.plot(r.t, 1e3 * (r.truth[:, 0] - r.reference[:, 0]), label=f"ε = {eps:g}")
    ax.set(xlabel="time (s)", ylabel="x error (mm)", title="Wind 0.2 N along x: the steady offset")
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, "wind.png")

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for controller in ("smc", "smc-i", "stsmc"):
        r = _fly(trajectory=Hover(duration=15.0), wind=(0.2, 0.0, 0.0), controller=controller,
                 mocap=quiet)  # fmt: skip
        ax.plot(r.t, 1e3 * (r.truth[:, 0] - r.reference[:, 0]), label=controller)
    ax.set(xlabel="time (s)", ylabel="x error (mm)", title="Wind 0.2 N along x, three laws")
    ax.legend()
    ax.grid(alpha=0.3)
    save(fig, "beyond.png")

    fig, ax = plt.subplots(figsize=(4.2, 4.2))
    for controller in ("smc", "pid"):
        r = _fly(trajectory=circle, controller=controller)
        e = r.truth[:, 0:2] - r.reference[:, 0:2]
        # The error magnified ten times around the reference, so the two are told apart.
        p = r.reference[:, 0:2] + 10.0 * e
        ax.plot(p[:, 0], p[:, 1], label=f"{controller} (error × 10)")
    ax.plot(r.reference[:, 0], r.reference[:, 1], "k--", lw=0.8, label="reference")
    ax.set(xlabel="x (m)", ylabel="y (m)", title="The same circle", aspect="equal")
    ax.legend(fontsize=8)
    save(fig, "smc-vs-pid.png")
    return out


if __name__ == "__main__":
    for written in write_figures(Path(sys.argv[1] if len(sys.argv) > 1 else "web_assets/lessons")):
        print(written)
