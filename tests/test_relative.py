"""Quantities relative to the stage profile: the shipped specs carry no stage's numbers, so the
same spec plans on stages of other scales (the resolved values are the profile's)."""
import pytest

from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile, load_spec, packaged_experiments
from nanopos_cli.config.relative import resolved
from nanopos_cli.errors import SpecError
from nanopos_cli.procedures.identify import plan_identify
from nanopos_cli.procedures.position import plan_position


@pytest.mark.parametrize("value,dimension,expected", [
    ("0.6 limit", "force", 600.0), ("1.25 Fs", "force", 342.5), ("2 Fc", "force", 304.0),
    ("342.5 N", "force", 342.5), (12.0, "force", 12.0), ("1 resolution", "length", 10e-9),
    ("3 noise", "length", 9e-9), ("2 nm", "length", 2e-9), ("resolution", "length", 10e-9)])
def test_resolved_on_the_paper_stage(value, dimension, expected, paper):
    assert resolved(value, dimension, paper, "f") == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("value", ["0.6 limits", "-1 Fs", "x Fs", "0 resolution", "10 furlongs"])
def test_bad_relative_values_name_the_field(value, paper):
    with pytest.raises(SpecError, match="field"):
        resolved(value, "force" if "Fs" in value or "limit" in value else "length", paper,
                 "field")


def test_the_shipped_position_spec_plans_on_each_stage():
    spec = load_spec(packaged_experiments() / "position.yaml", "position").model
    plans = {name: plan_position(spec, load_profile(name).model)
             for name in ("paper", "emps-like", "paper-macro")}
    assert plans["paper"].p.max_force_N == 1000.0 and plans["paper"].tolerance_m == 10e-9
    # the force limit: the braking curve brakes it (the predict rest rule)
    assert plans["emps-like"].p.max_force_N == pytest.approx(400.0)
    assert plans["emps-like"].tolerance_m == pytest.approx(50e-9)         # its encoder step
    assert plans["paper-macro"].tolerance_m == pytest.approx(10e-9)       # an ideal sensor


def test_identify_plan_resolves_its_forces():
    spec = load_spec(packaged_experiments() / "identify.yaml", "identify").model
    plan = plan_identify(spec, load_profile("emps-like").model)
    assert plan["ramp_max_force_N"] == pytest.approx(240.0)
    assert plan["approach_max_force_N"] == pytest.approx(240.0)
    assert PositionSpec().tolerance == "1 resolution"
