"""The compiled plant (physics/kernel.py) against the plain Python model of it
(tests/reference_plant.py): the same trajectories, step for step, on every shipped profile and
with every effect at once; and the simulator's compiled loops (backends/sim_loops.py) on
their own terms: determinism, their ends, the travel, the deadline."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nanopos_cli.backends.base import Brake, Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.loading import load_profile
from nanopos_cli.config.params import plant_params
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.plant import Plant
from reference_plant import ReferencePlant

SHIPPED = ("paper", "paper-macro", "paper-slide", "nano-slide", "emps-like", "paper-map",
           "paper-ripple")
# every undeclared effect the kernel carries, at once, on the paper stage; knots and values of
# the maps and the drift drawn irregular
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
REL = 1e-12


def close(a, b, scale):
    return abs(a - b) <= REL * max(abs(scale), 1e-30)


def profile_of(name):
    from nanopos_cli.config.profile import UndeclaredSpec
    base = load_profile("paper").model
    if name == "everything":
        return base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(EVERYTHING)})
    if name == "backlash":
        return base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
            {"backlash": {"gap": 2e-6}})})
    return load_profile(name).model


def both(name, seed=5):
    pp = plant_params(profile_of(name))
    return ReferencePlant(pp, seed), Plant(pp, seed), pp


def assert_same_plant(a, b):
    assert a.mode == b.mode and a.breakaways == b.breakaways
    assert close(a.t, b.t, a.t)
    assert close(a.xs, b.xs, max(abs(a.xs), 1e-6))
    assert close(a.x, b.x, max(abs(a.x), 1e-6))
    assert close(a.v, b.v, max(abs(a.v), 1e-3))
    assert close(a.v_last_step_start, b.v_last_step_start, max(abs(a.v), 1e-3))


@pytest.mark.parametrize("name", SHIPPED + ("everything", "backlash"))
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


def test_backlash_lets_the_drive_cross_the_gap_before_the_slide():
    """With a gap, a reversal moves the drive by about the gap before the slide follows."""
    _, b, pp = both("backlash")
    f = 1.6 * pp.friction.static_N
    b.advance(f, 0.1)
    b.advance(0.0, 3.0)
    x_drive, x_slide = b.x, b.xs
    assert 0.9e-6 < x_drive - x_slide <= 1e-6 * (1 + 1e-9)   # pushed, then sprung back a little
    b.advance(-f, 0.2)
    b.advance(0.0, 3.0)
    assert 0.9e-6 < b.xs - b.x <= 1e-6 * (1 + 1e-9)          # pushed the other way
    assert (x_drive - b.x) > 2e-6 * 0.999                        # the drive crossed the gap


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
                                  "everything", "backlash"])
def test_a_simulator_session_is_the_same_for_a_seed(name):
    """Every kind of operation, twice from the same seed: the same samples to the bit (the
    noise from the stage's Generator, whether Python or a compiled loop reads it); another
    seed gives other readings.  (The session's gains suit the paper's stages, not the
    heavier emps-like drive, whose P move is not judged.)"""
    profile = profile_of(name)
    runs = [_session(open_stage(profile, "sim", seed)) for seed in (11, 11, 12)]
    (ops_a, a), (ops_b, b), (ops_c, _) = runs
    for o_a, o_b in zip(ops_a, ops_b):
        assert o_a.reason == o_b.reason and o_a.rested == o_b.rested
        for col, v in o_a.samples.items():
            np.testing.assert_array_equal(v, o_b.samples[col], err_msg=col)
    assert a.now() == b.now() and a.true_position() == b.true_position()
    if profile.sensor.noise_rms > 0:
        assert any(not np.array_equal(o_a.samples["position_m"], o_c.samples["position_m"])
                   for o_a, o_c in zip(ops_a, ops_c))
    pmove = ops_a[1]          # 20 um: the P move ends far nearer the target than it started
    assert name == "emps-like" or abs(pmove.end_position_m - pmove.info["target_m"]) < \
        0.2 * abs(pmove.start_position_m - pmove.info["target_m"])


def test_a_long_p_move_records_every_10_ms_until_its_timeout(paper):
    """A P move of 21.5 s that never rests (a force above the static friction, the target
    4.9 mm away: it slides all along): a record every 10 ms, the whole timeout."""
    stage = open_stage(paper, "sim", 2)
    op = stage.p_move(stage.read_position(1) + 4.9e-3, 1e7, 330.0, Settle(0.5, 1e-9), 21.5)
    assert op.reason == "timeout" and len(op.samples["time_s"]) == 2150
    assert np.all(np.diff(op.samples["position_true_m"]) >= 0)


def test_deadline_and_travel_end_the_loops(paper):
    stage = open_stage(paper, "sim", 4)
    stage.deadline_s = stage.now() + 0.37
    op = stage.p_move(stage.read_position(1) + 50e-6, 1e7, 600.0, Settle(0.5, 1e-9), 5.0)
    stage.deadline_s = math.inf
    assert op.reason == "aborted" and op.samples["time_s"][-1] <= 0.37 + 1e-9 + 0.01
    with pytest.raises(LimitError, match="travel limit"):
        stage.hold_force(900.0, 60.0, record_dt_s=0.1)
    assert stage.truth()["position_m"] > stage.limits.travel_max_m


def test_a_hold_settles_within_its_window(paper):
    """A pulse whose rest window ends it: rested, the readings' block means within the
    tolerance over the window's length at the end."""
    stage = open_stage(paper, "sim", 9)
    hold = stage.hold_force(0.4 * paper.friction.static, 60.0, record_dt_s=0.02)
    assert len(hold.samples["time_s"]) == 3000
    pulse = stage.pulse(1.3 * paper.friction.static, 0.03,
                        Settle(window_s=0.6, tol_m=4e-9, timeout_s=20.0))
    assert pulse.reason == "rested" and pulse.end_position_m != pulse.start_position_m


def test_the_kernel_cache_is_stamped_by_every_source_a_kernel_imports(tmp_path,
                                                                      monkeypatch):
    """numba keys a cache on the function's own file only; nanopos stamps each kernel's cache
    with a digest of its module and every nanopos module it imports, transitively: a change to
    any of them compiles afresh, a change elsewhere does not."""
    import shutil

    import nanopos_cli
    from nanopos_cli.physics import kernel_cache as jit
    root = tmp_path / "nanopos_cli"
    shutil.copytree(__import__("pathlib").Path(nanopos_cli.__file__).parent, root,
                    ignore=shutil.ignore_patterns("__pycache__", "_experiments"))
    monkeypatch.setattr(jit, "PACKAGE_ROOT", root)

    def stamp(module="nanopos_cli.backends.sim_loops"):
        jit.source_digest.cache_clear()
        return jit.source_digest(module)
    first = stamp()
    assert first == stamp()
    for rel in ("backends/sim_loops.py", "physics/kernel.py", "physics/jit.py"):
        text = (root / rel).read_text()
        (root / rel).write_text(text + "\n# changed\n")
        assert stamp() != first, rel
        (root / rel).write_text(text)
    assert stamp() == first
    (root / "cli" / "app.py").write_text("# changed\n")        # not a kernel's source
    assert stamp() == first
    jit.source_digest.cache_clear()


def test_a_kernel_numba_cannot_cache_is_compiled_uncached():
    """numba refuses a cache where it finds no place for a function's (here: its source is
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
