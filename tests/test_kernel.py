"""The compiled plant and P loop (physics/kernel.py, backends/p_loop_kernel.py) against the
reference Python plant and loop (physics/plant.py, backends/p_loop.run_python): the same
trajectories, samples and outcomes, operation by operation, on every shipped profile they
serve; and the profiles they do not serve run the reference."""
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanopos_cli.backends import p_loop_kernel
from nanopos_cli.backends.base import Brake, Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.backends.p_loop import PLoop
from nanopos_cli.config.loading import load_profile
from nanopos_cli.config.params import plant_params
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.fast_plant import CompiledPlant, compiled
from nanopos_cli.physics.plant import Plant

COMPILED = ("paper", "paper-macro", "paper-slide", "nano-slide", "emps-like", "paper-map",
            "paper-ripple")
# every undeclared effect the kernel carries, at once, on the paper stage (backlash is left to
# the reference plant); knots and values of the maps and the drift drawn irregular
EVERYTHING = {
    "position_periodic": {"amplitude": 0.08, "period": 0.7e-3, "phase": 0.4},
    "friction_map": {"positions": [-2e-3, -0.3e-3, 0.1e-3, 1.7e-3, 4e-3],
                     "factors": [1.1, 0.93, 1.04, 0.97, 1.02]},
    "friction_drift": {"times": [0.0, 7.0, 19.0, 40.0], "factors": [1.0, 1.06, 0.95, 1.01]},
    "force_map": {"positions": [-1e-3, 0.2e-3, 0.9e-3, 3e-3], "forces": [3.0, -4.0, 6.0, 0.0]},
    "cogging": {"amplitude": 9.0, "period": 0.25e-3, "phase": 1.1},
    "preload_spring": {"stiffness": 2e3, "rest_position": -0.5e-3},
    "stribeck_rise": {"extra": 25.0, "velocity": 2e-5},
    "dwell_stiction": {"extra": 30.0, "time_constant": 0.8, "reversal": 12.0},
}
# the compiled code may round a sum or a complex product differently from CPython and numpy
# (on this machine it does not: the trajectories agree to the bit); what the tests allow
REL = 1e-12


def close(a, b, scale):
    return abs(a - b) <= REL * max(abs(scale), 1e-30)


def plant_choice(monkeypatch, reference: bool) -> None:
    """Stages opened from here on get the reference plant (True) or the compiled one."""
    if reference:
        monkeypatch.setenv("NANOPOS_REFERENCE_PLANT", "1")
    else:
        monkeypatch.delenv("NANOPOS_REFERENCE_PLANT", raising=False)


def profile_of(name):
    if name == "everything":
        from nanopos_cli.config.profile import UndeclaredSpec
        base = load_profile("paper").model
        return base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(EVERYTHING)})
    return load_profile(name).model


def both(name, seed=5):
    pp = plant_params(profile_of(name))
    return Plant(pp, seed), CompiledPlant(pp, seed), pp


def assert_same_plant(a, b):
    assert a.mode == b.mode and a.breakaways == b.breakaways
    assert close(a.t, b.t, a.t)
    assert close(a.xs, b.xs, max(abs(a.xs), 1e-6))
    assert close(a.v, b.v, max(abs(a.v), 1e-3))
    assert close(a.v_last_step_start, b.v_last_step_start, max(abs(a.v), 1e-3))


@pytest.mark.parametrize("name", COMPILED)
def test_shipped_profiles_without_effects_are_compiled(name):
    stage = open_stage(load_profile(name).model, "sim", 0)
    assert isinstance(stage.plant, CompiledPlant)


def test_a_profile_with_backlash_runs_the_reference():
    from nanopos_cli.config.profile import UndeclaredSpec
    base = load_profile("paper").model
    prof = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"backlash": {"gap": 20e-6}})})
    stage = open_stage(prof, "sim", 0)
    assert isinstance(stage.plant, Plant) and not compiled(stage.plant.p)


