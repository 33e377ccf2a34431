"""Bring your own stage (issue 17): every command runs on every shipped profile with the
shipped specs unedited (quantities relative to the profile, or derived from it), and the
derived defaults give the paper's own numbers on the paper's stage."""
import json

import pytest

from clirun import nanopos
from nanopos_cli.config import derived
from nanopos_cli.config.loading import load_profile, load_spec, stage_names
from nanopos_cli.procedures.identify import plan_identify
from nanopos_cli.procedures.position import plan_position
from nanopos_cli.procedures.track import plan_track

PROFILES = ["paper", "paper-macro", "paper-slide", "paper-ripple", "paper-map", "emps-like",
            "nano-slide"]
# the shortened forms keep the derived defaults (widths, speeds, windows, gains) but run
# fewer repeats and positions: the full shipped runs are measured for the README
COMMANDS = {"pulse": (), "position": (), "track": (), "sweep": ("--repeats", "1"),
            "identify": ("--positions", "1"),
            "breakaway": ("--dwells", "0.5s,2s,5s", "--repeats", "2")}


def test_the_shipped_profiles_are_the_ones_tested():
    assert sorted(stage_names()) == sorted(PROFILES)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_runs_on_every_profile(command, profile, tmp_path):
    r = nanopos(command, "--stage", profile, *COMMANDS[command], "--out", tmp_path, "--json")
    assert r.returncode == 0, r.stderr[-600:]
    summary = json.loads(r.stdout)
    if command == "position":
        step = derived.sensor_step_m(load_profile(profile).model)
        assert "held_error_true_m" in summary
        assert summary["stop_reason"] == "within_tolerance"
        assert abs(summary["final_error_true_m"]) <= 2 * step


def test_derived_defaults_are_the_papers_numbers_on_its_stage():
    paper = load_profile("paper").model
    plan = plan_position(load_spec(None, "position").model, paper)
    q = plan.derived
    assert q["p_threshold_m"] == pytest.approx(3e-6, rel=0.02)          # the paper's 3 um
    assert q["p_gain_N_per_m"] == pytest.approx(1e8, rel=0.05)          # its 1e8 N/m
    assert q["p_rate_Hz"] == 200.0
    assert q["max_width_s"] == pytest.approx(0.2, rel=1e-3)
    assert q["min_width_s"] == pytest.approx(2e-3, rel=0.02)
    assert q["settle_window_s"] == pytest.approx(1.0)
    assert q["settle_tol_m"] == pytest.approx(4e-9)
    assert q["tolerance_m"] == pytest.approx(10e-9)
    ident = plan_identify(load_spec(None, "identify").model, paper)
    assert ident["speeds_m_per_s"][-1] == pytest.approx(150e-6, rel=0.01)
    assert ident["speeds_m_per_s"][0] == pytest.approx(2e-6, rel=0.01)
    assert ident["step_time_s"] == pytest.approx(2.5, rel=0.01)
    assert ident["motion_tol_m"] == pytest.approx(30e-9)


def test_the_track_excitation_is_the_emps_record_on_the_emps_like_stage():
    emps = load_profile("emps-like").model
    spec = load_spec(None, "track").model
    plan = plan_track(spec, emps)
    e = plan["excitation"]
    assert e.span == pytest.approx(0.24, rel=0.01)
    assert e.speeds == pytest.approx([0.042, 0.083, 0.125], rel=0.01)
    assert e.acceleration == pytest.approx(1.0, rel=0.01)
    assert plan["kp_per_s"] == pytest.approx(160.18, rel=1e-3)
    assert plan["kv_N_s_per_m"] == pytest.approx(243.45 * 35.15065, rel=1e-3)


@pytest.mark.parametrize("profile", PROFILES)
def test_derived_p_loop_is_stable_and_inside_the_pulse_reach(profile):
    p = load_profile(profile).model
    q = plan_position(load_spec(None, "position").model, p).derived
    assert q["p_gain_N_per_m"] * q["p_rate_Hz"] ** -2 / p.mass <= derived.P_GAIN_MARGIN * (1 + 1e-9)
    assert q["p_rate_Hz"] <= p.sensor.sample_rate
    assert p.limits.min_width <= q["min_width_s"] <= q["max_width_s"] <= p.limits.max_width


def test_a_relative_quantity_with_a_bad_unit_names_its_line(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text("kind: position\nsettle_window: 2 taus\n")
    r = nanopos("position", "--spec", spec, "--dry-run")
    assert r.returncode == 2
    assert "s.yaml:2: settle_window" in r.stderr
