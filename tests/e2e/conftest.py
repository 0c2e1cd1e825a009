"""Fixtures of the end-to-end tests; the helpers they use are in :mod:`.harness` (and are
re-exported here for the tests that import them from the conftest).

Every wait is bounded; every process is stopped (terminate, wait 5 s, kill) and every
session closed by whoever started it, also when a test fails.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .harness import QUERY_TIMEOUT_S as QUERY_TIMEOUT_S
from .harness import REPO as REPO
from .harness import START_TIMEOUT_S as START_TIMEOUT_S
from .harness import BusClient as BusClient
from .harness import ControllerProcess as ControllerProcess
from .harness import Vehicle as Vehicle
from .harness import child_env as child_env
from .harness import descendants as descendants
from .harness import fly_to_hover as fly_to_hover
from .harness import gcs_command as gcs_command
from .harness import pid_alive as pid_alive
from .harness import run_gcs as run_gcs
from .harness import start_vehicle as start_vehicle
from .harness import stop_process as stop_process


@pytest.fixture
def reap() -> Iterator[list[subprocess.Popen[Any]]]:
    """A list to put child processes in: each one still running at the end of the test is
    terminated (then killed)."""
    procs: list[subprocess.Popen[Any]] = []
    yield procs
    for proc in procs:
        stop_process(proc)


@pytest.fixture(scope="module")
def log_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("e2e-logs")
