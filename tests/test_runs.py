"""Run records keep provenance, and an interrupted run keeps what it measured."""
import json

import numpy as np
import pytest

from nanopos_cli.io.records import RunWriter, read_samples, recover


def test_interrupted_run_keeps_journal(tmp_path):
    with pytest.raises(RuntimeError):
        with RunWriter(tmp_path, "test", spec_text="kind: x\n", resolved={"a": 1},
                       identity={"backend": "sim"}, seed=1) as rw:
            rw.append({"time_s": np.arange(5.0), "position_m": np.zeros(5)})
            raise RuntimeError("cable pulled")
    run = next(tmp_path.iterdir())
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "error" and "cable pulled" in meta["error"] and meta["rows"] == 5
    assert (run / "spec.yaml").read_text() == "kind: x\n"
    assert len(read_samples(run / "samples.csv")) == 5
    summary = recover(run)
    assert summary["rows"] == 5 and summary["status"] == "aborted" and summary["was"] == "error"
    assert len(read_samples(summary["samples_file"])) == 5
    assert json.loads((run / "metadata.json").read_text())["status"] == "aborted"


def test_finished_run_has_parquet_and_summary(tmp_path):
    with RunWriter(tmp_path, "test", spec_text=None, resolved={}, identity={}, seed=None) as rw:
        rw.append({"time_s": np.arange(3.0), "phase": np.array(["a", "b", "c"], dtype=object)})
        rw.finish({"x_m": 1.0, "nan": float("nan")})
    run = next(tmp_path.iterdir())
    df = read_samples(run)
    assert list(df["phase"]) == ["a", "b", "c"]
    s = json.loads((run / "summary.json").read_text())
    assert s == {"x_m": 1.0, "nan": None}


def test_positioning_below_the_sensor_step(tmp_path):
    """5 nm on the paper stage's 10 nm interferometer: the mean of the readings at rest tells
    the position below one step; every run ends within 5 nm true, and stays there after the
    60 s hold with no drive."""
    import pandas as pd

    from clirun import nanopos
    r = nanopos("position", "--target", "10um", "--tolerance", "5nm", "--runs", "20",
                "--seed", "1000", "--json", "--out", tmp_path / "runs")
    assert r.returncode == 0, r.stderr[-2000:]
    a = json.loads(r.stdout)["controllers"]["adaptive"]
    assert a["success_rate_tolerance"] == 1.0 and a["success_rate_tolerance_held"] == 1.0
    assert a["success_rate_5nm_held"] == 1.0 and a["held_error_p99_m"] <= 5e-9
    # the widths come from the model's net move (the contact springs back below ~11 ms)
    assert a["pulses_median"] <= 3
    # the creep still to come at each stop, as the model predicted it: the true motion from
    # the stop to the end of the hold (1.6 nm rms on these seeds), what the prediction leaves
    # of it within three of the runs' own standard errors of the estimate, and under half of
    # the creep itself
    d = pd.read_parquet(next((tmp_path / "runs").glob("*/runs.parquet")))
    moved = d.final_error_true_m - d.held_error_true_m
    assert np.sqrt((moved ** 2).mean()) > 1e-9
    left = np.sqrt(((moved - d.predicted_creep_m) ** 2).mean())
    assert left < 3 * d.estimate_sd_m.median() and left < 0.5 * np.sqrt((moved ** 2).mean())
    one = nanopos("position", "--target", "10um", "--tolerance", "5nm", "--json",
                  "--out", tmp_path)
    s = json.loads(one.stdout)
    assert abs(s["estimate_m"] - (s["target_m"] - s["final_error_m"])) < 1e-18
    assert 0 < s["estimate_sd_m"] < 1e-9 and abs(s["held_error_true_m"]) <= 5e-9
    assert s["seed"] == 0


def test_the_runs_table_has_each_runs_estimate_and_predicted_creep(tmp_path):
    from clirun import nanopos
    r = nanopos("position", "--target", "10um", "--runs", "4", "--json", "--out", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    import pandas as pd
    d = pd.read_parquet(next(tmp_path.glob("*/runs.parquet")))
    moved = d.final_error_true_m - d.held_error_true_m
    assert (d.estimate_sd_m > 0).all() and d.predicted_creep_m.notna().all()
    assert ((moved - d.predicted_creep_m).abs() < 0.5 * moved.abs() + 1e-9).all()
