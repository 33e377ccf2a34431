"""procedures/parallel.py: jobs in worker processes, results in job order, ticks to the map that
asked for them, and the pool of a size kept from one map to the next."""
import pytest

from nanopos_cli.procedures import parallel


def _double(job, tick):
    if tick is not None:
        tick(("tick", job))
    return 2 * job


def _fail(job, tick):
    if job == 3:
        raise ValueError("job 3 failed")
    return job


def test_results_in_order_and_each_map_gets_its_own_ticks():
    got, again, later = [], [], []
    assert parallel.parallel_map(_double, [1, 2, 3, 4], 2, on_tick=got.append) == [2, 4, 6, 8]
    pool = parallel._POOLS[2][0]
    assert parallel.parallel_map(_double, [5, 6, 7], 2, on_tick=again.append) == [10, 12, 14]
    assert parallel._POOLS[2][0] is pool                  # the same workers, started once
    assert sorted(got) == [("tick", j) for j in (1, 2, 3, 4)]
    assert sorted(again) == [("tick", j) for j in (5, 6, 7)]
    # a map that wants no ticks leaves none for the next one
    assert parallel.parallel_map(_double, [8, 9], 2) == [16, 18]
    assert parallel.parallel_map(_double, [10, 11], 2, on_tick=later.append) == [20, 22]
    assert sorted(later) == [("tick", 10), ("tick", 11)]


def test_a_failing_map_raises_and_the_next_starts_a_fresh_pool():
    with pytest.raises(ValueError, match="job 3 failed"):
        parallel.parallel_map(_fail, [1, 2, 3, 4], 2)
    assert 2 not in parallel._POOLS                      # its pool was shut down
    assert parallel.parallel_map(_double, [1, 2], 2) == [2, 4]


def test_many_quick_jobs_with_the_default_workers_run_here(monkeypatch):
    """With the default number of workers, jobs run in this process while a pool would not
    pay for its start: 64 jobs of nothing need no pool; slow ones still get one."""
    import time
    monkeypatch.setattr(parallel, "default_workers", lambda n: 2)
    for size in list(parallel._POOLS):
        parallel._discard(size)
    got = []
    assert parallel.parallel_map(_double, list(range(64)), on_tick=got.append) == \
        [2 * j for j in range(64)]
    assert 2 not in parallel._POOLS and len(got) == 64
    # jobs that keep this process busy longer than a pool takes to start (here: no time): a pool
    monkeypatch.setattr(parallel, "POOL_START_S", 0.0)
    monkeypatch.setattr(parallel, "PROBE_S", 0.0)
    t = time.perf_counter()
    assert parallel.parallel_map(_double, list(range(64))) == [2 * j for j in range(64)]
    assert 2 in parallel._POOLS, time.perf_counter() - t
