"""Every command: --help with an example, --json for scripts, records on disk."""
import json
from pathlib import Path

import pytest

from clirun import nanopos


def test_version():
    from nanopos_cli import __version__
    r = nanopos("--version")
    assert r.returncode == 0 and __version__ in r.stdout


def test_pulse_json_paper_macro(tmp_path):
    r = nanopos("pulse", "--width", "200ms", "--stage", "paper-macro", "--json",
                "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for key in ("displacement_m", "eq2_m", "eq3_m"):
        assert key in s
    assert s["displacement_m"] == pytest.approx(s["eq3_m"], rel=5e-3)
    assert s["eq2_m"] == pytest.approx(11.874e-6, rel=1e-3)


def test_position_json_and_record(tmp_path):
    r = nanopos("position", "--target", "10um", "--json", "--out", str(tmp_path), "--plot")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    for key in ("final_error_m", "final_error_true_m", "pulses", "settle_time_s", "stop_reason"):
        assert key in s
    assert s["stop_reason"] == "within_tolerance"
    assert abs(s["final_error_true_m"]) <= 20e-9
    run = tmp_path / s["run_dir"].split("/")[-1]
    names = {p.name for p in run.iterdir()}
    assert {"spec.resolved.json", "metadata.json", "samples.csv", "samples.parquet",
            "summary.json", "position.png"} <= names
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "ok" and meta["seed"] == 0 and meta["backend"]["backend"] == "sim"
    import numba
    import numpy
    # a seed's numbers depend on these too: they are in the run's provenance
    assert meta["numpy"] == numpy.__version__ and meta["numba"] == numba.__version__
    import pandas as pd
    df = pd.read_parquet(run / "samples.parquet")
    assert {"time_s", "position_m", "position_true_m", "force_N", "phase", "pulse_index",
            "width_s", "b_estimate"} <= set(df.columns)
    assert len(df) == meta["rows"] > 100


def test_position_runs_json(tmp_path):
    r = nanopos("position", "--target", "10um", "--runs", "3", "--controller", "all", "--json",
                "--out", str(tmp_path), "--workers", "1")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)["controllers"]
    for name in ("adaptive", "p", "fixed-pulse"):
        for key in ("success_rate_10nm", "success_rate_20nm", "pulses_median",
                    "settle_time_median_s"):
            assert key in s[name]
    assert s["p"]["success_rate_20nm"] < s["adaptive"]["success_rate_20nm"]


def test_target_beyond_travel_refused_nothing_written(tmp_path):
    r = nanopos("position", "--target", "6mm", "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and "outside the travel" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_force_beyond_limit_refused(tmp_path):
    r = nanopos("pulse", "--amplitude", "2kN", "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and "force limit" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_bad_option_unit(tmp_path):
    r = nanopos("position", "--target", "10 ms", "--out", str(tmp_path / "runs"))
    assert r.returncode == 2 and "--target" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_validate_json():
    from nanopos_cli.config.loading import packaged_experiments
    r = nanopos("validate", str(packaged_experiments() / "position.yaml"), "--json")
    assert r.returncode == 0
    s = json.loads(r.stdout)
    assert s["valid"] and s["resolved"]["target"] == 1e-05
    assert s["stage_profile"]["friction"]["static"] == 274.0


def test_runs_from_any_directory(tmp_path):
    r = nanopos("pulse", "--json", "--out", str(tmp_path), cwd=tmp_path)
    assert r.returncode == 0, r.stderr


# the paper's claims nanopos does not reproduce, each explained in the README
KNOWN_DISAGREEMENTS = {"a Stribeck curve is clearly seen (Fig. 3)",
                       "the quadratic law (eq. 2) fits very well up to 200 ms",
                       "alpha = 1, c_s = 0.9 (N s/mm, printed kg/s)"}


@pytest.mark.slow
def test_paper_reproduction_smoke(tmp_path):
    """The whole reproduction runs (2 Monte Carlo runs), every claim row is filled, and
    exactly the known disagreements disagree (``agrees`` is computed from the numbers)."""
    r = nanopos("paper", "--out", str(tmp_path), "--runs", "2", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert len(s["claims"]) >= 12
    assert all(c["nanopos"] for c in s["claims"])
    assert {c["claim"] for c in s["claims"] if not c["agrees"]} == KNOWN_DISAGREEMENTS
    for key in ("fig3", "fig7", "fig10_paper", "fig10_paper-macro", "fig11"):
        assert all((tmp_path / p).exists() or __import__("os").path.exists(p)
                   for p in s["figures"][key])
    own = Path(s["run_dir"])
    assert own.parent == tmp_path and (own / "claims.md").read_text().startswith("| the paper |")


@pytest.mark.parametrize("command", ["pulse", "position", "sweep", "identify", "presliding",
                                     "track", "breakaway"])
def test_dry_run_json_is_the_plan_as_json(command, tmp_path):
    """--dry-run --json prints the plan as JSON (the position plan carries the controller's
    rest model, which is not part of what is printed) and writes nothing."""
    r = nanopos(command, "--dry-run", "--json", "--out", tmp_path / "runs")
    assert r.returncode == 0, r.stderr[-400:]
    d = json.loads(r.stdout)
    assert d["dry_run"] is True and d["plan"]
    assert not (tmp_path / "runs").exists()


def test_the_compile_notice_is_said_once_where_the_kernels_are_not_compiled(monkeypatch, capsys):
    """Where the package was not built with its kernels (an editable checkout, another
    machine's wheel), a simulating command says so on stderr and compiles them all first;
    where they are compiled, nothing is said."""
    from nanopos_cli.backends import sim_compile
    from nanopos_cli.cli import app
    from nanopos_cli.physics import kernel_cache
    calls = []
    monkeypatch.setattr(sim_compile, "compile_all", lambda: calls.append(1) or 0.0)
    monkeypatch.setattr(kernel_cache, "is_compiled", lambda module: False)
    app._compile_notice()
    err = capsys.readouterr().err
    assert "compiling the simulator, once after an install" in err and calls == [1]
    monkeypatch.setattr(kernel_cache, "is_compiled", lambda module: True)
    app._compile_notice()
    assert capsys.readouterr().err == "" and calls == [1]
    assert "position" in app.SIMULATING and "validate" not in app.SIMULATING
