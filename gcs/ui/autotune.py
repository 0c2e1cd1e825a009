"""*Autotune* in the Gains tab: ``gcs tune auto`` run as a child process, with its progress
on the page; the gains it finds are staged, so the predictor shows them before they fly.

It runs as its own process (a pool of all cores) so that the UI's threads keep serving
the page; it is the same command a person runs, so its figures repeat with ``gcs sim``.
"""

from __future__ import annotations

import html
import json
import re
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Final

from gcs.ui._staging import StagingHooks
from gcs.ui.gains import format_preset

__all__ = ["TUNABLE_LAWS", "TUNABLE_SCENARIOS", "AutotuneView", "autotune_command"]

TUNABLE_SCENARIOS: Final = ("hover", "step", "circle", "helix", "figure8", "fig7")
"""The trajectories `gcs tune auto` flies (as `gcs sim NAME` does, with its defaults)."""
TUNABLE_LAWS: Final = ("smc", "smc-i")
"""The laws `gcs tune auto --controller` tunes."""
_PROGRESS = re.compile(r"progress: (\d+) of (\d+) generations, (\d+) runs")


def autotune_command(
    *, scenario: str, robust: float, maxiter: int, popsize: int, gains_file: Path,
    model_file: Path | None, controller: str = "smc",
) -> list[str]:  # fmt: skip
    """The ``gcs tune auto`` command line the page runs."""
    argv = [
        sys.executable, "-m", "gcs.cli", "tune", "auto", "--scenario", scenario,
        "--controller", controller,
        "--robust", f"{robust:g}", "--seeds", "1", "--maxiter", str(maxiter),
        "--popsize", str(popsize), "--gains", str(gains_file), "--progress", "--json",
    ]  # fmt: skip
    if model_file is not None:
        argv += ["--model", str(model_file)]
    return argv


class AutotuneView:
    """The Autotune folder: robustness, budget, *Autotune*, progress and the result.

    Args:
        gui: Where to build (the Gains tab).
        hooks: The page's context, staging, model and notifications.
    """

    def __init__(self, gui: Any, *, hooks: StagingHooks) -> None:
        self.hooks = hooks
        self._proc: subprocess.Popen[str] | None = None
        self._lock = threading.Lock()
        self.finished = 0  # runs finished (tests wait on it)
        self.result: dict[str, Any] | None = None
        with gui.add_folder("Autotune", expand_by_default=False):
            self.robust = gui.add_slider(
                "Robust ±", min=0.0, max=0.5, step=0.05, initial_value=0.2,
                hint="eq 13's roll and pitch terms scaled by 1 ± this: the worst case counts",
            )  # fmt: skip
            self.maxiter = gui.add_slider(
                "Generations", min=1, max=30, step=1, initial_value=4,
                hint="differential evolution's generations (the budget)",
            )  # fmt: skip
            self.popsize = gui.add_slider("Population", min=1, max=10, step=1, initial_value=3)
            self.run = gui.add_button("Autotune")
            self.run.on_click(lambda e: self._start(e.client))
            self.cancel = gui.add_button("Cancel autotune", disabled=True)
            self.cancel.on_click(lambda e: self.stop())
            self.output = gui.add_html("")

    def stop(self) -> None:
        with self._lock:
            proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()

    def _start(self, client: Any) -> None:
        ctx = self.hooks.context()
        if isinstance(ctx, str):
            self.hooks.notify(client, ctx.replace("landscape", "autotune"), False)
            return
        trajectory, controller, flying = ctx
        name = getattr(trajectory, "name", "")
        if name not in TUNABLE_SCENARIOS:
            self.hooks.notify(
                client,
                "autotune: the page tunes the built-in scenarios "
                f"({', '.join(TUNABLE_SCENARIOS)}); this trajectory is "
                f"{name or 'waypoints'}: run gcs tune auto",
                False,
            )
            return
        if controller != "smc":
            self.hooks.notify(
                client, f"autotune: tunes the smc law's gains; {controller} is flying", False
            )
            return
        with self._lock:
            if self._proc is not None:
                self.hooks.notify(client, "autotune: one is running already", False)
                return
            folder = Path(tempfile.mkdtemp(prefix="gcs-autotune-"))
            gains_file = folder / "base.toml"
            gains_file.write_text(format_preset(flying), encoding="utf-8")
            model_file = None
            if self.hooks.model is not None:
                model_file = folder / "model.toml"
                model_file.write_text(self.hooks.model.to_toml(), encoding="utf-8")
            argv = autotune_command(
                scenario=name, robust=float(self.robust.value), maxiter=int(self.maxiter.value),
                popsize=int(self.popsize.value), gains_file=gains_file, model_file=model_file,
                controller=controller,
            )  # fmt: skip
            self._proc = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
        self.run.disabled = True
        self.cancel.disabled = False
        self.output.content = self._box(f"autotune: starting on gcs sim {html.escape(name)}…")
        threading.Thread(
            target=self._follow, args=(self._proc, client, name), name="gcs-ui-autotune",
            daemon=True,
        ).start()  # fmt: skip

    def _follow(self, proc: subprocess.Popen[str], client: Any, name: str) -> None:
        assert proc.stderr is not None and proc.stdout is not None
        errors: list[str] = []
        for line in proc.stderr:
            found = _PROGRESS.search(line)
            if found:
                done, total, runs = (int(v) for v in found.groups())
                bar = round(20 * done / total)
                self.output.content = self._box(
                    f"<span style='font-family:monospace' data-testid='autotune-progress'>"
                    f"[{'#' * bar}{'.' * (20 - bar)}]</span> generation {done} of {total}, "
                    f"{runs} runs of gcs sim {html.escape(name)}"
                )
            elif line.strip():
                errors.append(line.strip())
        out = proc.stdout.read()
        code = proc.wait()
        with self._lock:
            self._proc = None
        self.run.disabled = False
        self.cancel.disabled = True
        try:
            if code != 0:
                why = errors[-1] if errors else f"exit status {code}"
                self.output.content = self._box(f"autotune stopped: {html.escape(why)}")
                self.hooks.notify(client, f"autotune stopped: {why}", False)
                return
            result = json.loads(out)
            gains = {k: float(v) for k, v in result["gains"].items()}
        except (ValueError, KeyError, TypeError):
            self.output.content = self._box("autotune: its output could not be read")
            return
        finally:
            self.finished += 1
        self.result = result
        n, w = result["nominal"], result["worst"]
        listed = ", ".join(f"{k} {v:.3g}" for k, v in gains.items())
        self.output.content = self._box(
            f"<div data-testid='autotune-result'><b>Autotuned</b> on gcs sim {html.escape(name)} "
            f"in {result['evaluations']} runs, {result['wall_seconds']:.1f} s: {listed}.<br>"
            f"nominal RMSE x/y {n['rmse_x_mm']:.2f} / {n['rmse_y_mm']:.2f} mm, chatter "
            f"{n['chatter_deg_per_tick']:.2f} °/tick; worst {w['rmse_x_mm']:.2f} / "
            f"{w['rmse_y_mm']:.2f} mm. Staged: see the prediction above, then Apply.</div>"
        )
        self.hooks.stage(gains, client)

    @staticmethod
    def _box(text: str) -> str:
        return f"<div style='padding:0 0.75em;font-size:0.8em'>{text}</div>"
