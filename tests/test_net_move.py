"""Pulses planned below the pre-sliding range (control/net_move.py): the width for a net move
from the controller's twin of the contact, and the stage's width scale learned from moves."""

import math

import pytest

from nanopos_cli.control.net_move import NetMovePlanner
from nanopos_cli.control.rest import RestModel

AMP = 342.5          # the paper stage's pulse amplitude, N


def _planner(model):
    return NetMovePlanner(model, AMP, 2e-3, 0.2, 0.8, 1.0)


def _stage_move(plant, width_s, direction, bias_N=0.0, horizon_s=20.0):
    """Fire a pulse on ``plant`` (moved), return its net move rest to rest along direction."""
    before = plant.clone()
    before.advance(0.0, horizon_s)
    plant.advance(direction * AMP + bias_N, width_s)
    after = plant.clone()
    after.advance(0.0, horizon_s)
    return (after.xs - before.xs) * direction


@pytest.fixture(scope="module")
def model(paper):
    return RestModel(paper, observe_s=4.0)


def test_short_pulses_only_strain_the_contact(model):
    """What sets the plan: below ~11 ms a pulse's b t^2 (tens of nm) springs back almost
    whole; the net move then rises steeply, and a long pulse keeps b t^2 less about the
    elastic range (0.1 N over 2.26 N/um: 44 nm)."""
    pl = _planner(model)
    b = (AMP - 152.0) / model.params.mass_kg
    assert pl.net_move(8e-3, 1.0) < 0.05 * b * 8e-3 ** 2
    assert pl.net_move(14e-3, 1.0) > 3 * pl.net_move(12e-3, 1.0) > 0
    long = pl.net_move(60e-3, 1.0)
    assert 0.85 * (b * 0.06 ** 2 - 44e-9) < long < b * 0.06 ** 2


def test_the_planned_width_makes_the_move_on_the_model_itself(model):
    """On a stage that is the controller's model (no scatter), each planned pulse lands the
    wanted net move, also fired 0.3 s after the last one while it still springs back, in
    either direction; the scale it learns stays 1."""
    pl = _planner(model)
    stage = model.preloaded(1.0)
    since = None
    for e in (700e-9, -40e-9, 10e-9, 5e-9, -3e-9, 25e-9):
        w = pl.width(e, since)
        d = 1.0 if e > 0 else -1.0
        if since is not None:
            stage.advance(0.0, since)
        moved = _stage_move(stage.clone(), w, d)
        assert moved == pytest.approx(abs(e), rel=0.01, abs=0.05e-9)
        stage.advance(d * AMP, w)
        pl.update(d, w, moved)
        assert pl.scale(d) == pytest.approx(1.0, abs=2e-3)
        since = 0.3


def test_the_width_scale_follows_a_stage_with_more_friction(paper):
    """The stage's Coulomb friction 10 % above the model's: eq. (2), b = F (F - Fc) / (2 M Fc),
    gives it 0.836 of the model's b, so widths scale by the square root of that (0.914).  From 700 nm the planner learns it from the first pulse and is within 2 nm in at
    most three pulses."""
    stage_profile = paper.model_copy(update={"friction": paper.friction.model_copy(
        update={"coulomb": 1.1 * paper.friction.coulomb})})
    stage = RestModel(stage_profile, observe_s=4.0).preloaded(1.0)
    pl = _planner(RestModel(paper, observe_s=4.0))
    fc = paper.friction.coulomb
    expected = math.sqrt((AMP - 1.1 * fc) / (1.1 * fc) / ((AMP - fc) / fc))
    e, pulses = 700e-9, 0
    while abs(e) > 2e-9:
        assert pulses < 3
        w = pl.width(e)
        d = 1.0 if e > 0 else -1.0
        moved = _stage_move(stage, w, d)
        stage.advance(0.0, 20.0)
        pl.update(d, w, moved)
        e -= d * moved
        pulses += 1
    assert pl.scale(1.0) == pytest.approx(expected, abs=0.03)


def test_a_pulse_that_did_not_move_makes_the_next_one_longer(model):
    pl = _planner(model)
    w = pl.width(5e-9)
    pl.update(1.0, w, 0.0)
    assert pl.scale(1.0) < 1.0
    assert pl.width(5e-9) > w


def test_the_plan_uses_the_twin_below_the_step_only(paper):
    from nanopos_cli.config.experiments import PositionSpec
    from nanopos_cli.procedures.position import plan_position

    def plan(tolerance, controller="adaptive"):
        spec = PositionSpec.model_validate({"target": "10um", "tolerance": tolerance})
        return plan_position(spec, paper, controller)
    assert plan("5nm").derived["pulse_widths"] == "net_move"
    assert plan("5nm").adaptive.planner is not None
    assert plan("1 resolution").derived["pulse_widths"] == "power_law"
    assert plan("5nm", "fixed-pulse").derived["pulse_widths"] == "power_law"


def test_runs_of_one_plan_do_not_share_the_twin(paper):
    """Each run adapts its own copy: one plan run twice on the same seed gives the same run,
    and the plan's own planner is never moved."""
    from nanopos_cli.config.experiments import PositionSpec
    from nanopos_cli.procedures.montecarlo import position_once
    from nanopos_cli.procedures.position import plan_position
    spec = PositionSpec.model_validate({"target": "10um", "tolerance": "5nm"})
    plan = plan_position(spec, paper)
    x0 = plan.adaptive.planner.twin.xs
    a, b = (position_once(spec, paper, 1003, plan=plan) for _ in range(2))
    keys = ("final_error_m", "pulses", "settle_time_s", "held_error_true_m", "b_final")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}
    assert plan.adaptive.planner.twin.xs == x0 and plan.adaptive.planner.lnc[1.0] == 0.0


def test_a_null_pulse_below_the_informative_move_lengthens_the_next(model):
    """A wanted move below what tells the width: a pulse that left nothing lowers the scale
    by a step, so the next width for the same move is longer."""
    pl = _planner(model)
    e = 0.5 * pl._floor[1.0]
    w = pl.width(e)
    pl.update(1.0, w, 0.0)
    assert pl.width(e) > w
