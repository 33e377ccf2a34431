"""Eq. (3) is exact for a pure macro pulse: the simulator must agree with it."""
import pytest

from nanopos_cli.backends.base import Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.physics import pulse as closed

# physics.md section 2, computed independently there
TABLE_UM = {0.01: (0.0297, 0.0292), 0.02: (0.119, 0.115), 0.05: (0.742, 0.689),
            0.1: (2.969, 2.572), 0.2: (11.874, 9.095), 1.0: (296.85, 120.06)}


@pytest.mark.parametrize("width", sorted(TABLE_UM))
def test_closed_forms_match_physics_table(width):
    eq2, eq3 = TABLE_UM[width]

    def half_digit(v):     # the table is rounded: half a unit of its last printed digit
        return 0.5 * 10 ** (len(repr(v).split(".")[1].rstrip("0")) * -1) if "." in repr(v) else 0.5
    assert closed.eq2_displacement(342.5, width, 0.723e6, 152) * 1e6 == \
        pytest.approx(eq2, abs=half_digit(eq2))
    assert closed.eq3_displacement(342.5, width, 0.723e6, 152, 967167) * 1e6 == \
        pytest.approx(eq3, abs=half_digit(eq3))


def test_departure_widths():
    assert closed.quadratic_departure_width(342.5, 0.723e6, 152, 967167, 0.03) == \
        pytest.approx(0.020, rel=0.05)
    assert closed.quadratic_departure_width(342.5, 0.723e6, 152, 967167, 0.10) == \
        pytest.approx(0.072, rel=0.05)


def test_eq2_is_small_width_limit_of_eq3():
    r = closed.eq3_displacement(342.5, 1e-4, 0.723e6, 152, 967167) / \
        closed.eq2_displacement(342.5, 1e-4, 0.723e6, 152)
    assert r == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("width", [0.02, 0.2, 1.0])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_simulator_matches_eq3_on_paper_macro(paper_macro, width, sign):
    stage = open_stage(paper_macro, "sim", seed=3)
    op = stage.pulse(sign * 342.5, width, Settle(window_s=1.0, tol_m=1e-12, timeout_s=60))
    expect = closed.eq3_displacement(sign * 342.5, width, 0.723e6, 152, 967167)
    assert op.rested
    assert op.displacement_m == pytest.approx(expect, rel=5e-3)      # the 0.5 %
    assert stage.true_position() == pytest.approx(expect, rel=1e-9)  # in fact to rounding


@pytest.mark.parametrize("width,lo,hi", [(0.01, 0.0, 0.2), (0.02, 0.3, 0.8), (0.2, 0.97, 1.0)])
def test_presliding_difference_is_visible(paper, width, lo, hi):
    """With the pre-sliding model on, short pulses spring back (net move far below eq. 3);
    long ones lose only the slide's elastic range (tens of nm)."""
    from dataclasses import replace

    from nanopos_cli.config.params import plant_params
    from nanopos_cli.physics.plant import Plant
    pp = replace(plant_params(paper), macro_scatter=0.0, micro_scatter=0.0)
    plant = Plant(pp)
    plant.advance(342.5, width)
    plant.advance(0.0, 60.0)
    eq3 = closed.eq3_displacement(342.5, width, 0.723e6, 152, 967167)
    assert lo * eq3 <= plant.x <= hi * eq3
