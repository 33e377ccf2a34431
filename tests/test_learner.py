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


@pytest.mark.parametrize("kind", KINDS)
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


def test_friction_of_position_and_speed_is_drawn_by_the_joint_map():
    """Random smooth friction of position and speed: a time drift stands in for part of it
    when the maps are tried one at a time (1.16 times the floor on this record); the joint map
    (friction and viscous maps on shared knots) draws it, and its profile fragment is the two
    maps the simulator uses."""
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.config.profile import StageProfile
    from nanopos_cli.diagnose.augmented import augmented_profile
    _d, r, fl = _diagnose("position_speed", 1, "heavy")
    joint = [e for e in r["effects"] if e["name"] == "friction_speed_map"]
    assert joint and r["data_driven"]["joint_map"]["heldout_rms_after"] <= \
        r["data_driven"]["joint_map"]["heldout_rms_before"] * 0.975
    assert r["heldout_rms_after"] <= 1.05 * fl
    p = joint[0]["params"]
    assert len(p["friction_factors"]) == len(p["viscous_factors"]) == len(p["positions_m"])
    aug = StageProfile.model_validate(augmented_profile(load_profile("emps-like").model,
                                                        r["profile_fragment"]))
    fm, vm = aug.effects.friction_map, aug.effects.viscous_map
    assert fm is not None and vm is not None and len(fm.positions) == len(vm.positions)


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


def _record_with(effect_of):
    """The worlds' motion and base force with an effect of the library's own form (a function
    of time, position, speed and direction) and 1 N of coloured noise: the report and the
    record's floor (the effect's shape known, its size fitted)."""
    from worlds import COULOMB, GRID_M, MASS_KG, OFFSET, VISCOUS, motion, noise
    t, x, v, a = motion()
    sg = np.sign(np.where(np.abs(v) > 1e-6, v, 0.0))
    base = MASS_KG * a + VISCOUS * v + COULOMB * sg + OFFSET * (sg != 0)
    e = effect_of(t, x, v, sg)
    d = Diagnosis().fit(t, np.round(x / GRID_M) * GRID_M,
                        base + e + noise(np.random.default_rng(7), len(t)))
    return d.report(), floor(d, {"effect_N": e})


def _effect(report, name):
    found = [e for e in report["effects"] if e["name"] == name]
    assert found, [e["name"] for e in report["effects"]]
    return found[0]["params"]


def test_friction_over_the_travel_after_a_reversal_is_modelled():
    """-6 N of friction that recovers over 8 mm of travel after each reversal or start:
    modelled to the record's floor by an effect of the motion's history, not by maps along the
    travel (which draw it too, the excitation repeating its moves).  Which of the two history
    effects names it, this record cannot tell: every start accelerates alike, so the travel
    since the start and the lagged speed are functions of the same time."""
    from nanopos_cli.diagnose.attribution import history

    def eff(t, x, v, sg):
        return -6.0 * np.exp(-history(t, x, sg)[0] / 8e-3) * sg
    r, fl = _record_with(eff)
    names = [e["name"] for e in r["effects"]]
    assert {"reversal_transition", "frictional_memory"} & set(names), names
    assert not {"friction_map", "force_map"} & set(names), names
    assert r["heldout_rms_after"] <= 1.05 * fl


def test_friction_that_lags_the_speed_is_modelled():
    """Low-speed friction (4 N below ~3 cm/s) that follows the speed through a lag of 0.2 s:
    modelled to the record's floor by the frictional memory.  Its parameters are not asserted:
    the record starts from rest a dozen times, too few to tell a lag and a speed scale from
    the present speed's share."""
    from scipy.signal import lfilter

    def eff(t, x, v, sg):
        k = 1.0 - np.exp(-1e-3 / 0.2)
        u = lfilter([k], [1.0, k - 1.0], np.abs(v))
        return 4.0 * np.exp(-(u / 0.03) ** 2) * sg
    r, fl = _record_with(eff)
    _effect(r, "frictional_memory")
    assert r["heldout_rms_after"] <= 1.05 * fl
