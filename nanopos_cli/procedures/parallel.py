"""One way to run independent jobs over the cores: ``parallel_map``.

Jobs run in worker processes started with the *spawn* method (safe with threads, the same on
every OS; a job's function and arguments must be picklable, i.e. module-level), or in this
process when one worker is asked for or there is one job.  Each job can report progress through
the ``tick`` it is handed (a callable taking a value); results come back in job order whatever
order they finish in.  No worker outlives the process that started it, even one killed with
SIGKILL.

The parent owns Ctrl-C: workers are started with SIGINT ignored (a terminal sends it to the
whole process group), and a map that ends in an exception, KeyboardInterrupt included,
terminates its workers at once instead of waiting for their jobs.

The pool of a given size is kept for the next ``parallel_map`` of this process (a worker's
start imports numpy, scipy and the kernels: about 1.5 s; ``nanopos paper`` maps four times).
With the default number of workers and many jobs, the first jobs run in this process while a
pool would not pay for its start (``_here``: 200 positioning runs of 7 ms each are done here
before two workers could have started).
Each map's ticks carry its own number, so a late tick of one map never reaches the next; a map
that fails shuts its pool down.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Callable, Sequence

PARENT_POLL_S = 0.5     # how often a worker checks that the process that started it lives
POOL_START_S = 1.5      # a worker's start: spawn, numpy, scipy, the kernels (measured 1.2-1.5 s)
PROBE_S = 0.3           # with the default workers, jobs run here this long before a pool starts
PROBE_MIN_JOBS = 8      # ... when there are this many jobs per worker (one job is a small part)


def default_workers(jobs: int) -> int:
    return max(1, min(jobs, os.cpu_count() or 1))


_TICKS = None          # in a worker: the queue its jobs report progress to


def _init_worker(queue, parent_pid: int) -> None:
    """A worker's start: keep the progress queue, and leave when the parent process is gone
    (killed with SIGKILL, it cannot shut the pool down: no worker outlives it)."""
    global _TICKS
    _TICKS = queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)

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
    """Let a pool go now: its queued jobs cancelled, its workers terminated (a running job is
    not waited for), so an interrupt ends the command at once."""
    pool, _queue = _POOLS.pop(workers)
    # the jobs' queue to dead workers may hold a pipe no one reads: its feeder thread is not
    # to be waited for (at exit it would wait for ever)
    calls = getattr(pool, "_call_queue", None)
    if calls is not None:
        calls.cancel_join_thread()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(1.0)


@contextlib.contextmanager
def _children_ignore_sigint():
    """While workers are spawned, SIGINT is ignored here (blocked, so one that arrives is kept
    and taken afterwards): a spawned process inherits the ignored disposition from its first
    instruction, before the initializer could set it.  Outside the main thread, nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def parallel_map(fn: Callable[[Any, Callable[[Any], None] | None], Any], jobs: Sequence,
                 workers: int | None = None, on_result: Callable[[int, Any], None] | None = None,
                 on_tick: Callable[[Any], None] | None = None) -> list:
    """``[fn(job, tick) for job in jobs]``, in ``workers`` processes (default: one per core);
    a job calls ``tick(value)`` to report progress or a result as it goes.
    ``on_result(i, result)`` is called in this process as each job finishes; ``on_tick(v)`` as
    jobs report.  An exception in a job is raised here (the other jobs are cancelled)."""
    n = len(jobs)
    chosen = workers is not None
    workers = default_workers(n) if workers is None else max(1, min(workers, n))
    results: list = [None] * n
    start = 0
    if workers <= 1:
        start = _here(fn, jobs, results, on_result, on_tick, None)
    elif not chosen and workers not in _POOLS and n >= PROBE_MIN_JOBS * workers:
        # a pool pays only when the rest takes more than POOL_START_S * w / (w - 1) here
        start = _here(fn, jobs, results, on_result, on_tick,
                      POOL_START_S * workers / (workers - 1))
    if start == n:
        return results
    call = next(_CALLS) if on_tick else None
    try:
        with _children_ignore_sigint():          # the queue's tracker and submit spawn
            pool, queue = _pool(workers)
            futures = {pool.submit(_call, fn, jobs[i], call): i for i in range(start, n)}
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
        if workers in _POOLS:
            _discard(workers)               # its other jobs cancelled, its workers let go
        raise
    _drain(queue, on_tick, call)
    return results


def _here(fn, jobs, results, on_result, on_tick, budget_s: float | None) -> int:
    """Run jobs in this process: all of them (``budget_s`` None), or for PROBE_S and then
    for as long as the rest, at the pace measured, would take at most ``budget_s``.  Returns
    how many ran; the results are the same wherever a job runs (each is a world of its own)."""
    t0 = time.perf_counter()
    i, n = 0, len(jobs)
    while i < n:
        elapsed = time.perf_counter() - t0
        if budget_s is not None and elapsed >= PROBE_S and i and \
                elapsed / i * (n - i) > budget_s:
            break
        results[i] = fn(jobs[i], on_tick)
        if on_result:
            on_result(i, results[i])
        i += 1
    return i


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
