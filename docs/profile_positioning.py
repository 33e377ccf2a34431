"""Where a positioning run's wall time goes: the README's split (Simulator speed, "What is not
at 10 000 x").  The bench's workload (10 um runs on the paper stage, alternating, each planned
before it is timed, no check hold), 40 runs after 5 unmeasured ones; every compiled kernel
call is timed, dispatch included.  Run it with the installed package:

    python docs/profile_positioning.py
"""

from __future__ import annotations

import collections
import time

from numba.core.registry import CPUDispatcher

from nanopos_cli.backends import drive_loops, p_loop_kernel
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.control import adaptive, adaptive_rls, rest, rest_fit
from nanopos_cli.physics import fast_plant, kernel, kernel_response, sensor
from nanopos_cli.procedures import rest_watch, rest_watch_kernel
from nanopos_cli.procedures.bench import warm_up
from nanopos_cli.procedures.position import plan_position, run_position

RUNS, UNMEASURED = 40, 5


def _timed(calls: collections.Counter, wall: collections.Counter) -> None:
    """Replace every compiled function of the kernel modules by a timed wrapper (and the
    names other modules imported them under)."""
    for mod in (kernel, kernel_response, p_loop_kernel, drive_loops, rest_fit,
                rest_watch_kernel, adaptive_rls):
        for name in dir(mod):
            f = getattr(mod, name)
            if isinstance(f, CPUDispatcher):
                def timed(*a, _f=f, _name=name):
                    t0 = time.perf_counter()
                    try:
                        return _f(*a)
                    finally:
                        wall[_name] += time.perf_counter() - t0
                        calls[_name] += 1
                setattr(mod, name, timed)
    fast_plant._pulse_response = kernel_response.pulse_response
    sensor.quantised_stats = kernel.quantised_stats
    rest._fit = rest_fit.fit
    rest_watch.watch_kernel = rest_watch_kernel
    adaptive.rls_step = adaptive_rls.rls_step


def main() -> None:
    warm_up()
    calls, wall = collections.Counter(), collections.Counter()
    _timed(calls, wall)
    profile = load_profile("paper").model
    stage = open_stage(profile, "sim", 0)
    run_wall = stage_s = 0.0
    run_calls, run_kernels = collections.Counter(), collections.Counter()
    for j in range(RUNS + UNMEASURED):
        step = 10e-6 if j % 2 == 0 else -10e-6
        plan = plan_position(PositionSpec(target=stage.read_position(20) + step, start=0.0,
                                          hold=0.0), profile)
        calls.clear()
        wall.clear()
        t0, s0 = time.perf_counter(), stage.now()
        run_position(plan, stage)
        if j >= UNMEASURED:
            run_wall += time.perf_counter() - t0
            stage_s += stage.now() - s0
            run_calls.update(calls)
            run_kernels.update(wall)
    kernels = sum(run_kernels.values())
    print(f"per run: {run_wall / RUNS * 1e3:.3f} ms of wall time for {stage_s / RUNS:.2f} s of "
          f"stage time ({stage_s / run_wall:.0f} x)")
    print(f"  compiled calls: {kernels / RUNS * 1e3:.3f} ms ({stage_s / kernels:.0f} x alone)")
    for name, w in run_kernels.most_common():
        print(f"    {name:16s} {run_calls[name] / RUNS:5.1f} per run  {w / RUNS * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
