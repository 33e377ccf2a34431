"""Rising static friction with the dwell at rest, and a breakaway against the previous slide
(issue 14's history effects): the simulator carries them, `nanopos breakaway` measures them."""
import json

import numpy as np
import pandas as pd
import pytest
import yaml

from clirun import nanopos
from nanopos_cli.backends.base import Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.loading import load_profile, load_spec, packaged_experiments
from nanopos_cli.config.profile import StageProfile, UndeclaredSpec
from nanopos_cli.physics.effects import DwellStiction
from nanopos_cli.procedures.breakaway import BREAKAWAY
from nanopos_cli.procedures.experiment import run_on

PAPER = load_profile("paper").model
SPEC = load_spec(packaged_experiments() / "breakaway.yaml", "breakaway").model


def _world(undeclared: dict, scatter: bool = True):
    p = PAPER if scatter else PAPER.model_copy(update={"scatter": PAPER.scatter.model_copy(
        update={"macro": 0.0, "micro": 0.0})})
    return p.model_copy(update={"undeclared": UndeclaredSpec.model_validate(undeclared)})


@pytest.mark.parametrize("law", ["saturating", "log"])
def test_the_plant_breaks_away_at_the_static_friction_the_dwell_has_built(law):
    """No scatter: a force rising in 1 ms steps after a dwell breaks the stage away at F_s +
    the law at the contact's age, plus the reversal term after a slide the other way."""
    ds = {"extra": 20.0, "time_constant": 2.0, "law": law, "reversal": 5.0}
    law_of = DwellStiction(20.0, 2.0, law, 5.0)
    st = open_stage(_world({"dwell_stiction": ds}, scatter=False), "sim", 0)
    plant, fs, step = st.plant, PAPER.friction.static, 0.3
    for dwell in (0.5, 5.0, 40.0):
        for prev in (1.0, -1.0):
            st.pulse(prev * 1.25 * fs, 0.05, Settle(0.3, 2e-9, 20.0))
            assert plant.mode == "stick" and plant.last_direction == prev
            st.hold_force(0.0, dwell, record_dt_s=0.1)
            f, broke = 0.0, plant.breakaways
            while plant.breakaways == broke:
                f += step
                plant.advance(f, 1e-3)
            want = fs + law_of.extra(plant.t - plant.last_stop_t, reversed_=prev < 0)
            assert want <= f <= want + step, (dwell, prev, f, want)
            st.hold_force(0.0, 2.0, record_dt_s=0.1)       # let it stop


def test_a_clean_stage_shows_no_dwell_law_and_no_memory():
    for seed in (0, 1):
        spec = SPEC.model_copy(update={"seed": seed})
        r = run_on(BREAKAWAY, BREAKAWAY.plan(spec, PAPER), seed=seed)
        f = r["fit"]
        assert r["broke_away"] == r["trials"] == 56
        assert f["law"] == "none", f["laws"]
        assert not f["reversal_found"], (f["reversal_N"], f["reversal_sd_N"])
        # the friction at the trials is the stage's, within the simulator's +-15 % scatter
        assert abs(f["static_at_zero_dwell_N"] / PAPER.friction.static - 1) < 0.15


@pytest.mark.parametrize("seed,law", [(0, "saturating"), (1, "log")])
def test_a_dwell_law_and_the_memory_are_measured(seed, law):
    """Random worlds: the rise of the breakaway over the measured ages within 25 % and the
    reversal term within 3 of its standard errors (the static friction drifts +-4.5 % with
    time in the simulated world; the trials run in a random order)."""
    rng = np.random.default_rng([seed, 0xD3E11])
    extra = rng.uniform(20, 40) if law == "saturating" else rng.uniform(8, 14)
    tau, rev = float(np.exp(rng.uniform(0, np.log(8)))), float(rng.uniform(4, 10))
    world = _world({"dwell_stiction": {"extra": extra, "time_constant": tau, "law": law,
                                       "reversal": rev}})
    spec = SPEC.model_copy(update={"seed": seed})
    r = run_on(BREAKAWAY, BREAKAWAY.plan(spec, world), seed=seed)
    f = r["fit"]
    truth = DwellStiction(extra, tau, law, rev)
    a0, a1 = f["ages_s"]
    rise = truth.extra(a1) - truth.extra(a0)
    assert f["law"] != "none", f["laws"]
    assert f["rise_over_ages_N"] == pytest.approx(rise, rel=0.25)
    assert f["reversal_found"]
    assert abs(f["reversal_N"] - rev) <= 3 * f["reversal_sd_N"]
    frag = r["profile_fragment"]
    assert frag["effects"]["dwell_stiction"]["law"] == f["law"]
    # the fragment makes a profile the simulator runs
    d = PAPER.model_dump(mode="json", by_alias=True, exclude_none=True)
    d["effects"] = {**d.get("effects", {}), **frag["effects"]}
    StageProfile.model_validate(d)


