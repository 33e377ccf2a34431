"""Identification: the EMPS reference reproduced from the real record; the simulated paper
stage identified within the issue's bounds; bad data refused with a clear message."""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clirun import nanopos
from nanopos_cli.errors import DataError
from nanopos_cli.estimators.inverse_dynamics import InverseDynamics, Processing

EMPS = Path(__file__).resolve().parent.parent / "data" / "emps" / "emps_estimation.csv"
PUBLISHED = {"symmetric": {"mass_kg": 95.1089, "viscous_Ns_per_m": 203.5034,
                           "coulomb_friction_N": 20.3935, "offset_N": -3.1648},
             "asymmetric": {"mass_kg": 95.1540, "viscous_pos_Ns_per_m": 166.7061,
                            "coulomb_friction_pos_N": 20.1440, "viscous_neg_Ns_per_m": 240.4236,
                            "coulomb_friction_neg_N": 20.6277}}


@pytest.fixture(scope="module")
def emps():
    return pd.read_csv(EMPS)


@pytest.mark.parametrize("model", ["symmetric", "asymmetric"])
def test_emps_published_reproduced(emps, model):
    e = InverseDynamics(model, Processing.published()).fit(emps.time_s, emps.position_m,
                                                           emps.force_N)
    for k, v in PUBLISHED[model].items():
        assert e.params_[k] == pytest.approx(v, rel=1e-3)          # the 0.1 %
        assert round(e.params_[k], 4) == pytest.approx(v, abs=1e-4)  # in fact every digit
    assert e.rel_error_pct_ == pytest.approx(4.0834 if model == "symmetric" else 3.1117,
                                             abs=1e-4)
    if model == "symmetric":
        assert e.std_["mass_kg"] == pytest.approx(0.1085, abs=1e-4)
        assert e.residual_std_N_ == pytest.approx(2.1843, abs=1e-4)
        assert e.condition_ == pytest.approx(25.99, abs=1e-2)


def test_emps_default_processing_differs_but_agrees(emps):
    e = InverseDynamics("symmetric", Processing()).fit(emps.time_s, emps.position_m,
                                                       emps.force_N)
    assert e.params_["mass_kg"] == pytest.approx(95.1089, rel=0.01)
    assert e.params_["coulomb_friction_N"] == pytest.approx(20.3935, rel=0.02)
    assert e.rel_error_pct_ < 4.0834          # the force is filtered with the regressors


@pytest.mark.slow
def test_identify_experiment_on_paper_stage(paper):
    from nanopos_cli.config.experiments import IdentifySpec
    from nanopos_cli.procedures.experiment import run_on
    from nanopos_cli.procedures.identify import IDENTIFY
    spec = IdentifySpec(seed=0)
    r = run_on(IDENTIFY, IDENTIFY.plan(spec, paper), seed=spec.seed)
    p = r["params"]
    assert p["static_friction_N"] == pytest.approx(274.0, rel=0.03)
    assert p["coulomb_friction_N"] == pytest.approx(152.0, rel=0.03)
    assert p["viscous_Ns_per_m"] == pytest.approx(967167.0, rel=0.03)
    # the truth, straight from the simulator (not through the estimator's fit): the Coulomb
    # friction each position's steps ran with, the profile's value times the multiplier
    per_position = {}
    for step in r["steps"]:
        if step["steady"]:
            per_position.setdefault(step["position_index"], []).append(
                step["friction_factor_true"])
    truth_i = np.array([152.0 * np.mean(per_position[i]) for i in sorted(per_position)])
    est_i = np.array([np.mean([row[k] for k in ("coulomb_pos_N", "coulomb_neg_N") if k in row])
                      for row in r["per_position"]])
    assert len(truth_i) == len(est_i) == spec.positions
    err = est_i / truth_i - 1
    assert np.max(np.abs(err)) <= 0.03                  # each position's friction within 3 %
    # the reported scatter is that of the per-position estimates: the friction's own scatter
    # plus the estimation error, independent of each other
    truth = float(np.std(truth_i, ddof=1) / np.mean(truth_i))
    expected = float(np.hypot(truth, np.std(err, ddof=1)))
    est = r["scatter"]["coulomb_friction_N"]["relative_sd"]
    assert est > truth
    assert est == pytest.approx(expected, rel=0.20)
    for k in ("static_friction_N", "coulomb_friction_N", "viscous_Ns_per_m"):
        lo, hi = r["intervals"][k]
        assert lo < p[k] < hi
    assert r["steps_rejected"] < 0.1 * (r["steps_used"] + r["steps_rejected"])


