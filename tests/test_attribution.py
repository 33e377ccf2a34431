"""diagnose beyond its catalogue (issue 14, first parts): the attribution of the residual to the
motion's variables, the data-driven friction map, and `structured` that holds under coloured
noise.  Test worlds: random smooth friction along the travel (a few Gaussian bumps of random
place, width and height: no period, so no named candidate has its form), and clean records
with AR(1) force noise (drive current ripple correlated over a few samples)."""
import json

import numpy as np
import pandas as pd
import pytest

from clirun import nanopos
from nanopos_cli.config.loading import load_profile
from nanopos_cli.config.profile import UndeclaredSpec
from nanopos_cli.diagnose.core import Diagnosis
from nanopos_cli.diagnose.selection import cv_rms
from nanopos_cli.diagnose.signals import base_columns
from nanopos_cli.physics.interpolation import Spline, hats
from nanopos_cli.procedures.track import emps_reference, record_motion

pytestmark = pytest.mark.slow
NAMED = {"position_periodic", "cogging", "position_linear", "direction_asymmetry", "stribeck",
         "velocity_nonlinear", "time_drift"}


def smooth_map(seed: int, lo: float, hi: float, bumps: int = 4, height: float = 0.12) -> dict:
    rng = np.random.default_rng([seed, 14])
    xs = np.linspace(lo, hi, 41)
    f = np.ones_like(xs)
    for _ in range(bumps):
        c = rng.uniform(lo, hi)
        w = rng.uniform(0.03, 0.08) * (hi - lo)
        f += rng.normal(0, height) * np.exp(-0.5 * ((xs - c) / w) ** 2)
    return {"positions": [float(x) for x in xs], "factors": [float(max(v, 0.5)) for v in f]}


def _fit(log, noise_N=0.0, seed=0):
    return _diagnosis(log, noise_N, seed).report()


def _diagnosis(log, noise_N=0.0, seed=0) -> Diagnosis:
    f = np.asarray(log["force_N"], float).copy()
    if noise_N:
        rng = np.random.default_rng([seed, 99])
        e = rng.normal(0.0, noise_N, len(f))
        n = np.zeros(len(f))
        for i in range(1, len(f)):
            n[i] = 0.8 * n[i - 1] + e[i]
        f += n
    return Diagnosis().fit(np.asarray(log["time_s"]), np.asarray(log["position_m"]), f)


def record_floor(d: Diagnosis, column) -> float:
    """The record's own noise floor: the held-out RMS, on the same samples and folds, of the
    base model with the world's effect supplied exactly (``column(signals)``: its shape over
    the filtered stretch, known; its size fitted): what a model that knows the effect does
    on this record.  A clean record of the same seed is no stand-in: the world's effect
    changes the motion, and with it the record's noise (on friction-map seed 0 the known
    map leaves 0.0100 N held out, the clean record 0.0095 N)."""
    s = d.signals_
    X = np.column_stack([base_columns(s), s.project(column(s))])
    return cv_rms(X, s.f, d.folds)


def knotted(knots, values, variable: str, with_sign: bool):
    """The column of a world's map (a natural cubic spline, as the simulator runs it) of
    ``variable`` ("position" or "time"), times the friction state where it is a friction."""
    sp = Spline(knots, values)

    def column(s):
        u = s.win(s.q_raw_full if variable == "position" else s.t_full)
        c = np.array([sp(float(x)) for x in u])
        return c * s.win(s.sgn_full) if with_sign else c
    return column


def test_hat_basis_interpolates_linearly():
    knots = np.array([0.0, 1.0, 3.0])
    x = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 4.0])
    h = hats(x, knots)
    assert np.allclose(h.sum(axis=1), 1.0)
    assert np.allclose(h @ np.array([1.0, 3.0, 2.0]), [1.0, 1.0, 2.0, 3.0, 2.5, 2.0, 2.0])


@pytest.mark.parametrize("seed", [0, 1])
def test_an_unnamed_friction_along_the_travel_is_attributed_and_mapped(seed):
    base = load_profile("emps-like").model
    fmap = smooth_map(seed, -0.01, 0.3)
    world = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"friction_map": fmap})})
    d = _diagnosis(record_motion(world, emps_reference(), seed=seed))
    s = d.report()
    floor = record_floor(d, knotted(fmap["positions"], fmap["factors"], "position", True))
    assert s["attribution"][0]["variables"] == ["position", "direction"]
    assert s["attribution"][0]["heldout_explained_fraction"] >= 0.3
    names = [e["name"] for e in s["effects"]]
    assert names == ["friction_map"]                        # and no named candidate
    assert s["effects"][0]["variables"] == ["position", "direction"]
    assert s["heldout_rms_after"] <= 1.10 * floor
    assert s["heldout_rms_before"] > 1.3 * floor            # the map was worth finding
    assert not s["structured"]