def test_breakaway_command_writes_trials_fragment_and_plot(tmp_path):
    r = nanopos("breakaway", "--dwells", "0.5s,5s,50s", "--repeats", "2", "--plot", "--json",
                "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    run = s["run_dir"]
    assert s["trials"] == 24 and s["law"] in ("none", "saturating", "log")
    df = pd.read_parquet(f"{run}/trial_rows.parquet")
    assert list(pd.read_csv(f"{run}/trial_rows.csv").columns) == list(df.columns)
    assert {"dwell_s", "age_s", "previous", "direction", "breakaway_force_N"} <= set(df.columns)
    assert (df["age_s"] > df["dwell_s"]).all() and (df["dwell_s"] >= 0.5 - 1e-9).all()
    assert s["plots"] and s["plots"][0].endswith("breakaway.png")
    frag = yaml.safe_load(open(s["profile_fragment_file"]))
    assert "static" in frag["friction"]
    r = nanopos("plot", run, "--json")                  # the run's plot again, from its files
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["plots"][0].endswith("breakaway.png")


@pytest.mark.parametrize("args,field", [
    (("--dwells", "0.1s,5s"), "--coast"),              # shorter than the coast
    (("--dwells", "5s"), "--dwells"),                  # one dwell: no law
    (("--ramp-rate", "-5N/s"), "--ramp-rate"),
])
def test_bad_breakaway_options_are_refused_before_anything_runs(args, field, tmp_path):
    r = nanopos("breakaway", *args, "--out", tmp_path / "runs")
    assert r.returncode == 2, r.stderr
    assert field in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.mark.parametrize("extra,raised", [(40.0, False), (200.0, True)])
def test_a_declared_dwell_stiction_sets_the_pulse_amplitude(extra, raised):
    """The controller's pulses follow a rest of up to about the settle window: where the
    static friction that rest builds (against either last direction) exceeds the pulse, the
    pulse is 1.1 times it; else it stays 1.25 F_s."""
    from nanopos_cli.procedures.position import plan_position
    spec = load_spec(None, "position").model
    base = plan_position(spec, PAPER)
    d = PAPER.model_dump(mode="json", by_alias=True, exclude_none=True)
    d["effects"] = {"dwell_stiction": {"extra": f"{extra} N", "time_constant": "2 s",
                                       "reversal": "10 N"}}
    plan = plan_position(spec, StageProfile.model_validate(d))
    w = plan.derived["settle_window_s"]
    aged = PAPER.friction.static + DwellStiction(extra, 2.0, "saturating", 10.0).extra(
        w, reversed_=True)
    assert base.derived["amplitude_N"] == pytest.approx(1.25 * PAPER.friction.static)
    want = 1.1 * aged if raised else 1.25 * PAPER.friction.static
    assert (1.1 * aged > 1.25 * PAPER.friction.static) == raised
    assert plan.derived["amplitude_N"] == pytest.approx(want)


def test_the_loop_closed_with_the_measured_dwell_law(tmp_path):
    """A stage whose static friction rises with the dwell far beyond the declared pulse
    amplitude: breakaway measures it (its slides raised where the aged contact holds them),
    and positioning with the augmented model raises the pulses and gets there every time
    (16 seeds; the README has 200)."""
    d = PAPER.model_dump(mode="json", by_alias=True, exclude_none=True)
    d.update(name="paper-dwell", undeclared={"dwell_stiction": {
        "extra": "200 N", "time_constant": "2 s", "reversal": "10 N"}})
    world = tmp_path / "paper-dwell.yaml"
    world.write_text(yaml.safe_dump(d))
    r = nanopos("breakaway", "--stage", world, "--out", tmp_path / "runs", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    f = s["fit"]
    assert s["law"] == "saturating" and s["slides_raised"] > 0
    assert f["extra_N"] == pytest.approx(200.0, rel=0.10)
    assert f["reversal_found"] and abs(f["reversal_N"] - 10.0) <= 3 * f["reversal_sd_N"]
    out = {}
    for label, extra in (("declared", []), ("augmented", ["--model", s["augmented_model"]])):
        r = nanopos("position", "--stage", world, "--target", "10um", "--runs", "16", "--seed",
                    "1000", *extra, "--out", tmp_path / "runs", "--json")
        assert r.returncode == 0, r.stderr
        out[label] = json.loads(r.stdout)["controllers"]["adaptive"]
    a, dc = out["augmented"], out["declared"]
    assert a["success_rate_10nm"] == 1.0 and a["success_rate_10nm_held"] == 1.0
    assert a["success_rate_10nm_held"] >= dc["success_rate_10nm_held"]
    assert "max_pulses" not in a["stop_reasons"]
