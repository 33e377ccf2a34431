"""diagnose on the other records nanopos writes: identify's friction points and sweep's pulse
records, each from a simulated stage with an undeclared effect (random parameters)."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from clirun import nanopos
from nanopos_cli.config.loading import packaged_experiments
from test_diagnose import draw

pytestmark = pytest.mark.slow

EXPERIMENTS = packaged_experiments()          # the shipped specs, as installed
# parameters per test from a seed named after it (test_diagnose.draw)
STRIBECK = draw("table-stribeck", {"extra": (15, 40), "velocity": (10e-6, 40e-6)}, seed=7)
SPRING = draw("table-spring", {"stiffness": (1000, 3000), "rest_position": (-12e-3, -8e-3)},
              seed=7)


def _stage(tmp_path, name, undeclared):
    prof = yaml.safe_load((EXPERIMENTS / "stages" / "paper-macro.yaml").read_text())
    prof["name"] = name
    prof["undeclared"] = undeclared
    prof["sensor"] = {"resolution": "10 nm", "noise_rms": "3 nm", "sample_rate": "1 kHz"}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(prof))
    return p


def _record(tmp_path, *args):
    r = nanopos(*args, "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    return Path(json.loads(r.stdout)["run_dir"]) / "samples.parquet"


def _diagnose(tmp_path, data, *args):
    r = nanopos("diagnose", "--data", str(data), *args, "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_friction_points_stribeck(tmp_path):
    stage = _stage(tmp_path, "macro-stribeck", {"stribeck_rise": STRIBECK})
    data = _record(tmp_path, "identify", "--stage", str(stage), "--positions", "3")
    s = _diagnose(tmp_path, data)
    assert s["record"] == "friction_points" and s["quantity"] == "force_N"
    e = s["effects"][0]
    assert e["name"] == "stribeck"
    assert e["params"]["extra_N"] == pytest.approx(STRIBECK["extra"], rel=0.10)
    assert e["params"]["velocity_m_per_s"] == pytest.approx(STRIBECK["velocity"], rel=0.10)
    assert s["heldout_rms_after"] < 0.2 * s["heldout_rms_before"]


def _sweep(tmp_path, stage):
    return _record(tmp_path, "sweep", "--stage", str(stage), "--widths", "20ms:200ms:8",
                   "--repeats", "3")


def test_pulse_record_spring(tmp_path):
    stage = _stage(tmp_path, "macro-spring", {"preload_spring": SPRING})
    s = _diagnose(tmp_path, _sweep(tmp_path, stage), "--stage", "paper-macro")
    assert s["record"] == "pulses"
    assert [e["name"] for e in s["effects"]] == ["preload_spring"]
    p = s["effects"][0]["params"]
    assert p["stiffness_N_per_m"] == pytest.approx(SPRING["stiffness"], rel=0.10)
    assert p["rest_position_m"] == pytest.approx(SPRING["rest_position"], abs=1e-3)
    assert s["rms_after_m"] < 0.05 * s["rms_before_m"]


def test_pulse_record_clean(tmp_path):
    s = _diagnose(tmp_path, _sweep(tmp_path, "paper-macro"), "--stage", "paper-macro")
    assert s["effects"] == []
    assert s["rms_before_m"] < 1e-9            # eq. (3) is exact on the macro stage


def test_positioning_run_too_short_is_refused(tmp_path):
    data = _record(tmp_path, "position", "--target", "10um")
    r = nanopos("diagnose", "--data", str(data), "--out", str(tmp_path / "d"))
    assert r.returncode == 2
    assert "positioning run" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "d").exists()


def test_pulses_of_positioning_run(tmp_path):
    import pandas as pd

    from nanopos_cli.diagnose.tables import pulses_of_positioning
    data = _record(tmp_path, "position", "--target", "10um")
    df = pd.read_parquet(data)
    pulses = pulses_of_positioning(df)
    summary = json.loads((data.parent / "summary.json").read_text())
    assert len(pulses) == summary["pulses"]
    assert set(np.sign(pulses["force_N"])) <= {1.0, -1.0}
    # the pulses' displacements add up to the move after the P phase (single readings)
    p = df[df["phase"].isin(("pulse", "rest", "settle")) & (df["pulse_index"] >= 1)]
    assert pulses["displacement_m"].sum() == pytest.approx(
        p["position_m"].iloc[-1] - p["position_m"].iloc[0], abs=30e-9)