@pytest.mark.parametrize("name", COMPILED + ("everything",))
def test_compiled_plant_follows_the_reference_through_pulses_and_holds(name):
    a, b, pp = both(name)
    f = 1.6 * pp.friction.static_N      # above the highest static friction of every world
    seq = [(f, 0.05), (0.0, 3.0), (-f, 0.2), (0.0, 5.0), (0.5 * f, 10.0), (f, 0.005),
           (0.0, 2.0), (-1.1 * f, 0.5), (0.0, 4.0), (0.9 * f, 1.0), (0.0, 30.0)]
    for force, width in seq:
        a.advance(force, width)
        b.advance(force, width)
        assert_same_plant(a, b)
    assert a.breakaways >= 4                  # the sequence did slide the stage
    assert close(b.friction_factor(b.x, b.t), a.friction_factor(a.x, a.t), 1.0)
    for direction in (-1.0, 0.0, 1.0):
        assert close(b.static_friction(direction), a.static_friction(direction), 1.0)
    assert b.micro_factor(b.xs, b.t) == a.micro_factor(a.xs, a.t)
    assert close(b.contact_force(), a.contact_force(), max(abs(a.contact_force()), 1e-6))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-1.6, 1.6), st.floats(1e-4, 2.0)), min_size=1,
                max_size=12), st.integers(0, 2**16))
def test_compiled_plant_equals_the_reference_for_any_force_history(steps, seed):
    a, b, pp = both("paper", seed)
    for frac, width in steps:
        a.advance(frac * pp.friction.static_N, width)
        b.advance(frac * pp.friction.static_N, width)
        assert_same_plant(a, b)


@pytest.mark.parametrize("name", ["paper", "paper-slide", "everything"])
def test_the_pulse_response_is_the_references(name):
    """The rest model's question (Plant.pulse_response, compiled in kernel_response.py): a
    pulse, the coast to the stop, the spring-back on a grid and the rest, on a clone of a
    plant that had moved; the clone leaves its original where it was."""
    a, b, pp = both(name)
    f = 1.6 * pp.friction.static_N
    for p in (a, b):
        p.advance(f, 0.05)
        p.advance(0.0, 3.0)
    tau = np.arange(401) * 0.01
    for width in (0.002, 0.03, 0.2):
        ca, cb = a.clone(), b.clone()
        ra, rb = ca.pulse_response(-f, width, tau, 20.0), cb.pulse_response(-f, width, tau, 20.0)
        assert close(ra[0], rb[0], ra[0]) and close(ra[1], rb[1], ra[1])
        assert np.allclose(ra[2], rb[2], rtol=REL, atol=0.0)
        assert close(ra[3], rb[3], abs(ra[3]))
        assert_same_plant(ca, cb)
        assert ra[1] > ra[0] and ca.t == pytest.approx(ra[1] + 20.0)
    assert_same_plant(a, b)
    assert a.t == pytest.approx(3.05) and b.t == pytest.approx(3.05)
    # no grid: the stop and the rest alone
    t_end, t_stop, xs, rest = b.clone().pulse_response(f, 0.01, np.zeros(1), 20.0)
    assert xs.shape == (1,) and t_stop >= t_end


def test_capture_and_travel_stop_agree():
    a, b, pp = both("paper")
    times = 0.3 + 1e-3 * np.arange(1, 501)
    out_a, out_b = np.empty(500), np.empty(500)
    a.advance(1.3 * pp.friction.static_N, 0.3)
    b.advance(1.3 * pp.friction.static_N, 0.3)
    ra = a.capture(0.0, times, out_a, 0, math.inf, -1.0, 1.0)
    rb = b.capture(0.0, times, out_b, 0, math.inf, -1.0, 1.0)
    assert ra == rb == (500, 0)
    assert np.allclose(out_a, out_b, rtol=REL, atol=0)
    # a step that leaves the travel stops both at the same step
    lo, hi = -1.0, a.xs + 2e-6
    assert a.advance_within(1.5 * pp.friction.static_N, 5.0, lo, hi) is True
    assert b.advance_within(1.5 * pp.friction.static_N, 5.0, lo, hi) is True
    assert_same_plant(a, b)


