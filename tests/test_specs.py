"""Bad specs give one clear line naming file, line and field; nothing is written."""

import pytest

from clirun import nanopos
from nanopos_cli.config.loading import load_spec, packaged_experiments, validate_file
from nanopos_cli.errors import SpecError

GOOD = """kind: position
stage: paper
target: 10 um
p_control:
  gain: 1e8 N/m
"""


def _write(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text,line,field,needle", [
    (GOOD + "colour: red\n", 6, "colour", "unknown key"),
    (GOOD.replace("10 um", "10 ms"), 3, "target", "'ms' is a time"),
    (GOOD.replace("gain: 1e8 N/m", "gain: 1e8 N/s"), 5, "p_control.gain", "not a stiffness"),
    ("kind: position\ntarget: [1, 2\n", 3, None, "malformed YAML"),
    ("kind: position\nruns: 0\n", 2, "runs", "greater than or equal to 1"),
    ("kind: position\nstage:\n  mass: -1 kg\n", None, "stage", ""),
])
def test_bad_spec_names_line_and_field(tmp_path, text, line, field, needle):
    p = _write(tmp_path, text)
    with pytest.raises(SpecError) as exc:
        load_spec(p, "position")
    e = exc.value
    assert e.file == str(p)
    if line is not None:
        assert e.line == line
    if field is not None:
        assert e.field == field
    assert needle in str(e)
    assert "\n" not in str(e)


def test_negative_mass_in_profile(tmp_path):
    prof = (packaged_experiments() / "stages" / "paper-macro.yaml").read_text()
    p = _write(tmp_path, prof.replace("mass: 0.723 Gg", "mass: -0.723 Gg"), "neg.yaml")
    with pytest.raises(SpecError) as exc:
        validate_file(p)
    assert exc.value.field == "mass" and exc.value.line is not None
    assert "greater than 0" in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(SpecError, match="no such file"):
        load_spec(tmp_path / "nope.yaml", "position")


def test_unknown_stage_name(tmp_path):
    from nanopos_cli.config.loading import stage_of
    spec = load_spec(_write(tmp_path, GOOD.replace("stage: paper", "stage: nosuch")),
                     "position").model
    with pytest.raises(SpecError, match="no shipped stage profile named 'nosuch'"):
        stage_of(spec)


def test_every_example_spec_and_profile_validates():
    base = packaged_experiments()
    files = sorted(base.glob("*.yaml")) + sorted((base / "stages").glob("*.yaml"))
    assert len(files) >= 4
    for f in files:
        validate_file(f)


def test_si_resolution(tmp_path):
    spec = load_spec(_write(tmp_path, GOOD), "position").model
    assert spec.target == 1e-05 and spec.p_control.gain == 1e8


@pytest.mark.parametrize("text", [GOOD + "colour: red\n", "kind: position\ntarget: [1, 2\n",
                                  GOOD.replace("10 um", "10 ms")])
def test_cli_bad_spec_exits_nonzero_one_line_no_run_dir(tmp_path, text):
    p = _write(tmp_path, text)
    out = tmp_path / "runs"
    r = nanopos("position", "--spec", p, "--out", out)
    assert r.returncode == 2
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and str(p) in lines[0]
    assert r.stdout == ""
    assert not out.exists()


def test_cli_missing_spec_file(tmp_path):
    r = nanopos("validate", tmp_path / "missing.yaml")
    assert r.returncode == 2 and "no such file" in r.stderr


def test_validate_refuses_an_empty_file_as_every_command_does(tmp_path):
    p = tmp_path / "empty.yaml"
    p.write_text("")
    r = nanopos("validate", p)
    assert r.returncode == 2 and "empty file" in r.stderr
