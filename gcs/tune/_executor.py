"""Where sweeps and autotune fly their runs: local processes, or a Dask cluster.

Both are a :class:`concurrent.futures.Executor`, so the sweep and the optimiser do not know
which. Dask is an optional extra (``pip install 'smc-gcs[dask]'``): a lab with a few
machines starts ``dask scheduler`` on one and ``dask worker ADDRESS`` on each (each with
this package installed), and passes ``--dask ADDRESS``.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
from collections.abc import Iterator
from typing import Any

from gcs._cliutil import UsageError

__all__ = ["DASK_CONNECT_S", "executor_for"]

DASK_CONNECT_S = 10.0
"""How long ``--dask`` waits for its scheduler, s."""


@contextlib.contextmanager
def executor_for(
    *, dask: str | None, workers: int | None
) -> Iterator[tuple[concurrent.futures.Executor, int]]:
    """The executor to fly on, and how many runs it flies at once.

    Args:
        dask: A Dask scheduler's address (``tcp://HOST:8786``), or None for local processes.
        workers: Local processes (None: every core); with Dask, the cluster's threads.

    Raises:
        UsageError: ``--dask`` without the extra, or a scheduler that does not answer.
    """
    if dask is None:
        n = workers or os.cpu_count() or 1
        with concurrent.futures.ProcessPoolExecutor(max_workers=n) as pool:
            yield pool, n
        return
    try:
        import distributed
    except ImportError:
        raise UsageError("--dask needs the dask extra: pip install 'smc-gcs[dask]'") from None
    # distributed is untyped: held as Any, so mypy reads this the same with or without it.
    client_type: Any = distributed.Client
    try:
        client: Any = client_type(dask, timeout=DASK_CONNECT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"--dask {dask!r}: cannot reach the scheduler ({reason})") from None
    try:
        threads = sum(client.nthreads().values()) or 1
        yield client.get_executor(), workers or threads
    finally:
        client.close()
