"""The pulse-width sweep against the closed forms on paper-macro, and its fits."""
import json

import numpy as np
import pytest

from clirun import nanopos
from nanopos_cli.config.experiments import SweepSpec
from nanopos_cli.estimators.sweep_fit import Eq3Fit, agreement_window, departure_width, fit_b
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.experiment import run_on
from nanopos_cli.procedures.sweep import SWEEP


def test_sweep_on_paper_macro_matches_eq3(paper_macro):
    widths = sorted(set([float(w) for w in np.geomspace(1e-3, 1.0, 30)] + [0.2]))
    spec = SweepSpec(widths={"values": widths}, repeats=3, start_positions=2)
    r = run_on(SWEEP, SWEEP.plan(spec, paper_macro), seed=spec.seed, workers=1)
    i = r["widths_s"].tolist().index(0.2)
    assert r["mean_displacement_m"][i] == pytest.approx(9.095e-6, rel=0.01)
    assert r["mean_displacement_200ms_interpolated"] is False
    assert r["departure_3pct_width_s"] == pytest.approx(
        closed.quadratic_departure_width(342.5, 0.723e6, 152, 967167, 0.03), rel=0.10)
    assert r["departure_3pct_width_s"] == pytest.approx(0.020, rel=0.10)
    assert r["departure_10pct_width_s"] == pytest.approx(0.072, rel=0.10)
    fit = r["eq3_fit"]
    assert fit["mass_kg"] == pytest.approx(0.723e6, rel=1e-3)
    assert fit["coulomb_friction_N"] == pytest.approx(152, rel=1e-3)
    assert fit["viscous_Ns_per_m"] == pytest.approx(967167, rel=1e-3)
    assert r["pulses"] == len(widths) * 3 * 2


def test_fit_b_recovers_quadratic():
    t = np.geomspace(1e-3, 0.1, 20)
    b, se, n = fit_b(t, 3e-4 * t ** 2)
    assert b == pytest.approx(3e-4, rel=1e-12) and se < 1e-12 and n == 20


def test_eq3_fit_reports_poor_determination():
    t = np.geomspace(1e-3, 0.02, 6)      # far too short to see the viscous term
    x = np.array([closed.eq3_displacement(342.5, w, 0.723e6, 152, 967167) for w in t])
    rng = np.random.default_rng(1)
    f = Eq3Fit(342.5).fit(t, x * (1 + 0.02 * rng.standard_normal(t.size)))
    lo, hi = f.intervals_["viscous_Ns_per_m"]
    assert hi / lo > 10          # an interval, not a silent number


def test_departure_and_window():
    t = np.geomspace(1e-3, 1, 60)
    b = 3e-4
    x = b * t ** 2 * np.where(t < 0.01, 0.5, 1.0) * (1 - 0.2 * t)
    assert departure_width(t, x, b, 0.03) == 0.0                 # departs at the start
    lo, hi = agreement_window(t, x, b, 0.03)
    assert lo == pytest.approx(0.01, rel=0.15) and hi == pytest.approx(0.15, rel=0.05)


def test_sweep_cli_json(tmp_path):
    r = nanopos("sweep", "--stage", "paper-macro", "--widths", "10ms,200ms", "--repeats", "2",
                "--json", "--out", tmp_path, "--workers", "1")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for key in ("widths_s", "mean_displacement_m", "b_fit", "departure_3pct_width_s",
                "departure_10pct_width_s"):
        assert key in s
    assert s["widths_s"] == [0.01, 0.2]
    assert len(s["mean_displacement_m"]) == 2
    run = tmp_path / s["run_dir"].split("/")[-1]
    assert (run / "pulse_model.yaml").exists() and (run / "samples.parquet").exists()


def test_sweep_bad_widths(tmp_path):
    r = nanopos("sweep", "--widths", "1ms:5s:10", "--out", tmp_path / "runs")
    assert r.returncode == 2 and "outside" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_pulse_model_seeds_controller(paper):
    from nanopos_cli.config.experiments import PositionSpec
    from nanopos_cli.config.profile import PulseModelSpec
    from nanopos_cli.procedures.position import plan_position
    p2 = paper.model_copy(update={"pulse_model": PulseModelSpec(b=1.5e-4, amplitude=342.5)})
    assert plan_position(PositionSpec(), p2).adaptive.b0 == 1.5e-4
    assert plan_position(PositionSpec(), paper).adaptive.b0 == pytest.approx(2.9685e-4, rel=1e-4)
