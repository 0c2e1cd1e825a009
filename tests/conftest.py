"""Suite-wide settings."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import settings

# The first call of a compiled kernel includes its compile (or cache load) time, which
# has nothing to do with the property under test: no per-example deadline.
settings.register_profile("gcs", deadline=None, max_examples=100)
settings.load_profile("gcs")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The real-clock tests (marked ``slow``: real processes, sockets, a browser, at 120 Hz
    on two shared cores; or ``realclock``: a wall-clock bound in the fast suite) get one
    rerun, 3 s later; the summary lists each one as RERUN.

    They hold real-time bounds on a machine they share with others: a neighbour's burst
    can make one miss once. A defect fails both runs. The pure and in-process tests, whose
    results do not depend on the clock, never rerun.
    """
    for item in items:
        real = any(item.get_closest_marker(m) is not None for m in ("slow", "realclock"))
        if real and item.get_closest_marker("flaky") is None:
            item.add_marker(pytest.mark.flaky(reruns=1, reruns_delay=3))


@pytest.fixture(autouse=True, scope="session")
def _flight_logs_in_tmp(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Controllers record flight logs by default: in tests (and their child processes,
    which inherit the environment) into a temporary folder, not the home folder."""
    before = os.environ.get("GCS_LOG_DIR")
    os.environ["GCS_LOG_DIR"] = str(tmp_path_factory.mktemp("flight-logs"))
    yield
    if before is None:
        os.environ.pop("GCS_LOG_DIR", None)
    else:
        os.environ["GCS_LOG_DIR"] = before
