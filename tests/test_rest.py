"""Issue 15: where the stage will rest, before it does (control/rest.py), and the damped
approach of the P phase."""

import math

import numpy as np
import pytest

from nanopos_cli.backends.base import Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.control.rest import (
    HISTORY_SPREAD_MAX,
    K_SIGMA,
    RestEstimate,
    RestModel,
    decide,
    fit_rest,
    history_spread,
)
from nanopos_cli.procedures.montecarlo import position_once
from nanopos_cli.procedures.position import plan_position


@pytest.fixture(scope="module")
def model(paper):
    return RestModel(paper, observe_s=4.0)


def test_the_models_spring_back_is_its_contact_returning(paper, model):
    """After a long pulse the contact has fully slipped: the spring-back is the slide's
    friction over the unloading stiffness k1 + k2, plus what the hysteresis adds, and it
    points back against the pulse; the coasting time matches eq. (3)'s stop."""
    ps = paper.presliding
    sb = model.after_pulse(342.5, 0.06)
    assert model.largest_amplitude_m(342.5, 0.2) == pytest.approx(abs(sb.amplitude_m), rel=0.01)
    elastic = ps.slide_friction / (ps.k1 + ps.k2)
    assert 0.9 * elastic < sb.amplitude_m < 1.25 * elastic
    assert model.after_pulse(-342.5, 0.06).amplitude_m == pytest.approx(-sb.amplitude_m, rel=1e-6)
    M, fc, c = paper.mass, paper.friction.coulomb, paper.friction.viscous
    v_end = (342.5 - fc) / c * (1 - math.exp(-c * 0.06 / M))
    assert sb.stop_after_s == pytest.approx(M / c * math.log(1 + c * v_end / fc), abs=2e-3)
    assert sb.y(np.array([0.0]))[0] == 1.0 and abs(sb.y(np.array([4.0]))[0]) < 0.1
    # a short pulse barely loads the contact: a much smaller spring-back
    assert abs(model.after_pulse(342.5, 0.004).amplitude_m) < 0.2 * sb.amplitude_m


def test_fit_is_exact_on_the_models_own_noise_free_motion(model):
    sb = model.after_pulse(342.5, 0.03)
    tau = np.arange(0.02, 0.6, 1e-3)
    x = 1e-5 + 0.8 * sb.amplitude_m * sb.y(tau)          # friction scatter: another amplitude
    est = fit_rest(sb, tau, x, model.reading_sd_m)
    assert est.position_m == pytest.approx(1e-5, abs=1e-13)
    assert est.consistent


