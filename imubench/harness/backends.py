"""Where calls run: :func:`run_calls` dispatches ``fn(*call)`` in this process, in local worker processes
(joblib/loky) or on a Dask cluster, as :class:`RunOptions` says; worker housekeeping (exit with the parent,
loky's memory bound) and the worker count.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from imubench.errors import InputError

_WATCHING: list[int] = []


#: How much a local worker process may grow before loky replaces it. loky's own bound (300 MB over the worker's
#: size after its first task) takes this harness's bounded per-process caches (shared trials and reference
#: keypoints, at most 768 MB together) and the lazy torch import of the learned baselines (~200 MB) for a memory
#: leak: the replacement worker starts cold and loses them, and the user sees loky's "worker stopped" warning.
WORKER_GROWTH_BYTES = 2 * 2**30


def allow_worker_caches() -> None:
    """In a loky worker: raise loky's memory-leak bound to :data:`WORKER_GROWTH_BYTES` (a no-op elsewhere, and if
    a joblib version moves that private setting, the worst case is loky's restarts, which lose nothing else)."""
    executor = sys.modules.get("joblib.externals.loky.process_executor")
    if executor is not None and getattr(executor, "_MAX_MEMORY_LEAK_SIZE", WORKER_GROWTH_BYTES) < WORKER_GROWTH_BYTES:
        executor._MAX_MEMORY_LEAK_SIZE = WORKER_GROWTH_BYTES


def exit_with_parent(parent_pid: int) -> None:
    """In a worker process: exit as soon as ``parent_pid`` is gone, so killing ``imubench`` (even with -9) never
    leaves workers computing for minutes. One daemon thread per process polls the parent id twice a second."""
    import threading

    if _WATCHING or os.getpid() == parent_pid:
        return
    _WATCHING.append(parent_pid)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="imubench-parent-watch", daemon=True).start()


def resolve_jobs(jobs: Any, note: Any = None) -> int:
    """The worker count to use: ``jobs`` must be an integer >= 1 (else :class:`InputError`); above the CPU count it
    is capped to it, with a note (``note(text)``, default a warning), since oversubscribed workers only slow down."""
    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1 (worker processes), got {jobs!r}")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if jobs > cores:
        msg = f"note: --jobs {jobs} capped to {cores}, the CPU cores available (more only slows every worker down)"
        (note or (lambda m: warnings.warn(m, stacklevel=3)))(msg)
        return cores
    return int(jobs)


def default_jobs(jobs: int | None) -> int:
    """``jobs`` (checked and capped by :func:`resolve_jobs`) or, when None, the cores available to this process
    (results do not depend on it)."""
    from imubench.sysinfo import available_cores

    return available_cores() if jobs is None else resolve_jobs(jobs)


@dataclass(frozen=True)
class RunOptions:
    """Where :func:`run_calls` runs its calls: ``backend`` ``"local"`` (this process when ``jobs`` is 1, else
    ``jobs`` worker processes; None: the available cores) or ``"dask"`` (``scheduler``: an address or a
    ``distributed.Client`` of a running cluster). ``job_timeout`` (seconds, None: none) bounds each harness job:
    one that runs longer fails with a clear error and the others go on (local backend; a job stuck inside
    compiled code is stopped when it next returns to Python)."""

    backend: str = "local"
    jobs: int | None = 1
    scheduler: Any = None
    job_timeout: float | None = None


def run_calls(fn: Callable[..., Any], calls: list[tuple[Any, ...]], *, options: RunOptions) -> Iterator[Any]:
    """``fn(*call)`` for every call, as they finish, on the backend ``options`` names; the harness, the
    robustness study and the ablations all dispatch through here. Locally ``fn`` takes a ``parent_pid`` keyword,
    as :func:`run_job` does (a worker exits when its parent dies). An unknown backend raises :class:`InputError`
    at once, before any call runs."""
    if options.backend == "local":
        jobs = default_jobs(None) if options.jobs is None else max(1, int(options.jobs))
        return _iter_local(calls, jobs, fn)
    if options.backend == "dask":
        return _iter_dask(calls, options.scheduler, fn)
    raise InputError(f"backend must be 'local' or 'dask', got {options.backend!r}")


def _iter_local(calls: list[tuple[Any, ...]], jobs: int, fn: Callable[..., Any]) -> Iterator[Any]:
    """``fn(*call)`` for every call, in this process (``jobs=1``) or in ``jobs`` local processes, as they finish.
    ``fn`` takes a ``parent_pid`` keyword, as :func:`run_job` does (a worker exits when its parent dies)."""
    if jobs == 1 or len(calls) <= 1:
        for c in calls:
            yield fn(*c)
        return
    from joblib import Parallel, delayed

    par = Parallel(n_jobs=jobs, return_as="generator_unordered")
    yield from par(delayed(fn)(*c, parent_pid=os.getpid()) for c in calls)


def _iter_dask(calls: list[tuple[Any, ...]], scheduler: Any, fn: Callable[..., Any]) -> Iterator[Any]:
    """``fn(*call)`` for every call on a Dask cluster (an address or a ``Client``), as they finish."""
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ImportError("backend='dask' needs the optional extra: pip install 'imubench[dask]'") from err
    if scheduler is None:
        raise InputError("backend='dask' needs scheduler=ADDRESS (e.g. 'tcp://host:8786') of a running cluster")
    own = not isinstance(scheduler, Client)
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(fn, *c, pure=False) for c in calls]
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()
    finally:
        if own:
            client.close()
