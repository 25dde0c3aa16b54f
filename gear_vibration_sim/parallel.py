"""Where parallel work runs: local worker processes, or the workers of a Dask cluster.

Generating a scenario's recordings and scoring a suite are many independent tasks, one per
recording. On one machine they run on a :class:`concurrent.futures.ProcessPoolExecutor`; a suite
that outgrows it runs unchanged on a Dask distributed cluster (``--scheduler ADDRESS``, e.g.
``tcp://10.0.0.5:8786`` of a ``dask scheduler`` with ``dask worker`` processes on other hosts),
through the cluster's own :class:`concurrent.futures.Executor`
(``distributed.Client.get_executor``), so the callers do not change. Dask is the engine made for
this in the scientific Python stack (plain Python functions and files, no actor model to adopt, a
local cluster for tests, the same ``Executor`` interface as the standard library); Ray would do
too but brings its own object store and runtime for what is a map over files.

The workers must import this package and see the input and output paths at the same names
(a shared file system), as they run the same functions on the same paths.
"""

from __future__ import annotations

import contextlib
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Iterator

from .errors import GearSimError, ParameterError


@contextlib.contextmanager
def worker_pool(jobs: int | None = None, scheduler: str | None = None) -> Iterator[Executor]:
    """An executor for independent tasks: ``jobs`` local processes (``None``: one per core), or
    the workers of the Dask scheduler at ``scheduler`` (then ``jobs`` is not used).

    Raises
    ------
    GearSimError
        ``scheduler`` given but ``distributed`` is not installed.
    ParameterError
        ``scheduler`` cannot be reached.
    """
    if scheduler is None:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            yield pool
        return
    try:
        from distributed import Client
    except ImportError:
        raise GearSimError("--scheduler needs Dask distributed, which is not installed: pip install "
                           "'gear_vibration_sim[cluster]'") from None
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ParameterError("--scheduler", scheduler, f"the address of a running Dask scheduler ({error})") from None
    try:
        with client.get_executor(pure=False) as pool:
            yield pool
    finally:
        client.close()
