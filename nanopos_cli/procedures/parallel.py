"""One way to run independent jobs over the cores: ``parallel_map``.

Jobs run in worker processes started with the *spawn* method (safe with threads, the same on
every OS; a job's function and arguments must be picklable, i.e. module-level), or in this
process when one worker is asked for or there is one job.  Each job can report progress through
the ``tick`` it is handed (a callable taking a value); results come back in job order whatever
order they finish in.  No worker outlives the process that started it, even one killed with
SIGKILL.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Sequence

PARENT_POLL_S = 0.5     # how often a worker checks that the process that started it lives


def default_workers(jobs: int) -> int:
    return max(1, min(jobs, os.cpu_count() or 1))


_TICKS = None          # in a worker: the queue its jobs report progress to


def _init_worker(queue, parent_pid: int) -> None:
    """A worker's start: keep the progress queue, and leave when the parent process is gone
    (killed with SIGKILL, it cannot shut the pool down: no worker outlives it)."""
    global _TICKS
    _TICKS = queue
    import threading

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _call(fn, job):
    return fn(job, _TICKS.put if _TICKS is not None else None)


def parallel_map(fn: Callable[[Any, Callable[[Any], None] | None], Any], jobs: Sequence,
                 workers: int | None = None, on_result: Callable[[int, Any], None] | None = None,
                 on_tick: Callable[[Any], None] | None = None) -> list:
    """``[fn(job, tick) for job in jobs]``, in ``workers`` processes (default: one per core);
    a job calls ``tick(value)`` to report progress or a result as it goes.
    ``on_result(i, result)`` is called in this process as each job finishes; ``on_tick(v)`` as
    jobs report.  An exception in a job is raised here (the other jobs are cancelled)."""
    n = len(jobs)
    workers = default_workers(n) if workers is None else max(1, min(workers, n))
    results: list = [None] * n
    if workers <= 1:
        for i, job in enumerate(jobs):
            results[i] = fn(job, on_tick)
            if on_result:
                on_result(i, results[i])
        return results
    import multiprocessing as mp
    ctx = mp.get_context("spawn")
    queue = ctx.Queue() if on_tick else None
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(queue, os.getpid())) as pool:
        futures = {pool.submit(_call, fn, job): i for i, job in enumerate(jobs)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                _drain(queue, on_tick)
                for f in done:
                    i = futures[f]
                    results[i] = f.result()
                    if on_result:
                        on_result(i, results[i])
        except BaseException:
            for f in pending:
                f.cancel()
            raise
        _drain(queue, on_tick)
    return results


def _drain(queue, on_tick) -> None:
    if queue is None:
        return
    import queue as stdlib_queue
    while True:
        try:
            on_tick(queue.get(timeout=0.05))
        except stdlib_queue.Empty:
            return
