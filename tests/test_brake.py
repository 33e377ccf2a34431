"""The P move's braking curve (issue 15): the approach runs at the force limit and brakes onto
sqrt(2 a (|e| - d)), so a long move stops a standoff d before the target instead of
overshooting and coming back."""

import math

import numpy as np
import pytest

from nanopos_cli.backends.base import Brake, braked
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config import derived
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.errors import LimitError
from nanopos_cli.procedures.position import brake_of, plan_position

BRAKE = Brake(decel_m_per_s2=1e-3, gain_Ns_per_m=3.6e7, standoff_m=1e-6)


def test_the_curve_limits_the_p_force_only_when_too_fast():
    u = 1e3                          # P at its limit, 1 mm away
    # at rest far away: the curve asks for more than P, so P it is
    assert braked(u, 1e-3, 0.0, BRAKE) == u
    # faster than the curve allows (sqrt(2 a (e - d)) = 44.7 um/s at 2 um): it brakes
    v_curve = math.sqrt(2 * BRAKE.decel_m_per_s2 * 1e-6)
    assert braked(u, 2e-6, v_curve + 10e-6, BRAKE) == pytest.approx(-BRAKE.gain_Ns_per_m * 10e-6)
    # the same the other way round
    assert braked(-u, -2e-6, -(v_curve + 10e-6), BRAKE) == pytest.approx(
        BRAKE.gain_Ns_per_m * 10e-6)
    # within the standoff: braked to rest, no push on
    assert braked(100.0, 0.5e-6, 0.0, BRAKE) == 0.0
    assert braked(100.0, 0.5e-6, 1e-6, BRAKE) == pytest.approx(-BRAKE.gain_Ns_per_m * 1e-6)
    # moving away from the target (an overshoot): the P law pulls back
    assert braked(-50.0, -3e-6, 20e-6, BRAKE) == -50.0


def test_a_braking_curve_needs_positive_numbers(paper):
    stage = open_stage(paper, "sim", 0)
    with pytest.raises(LimitError, match="braking curve"):
        stage.p_move(1e-3, 1e8, 600.0, brake=Brake(0.0, 3.6e7, 1e-6))


@pytest.fixture(scope="module")
def moves(paper):
    """A 1 mm move of the paper stage with the plan's braking curve, and with the paper's P."""
    plan = plan_position(PositionSpec(target=1e-3), paper)
    p = plan.p
    args = (1e-3, p.gain_N_per_m, p.max_force_N, plan.p_settle, p.timeout_s, p.rate_Hz)
    braked_move = open_stage(paper, "sim", 3).p_move(*args, brake=brake_of(p))
    paper_move = open_stage(paper, "sim", 3).p_move(*args)
    return plan, braked_move, paper_move


def test_the_plan_derives_the_curve_from_the_profile(paper, moves):
    plan = moves[0]
    b = brake_of(plan.p)
    assert b.decel_m_per_s2 == pytest.approx(
        derived.BRAKE_MARGIN * (plan.p.max_force_N + paper.friction.coulomb) / paper.mass)
    assert b.gain_Ns_per_m == pytest.approx(paper.mass / derived.BRAKE_RESPONSE_S)
    assert b.standoff_m == pytest.approx(derived.BRAKE_STANDOFF * plan.p_threshold_m)
    # the paper's law on request
    paper_law = plan_position(PositionSpec(target=1e-3, p_control={"brake": 0}), paper).p
    assert brake_of(paper_law) is None
    # the full force limit with the curve, 0.6 of it without
    assert plan.p.max_force_N == paper.limits.max_force
    assert paper_law.max_force_N == pytest.approx(0.6 * paper.limits.max_force)


def test_a_long_move_stops_at_the_standoff_without_overshoot(moves):
    plan, move, paper_move = moves
    d = plan.p.brake_standoff_m
    x = move.samples["position_true_m"]
    assert move.rested
    assert np.max(x) < 1e-3                           # never past the target
    short = 1e-3 - x[-1]
    assert 0.5 * d < short < 1.2 * d                 # at the standoff (lag costs a little)
    # the paper's P overshoots by tens of micrometres and takes longer to rest
    assert np.max(paper_move.samples["position_true_m"]) > 1e-3 + 20e-6
    assert move.samples["time_s"][-1] < paper_move.samples["time_s"][-1] - 1.0


def test_the_standoff_is_inside_the_pulses_reach(paper, moves):
    """Where the curve stops, the adaptive pulses take over: less than the P threshold away."""
    plan, move, _ = moves
    assert 1e-3 - move.end_position_m < plan.p_threshold_m
