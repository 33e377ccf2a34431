"""Issue 15: the rest watch's holds compiled on the simulator (procedures/rest_watch_kernel.py)
are the Python watch's holds: the same results, the same recorded frames, the same random
stream; and the look's fit, kept from one look to the next, is the fit from scratch."""

import dataclasses

import numpy as np
import pytest

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.backends.sim import SimStage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.control import rest_fit
from nanopos_cli.control.rest import (
    DECISIONS,
    K_SIGMA,
    PLAN_PRECISION,
    RestModel,
    decide,
    fit_rest,
)
from nanopos_cli.errors import LimitError
from nanopos_cli.procedures import position
from nanopos_cli.procedures.frames import noop
from nanopos_cli.procedures.montecarlo import position_once
from nanopos_cli.procedures.rest_watch import watch_rest

CASES = [("paper", 10e-6, 0), ("paper", 10e-6, 1), ("paper", 1e-3, 2), ("paper", 1e-3, 3),
         ("paper-ripple", 10e-6, 4), ("paper-macro", 10e-6, 5), ("emps-like", 10e-6, 6)]


def _runs(monkeypatch, compiled: bool, with_sink: bool) -> tuple[list, list, dict]:
    """The CASES' positioning runs (and their frames where ``with_sink``), counting the holds
    the watch took compiled and in Python."""
    counts = {"compiled": 0, "python": 0}
    real_loop, real_hold = SimStage.hold_loop, SimStage.hold_force

    def hold_loop(self, *a):
        out = real_loop(self, *a) if compiled else None
        counts["compiled"] += 0 if out is None else out[3]
        return out

    def hold_force(self, force_N, duration_s, record_dt_s=0.05):
        counts["python"] += record_dt_s < 0.01
        return real_hold(self, force_N, duration_s, record_dt_s)
    monkeypatch.setattr(SimStage, "hold_loop", hold_loop)
    monkeypatch.setattr(SimStage, "hold_force", hold_force)
    # the watch step by step (not the whole run compiled: procedures/position_fast.py)
    monkeypatch.setattr(position, "run_compiled", lambda *a, **k: None)
    results, frames = [], []
    for name, target, seed in CASES:
        out = position_once(PositionSpec(target=target), load_profile(name).model, seed,
                            sink=frames.append if with_sink else noop)
        out.pop("wall_s")
        results.append(out)
    monkeypatch.undo()
    return results, frames, counts


@pytest.mark.slow
@pytest.mark.parametrize("with_sink", [False, True])
def test_the_compiled_watch_is_the_python_watch(monkeypatch, with_sink):
    fast, fast_frames, fast_n = _runs(monkeypatch, True, with_sink)
    slow, slow_frames, slow_n = _runs(monkeypatch, False, with_sink)
    assert fast == slow
    # the compiled holds ran, and handed back to Python where the noise buffer ran out
    assert fast_n["compiled"] > 10 * fast_n["python"] > 0
    assert slow_n["compiled"] == 0
    assert slow_n["python"] == fast_n["compiled"] + fast_n["python"]
    # one frame per hold, as the Python watch records them
    assert len(fast_frames) == len(slow_frames) > (slow_n["python"] if with_sink else -1)
    for a, b in zip(fast_frames, slow_frames):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_watch_past_the_travel_limit_stops_the_drive(paper, monkeypatch, compiled):
    """A pulse that leaves the stage coasting 20 nm short of the travel's end: the watch's
    hold stops with the limit's error, the compiled one as the Python one."""
    if not compiled:
        monkeypatch.setattr(SimStage, "hold_loop", lambda self, *a: None)
    st = open_stage(paper, "sim", 0)
    st.pulse(342.5, 0.05, None)
    x = st.true_position()
    model = RestModel(paper, observe_s=4.0, at_m=x)
    sb = model.after_pulse(342.5, 0.05)
    st.limits = dataclasses.replace(st.limits, travel_max_m=x + 20e-9)
    with pytest.raises(LimitError, match="travel limit"):
        watch_rest(st, model, sb, st.now(), x, 10e-9, 1.4e-9, 4.0, 1e-3)
    assert st.true_position() > x + 20e-9 and st._force == 0.0


def test_the_kept_fit_is_the_fit_from_scratch(paper):
    """Readings of a simulated spring-back looked at 100 at a time, the shape's y kept from
    one look to the next: each look's fit and decision are those of fit_rest and decide on
    all readings so far, bit for bit (the skip doubled as the watch doubles it)."""
    model = RestModel(paper, observe_s=4.0)
    rng = np.random.default_rng(7)
    for force, width in ((342.5, 0.004), (-342.5, 0.03), (342.5, 0.12)):
        sb = model.after_pulse(force, width)
        tau = np.arange(1, 3001) * 1e-3 - 0.02
        q = paper.sensor.resolution
        x = np.rint((5e-9 + sb.amplitude_m * sb.y(tau) + rng.normal(0, 3e-9, tau.size)) / q) * q
        t, xb, work = np.empty(3000), np.empty(3000), np.empty((2, 3000))
        acc = np.zeros(rest_fit.ACC_SIZE)
        n = ny = 0
        skip = 0.3 * sb.stop_after_s + 5e-3
        decided = 0
        for k in range(30):
            t[n:n + 100], xb[n:n + 100] = tau[n:n + 100], x[n:n + 100]
            n += 100
            elapsed = sb.stop_after_s + tau[n - 1]
            before = skip
            code, rest, now, se, m, ok, skip, ny = rest_fit.look(
                sb.tau_s, sb.shape, t, xb, n, ny, skip, model.reading_sd_m, K_SIGMA, work, acc,
                elapsed, 1.0, 4.0, 0.0, 10e-9, 1.4e-9, PLAN_PRECISION)
            est = fit_rest(sb, tau[:n], x[:n], model.reading_sd_m,
                           int(np.searchsorted(tau[:n], before)))
            assert ny == n and m == est.samples
            assert (rest, now, se, ok) == (est.position_m, est.now_m, est.se_m,
                                           est.consistent)
            se_end = est.se_m * (elapsed / 4.0) ** 0.5 if elapsed >= 1.0 else None
            assert DECISIONS[code] == decide(est, 0.0, 10e-9, 1.4e-9, se_at_end_m=se_end)
            decided += code != rest_fit.READ_ON
        assert decided > 0