def _session(stage):
    """Every kind of simulator operation, with the samples each returns (the voltage holds:
    the drive's current in the plant's steps, or its quasi-static force where the back-EMF is
    stiff, as on nano-slide)."""
    f = 1.25 * stage.plant.p.friction.static_N
    x = stage.read_position(20)
    ops = [stage.pulse(f, 0.05, Settle(window_s=0.5, tol_m=4e-9, timeout_s=10.0)),
           stage.p_move(x + 20e-6, 2e7, 0.8 * stage.limits.max_force_N,
                        Settle(0.3, 1e-8), 10.0, brake=Brake(1.2e-3, 5e4, 0.9e-6)),
           stage.p_move(x - 5e-6, 2e7, 0.6 * stage.limits.max_force_N, Settle(0.3, 1e-8),
                        10.0, damping_Ns_per_m=2e4),
           stage.p_move(x, 1e7, 0.6 * stage.limits.max_force_N, Settle(0.3, 1e-8), 10.0),
           stage.hold_force(0.0, 0.4, record_dt_s=1e-3),
           stage.hold_force(0.5 * f, 20.0, record_dt_s=0.1),
           stage.ramp_force(2e3, 1.5 * f),
           stage.hold_voltage(0.5 * stage.limits.max_voltage_V, 0.05, record_dt_s=0.005),
           stage.hold_voltage(-0.3 * stage.limits.max_voltage_V, 0.05, record_dt_s=0.005),
           stage.hold_voltage(0.0, 1.0, record_dt_s=0.05),
           stage.settle(Settle(window_s=0.5, tol_m=4e-9, timeout_s=10.0))]
    # a tracked move of 0.5 mm in 5 s at 1 kHz (more readings than a noise buffer holds),
    # away from position 0 (where a relative comparison would judge the rounding of 1e-19 m)
    x = stage.read_position(20)
    ref = x + 0.25e-3 * (1 - np.cos(np.linspace(0.0, np.pi, 5000)))
    ops.append(stage.track(ref, 1000.0, 160.18, 243.45 * 35.15065,
                           0.8 * stage.limits.max_force_N))
    # a fine capture with more readings than a noise buffer holds (4 096)
    ops.append(stage.hold_force(0.0, 4.5, record_dt_s=1e-3))
    return ops, stage


@pytest.mark.parametrize("name", ["paper", "nano-slide", "emps-like", "paper-ripple",
                                  "everything"])
def test_simulator_sessions_agree_sample_for_sample(name, monkeypatch):
    profile = profile_of(name)
    ref_ops, ref = _session_with(profile, monkeypatch, reference=True)
    new_ops, new = _session_with(profile, monkeypatch, reference=False)
    assert isinstance(new.plant, CompiledPlant) and isinstance(ref.plant, Plant)
    for o_ref, o_new in zip(ref_ops, new_ops):
        assert o_ref.reason == o_new.reason and o_ref.rested == o_new.rested
        assert set(o_ref.samples) == set(o_new.samples)
        for col, v in o_ref.samples.items():
            assert v.shape == o_new.samples[col].shape, col
            assert np.allclose(v, o_new.samples[col], rtol=REL, atol=1e-300), col
    assert ref.now() == pytest.approx(new.now(), rel=REL)
    assert ref.true_position() == pytest.approx(new.true_position(), rel=REL)


def _session_with(profile, monkeypatch, reference):
    plant_choice(monkeypatch, reference)
    return _session(open_stage(profile, "sim", 11))


def test_compiled_p_loop_resumes_across_noise_buffers_and_space(paper, monkeypatch):
    """A P move of 21.5 s (4 300 readings, the noise buffer holds 4 096) that never rests (a
    force above the static friction, the target 4.9 mm away: it slides all along): the
    same samples as the Python loop; and the driver resumes a history first too short."""
    def run(reference):
        plant_choice(monkeypatch, reference)
        stage = open_stage(paper, "sim", 2)
        return stage.p_move(stage.read_position(1) + 4.9e-3, 1e7, 330.0,
                            Settle(0.5, 1e-9), 21.5), stage
    (ref, _), (new, stage) = run(True), run(False)
    assert ref.reason == new.reason == "timeout"
    assert np.allclose(ref.samples["position_m"], new.samples["position_m"], rtol=REL)
    assert len(new.samples["time_s"]) == 2150
    # the driver's own resumption: too little history space to begin with
    loop = PLoop(stage.true_position(), 1e7, 500.0, stage.now() + 1.0, math.inf, 200.0, 0.0,
                 None, 0.5, 1e-15, 1e-6, -1.0, 1.0)
    d = stage.motor.p
    cfg = loop.kernel_cfg(stage.resolution_m, True, d.force_per_amp_N_per_A, d.resistance_ohm,
                          d.emf_constant_Vs_per_rad * d.G_rad_per_m)
    status, rows = p_loop_kernel.drive(stage.plant, stage.sensor, cfg, n_hint=16)
    assert status == p_loop_kernel.TIMEOUT and rows.shape == (6, 100)


