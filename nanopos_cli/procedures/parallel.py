"""One way to run independent jobs over the cores: ``parallel_map``.

Jobs run in worker processes started with the *spawn* method (safe with threads, the same on
every OS; a job's function and arguments must be picklable, i.e. module-level), or in this
process when one worker is asked for or there is one job.  Each job can report progress through
the ``tick`` it is handed (a callable taking a count); results come back in job order whatever
order they finish in.
"""

from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Sequence


def default_workers(jobs: int) -> int:
    return max(1, min(jobs, os.cpu_count() or 1))


def _call(fn, job, queue):
    return fn(job, queue.put if queue is not None else None)


def parallel_map(fn: Callable[[Any, Callable[[int], None] | None], Any], jobs: Sequence,
                 workers: int | None = None, on_result: Callable[[int, Any], None] | None = None,
                 on_tick: Callable[[int], None] | None = None) -> list:
    """``[fn(job, tick) for job in jobs]``, in ``workers`` processes (default: one per core).
    ``on_result(i, result)`` is called in this process as each job finishes; ``on_tick(n)`` as
    jobs report progress.  An exception in a job is raised here (the other jobs are cancelled)."""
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
    with ctx.Manager() as manager:
        queue = manager.Queue() if on_tick else None
        with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            futures = {pool.submit(_call, fn, job, queue): i for i, job in enumerate(jobs)}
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
    while not queue.empty():
        on_tick(queue.get())
