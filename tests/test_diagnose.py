"""diagnose on simulated records with an undeclared effect (random parameters), on a clean
record, and on the real EMPS record."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nanopos_cli.diagnose.core import Diagnosis
from nanopos_cli.specs import UndeclaredSpec, load_profile
from nanopos_cli.trajectory import emps_reference, record_motion

EMPS = Path(__file__).resolve().parent.parent / "data" / "emps" / "emps_estimation.csv"
RNG = np.random.default_rng(2026)
CASES = {
    "position_periodic": {"amplitude": RNG.uniform(0.05, 0.2), "period": RNG.uniform(3e-3, 20e-3),
                          "phase": RNG.uniform(0, 6)},
    "cogging": {"amplitude": RNG.uniform(1.0, 5.0), "period": RNG.uniform(2e-3, 10e-3),
                "phase": RNG.uniform(0, 6)},
    "preload_spring": {"stiffness": RNG.uniform(20, 100), "rest_position": RNG.uniform(0, 0.2)},
}
FOUND_AS = {"position_periodic": "position_periodic", "cogging": "cogging",
            "preload_spring": "position_linear"}


def _diagnose(undeclared: dict):
    base = load_profile("emps-like").model
    prof = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(undeclared)})
    log = record_motion(prof, emps_reference(), seed=0)
    return Diagnosis().fit(log["time_s"], log["position_m"], log["force_N"])


@pytest.fixture(scope="module")
def clean():
    return _diagnose({})


def test_clean_record_reports_no_effect(clean):
    assert clean.effects_ == []
    assert clean.rms_after_ == clean.rms_before_


@pytest.mark.parametrize("name", sorted(CASES))
def test_undeclared_effect_is_found(name, clean):
    d = _diagnose({name: CASES[name]})
    names = [e["name"] for e in d.effects_]
    assert names == [FOUND_AS[name]], names
    p = d.effects_[0]["params"]
    truth = CASES[name]
    if name == "position_periodic":
        assert p["amplitude"] == pytest.approx(truth["amplitude"], rel=0.10)
        assert p["period_m"] == pytest.approx(truth["period"], rel=0.10)
    elif name == "cogging":
        assert p["amplitude_N"] == pytest.approx(truth["amplitude"], rel=0.10)
        assert p["period_m"] == pytest.approx(truth["period"], rel=0.10)
    else:
        assert p["stiffness_N_per_m"] == pytest.approx(truth["stiffness"], rel=0.10)
    assert d.rms_before_ > 1.5 * clean.rms_before_          # the effect was there ...
    assert d.rms_after_ <= 1.15 * clean.rms_before_          # ... and is gone: noise floor
    assert d.effects_[0]["heldout_rms_after"] < d.effects_[0]["heldout_rms_before"]


def test_emps_record_diagnosis(tmp_path):
    r = subprocess.run([sys.executable, "-m", "nanopos_cli", "diagnose", "--data", str(EMPS),
                        "--json", "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for k in ("rms_before", "rms_after", "effects", "remaining_structure"):
        assert k in s
    names = [e["name"] for e in s["effects"]]
    assert names[0] == "direction_asymmetry"            # the published asymmetric variant
    asym = s["effects"][0]["params"]
    assert asym["viscous_neg_Ns_per_m"] > 1.3 * asym["viscous_pos_Ns_per_m"]
    assert s["heldout_rms_after"] < 0.7 * s["heldout_rms_before"]
    assert s["remaining_structure"]                      # real data: more than the library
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
    r = subprocess.run([sys.executable, "-m", "nanopos_cli", "diagnose", "--data", str(paths[0]),
                        "--validate", str(paths[1]), "--json", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    v = s["validation"]
    assert v["rms_after"] < 0.6 * v["rms_before"]