def test_deadline_and_travel_end_both_loops_alike(paper, monkeypatch):
    outcomes = []
    for reference in (True, False):
        plant_choice(monkeypatch, reference)
        stage = open_stage(paper, "sim", 4)
        stage.deadline_s = stage.now() + 0.37
        op = stage.p_move(stage.read_position(1) + 50e-6, 1e7, 600.0, Settle(0.5, 1e-9), 5.0)
        stage.deadline_s = math.inf
        with pytest.raises(LimitError) as err:
            stage.hold_force(900.0, 60.0, record_dt_s=0.1)
        outcomes.append((op.reason, len(op.samples["time_s"]), op.samples["position_m"][-1],
                         str(err.value), stage.true_position()))
    (r1, n1, x1, e1, p1), (r2, n2, x2, e2, p2) = outcomes
    assert r1 == r2 == "aborted" and n1 == n2
    assert x1 == pytest.approx(x2, rel=REL) and p1 == pytest.approx(p2, rel=REL)
    assert e1 == e2 and "travel limit" in e1


def test_the_kernel_cache_follows_every_kernel_source(tmp_path, monkeypatch):
    """numba keys a cache on the function's own file only; nanopos' cache folder is named for
    a hash of all kernel sources, so a change to any of them compiles afresh."""
    import shutil

    import nanopos_cli
    from nanopos_cli.physics import jit
    root = Path(nanopos_cli.__file__).resolve().parent
    for rel in jit.SOURCES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(root / rel, tmp_path / rel)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    first = jit.cache_dir(tmp_path)
    assert first == jit.cache_dir(tmp_path) and first.parent == tmp_path / "cache" / "nanopos"
    assert first.name == jit.cache_dir(root).name        # the same sources: the same folder
    for rel in jit.SOURCES:          # any one source changed: another folder
        text = (tmp_path / rel).read_text()
        (tmp_path / rel).write_text(text + "\n# changed\n")
        assert jit.cache_dir(tmp_path) != first, rel
        (tmp_path / rel).write_text(text)
    assert jit.cache_dir(tmp_path) == first


def test_compiled_ticks_resume_across_noise_buffers(paper, monkeypatch):
    """A 60 s hold ticked every 20 ms (3 000 blocks of 20 readings: the sensor draws about 15
    buffers) and a pulse whose rest window ends it: the same samples, the same rest and the
    same random stream afterwards as the Python tick loop."""
    out = []
    for reference in (True, False):
        plant_choice(monkeypatch, reference)
        stage = open_stage(paper, "sim", 9)
        hold = stage.hold_force(0.4 * paper.friction.static, 60.0, record_dt_s=0.02)
        pulse = stage.pulse(1.3 * paper.friction.static, 0.03,
                            Settle(window_s=0.6, tol_m=4e-9, timeout_s=20.0))
        out.append((hold, pulse, stage.read_position(7), stage.now()))
    (h1, p1, x1, t1), (h2, p2, x2, t2) = out
    assert len(h1.samples["time_s"]) == len(h2.samples["time_s"]) == 3000
    for a, b in ((h1, h2), (p1, p2)):
        for col in a.samples:
            assert np.allclose(a.samples[col], b.samples[col], rtol=REL, atol=1e-300), col
    assert p1.reason == p2.reason == "rested"
    assert x1 == x2 and t1 == pytest.approx(t2, rel=REL)


def test_a_kernel_numba_cannot_cache_is_compiled_uncached():
    """numba refuses cache=True where it finds no cache for a function (here: its source is
    not a file, as when a source is being replaced under a running process); jit.njit then
    compiles it uncached instead of failing."""
    import numba

    from nanopos_cli.physics.jit import njit
    code = compile("def twice(x):\n    return 2.0 * x\n", "<not a file>", "exec")
    ns: dict = {}
    exec(code, ns)
    with pytest.raises(RuntimeError, match="cannot cache"):
        numba.njit(cache=True)(ns["twice"])
    assert njit(cache=True)(ns["twice"])(1.5) == 3.0


def test_kernels_without_reference_counts_write_only_into_arrays_they_are_given():
    """jit.njit(refcounts=False) compiles without numba's runtime (the plant's kernels: a slip
    step 0.35 us instead of 0.9): such a function fills an array it is passed, and one that
    allocates is refused when it is compiled, not run wrong."""
    import numba

    from nanopos_cli.physics import kernel
    from nanopos_cli.physics.jit import njit

    @njit(refcounts=False)
    def fill(out, v):
        for i in range(out.size):
            out[i] = v * i
        return out.size

    out = np.empty(4)
    assert fill(out, 0.5) == 4 and list(out) == [0.0, 0.5, 1.0, 1.5]
    assert fill.targetoptions["_nrt"] is False
    assert kernel.step.targetoptions["_nrt"] is False

    @njit(refcounts=False)
    def allocates(n):
        return np.zeros(n).sum()

    with pytest.raises(numba.core.errors.NumbaError):
        allocates(3)