def _fit_in_numpy(sb, tau, x, reading_sd):
    """control/rest.fit_rest as numpy array operations (what rest_fit.py compiles)."""
    n = x.size
    y = sb.y(tau)
    xm = x.mean()
    if sb.shape.size == 0 or np.ptp(y) < 1e-9:
        resid, rest, now, var00, params = x - xm, xm, xm, 1.0 / n, 1
    else:
        dy = y - y.mean()
        slope = dy @ (x - xm) / (dy @ dy)
        rest = xm - slope * y.mean()
        fit = rest + slope * y
        resid, now, var00, params = x - fit, fit[-1], 1.0 / n + y.mean() ** 2 / (dy @ dy), 2
    rms = math.sqrt(resid @ resid / max(1, n - params))
    sd = max(rms, reading_sd, 1e-15)
    third = resid[-max(4, n // 3):]
    trend_ok = abs(third.mean()) <= K_SIGMA * sd / math.sqrt(third.size)
    return rest, now, sd * math.sqrt(var00), rms <= 1.5 * max(reading_sd, 1e-15) and trend_ok


@pytest.mark.parametrize("case", range(8))
def test_the_compiled_fit_is_the_least_squares_fit(model, case):
    """rest_fit.py against the same fit in numpy: noisy readings from before the model's
    stop (the shape's 1), over it and past its tabulated end (its 0), fitted from an index on,
    with a shape and without one (the mean), a stage at rest and one still creeping."""
    rng = np.random.default_rng(case)
    sb = model.after_pulse(342.5, [0.004, 0.03, 0.2][case % 3])
    if case == 7:
        sb = type(sb)(sb.stop_after_s, sb.tau_s[:0], sb.shape[:0], 0.0)
    tau = np.sort(rng.uniform(-0.05, 4.5 if case == 6 else 1.2, 300))
    x = 1e-5 + 0.9 * sb.amplitude_m * sb.y(tau) + rng.normal(0, 3e-9, tau.size)
    if case in (2, 5):
        x += 150e-9 * tau
    start = [0, 17, 0, 120, 296, 40, 0, 3][case]
    est = fit_rest(sb, tau, x, model.reading_sd_m, start)
    if tau.size - start < 4:
        assert est is None
        return
    rest, now, se, consistent = _fit_in_numpy(sb, tau[start:], x[start:], model.reading_sd_m)
    assert est.position_m == pytest.approx(rest, rel=1e-12, abs=1e-18)
    assert est.now_m == pytest.approx(now, rel=1e-12, abs=1e-18)
    assert est.se_m == pytest.approx(se, rel=1e-9)
    assert est.samples == tau.size - start and est.consistent == consistent


def test_a_stage_still_moving_is_not_consistent(model):
    sb = model.after_pulse(342.5, 0.03)
    tau = np.arange(0.02, 0.6, 1e-3)
    x = 1e-5 + sb.amplitude_m * sb.y(tau) + 200e-9 * tau   # a creep the model does not have
    assert not fit_rest(sb, tau, x, model.reading_sd_m).consistent


def test_decisions():
    tol, guard = 10e-9, 1.4e-9
    near = RestEstimate(2e-9, 3e-9, 0.5e-9, 500, True)
    assert decide(near, 0.0, tol, guard) == "stop"
    # at rest within tolerance, but now still outside it: read on
    assert decide(RestEstimate(2e-9, 12e-9, 0.5e-9, 500, True), 0.0, tol, guard) is None
    far = RestEstimate(300e-9, 320e-9, 10e-9, 100, True)
    assert decide(far, 0.0, tol, guard) == "pulse"
    # far, but not known well enough to plan the width
    assert decide(RestEstimate(300e-9, 320e-9, 20e-9, 100, True), 0.0, tol, guard) is None
    # near the edge: neither decision with K_SIGMA standard errors to spare
    assert decide(RestEstimate(9e-9, 9e-9, 1e-9, 500, True), 0.0, tol, guard) is None
    assert decide(RestEstimate(2e-9, 2e-9, 0.1e-9, 500, False), 0.0, tol, guard) is None
    assert K_SIGMA >= 3


def test_a_rest_at_the_tolerance_edge_is_pulsed_from_once_the_watch_has_waited():
    """8.7 nm at rest, known to 0.07 nm (the fit's floor): 8.7 + 1.4 + 3 x 0.07 > 10 nm, no stop
    can be shown, nor is it outside by 3 standard errors.  Read on at first; once the watch has
    waited a rest window, and no stop could be shown by its end either, pulse."""
    tol, guard = 10e-9, 1.4e-9
    edge = RestEstimate(8.7e-9, 8.7e-9, 0.07e-9, 4000, True)
    assert decide(edge, 0.0, tol, guard) is None
    assert decide(edge, 0.0, tol, guard, se_at_end_m=0.05e-9) == "pulse"
    # a stop that more reading can still show is waited for
    soon = RestEstimate(8.0e-9, 8.0e-9, 0.4e-9, 800, True)     # known to plan a pulse
    assert decide(soon, 0.0, tol, guard) is None
    assert decide(soon, 0.0, tol, guard, se_at_end_m=0.15e-9) is None   # 9.85 nm by the end
    assert decide(soon, 0.0, tol, guard, se_at_end_m=0.25e-9) == "pulse"  # 10.15 nm
    # and a rest not known well enough to plan a pulse is read on, patient or not
    vague = RestEstimate(9.5e-9, 9.5e-9, 1.0e-9, 800, True)
    assert decide(vague, 0.0, tol, guard, se_at_end_m=0.5e-9) is None


def test_the_prediction_is_calibrated_on_the_simulated_stage(paper, model):
    """Paper stage, 6 seeds x 5 pulses of 2 to 60 ms from a P-phase rest: the rest position
    predicted from the first 0.8 s of 1 kHz readings after the pulse, against the true rest
    10 s later.  Measured: 1.0 nm RMS, 90 % within 3 standard errors; the linear oscillation
    alone (no hysteresis) is biased by about 4 nm after a long pulse."""
    errs, z = [], []
    for seed in range(6):
        st = open_stage(paper, seed=seed)
        st.p_move(10e-6, 1.03e8, 600, Settle(0.5, 10e-9, 30), 60, 200)
        st.hold_force(0.0, 5.0)
        for w in (0.06, 0.03, 0.015, 0.006, 0.002):
            f = 342.5 if st.true_position() < 10e-6 else -342.5
            st.pulse(f, w, None)
            t_end = st.now()
            sb = model.after_pulse(f, w)
            r = st.hold_force(0.0, 0.8, record_dt_s=1e-3)
            tau = r.samples["time_s"] - t_end - sb.stop_after_s
            keep = tau >= 0.3 * sb.stop_after_s + 5e-3
            est = fit_rest(sb, tau[keep], r.samples["position_m"][keep], model.reading_sd_m)
            st.hold_force(0.0, 10.0, record_dt_s=1.0)
            errs.append(est.position_m - st.true_position())
            z.append(abs(errs[-1]) / est.se_m)
    errs, z = np.array(errs), np.array(z)
    assert np.sqrt(np.mean(errs ** 2)) < 2.0e-9
    assert np.mean(z <= K_SIGMA) >= 0.9


def test_auto_predicts_only_where_the_history_does_not_matter(paper):
    """rest: auto -> predict on the paper stage (the three histories' spring-backs agree to
    18 %), window on paper-slide (a 1 N slide: pre-sliding over micrometres, the histories
    differ by 99 %); the spread is in the plan."""
    from nanopos_cli.config.loading import load_profile
    slide = load_profile("paper-slide").model
    fast, slow = plan_position(PositionSpec(), paper), plan_position(PositionSpec(), slide)
    assert fast.rest_rule == "predict" and slow.rest_rule == "window"
    assert fast.derived["rest_history_spread"] <= HISTORY_SPREAD_MAX < 0.9 <= \
        slow.derived["rest_history_spread"]
    forced = plan_position(PositionSpec(rest="predict"), slide)
    assert forced.rest_rule == "predict"
    m = RestModel(paper)
    assert history_spread(m, 342.5, (0.05, 0.1, 0.2)) < 0.01      # long pulses slip through


def test_predicted_rest_stops_sooner_and_the_result_stays(paper):
    """The same world (seed 3), both rules: the predict rule stops within 10 nm, stays there
    after the 60 s hold, and takes less stage time than waiting for settle windows."""
    fast = position_once(PositionSpec(target=10e-6), paper, seed=3)
    slow = position_once(PositionSpec(target=10e-6, rest="window"), paper, seed=3)
    assert fast["rest_rule"] == "predict" and slow["rest_rule"] == "window"
    assert fast["stop_reason"] == "within_tolerance"
    assert abs(fast["final_error_true_m"]) <= 10e-9 and abs(fast["held_error_true_m"]) <= 10e-9
    assert fast["rest_watch"]["decided"] == fast["pulses"]
    assert fast["settle_time_s"] < 0.5 * slow["settle_time_s"]


def test_damping_brakes_a_long_approach(paper):
    """1 mm with the paper's P law overshoots by tens of micrometres at the force limit's top
    speed (68.5 um on seed 0); with critical damping of the loop during the approach
    (p_control.damping: auto) it brakes before the target instead (7.0 um)."""
    def overshoot(kd):
        st = open_stage(paper, seed=0)
        op = st.p_move(1e-3, 1.03e8, 600, Settle(0.5, 10e-9, 30), 60, 200, damping_Ns_per_m=kd)
        return float(np.max(op.samples["position_true_m"])) - 1e-3, op.end_position_m
    from nanopos_cli.config.derived import p_damping
    kd = p_damping(paper, 1.03e8)
    assert kd == pytest.approx(2 * math.sqrt(1.03e8 * paper.mass) - paper.friction.viscous)
    plain, _ = overshoot(0.0)
    damped, end = overshoot(kd)
    assert plain > 20e-6 and damped < 0.2 * plain
    assert abs(end - 1e-3) < 3e-6
