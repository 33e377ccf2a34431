"""The controllers on the simulator: adaptive beats fixed b and P control."""

import math

import numpy as np
import pytest

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.control.adaptive import AdaptivePulseWidth
from nanopos_cli.errors import LimitError
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.montecarlo import position_once
from nanopos_cli.procedures.position import plan_position


def _plant_eq3(b_true_scale=1.0):
    """A plant that moves exactly eq. (3) with Coulomb friction scaled (a wrong preset)."""
    def move(width, force):
        return closed.eq3_displacement(force, width, 0.723e6, 152 * b_true_scale, 967167)
    return move


@pytest.mark.parametrize("scale", [0.7, 1.0, 1.4])
def test_adaptive_converges_on_eq3_plant(scale):
    move = _plant_eq3(scale)
    ctrl = AdaptivePulseWidth(b0=closed.b_coefficient(342.5, 0.723e6, 152), amplitude_N=342.5)
    x, target = 0.0, 2e-6
    for k in range(12):
        e = target - x
        if abs(e) < 5e-9:
            break
        cmd = ctrl.command(e)
        d = move(cmd.width_s, cmd.force_N)
        ctrl.update(cmd, d)
        x += d
    assert abs(target - x) < 5e-9 and k <= 6


def test_fixed_b_is_slower_with_a_wrong_preset():
    move = _plant_eq3(1.4)     # b about 0.6 of the preset: under-shoots every time
    def pulses(adapt):
        ctrl = AdaptivePulseWidth(b0=closed.b_coefficient(342.5, 0.723e6, 152),
                                  amplitude_N=342.5, adapt=adapt)
        x = 0.0
        for k in range(40):
            e = 2e-6 - x
            if abs(e) < 5e-9:
                return k
            cmd = ctrl.command(e)
            d = move(cmd.width_s, cmd.force_N)
            ctrl.update(cmd, d)
            x += d
        return 40
    assert pulses(True) < pulses(False)


def test_spring_back_pulse_grows_width():
    ctrl = AdaptivePulseWidth(b0=3e-4, amplitude_N=342.5)
    c1 = ctrl.command(50e-9)
    ctrl.update(c1, 0.0)          # the contact only deformed and sprang back
    c2 = ctrl.command(50e-9)
    assert c2.width_s > c1.width_s


def test_a_pulse_against_the_previous_one_learns_its_own_b():
    """Where a pulse reverses the previous one the contact it starts from is strained the
    other way, and the same width moves the stage less (paper stage with a 55 N force at the
    target: 22 nm for 16 ms after a reversal, 60 nm for 14 ms after a pulse the same way).
    Such pulses have their own model: learning from them leaves the same-direction one."""
    ctrl = AdaptivePulseWidth(b0=3e-4, amplitude_N=342.5)
    up = ctrl.command(50e-9)
    ctrl.update(up, 50e-9)
    b_up = ctrl.b_estimate(1.0)
    down = ctrl.command(-50e-9)            # against the last pulse: its own model, started
    assert ctrl.b_estimate(-1.0) == pytest.approx(ctrl.b_[1.0])   # from the + one
    ctrl.update(down, -10e-9)             # it moved a fifth of what was asked
    assert ctrl.b_[-2.0] < 0.5 * ctrl.b_[1.0]
    b_reversal = ctrl.b_[-2.0]
    again = ctrl.command(-40e-9)          # the same way as the last: the other model
    ctrl.update(again, -80e-9)            # (it moved twice what was asked)
    assert ctrl.b_[-2.0] == b_reversal    # untouched by a pulse the same way
    assert ctrl.b_[-1.0] > ctrl.b_[-2.0]
    assert ctrl.b_[1.0] == pytest.approx(b_up)
    # off: one model per direction, as before
    one = AdaptivePulseWidth(b0=3e-4, amplitude_N=342.5, after_reversal=False)
    assert set(one.b_) == {1.0, -1.0}