def smooth_force(seed: int, lo: float, hi: float, bumps: int = 4, height: float = 3.0):
    """A random smooth conservative force along the travel (N): a level and a few Gaussian
    bumps (a cable's drag, a magnet: no period, no spring)."""
    rng = np.random.default_rng([seed, 15])
    xs = np.linspace(lo, hi, 41)
    f = np.zeros_like(xs) + rng.normal(0, 1.0)
    for _ in range(bumps):
        c = rng.uniform(lo, hi)
        w = rng.uniform(0.03, 0.08) * (hi - lo)
        f += rng.normal(0, height) * np.exp(-0.5 * ((xs - c) / w) ** 2)
    return {"positions": [float(x) for x in xs], "forces": [float(v) for v in f]}


@pytest.mark.parametrize("seed", [0, 1])
def test_an_unnamed_conservative_force_is_attributed_and_mapped(seed):
    base = load_profile("emps-like").model
    fmap = smooth_force(seed, -0.01, 0.3)
    world = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"force_map": fmap})})
    d = _diagnosis(record_motion(world, emps_reference(), seed=seed))
    s = d.report()
    floor = record_floor(d, knotted(fmap["positions"], fmap["forces"], "position", False))
    assert s["attribution"][0]["variables"] == ["position"]     # not with the direction
    assert s["attribution"][0]["heldout_explained_fraction"] >= 0.3
    assert [e["name"] for e in s["effects"]] == ["force_map"]   # and no named candidate
    eff = s["effects"][0]
    assert eff["variables"] == ["position"]
    assert s["heldout_rms_after"] <= 1.10 * floor
    assert s["heldout_rms_before"] > 1.3 * floor
    assert not s["structured"]
    # the fitted force follows the world's within 5 % of its range over the record
    xs, f = np.array(fmap["positions"]), np.array(fmap["forces"])
    p = eff["params"]
    inside = (xs >= min(p["positions_m"])) & (xs <= max(p["positions_m"]))
    got = np.interp(xs[inside], p["positions_m"], p["forces_N"])
    assert np.max(np.abs(got - f[inside])) <= 0.05 * np.ptp(f)


@pytest.mark.parametrize("seed", range(4))
def test_clean_records_with_coloured_noise_are_not_structured(seed):
    log = record_motion(load_profile("emps-like").model, emps_reference(), seed=seed)
    s = _fit(log, noise_N=1.0, seed=seed)
    assert s["effects"] == []
    assert s["structured"] is False
    assert all(r["heldout_explained_fraction"] < 0.02 for r in s["attribution"])