def _cli(*args):
    return nanopos("identify", *args)


def test_identify_cli_emps_json(tmp_path):
    r = _cli("--data", str(EMPS), "--processing", "published", "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for k in ("mass_kg", "viscous_Ns_per_m", "coulomb_friction_N", "offset_N"):
        assert k in s["params"] and k in s["intervals"]
    assert s["params"]["mass_kg"] == pytest.approx(95.1089, rel=1e-4)


def _write(tmp_path, df, name="log.csv"):
    p = tmp_path / name
    df.to_csv(p, index=False)
    return p


def _motion(n=3000, v=0.01):
    t = np.arange(n) * 1e-3
    x = 0.05 * np.sin(2 * np.pi * 0.5 * t)
    f = 95 * np.gradient(np.gradient(x, t), t) + 200 * np.gradient(x, t) + 20 * np.sign(
        np.gradient(x, t))
    return pd.DataFrame({"time_s": t, "position_m": x, "force_N": f})


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.assign(force_N=d.force_N.where(d.index != 17)), "NaN"),
    (lambda d: d.assign(colour=1.0), "unknown column 'colour'"),
    (lambda d: d.rename(columns={"position_m": "position_mm"}), "convert it to 'position_m'"),
    (lambda d: d.head(5), "too few rows"),
    (lambda d: d.assign(command_V=np.clip(d.force_N / 3, -10, 10) * 0 + 10.0),
     "saturated"),
    (lambda d: d.rename(columns={"force_N": "torque_Nm"}), "unknown column"),
])
def test_bad_data_refused(tmp_path, mutate, needle):
    p = _write(tmp_path, mutate(_motion()))
    r = _cli("--data", str(p), "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and needle in r.stderr, r.stderr
    assert len([x for x in r.stderr.splitlines() if x.strip()]) == 1
    assert not (tmp_path / "runs").exists()


def test_no_steady_state_refused(tmp_path):
    from nanopos_cli.estimators.steps import analyse_steps
    steps = [{"speed_m_per_s": 1e-5, "force_N": 150.0, "position_index": 0, "steady": False}] * 5
    with pytest.raises(DataError, match="reached steady state"):
        analyse_steps(steps, [])


def test_poorly_determined_parameter_flagged(tmp_path):
    # motion in one direction only, speeds 5 to 15 mm/s: sign(v) and the offset are the
    # same column, so Coulomb friction and offset cannot be told apart
    t = np.arange(6000) * 1e-3
    v = 0.01 + 0.005 * np.sin(2 * np.pi * 0.3 * t)
    x = np.cumsum(v) * 1e-3
    rng = np.random.default_rng(0)
    f = 95 * np.gradient(v, t) + 200 * v + 20 + rng.normal(0, 2, t.size)
    p = _write(tmp_path, pd.DataFrame({"time_s": t, "position_m": x, "force_N": f}))
    r = _cli("--data", str(p), "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert {"coulomb_friction_N", "offset_N"} <= set(s["poorly_determined"])


def test_element_by_element(tmp_path):
    """Steady points labelled by configuration: each element's share, on the motor axis."""
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.config.params import drive_params
    G = drive_params(load_profile("paper").model).G_rad_per_m
    rows = []
    truth = {"motor": (40.0, 2e5), "+ gear": (90.0, 5e5), "+ screw": (152.0, 967167.0)}
    for name, (fc, c) in truth.items():
        for v in np.geomspace(5e-6, 150e-6, 8):
            for s in (1, -1):
                rows.append({"configuration": name, "position_index": 0,
                             "speed_m_per_s": s * v, "force_N": s * (fc + c * v)})
    p = _write(tmp_path, pd.DataFrame(rows), "steps.csv")
    r = _cli("--data", str(p), "--stage", "paper", "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    conf = {c["configuration"]: c for c in s["configurations"]}
    assert list(conf) == ["motor", "+ gear", "+ screw"]
    assert conf["+ gear"]["added_coulomb_torque_motor_Nm"] == pytest.approx(50.0 / G, rel=1e-9)
    assert conf["+ screw"]["added_viscous_motor_Nms_per_rad"] == pytest.approx(
        (967167.0 - 5e5) / G ** 2, rel=1e-9)
    assert s["params"]["coulomb_friction_N"] == pytest.approx(152.0, rel=1e-9)