@pytest.mark.parametrize("target", [10e-6, 1e-3])
def test_adaptive_reaches_tolerance_on_paper_stage(paper, target):
    r = position_once(PositionSpec(target=target), paper, seed=2)
    assert r["stop_reason"] == "within_tolerance"
    assert abs(r["final_error_true_m"]) <= 10e-9
    assert r["p_phase"]["used"]


def test_p_control_alone_stalls_with_steady_error(paper):
    r = position_once(PositionSpec(target=10e-6), paper, seed=2, controller="p")
    assert r["stop_reason"] == "p_rest"
    assert abs(r["final_error_true_m"]) > 50e-9          # far outside the 20 nm band
    assert abs(r["final_error_true_m"]) < 1.2 * paper.friction.static / 1e8 + 2e-6


def test_target_beyond_travel_refused_before_anything_moves(paper):
    with pytest.raises(LimitError, match="outside the travel"):
        plan_position(PositionSpec(target=6e-3), paper)
    stage = open_stage(paper, "sim")
    with pytest.raises(LimitError):
        stage.p_move(-7e-3, 1e8, 600)
    assert stage.true_position() == 0.0 and stage.now() == 0.0
    with pytest.raises(LimitError):
        stage.pulse(5000.0, 0.01)
    assert stage.now() == 0.0


def test_amplitude_below_static_friction_refused(paper):
    spec = PositionSpec(target=10e-6, adaptive={"amplitude": "0.9 Fs"})
    with pytest.raises(LimitError, match="never break away"):
        plan_position(spec, paper)


def test_escalation_raises_the_amplitude_and_rescales_b():
    c = AdaptivePulseWidth(b0=3e-4, amplitude_N=342.5, b_floor=6e-6)
    for _ in range(12):                          # pulses that never break away
        c.update(c.command(70e-9), 0.0)
    cmd = c.command(70e-9)
    assert c.at_floor(cmd.direction, cmd.width_s)
    assert c.escalate(1.1, 152.0, 600.0)
    assert c.amplitude_N == pytest.approx(376.75)
    want = 3e-4 * 376.75 * (376.75 - 152.0) / (342.5 * (342.5 - 152.0))
    assert c.b_estimate(1.0) == pytest.approx(want, rel=1e-9)
    assert c.command(70e-9).force_N == pytest.approx(376.75)
    assert not AdaptivePulseWidth(b0=3e-4, amplitude_N=600.0).escalate(1.1, 152.0, 600.0)


def test_undeclared_friction_above_the_amplitude_is_escalated_through():
    """paper-ripple, seed 0: the ripple (+-20 %, undeclared) and the scatter put the local
    static friction above 1.25 F_s of the model; without escalation the run ends at
    max_pulses 120 nm off."""
    from nanopos_cli.config.loading import load_profile, load_spec
    prof = load_profile("paper-ripple").model
    spec = load_spec(None, "position").model.model_copy(update={"hold": 0.0})
    out = position_once(spec, prof, 0)
    assert out["stop_reason"] == "within_tolerance"
    assert out["amplitude_escalations"] >= 1
    assert abs(out["final_error_true_m"]) <= 10e-9


def test_a_confirmation_window_keeps_the_result_after_the_hold():
    """The window rule (rest: window), paper stage, 10 um, the P phase the paper's law at
    600 N: some runs stop within 10 nm and are outside 10 nm 60 s later with no drive (the
    contact went on springing back; about 3 % of seeds, 9 of 1000-1299 on one noise stream).
    The first such seed from 1000 on is found here; with one more rest window and reading
    before the stop is final (confirm_windows: 1) the same run goes on and stays within
    10 nm."""
    from nanopos_cli.config.experiments import PControlSpec
    from nanopos_cli.config.loading import load_profile, load_spec
    prof = load_profile("paper").model
    spec = load_spec(None, "position").model.model_copy(update={
        "rest": "window", "p_control": PControlSpec(max_force="0.6 limit", brake=0)})
    for seed in range(1000, 1300):
        plain = position_once(spec, prof, seed)
        if abs(plain["final_error_true_m"]) <= 10e-9 < abs(plain["held_error_true_m"]):
            break
    else:
        pytest.fail("no seed of 1000-1299 lost its result in the hold")
    sure = position_once(spec.model_copy(update={"confirm_windows": 1}), prof, seed)
    assert sure["stop_reason"] == "within_tolerance"
    assert abs(sure["held_error_true_m"]) <= 10e-9
    assert sure["settle_time_s"] > plain["settle_time_s"]


