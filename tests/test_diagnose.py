"""diagnose on simulated records with an undeclared effect (random parameters), on a clean
record, and on the real EMPS record."""
import json
import zlib
from pathlib import Path

import numpy as np
import pytest

from clirun import nanopos
from nanopos_cli.config.loading import load_profile, packaged_experiments
from nanopos_cli.config.profile import UndeclaredSpec
from nanopos_cli.diagnose.core import Diagnosis
from nanopos_cli.procedures.track import emps_reference, record_motion

pytestmark = pytest.mark.slow

EMPS = Path(__file__).resolve().parent.parent / "data" / "emps" / "emps_estimation.csv"
EXPERIMENTS = packaged_experiments()          # the shipped specs, as installed
# each undeclared effect of the simulator, parameters drawn in a realistic range (per test,
# from a seed named after the test, so no test's values depend on which others run), with the
# excitation that shows it: the EMPS shape; its low-speed variant for the Stribeck rise; the
# EMPS shape and a 600 s hold for the reading drift
RANGES = {
    "position_periodic": ("emps", {"amplitude": (0.05, 0.2), "period": (3e-3, 20e-3),
                                   "phase": (0, 6)}),
    "cogging": ("emps", {"amplitude": (1.0, 5.0), "period": (2e-3, 10e-3), "phase": (0, 6)}),
    "preload_spring": ("emps", {"stiffness": (20, 100), "rest_position": (0, 0.2)}),
    "stribeck_rise": ("low_speed", {"extra": (2.0, 8.0), "velocity": (2e-3, 10e-3)}),
    "thermal_drift": ("hold", {"rate": (1e-9, 5e-9)}),
    "thermal_drift_saturating": ("hold", {"rate": (1e-9, 5e-9), "time_constant": (100, 400)}),
    "backlash": ("emps", {"gap": (10e-6, 100e-6)}),
}


def draw(name: str, ranges: dict, seed: int = 2026) -> dict:
    """Uniform draws in ``ranges`` from the seed (seed, crc32(name)): one stream per test."""
    rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()}


CASES = {name: (kind, draw(name, r)) for name, (kind, r) in RANGES.items()}
FOUND_AS = {"position_periodic": "position_periodic", "cogging": "cogging",
            "preload_spring": "position_linear", "stribeck_rise": "stribeck",
            "thermal_drift": "reading_drift",
            "thermal_drift_saturating": "reading_drift_saturating", "backlash": "backlash"}
QUANTISER_RMS = 50e-9 / np.sqrt(12)          # the EMPS-like encoder at rest


def _reference(kind):
    if kind == "low_speed":
        from nanopos_cli.config.loading import load_spec
        from nanopos_cli.procedures.track import excitation_of, reference_of
        spec = load_spec(EXPERIMENTS / "track-low-speed.yaml", "track").model
        return reference_of(excitation_of(spec, load_profile("emps-like").model), spec.rate)
    return emps_reference(hold_s=600.0 if kind == "hold" else 0.0)


def _diagnose(undeclared: dict, kind="emps"):
    base = load_profile("emps-like").model
    prof = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(undeclared)})
    log = record_motion(prof, _reference(kind), seed=0)
    return Diagnosis().fit(log["time_s"], log["position_m"], log["force_N"])


_CLEAN = {}


def _clean(kind):
    if kind not in _CLEAN:
        _CLEAN[kind] = _diagnose({}, kind)
    return _CLEAN[kind]


@pytest.fixture(scope="module")
def clean():
    return _clean("emps")


@pytest.mark.parametrize("kind", ["emps", "low_speed", "hold"])
def test_clean_record_reports_no_effect(kind):
    d = _clean(kind)
    r = d.report()
    assert r["effects"] == [], [e["name"] for e in r["effects"]]
    assert d.rms_after_ == d.rms_before_
    assert "backlash" not in r["profile_fragment"].get("effects", {})


def _truth_key(name):
    return "thermal_drift" if name.startswith("thermal_drift") else name


