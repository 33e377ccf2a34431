"""diagnose on worlds it was not built from (tests/worlds.py: a prescribed motion and an
inverse dynamics of the test's own, effects of shapes the library lacks by construction,
coloured and heavy-tailed noise).  A record with an effect is modelled to within 10 % of its own
floor held out, or flagged structured; a clean record is clean.  The full table over many seeds
is tests/diagnose_worlds.py; here one seed of each world and clean records of both noises."""
import numpy as np
import pytest

from nanopos_cli.diagnose.core import Diagnosis
from nanopos_cli.diagnose.learner import learn, surrogate
from worlds import KINDS, floor, world

pytestmark = pytest.mark.slow


def _diagnose(kind, seed, noise_kind):
    w = world(kind, seed, noise_kind)
    d = Diagnosis().fit(w["time_s"], w["position_m"], w["force_N"])
    return d, d.report(), floor(d, w)


@pytest.mark.parametrize("seed,noise_kind", [(0, "coloured"), (1, "heavy"), (2, "heavy")])
def test_clean_records_are_clean(seed, noise_kind):
    _d, r, _floor = _diagnose(None, seed, noise_kind)
    assert r["structured"] is False
    assert r["effects"] == []
    lr = r["learner"]["after"]
    assert lr["heldout_explained_fraction"] <= lr["surrogate_explained_fraction"] + 0.03


# open: what these worlds leave (1.1 to 1.3 times the floor) is neither drawn by an effect nor
# seen by the learner on seed 0 (tests/diagnose_worlds.py measures every world on more seeds)
OPEN = {"travel_memory"}


@pytest.mark.parametrize("kind", [pytest.param(k, marks=pytest.mark.xfail(
    strict=True, reason="not yet modelled nor flagged")) if k in OPEN else k for k in KINDS])
def test_an_effect_of_any_shape_is_modelled_or_flagged(kind):
    _d, r, fl = _diagnose(kind, 0, "coloured")
    assert r["heldout_rms_before"] > 1.03 * fl or kind == "friction_lag"   # the world has one
    assert r["heldout_rms_after"] <= 1.10 * fl or r["structured"], (
        r["heldout_rms_after"] / fl, [e["name"] for e in r["effects"]])


def test_a_narrow_spot_is_drawn_by_a_refined_map():
    """A spot of extra friction 2 to 4 mm wide on 0.2 m: a few evenly spread knots and fine
    ones around the spot, within 5 % of the floor."""
    d, r, fl = _diagnose("spot", 0, "coloured")
    fm = [e for e in r["effects"] if e["name"] == "friction_map"]
    assert fm and r["data_driven"]["refined"]
    knots = np.array(fm[0]["params"]["positions_m"])
    assert np.min(np.diff(knots)) < 0.2 * np.max(np.diff(knots))      # fine where the spot is
    assert len(knots) <= 24
    assert r["heldout_rms_after"] <= 1.05 * fl


def test_a_viscous_map_is_found_and_runs_in_the_simulator():
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.config.params import plant_params
    from nanopos_cli.config.profile import StageProfile
    from nanopos_cli.diagnose.augmented import augmented_profile
    from nanopos_cli.physics.plant import Plant
    _d, r, fl = _diagnose("viscous_map", 0, "coloured")
    assert "viscous_map" in [e["name"] for e in r["effects"]]
    assert r["heldout_rms_after"] <= 1.05 * fl
    aug = StageProfile.model_validate(augmented_profile(load_profile("emps-like").model,
                                                        r["profile_fragment"]))
    vm = aug.effects.viscous_map
    assert vm is not None and len(vm.positions) == len(vm.factors)
    # the plant slides at (F - F_c) / (F_v m(x)) where the map is m(x)
    world = aug.model_copy(update={"effects": aug.effects.model_copy(update={
        "viscous_map": vm.model_copy(update={"positions": [0.0, 0.1], "factors": [1.0, 2.0]}),
        "friction_map": None, "force_map": None, "cogging": None})})
    p = Plant(plant_params(world))
    fc, fv = world.friction.coulomb, world.friction.viscous
    p.advance(3 * (fc + 0.05 * fv), 0.05)
    p.advance(fc + 0.05 * fv, 30.0)
    assert p.x > 0.1 and p.v == pytest.approx(0.025, rel=1e-3)


def test_the_surrogate_has_the_residuals_spectrum():
    rng = np.random.default_rng(0)
    e = rng.standard_t(3, 20000)
    r = np.zeros_like(e)
    for i in range(1, len(e)):
        r[i] = 0.9 * r[i - 1] + e[i]
    s = surrogate(r, np.random.default_rng(1))
    ac = lambda x, k: float(np.corrcoef(x[:-k], x[k:])[0, 1])      # noqa: E731
    for k in (1, 5, 20):
        assert ac(s, k) == pytest.approx(ac(r, k), abs=0.05)
    assert np.std(s) == pytest.approx(np.std(r), rel=0.1)


def test_the_learner_finds_a_function_no_basis_has():
    """A residual that is a function of position x speed (0.49 N rms in 0.60 N of coloured
    noise), no basis of the library's: explained held out beyond the surrogates, and speed
    and position are what the learner relies on."""
    w = world(None, 3, "coloured")
    d = Diagnosis().fit(w["time_s"], w["position_m"], w["force_N"])
    s = d.signals_
    x, v = s.q_raw_full[s.idx], np.abs(s.v)
    bump = 2.0 * np.exp(-0.5 * (((x - 0.1) / 0.02) ** 2 + ((v - 0.1) / 0.02) ** 2))
    out = learn(s, [d.design(s)], s.f + bump, floor_N=0.05)[0]
    assert out["structured"]
    ranked = list(out["importance"])
    assert ranked[0] == "speed" and "position" in ranked[:3]
