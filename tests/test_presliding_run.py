"""Pre-sliding load tests: the fitted model reproduces the branches within twice the noise."""
import pytest

from nanopos_cli.config.experiments import PreslidingTestSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.procedures.experiment import run_on
from nanopos_cli.procedures.presliding import PRESLIDING

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def slide_result():
    prof = load_profile("paper-slide").model
    return prof, run_on(PRESLIDING, PRESLIDING.plan(PreslidingTestSpec(load_step=0.02), prof))


def test_parameters_recovered_on_the_bench_slide(slide_result):
    prof, r = slide_result
    p, ps = r["params"], prof.presliding
    assert p["k1_N_per_m"] == pytest.approx(ps.k1, rel=0.05)
    assert p["k2_N_per_m"] == pytest.approx(ps.k2, rel=0.05)
    assert p["beta_per_m"] == pytest.approx(ps.beta, rel=0.05)
    assert p["lambda_m"] == pytest.approx(ps.lambda_, rel=0.15)
    # n and lambda are determined together (creep lambda F^n over loads of 0.1 to 1 N): over
    # seeds 0 to 5 n came out at 0.95 to 1.09 of the truth, lambda at 0.94 to 1.09
    assert p["n"] == pytest.approx(ps.n, rel=0.10)
    assert p["alpha_per_s"] == pytest.approx(ps.alpha, rel=0.05)
    assert p["slide_friction_N"] == pytest.approx(r["simulated"]["slide_friction_N"], rel=0.01)
    # the release test sees c_s plus the hysteresis of slipping elements: not below c_s
    assert ps.damping * 0.9 < p["damping_Ns_per_m"] < ps.damping * 1.6


def test_branches_reproduced_within_twice_noise(slide_result):
    prof, r = slide_result
    q = r["fit_quality"]
    assert q["loading_rms_m"] <= 2 * prof.sensor.noise_rms
    assert q["unloading_rms_m"] <= 2 * prof.sensor.noise_rms
    assert r["within_twice_noise"]


def test_coupled_paper_stage_reports_what_it_cannot_see():
    prof = load_profile("paper").model
    r = run_on(PRESLIDING, PRESLIDING.plan(PreslidingTestSpec(), prof))
    assert r["within_twice_noise"]
    assert {"n", "lambda_m", "alpha_per_s"} <= set(r["not_determined"])
    assert r["params"]["lambda_m"] is None


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_the_readme_presliding_example_runs_on_the_seeds_around_it(seed, tmp_path):
    """`nanopos presliding --stage paper-slide --plot`: an unloading step within one reading
    step reads its slope as not measured (a division by zero ended seed 0 once)."""
    from clirun import nanopos
    r = nanopos("presliding", "--stage", "paper-slide", "--seed", str(seed), "--plot",
                "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