def test_a_declared_force_map_is_simulated_and_fed_forward():
    """The plant feels a force map's force where it is; a model that declares it feeds its
    opposite forward at the target, and its rest model starts there."""
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.config.params import plant_params
    from nanopos_cli.config.profile import StageProfile
    from nanopos_cli.control.local_model import local_model
    from nanopos_cli.physics.plant import Plant
    paper = load_profile("paper").model
    d = paper.model_dump(mode="json", by_alias=True, exclude_none=True)
    d["effects"] = {"force_map": {"positions": ["0 mm", "2 mm"], "forces": ["-10 N", "30 N"]}}
    prof = StageProfile.model_validate(d)
    plant = Plant(plant_params(prof), x0_m=1e-3)
    assert plant.external_force(1e-3) == pytest.approx(10.0)
    assert plant.external_force(5e-3) == pytest.approx(30.0)       # constant beyond the ends
    assert local_model(prof, 1.5e-3).bias_N == pytest.approx(-20.0)
    assert local_model(paper, 1.5e-3).bias_N == 0.0


def test_the_adaptation_is_weighted_least_squares():
    """The recursive step, fed measurements one at a time, is the batch least-squares fit of
    ln d = ln b' + p ln(t / t_ref) with exponential forgetting and the prior as a weighted
    pseudo-measurement (where no bound or cap acts)."""
    rng = np.random.default_rng(11)
    for lam in (1.0, 0.8):
        ctrl = AdaptivePulseWidth(b0=2.3e-4, amplitude_N=300.0, forgetting=lam,
                                  exponent_bounds=(-50.0, 50.0))
        m = ctrl._models[1.0]
        theta0, P0 = np.array([m.lnb, m.p]), np.array(m.P).reshape(2, 2)
        phis = rng.normal(0, 1.0, 8)
        ys = -14 + 2.6 * phis + rng.normal(0, 0.2, 8)
        for phi1, y in zip(phis, ys):
            ctrl._rls(m, float(phi1), float(y), -math.inf)
        n = len(phis)
        w = lam ** (n - 1 - np.arange(n))
        X = np.column_stack([np.ones(n), phis])
        info = lam ** n * np.linalg.inv(P0) + X.T @ (w[:, None] * X)
        rhs = lam ** n * np.linalg.inv(P0) @ theta0 + X.T @ (w * ys)
        np.testing.assert_allclose([m.lnb, m.p], np.linalg.solve(info, rhs), rtol=1e-9)
        np.testing.assert_allclose(np.array(m.P).reshape(2, 2), np.linalg.inv(info),
                                   rtol=1e-9)


def test_runs_from_one_plan_are_the_runs_of_their_own_plans():
    """``position --runs`` plans once: each run starts from ``plan.fresh()`` (the law as
    planned, its amplitude too after an escalation), and gives what a run planned for itself
    gives, field for field (paper-ripple escalates its amplitude)."""
    from nanopos_cli.config.loading import load_profile, load_spec
    for name in ("paper", "paper-ripple"):
        prof = load_profile(name).model
        spec = load_spec(None, "position").model.model_copy(update={"hold": 0.0})
        shared = plan_position(spec, prof)
        for seed in (0, 1, 2):
            own = position_once(spec, prof, seed)
            reused = position_once(spec, prof, seed, plan=shared)
            own.pop("wall_s"), reused.pop("wall_s")
            assert own == reused
        assert shared.adaptive.history_ == []            # the shared plan never ran
