"""One way to run independent jobs over the cores: ``parallel_map``.

Jobs run in worker processes started with the *spawn* method (safe with threads, the same on
every OS; a job's function and arguments must be picklable, i.e. module-level), or in this
process when one worker is asked for or there is one job.  Each job can report progress through
the ``tick`` it is handed (a callable taking a value); results come back in job order whatever
order they finish in.  No worker outlives the process that started it, even one killed with
SIGKILL.

The pool of a given size is kept for the next ``parallel_map`` of this process (a worker's
start imports numpy, scipy and the kernels: about 1.5 s; ``nanopos paper`` maps four times).
Each map's ticks carry its own number, so a late tick of one map never reaches the next; a map
that fails shuts its pool down.
"""

from __future__ import annotations

import itertools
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


def _call(fn, job, call: int | None):
    """A job in a worker; its ticks tagged with its map's number (None: no ticks wanted)."""
    if call is None or _TICKS is None:
        return fn(job, None)
    return fn(job, lambda value: _TICKS.put((call, value)))


_POOLS: dict = {}               # workers -> (pool, tick queue), kept for the next map
_CALLS = itertools.count()


def _pool(workers: int):
    if workers not in _POOLS:
        import multiprocessing as mp
        ctx = mp.get_context("spawn")
        queue = ctx.Queue()
        _POOLS[workers] = (ProcessPoolExecutor(workers, mp_context=ctx,
                                               initializer=_init_worker,
                                               initargs=(queue, os.getpid())), queue)
    return _POOLS[workers]


def _discard(workers: int) -> None:
    pool, _queue = _POOLS.pop(workers)
    pool.shutdown(wait=False, cancel_futures=True)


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
    pool, queue = _pool(workers)
    call = next(_CALLS) if on_tick else None
    try:
        futures = {pool.submit(_call, fn, job, call): i for i, job in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(queue, on_tick, call)
            for f in done:
                i = futures[f]
                results[i] = f.result()
                if on_result:
                    on_result(i, results[i])
    except BaseException:
        _discard(workers)               # its other jobs cancelled, its workers let go
        raise
    _drain(queue, on_tick, call)
    return results


def _drain(queue, on_tick, call) -> None:
    """Hand this map's ticks to on_tick (those of an earlier map, arriving late, dropped)."""
    if call is None:
        return
    import queue as stdlib_queue
    while True:
        try:
            tag, value = queue.get(timeout=0.05)
        except stdlib_queue.Empty:
            return
        if tag == call:
            on_tick(value)
