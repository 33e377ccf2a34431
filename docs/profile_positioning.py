"""Where a positioning run's wall time goes: the bench's workload (10 um runs on the paper
stage, alternating, each planned before it is timed, no check hold), 40 runs after 5 unmeasured
ones, profiled (cProfile) and summed by the module of each function's own time: the compiled
loops and plant (their calls from Python), the controller and the rest watch, numpy.

Run it with the installed package (``python docs/profile_positioning.py [PROFILE]``).
"""

from __future__ import annotations

import collections
import cProfile
import pstats
import sys
import time

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.procedures import position
from nanopos_cli.procedures.bench import warm_up

RUNS, UNMEASURED = 40, 5


def _run(stage, profile, j):
    step = 10e-6 if j % 2 == 0 else -10e-6
    plan = position.plan_position(PositionSpec(target=stage.read_position(20) + step,
                                               start=0.0, hold=0.0), profile)
    s0 = stage.now()
    position.run_position(plan, stage)
    return stage.now() - s0


def main(name: str = "paper") -> None:
    warm_up()
    profile = load_profile(name).model
    stage = open_stage(profile, "sim", 0)
    for j in range(UNMEASURED):
        _run(stage, profile, j)
    prof = cProfile.Profile()
    t0, stage_s = time.perf_counter(), 0.0
    prof.enable()
    for j in range(RUNS):
        stage_s += _run(stage, profile, UNMEASURED + j)
    prof.disable()
    wall = time.perf_counter() - t0
    by_module: dict[str, float] = collections.Counter()
    for (file, _line, func), (_cc, _nc, tottime, _ct, _callers) in \
            pstats.Stats(prof).stats.items():
        key = file.split("site-packages/")[-1].split("nanopos_cli/")[-1] if "/" in file \
            else func
        by_module[key] += tottime
    total = sum(by_module.values())
    print(f"{name}: {RUNS} runs, {wall / RUNS * 1e3:.2f} ms of wall time per run "
          f"(profiled), {stage_s / RUNS:.2f} s of stage time per run")
    for key, seconds in sorted(by_module.items(), key=lambda kv: -kv[1])[:15]:
        print(f"  {seconds / total:6.1%}  {seconds / RUNS * 1e3:7.3f} ms  {key}")


if __name__ == "__main__":
    main(*sys.argv[1:])
