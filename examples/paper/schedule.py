"""A priority scheduler for the figure runs: one process pool, jobs added as earlier ones finish.

The figure scripts' work is a set of independent jobs (one u_max(c) or one line each) whose
costs differ by up to ~100x (the line path's convergence check near nearly real poles), and
whose refinement passes depend on the curve's previous pass. A pool fed pass by pass waits for
each pass's slowest job with one core idle; here instead

* every job is queued with a priority (its estimated cost plus the estimated cost of the work
  it unlocks: critical-path list scheduling), and the highest one starts whenever a worker is
  free (exactly ``workers`` jobs are in the pool at a time, so the queue order is ours);
* a job's ``then`` callbacks run in this process when it finishes, and may queue more jobs
  (a curve's next refinement pass as soon as that curve's pass is done);
* jobs are memoised by key, also while queued or running: a key asked for twice (a curve that
  two figures share) is computed once and every asker gets the result (a dict result gets
  the job's 'cpu_s' and 'wall_s' added).

Time accounting (``Scheduler.stats``): each job reports its own CPU and wall seconds from the
worker (``time.process_time`` and ``time.monotonic``, one job per worker at a time); idle-core
seconds = workers x the run's wall time - the jobs' summed wall time (cores left without a job:
waiting for a dependency, or the queue empty at the end).
"""

from __future__ import annotations

import concurrent.futures as cf
import heapq
import itertools
import time
from typing import Any, Callable

from poro_model.parallel import default_workers, process_pool


def timed_call(packed):
    """Worker: (func, args) -> (func(args), cpu [s], wall [s], start, end [monotonic s])."""
    func, args = packed
    c0, t0 = time.process_time(), time.monotonic()
    out = func(args)
    t1 = time.monotonic()
    return out, time.process_time() - c0, t1 - t0, t0, t1


class Scheduler:
    """Run keyed jobs on ``workers`` processes, highest priority first, with a shared memo.

    Parameters
    ----------
    workers : int or None
        Worker processes (None: the machine's cores). 1: every job runs in this process.
    memo : dict or None
        key -> result of jobs already done (kept across runs when the caller passes its own).
    """

    def __init__(self, workers: int | None = None, memo: dict | None = None):
        self.workers = default_workers(10**6) if workers is None else int(workers)
        if self.workers < 1:
            raise ValueError(f"workers = {workers!r} must be >= 1")
        self.memo = {} if memo is None else memo
        self._heap: list = []
        self._seq = itertools.count()
        self._waiting: dict = {}   # key -> callbacks, for queued and running jobs
        self._jobs: dict = {}      # key -> (func, args) of queued jobs
        self.records: list = []    # one dict per job run: key, cpu, wall, start, end, priority
        self.t_start = self.t_end = None

    def submit(self, key, func: Callable[[Any], Any], args, priority: float,
               then: Callable[[Any], None] | None = None) -> None:
        """Queue func(args) under ``key`` (a memo hit calls ``then`` at once)."""
        if key in self.memo:
            if then is not None:
                then(self.memo[key])
            return
        if key in self._waiting:
            if then is not None:
                self._waiting[key].append(then)
            if key in self._jobs:  # still queued: a later, higher priority wins (lazy heap)
                heapq.heappush(self._heap, (-float(priority), next(self._seq), key))
            return
        self._waiting[key] = [then] if then is not None else []
        self._jobs[key] = (func, args)
        heapq.heappush(self._heap, (-float(priority), next(self._seq), key))

    def known(self, key) -> bool:
        """True when ``key`` is done, queued or running (asking for it again costs nothing)."""
        return key in self.memo or key in self._waiting

    def _pop(self):
        while self._heap:
            p, _, key = heapq.heappop(self._heap)
            if key in self._jobs:
                return key, self._jobs.pop(key), -p
        return None

    def _finish(self, key, priority, out):
        res, cpu, wall, t0, t1 = out
        self.records.append({"key": key, "cpu": cpu, "wall": wall, "start": t0, "end": t1,
                             "priority": priority})
        if isinstance(res, dict):  # the job's own cost travels with its result
            res = {**res, "cpu_s": round(cpu, 3), "wall_s": round(wall, 3)}
        self.memo[key] = res
        for cb in self._waiting.pop(key):
            if cb is not None:
                cb(res)

    def run(self) -> None:
        """Run until no job is queued or running (callbacks may queue more)."""
        self.t_start = time.monotonic()
        if self.workers == 1:
            from threadpoolctl import threadpool_limits

            while (item := self._pop()) is not None:
                key, job, prio = item
                with threadpool_limits(limits=1, user_api="blas"):
                    out = timed_call(job)
                self._finish(key, prio, out)
        else:
            with process_pool(self.workers) as pool:
                running: dict = {}
                while True:
                    while len(running) < self.workers and (item := self._pop()) is not None:
                        key, job, prio = item
                        running[pool.submit(timed_call, job)] = (key, prio)
                    if not running:
                        break
                    done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                    for fut in done:
                        key, prio = running.pop(fut)
                        self._finish(key, prio, fut.result())
        self.t_end = time.monotonic()

    def stats(self) -> dict:
        """Wall, job CPU and wall, and idle-core seconds of the last :meth:`run`."""
        wall = (self.t_end or time.monotonic()) - (self.t_start or time.monotonic())
        job_wall = sum(r["wall"] for r in self.records)
        return {"workers": self.workers, "seconds": round(wall, 2), "jobs": len(self.records),
                "job_cpu_seconds": round(sum(r["cpu"] for r in self.records), 2),
                "job_wall_seconds": round(job_wall, 2),
                "idle_core_seconds": round(max(self.workers * wall - job_wall, 0.0), 2)}
