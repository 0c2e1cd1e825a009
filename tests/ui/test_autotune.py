"""The page's autotune runs the documented command, whose progress lines it reads."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from gcs.ui.autotune import _PROGRESS, autotune_command
from gcs.ui.gains import format_preset


def test_the_page_runs_gcs_tune_auto_and_reads_its_progress(tmp_path: Path) -> None:
    base = tmp_path / "base.toml"
    base.write_text(format_preset({"lambda_z": 9.0}))
    argv = autotune_command(
        scenario="hover", robust=0.0, maxiter=1, popsize=1, gains_file=base, model_file=None
    )
    assert argv[3:6] == ["tune", "auto", "--scenario"] and "--progress" in argv
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    steps = [m.groups() for line in done.stderr.splitlines() if (m := _PROGRESS.search(line))]
    assert steps[-1][0:2] == ("2", "2") and int(steps[-1][2]) > 0
    result = json.loads(done.stdout)
    assert set(result["gains"]) == {"lambda_x", "lambda_y", "sigma_x", "sigma_y", "epsilon"}
