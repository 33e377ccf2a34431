"""nanopos commission (issue 17): from a draft that holds no friction to a complete profile
whose friction is within 5 % of the simulated world's, with provenance, and a positioning
check beside the world's own profile."""
import json

import pytest

from clirun import nanopos
from nanopos_cli.config.loading import load_profile


@pytest.mark.parametrize("stage", ["emps-like", "nano-slide"])
def test_commission_measures_the_worlds_friction(stage, tmp_path):
    r = nanopos("commission", "--draft", stage, "--stage", stage, "--check-runs", "4",
                "--out", tmp_path, "--json")
    assert r.returncode == 0, r.stderr[-800:]
    s = json.loads(r.stdout)
    world = load_profile(stage).model
    # the sliding damping the identification sees is the drive's viscous friction plus the
    # slide's c_s (the simulator applies both while sliding)
    viscous = world.friction.viscous + (world.presliding.damping if world.presliding else 0.0)
    truth = {"friction.static": world.friction.static,
             "friction.coulomb": world.friction.coulomb, "friction.viscous": viscous}
    for name, value in truth.items():
        assert s["params"][name] == pytest.approx(value, rel=0.05), name
        lo, hi = s["intervals"][name]
        assert lo <= s["params"][name] <= hi
    written = load_profile(s["profile_file"]).model          # it loads as a profile
    assert written.friction.coulomb == pytest.approx(s["params"]["friction.coulomb"], rel=1e-6)
    assert written.pulse_model is not None and written.pulse_model.b > 0
    text = open(s["profile_file"]).read()
    assert "measured (identify), 95 % interval" in text and "given (draft)" in text
    assert (written.presliding is not None) == (world.presliding is not None)
    chk = s["check"]
    assert chk["runs"] == 4 and set(chk) >= {"commissioned", "true_profile"}
    assert chk["commissioned"]["success_rate_2step"] >= chk["true_profile"]["success_rate_2step"] - 0.25
    assert s["run_dir"] and len([st for st in s["steps"] if st["run_dir"]]) >= 3


def test_commission_refuses_a_draft_with_a_bad_field(tmp_path):
    draft = tmp_path / "d.yaml"
    draft.write_text("name: x\nmass: 1 kgg\n")
    r = nanopos("commission", "--draft", draft, "--stage", "paper", "--out", tmp_path)
    assert r.returncode == 2
    assert "d.yaml:2: mass" in r.stderr
    assert not any(tmp_path.glob("*commission*"))