def test_diagnose_json_has_attribution_and_the_augmented_map(tmp_path):
    base = load_profile("emps-like").model
    world = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"friction_map": smooth_map(5, -0.01, 0.3, height=0.2)})})
    log = record_motion(world, emps_reference(), seed=5)
    data = tmp_path / "log.csv"
    pd.DataFrame({k: log[k] for k in ("time_s", "position_m", "force_N")}).to_csv(data,
                                                                                 index=False)
    r = nanopos("diagnose", "--data", data, "--stage", "emps-like", "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr[-800:]
    s = json.loads(r.stdout)
    top = s["attribution"][0]
    assert top["variables"] == ["position", "direction"]
    assert 0 <= top["heldout_explained_fraction"] <= 1
    assert isinstance(s["structured"], bool)
    assert [e["name"] for e in s["effects"]] == ["friction_map"]
    aug = load_profile(s["augmented_model"]).model
    fm = aug.effects.friction_map
    true = world.undeclared.friction_map
    x = np.linspace(0.02, 0.22, 12)          # inside the record's span (0 to 0.24 m)
    fitted = np.interp(x, fm.positions, fm.factors) * aug.friction.coulomb
    truth = np.interp(x, true.positions, true.factors) * world.friction.coulomb
    assert np.max(np.abs(fitted / truth - 1)) < 0.05
    assert not (NAMED & {e["name"] for e in s["effects"]})


def smooth_drift(seed: int, t_end: float, bumps: int = 3, height: float = 0.12) -> dict:
    """Friction against time: a slow random trend and a few Gaussian bumps 12 to 25 % of the
    record wide (no named form).  Slow on purpose: the blocked cross-validation holds out
    segments of 1/25 of the record, and what changes faster than that cannot be learned from
    the other segments (the README says so)."""
    rng = np.random.default_rng([seed, 15])
    ts = np.linspace(0.0, t_end, 49)
    f = 1.0 + rng.normal(0, 0.06) * ts / t_end
    for _ in range(bumps):
        c = rng.uniform(0.1, 0.9) * t_end
        w = rng.uniform(0.12, 0.25) * t_end
        f += rng.normal(0, height) * np.exp(-0.5 * ((ts - c) / w) ** 2)
    return {"times": [float(t) for t in ts], "factors": [float(max(v, 0.5)) for v in f]}


@pytest.mark.parametrize("seed", [0, 1])
def test_friction_that_changes_with_time_is_attributed_and_fitted(seed):
    """A random smooth change of the friction over the record (issue 14: a parameter that
    changes with time): the attribution names time x direction, the data-driven
    friction_drift alone is reported, held out within 10 % of the noise floor, and its
    levels follow the world's."""
    base = load_profile("emps-like").model
    ref = emps_reference()
    t_end = len(ref) / 1000.0
    drift = smooth_drift(seed, t_end)
    world = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"friction_drift": drift})})
    d = _diagnosis(record_motion(world, ref, seed=seed))
    s = d.report()
    floor = record_floor(d, knotted(drift["times"], drift["factors"], "time", True))
    # the EMPS excitation's directions alternate within seconds and its speed plateaus come in
    # time order: a slow friction change is largely a function of time alone, and partly of
    # speed, for the attribution; time leads it
    assert "time" in s["attribution"][0]["variables"]
    assert ["time", "direction"] in [a["variables"] for a in s["attribution"][:3]]
    assert [e["name"] for e in s["effects"]] == ["friction_drift"]   # and no named candidate
    eff = s["effects"][0]
    assert eff["variables"] == ["time", "direction"]
    assert s["heldout_rms_after"] <= 1.10 * floor
    assert s["heldout_rms_before"] > 1.3 * floor
    assert not s["structured"]
    p = eff["params"]
    fc = s["final_model"]["params"]["coulomb_friction_N"]
    true = world.undeclared.friction_drift
    t = np.linspace(0.1, 0.9, 9) * t_end
    fitted = np.interp(t, p["times_s"], p["factors"]) * fc
    truth = np.interp(t, true.times, true.factors) * world.friction.coulomb
    assert np.max(np.abs(fitted / truth - 1)) < 0.05


def test_the_simulator_runs_a_friction_drift():
    """The plant's friction follows the drift's factor at its own clock's time."""
    from nanopos_cli.config.params import plant_params
    from nanopos_cli.physics.plant import Plant
    base = load_profile("paper-macro").model
    world = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(
        {"friction_drift": {"times": ["0 s", "10 s"], "factors": [1.0, 1.2]}})})
    plant = Plant(plant_params(world))
    f0 = plant.static_friction()
    plant.advance(0.0, 5.0)
    assert plant.static_friction() == pytest.approx(1.1 * f0, rel=1e-12)
    plant.advance(0.0, 20.0)
    assert plant.static_friction() == pytest.approx(1.2 * f0, rel=1e-12)


def test_spline_basis_is_the_simulators_spline():
    """The maps' basis (diagnose) and the maps' evaluation (simulator) are the same natural
    cubic spline: interpolating at the knots, zero curvature at the ends, constant beyond."""
    from nanopos_cli.physics.interpolation import second_derivatives, splines
    rng = np.random.default_rng(3)
    knots = np.cumsum(rng.uniform(0.5, 2.0, 9))
    y = rng.normal(1.0, 0.3, 9)
    x = np.linspace(knots[0] - 1, knots[-1] + 1, 2001)
    sp = Spline(knots, y)
    assert np.allclose(splines(x, knots) @ y, [sp(float(u)) for u in x], atol=1e-12)
    assert np.allclose(splines(knots, knots), np.eye(9), atol=1e-12)
    m = second_derivatives(knots, y)
    assert m[0] == 0 and m[-1] == 0 and np.any(np.abs(m[1:-1]) > 0.01)
    inside = x[(x >= knots[0]) & (x <= knots[-1])]
    lowest = min(sp(float(u)) for u in inside)
    assert lowest - 1e-3 < sp.minimum() <= lowest


def test_a_map_that_dips_below_zero_between_its_knots_is_refused():
    from nanopos_cli.config.profile import FrictionMapSpec
    ok = {"positions": [0.0, 1e-3, 2e-3, 3e-3, 4e-3], "factors": [1, 1.2, 0.9, 1.1, 1]}
    FrictionMapSpec.model_validate(ok)
    with pytest.raises(ValueError, match="dips to"):
        FrictionMapSpec.model_validate({**ok, "factors": [0.1, 0.1, 3, 0.1, 0.1]})   # -0.38