@pytest.mark.parametrize("name", list(CASES))
def test_undeclared_effect_is_found(name):
    kind, truth = CASES[name]
    d = _diagnose({_truth_key(name): truth}, kind)
    clean = _clean(kind)
    r = d.report()
    names = [e["name"] for e in r["effects"]]
    assert names == [FOUND_AS[name]], names
    e = r["effects"][0]
    p = e["params"]
    assert e["heldout_rms_after"] < e["heldout_rms_before"]
    if name in ("position_periodic", "cogging"):
        key = "amplitude" if name == "position_periodic" else "amplitude_N"
        assert p[key] == pytest.approx(truth["amplitude"], rel=0.10)
        assert p["period_m"] == pytest.approx(truth["period"], rel=0.10)
    elif name == "preload_spring":
        assert p["stiffness_N_per_m"] == pytest.approx(truth["stiffness"], rel=0.10)
        # the simulated drive has no offset, so all of the fitted one is the spring's
        assert p["rest_position_m"] == pytest.approx(truth["rest_position"], abs=2e-3)
    elif name == "stribeck_rise":
        assert p["extra_N"] == pytest.approx(truth["extra"], rel=0.10)
        assert p["velocity_m_per_s"] == pytest.approx(truth["velocity"], rel=0.10)
    elif name.startswith("thermal_drift"):
        assert p["rate_m_per_s"] == pytest.approx(truth["rate"], rel=0.10)
        if "time_constant" in truth:
            assert p["time_constant_s"] == pytest.approx(truth["time_constant"], rel=0.10)
        # the reading at rest is left at the quantiser's floor
        assert r["rest"]["rms_before"] > 3 * QUANTISER_RMS
        assert r["rest"]["rms_after"] <= 1.15 * QUANTISER_RMS
        assert r["profile_fragment"]["effects"]["thermal_drift"]
        return
    elif name == "backlash":
        assert p["gap_m"] == pytest.approx(truth["gap"], rel=0.10)
        rv = r["reversals"]
        assert rv["rms_after"] < 0.15 * rv["rms_before"]
        # the force fit is not disturbed: the clean record's floor
        assert d.rms_after_ <= 1.15 * clean.rms_before_
        return
    assert d.rms_before_ > 1.5 * clean.rms_before_          # the effect was there ...
    assert d.rms_after_ <= 1.15 * clean.rms_before_          # ... and is gone: noise floor


def test_emps_record_diagnosis(tmp_path):
    r = nanopos("diagnose", "--data", EMPS, "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for k in ("rms_before", "rms_after", "effects", "remaining_structure"):
        assert k in s
    # the named model first: the published asymmetric variant leads it
    named = s["data_driven"]["named"]["effects"]
    assert named[0]["name"] == "direction_asymmetry"
    asym = named[0]["params"]
    assert asym["viscous_neg_Ns_per_m"] > 1.3 * asym["viscous_pos_Ns_per_m"]
    assert s["heldout_rms_after"] < 0.7 * s["heldout_rms_before"]
    assert s["remaining_structure"]                      # real data: more than the library
    top = s["attribution"][0]
    assert top["variables"] == ["speed"] and top["heldout_explained_fraction"] > 0.3
    # beside the data-driven maps and drift (which describe the asymmetry too, on this
    # excitation), a once-per-revolution force: cogging at the screw's 2.5 mm lead (README)
    assert {e["name"] for e in s["effects"]} <= {"direction_asymmetry", "friction_map",
                                                   "force_map", "stribeck", "time_drift",
                                                   "friction_drift", "cogging", "viscous_map"}
    # a drift over the record's own clock is the record's, not the stage's
    bound = {e["name"] for e in s["effects"] if e["transfer"] == "record"}
    assert bound <= {"friction_drift", "time_drift", "viscous_drift"}
    assert set(s["transferable_model"]["effects"]).isdisjoint(bound)
    assert not bound & set(s["profile_fragment"].get("effects", {}))
    for e in s["effects"]:
        if e["name"] == "cogging":
            assert e["params"]["period_m"] == pytest.approx(2.5e-3, rel=0.01)
    for e in s["effects"]:
        assert e["heldout_rms_after"] < e["heldout_rms_before"]
        assert "rms_after" in e and "params" in e


def test_validate_on_second_record(tmp_path):
    import pandas as pd
    base = load_profile("emps-like").model
    und = UndeclaredSpec.model_validate({"cogging": {"amplitude": 3.0, "period": 5e-3}})
    prof = base.model_copy(update={"undeclared": und})
    paths = []
    for seed, repeats in ((0, 1), (1, 1)):
        log = record_motion(prof, emps_reference(speeds=(0.05, 0.1)), seed=seed)
        p = tmp_path / f"r{seed}.csv"
        pd.DataFrame({k: log[k] for k in ("time_s", "position_m", "force_N")}).to_csv(p,
                                                                                    index=False)
        paths.append(p)
    r = nanopos("diagnose", "--data", paths[0], "--validate", paths[1], "--json",
                "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    v = s["validation"]
    assert v["rms_after"] < 0.6 * v["rms_before"]


def test_emps_fit_on_two_cycles_validates_on_the_other_two(tmp_path):
    """--split: the first two of the record's four cycles fitted, the last two validated with
    the transferable model; the validation figure is the headline."""
    r = nanopos("diagnose", "--data", "emps", "--split", "0.5", "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    v = s["validation"]
    assert v["model"] == "transferable"
    assert v["rms_after"] < 0.4 * v["rms_before"]
    assert s["headline"] == {"record": "validation", "rms_before": v["rms_before"],
                             "rms_after": v["rms_after"]}
    assert 10000 < v["samples"] < 11000
