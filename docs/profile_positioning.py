"""Where a positioning run's wall time goes: the README's split (Simulator speed).  The bench's
workload (10 um runs on the paper stage, alternating, each planned before it is timed, no check
hold), 40 runs after 5 unmeasured ones, twice:

* compiled (procedures/position_fast.py, as a Monte Carlo and the bench run it): the compiled
  run itself, the sensor's noise drawn for it, and the Python around them;
* step by step (procedures/position.py's loop, as with a sink or a progress display): every
  compiled call timed, dispatch included.

Run it with the installed package (``python docs/profile_positioning.py [PROFILE]``).
"""

from __future__ import annotations

import collections
import sys
import time

from numba.core.registry import CPUDispatcher

from nanopos_cli.backends import drive_loops, p_loop_kernel
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.control import adaptive_kernel, adaptive_rls, rest_fit
from nanopos_cli.physics import fast_plant, kernel, kernel_response, sensor
from nanopos_cli.procedures import position, position_fast, rest_watch, rest_watch_kernel
from nanopos_cli.procedures.bench import warm_up

RUNS, UNMEASURED = 40, 5


def _runs(profile, *counters) -> tuple[float, float]:
    """(wall, stage) seconds per measured run (the counters cleared when they start)."""
    stage = open_stage(profile, "sim", 0)
    wall = stage_s = 0.0
    for j in range(RUNS + UNMEASURED):
        step = 10e-6 if j % 2 == 0 else -10e-6
        plan = position.plan_position(PositionSpec(target=stage.read_position(20) + step,
                                                   start=0.0, hold=0.0), profile)
        if j == UNMEASURED:
            for c in counters:
                c.clear()
        t0, s0 = time.perf_counter(), stage.now()
        position.run_position(plan, stage)
        if j >= UNMEASURED:
            wall += time.perf_counter() - t0
            stage_s += stage.now() - s0
    return wall / RUNS, stage_s / RUNS


def _timing(wall: collections.Counter, calls: collections.Counter):
    def wrap(f, name):
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                wall[name] += time.perf_counter() - t0
                calls[name] += 1
        return timed
    return wrap


def compiled(profile) -> None:
    wall, calls = collections.Counter(), collections.Counter()
    wrap = _timing(wall, calls)
    module, ahead = position_fast.pk, sensor.Interferometer.ahead
    position_fast.pk = type("Kernel", (), {**vars(module), "run": wrap(module.run, "kernel")})
    sensor.Interferometer.ahead = wrap(ahead, "noise")
    try:
        per_run, stage_s = _runs(profile, wall, calls)
    finally:
        position_fast.pk, sensor.Interferometer.ahead = module, ahead
    k, n = wall["kernel"] / RUNS, wall["noise"] / RUNS
    print(f"compiled: {per_run * 1e3:.3f} ms of wall time for {stage_s:.2f} s of stage time "
          f"({stage_s / per_run:.0f} x)")
    print(f"  the compiled run {k * 1e3:.3f} ms, the noise drawn for it {n * 1e3:.3f} ms, "
          f"the Python around them {(per_run - k - n) * 1e3:.3f} ms")


def step_by_step(profile) -> None:
    """Every compiled function of the kernel modules replaced by a timed wrapper (and the
    names other modules imported them under)."""
    calls, wall = collections.Counter(), collections.Counter()
    wrap = _timing(wall, calls)
    for mod in (kernel, kernel_response, p_loop_kernel, drive_loops, rest_fit,
                rest_watch_kernel, adaptive_rls, adaptive_kernel):
        for name in dir(mod):
            f = getattr(mod, name)
            if isinstance(f, CPUDispatcher):
                setattr(mod, name, wrap(f, name))
    fast_plant._pulse_response = kernel_response.pulse_response
    sensor.quantised_stats = kernel.quantised_stats
    rest_watch.watch_kernel = rest_watch_kernel
    saved = position.run_compiled
    position.run_compiled = lambda *a, **k: None
    try:
        per_run, stage_s = _runs(profile, wall, calls)
    finally:
        position.run_compiled = saved
    total = sum(wall.values()) / RUNS
    print(f"step by step: {per_run * 1e3:.3f} ms per run ({stage_s / per_run:.0f} x)")
    print(f"  compiled calls: {total * 1e3:.3f} ms ({stage_s / total:.0f} x alone)")
    for name, w in wall.most_common(8):
        print(f"    {name:16s} {calls[name] / RUNS:5.1f} per run  {w / RUNS * 1e3:.3f} ms")


def main() -> None:
    warm_up()
    profile = load_profile(sys.argv[1] if len(sys.argv) > 1 else "paper").model
    compiled(profile)
    step_by_step(profile)


if __name__ == "__main__":
    main()
