"""One process pool for the package's parallel work (tables, sweeps, figure scripts).

``parallel_map(func, jobs, workers)`` yields ``(index, result)`` as the jobs finish. It

* runs in this process when ``workers <= 1`` or there is one job (no pool, no pickling);
* forks workers where the platform can (the solver's state is then shared, not pickled);
* makes every worker exit with its parent (Linux: ``PR_SET_PDEATHSIG``), so a killed
  ``poro-model`` never leaves workers behind, and has the workers ignore SIGINT, so Ctrl-C
  reaches the parent alone and stops it at once;
* on any exception in the parent or a worker (KeyboardInterrupt included) cancels what has not
  started, terminates the workers and re-raises: nothing keeps running after the call;
* runs every job on one BLAS thread (threadpoolctl; in this process only while a job runs):
  the workers already use every core, and OpenBLAS's own threads on the quadratures' small
  matrix products only compete with them (a line path at 116 m/s: 2.33 CPU-s with one
  thread, 3.97 CPU-s with two, the same wall time; a damped table in this process: 1.7 s
  with one, 2.0 s with two).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import sys
from typing import Any, Callable, Iterable, Iterator, Sequence

__all__ = ["parallel_map", "default_workers", "process_pool"]


def default_workers(n_jobs: int) -> int:
    """The machine's cores, at most the number of jobs, at least 1."""
    return max(1, min(os.cpu_count() or 1, n_jobs))


#: the worker's BLAS thread limit (kept referenced for the worker's lifetime)
_BLAS_LIMIT = None


def _worker_init() -> None:
    global _BLAS_LIMIT
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # first: a Ctrl-C is the parent's alone
    from threadpoolctl import threadpool_limits

    _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
            pass
        if os.getppid() == 1:  # the parent died before prctl took effect
            os._exit(1)


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=1.0)


def parallel_map(func: Callable[[Any], Any], jobs: Sequence[Any], workers: int | None = None
                 ) -> Iterator[tuple[int, Any]]:
    """Yield ``(i, func(jobs[i]))`` in completion order, over ``workers`` processes.

    ``func`` must be a module-level function (it is sent to the workers by reference).
    """
    jobs = list(jobs)
    workers = default_workers(len(jobs)) if workers is None else int(workers)
    if workers <= 1 or len(jobs) <= 1:
        from threadpoolctl import threadpool_limits

        for i, job in enumerate(jobs):
            with threadpool_limits(limits=1, user_api="blas"):
                r = func(job)
            yield i, r
        return
    with process_pool(min(workers, len(jobs))) as pool:
        futures = {pool.submit(func, job): i for i, job in enumerate(jobs)}
        for fut in cf.as_completed(futures):
            yield futures[fut], fut.result()


@contextlib.contextmanager
def process_pool(workers: int) -> Iterator[cf.ProcessPoolExecutor]:
    """A ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes with the
    guarantees of :func:`parallel_map` (forked workers on one BLAS thread that die with their
    parent and ignore SIGINT; on any exception in the ``with`` body the pending jobs are
    cancelled and the workers terminated). For callers that submit jobs as earlier ones finish
    (examples/paper/schedule.py); ``workers`` >= 1."""
    if int(workers) < 1:
        raise ValueError(f"workers = {workers!r} must be >= 1")
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    pool = cf.ProcessPoolExecutor(max_workers=int(workers), mp_context=ctx,
                                  initializer=_worker_init)
    try:
        yield pool
    except BaseException:
        _terminate(pool)
        raise
    pool.shutdown(wait=True)


def ordered(results: Iterable[tuple[int, Any]], n: int) -> list:
    """The results of :func:`parallel_map` in job order."""
    out: list = [None] * n
    for i, r in results:
        out[i] = r
    return out
