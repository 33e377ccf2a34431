"""Issue 15: the compiled positioning run (procedures/position_kernel.py) is the Python run:
the same results, field for field, on the profiles it takes, and where it declines (more
noise than was drawn ahead, a limit) the Python run takes the run from the untouched state."""

import numpy as np
import pytest

from nanopos_cli.backends.sim import SimStage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.procedures import position, position_fast
from nanopos_cli.procedures.montecarlo import position_once

CASES = [("paper", 10e-6, range(0, 24)), ("paper", 1e-3, range(100, 124)),
         ("paper-ripple", 10e-6, range(8)), ("paper-macro", 10e-6, range(8)),
         ("emps-like", 10e-6, range(8)), ("paper-map", 10e-6, range(4))]


def _runs(monkeypatch, compiled: bool, controller=None, **spec) -> tuple[list, dict]:
    taken = {"compiled": 0, "declined": 0}
    real = SimStage.run_loop

    def run_loop(self, *a):
        reason = real(self, *a)
        taken["compiled" if reason == 0 else "declined"] += 1
        return reason
    monkeypatch.setattr(SimStage, "run_loop", run_loop)
    if not compiled:
        monkeypatch.setattr(position, "run_compiled", lambda *a, **k: None)
    out = []
    for name, target, seeds in CASES:
        profile = load_profile(name).model
        for seed in seeds:
            r = position_once(PositionSpec(target=target, **spec), profile, seed, controller)
            r.pop("wall_s")
            out.append(r)
    monkeypatch.undo()
    return out, taken


@pytest.mark.parametrize("controller", ["adaptive", "fixed-pulse"])
def test_the_compiled_run_is_the_python_run(monkeypatch, controller):
    fast, taken = _runs(monkeypatch, True, controller)
    slow, none = _runs(monkeypatch, False, controller)
    assert none == {"compiled": 0, "declined": 0}
    assert taken["compiled"] >= 0.95 * len(fast)
    assert fast == slow


def test_a_declined_run_is_the_python_run(monkeypatch, paper):
    """No noise drawn ahead and none more: the compiled run declines for noise every time;
    the results are the Python run's."""
    monkeypatch.setattr(position_fast, "AHEAD", (0,))
    fast, taken = [], {"declined": 0}
    real = SimStage.run_loop

    def run_loop(self, *a):
        reason = real(self, *a)
        taken["declined"] += reason != 0
        return reason
    monkeypatch.setattr(SimStage, "run_loop", run_loop)
    for seed in range(3):
        fast.append(position_once(PositionSpec(), paper, seed))
    monkeypatch.undo()
    monkeypatch.setattr(position, "run_compiled", lambda *a, **k: None)
    slow = [position_once(PositionSpec(), paper, seed) for seed in range(3)]
    for r in fast + slow:
        r.pop("wall_s")
    assert taken["declined"] == 3 and fast == slow


def test_the_compiled_run_records_the_laws_history(paper):
    """The adaptive law's state and records after a compiled run are those of the Python
    run (its b per key, one record per pulse)."""
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.position import plan_position, run_position
    plans, outs = [], []
    for compiled in (True, False):
        plan = plan_position(PositionSpec(target=1e-3), paper)
        with open_stage(paper, "sim", 7, start_m=plan.start_m) as st:
            outs.append(run_position(plan, st) if compiled else _python_run(plan, st))
        plans.append(plan)
    assert outs[0] == outs[1]
    a, b = plans[0].adaptive, plans[1].adaptive
    np.testing.assert_array_equal(a.state, b.state)
    assert a.history_ == b.history_ and len(a.history_) == outs[0]["pulses"] > 0


def _python_run(plan, stage):
    saved = position.run_compiled
    position.run_compiled = lambda *a, **k: None
    try:
        return position.run_position(plan, stage)
    finally:
        position.run_compiled = saved


@pytest.mark.parametrize("stage,model,seeds", [
    ("paper-slide", "paper", (3, 17, 23)),      # the watch cannot decide: the window rule's rest
    ("nano-slide", None, (27,))])               # the P phase ends too near to plan a pulse
def test_the_compiled_run_takes_the_rare_paths_as_the_python_run(monkeypatch, stage, model,
                                                                 seeds):
    """The predict rule forced where its model is wrong (a 1 N slide planned as the paper
    stage: the watch falls back to a rest window) and a P phase that ends within the
    tolerance (it waits for a rest window before the first pulse): both run compiled and
    give the Python run's results."""
    profile = load_profile(stage).model
    spec = PositionSpec(target=10e-6, model=model, rest="predict")
    settles = {"n": 0}
    real_settle = SimStage.settle

    def settle(self, *a, **k):
        settles["n"] += 1
        return real_settle(self, *a, **k)
    taken = []
    real = SimStage.run_loop
    monkeypatch.setattr(SimStage, "run_loop",
                        lambda self, *a: taken.append(real(self, *a)) or taken[-1])
    fast = [position_once(spec, profile, s) for s in seeds]
    monkeypatch.undo()
    monkeypatch.setattr(position, "run_compiled", lambda *a, **k: None)
    monkeypatch.setattr(SimStage, "settle", settle)
    slow = [position_once(spec, profile, s) for s in seeds]
    for r in fast + slow:
        r.pop("wall_s")
    assert taken.count(0) == len(seeds) and fast == slow      # (after retries for noise)
    assert settles["n"] >= len(seeds)           # the rare path ran (step by step, counted)
    if model is not None:
        assert all(r["rest_watch"]["fallbacks"] > 0 for r in fast)
