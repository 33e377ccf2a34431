"""Every command's --json output against the JSON Schema the installed package publishes
(``nanopos schema``), generated from its typed result.  clirun.py validates every --json
output of the suite the same way; here each command runs once, so none is left out."""
import json
import re
import signal
import subprocess
from pathlib import Path

import jsonschema
import pytest

from clirun import NANOPOS, console, nanopos

ROOT = Path(__file__).resolve().parent.parent


def _commands() -> list[str]:
    """The commands ``nanopos --help`` lists."""
    text = console("--help").stdout
    block = text.split("Commands:")[1]
    return re.findall(r"^  ([a-z-]+)\s", block, flags=re.M)


def test_schema_lists_every_command():
    r = console("schema", "--json")
    assert r.returncode == 0, r.stderr
    schemas = json.loads(r.stdout)["commands"]
    assert set(schemas) == set(_commands())
    for name, s in schemas.items():
        jsonschema.Draft202012Validator.check_schema(s)     # each a valid JSON Schema
        assert s["title"] == f"nanopos {name} --json"
    one = console("schema", "position")
    assert json.loads(one.stdout) == schemas["position"]


def test_schema_refuses_an_unknown_command():
    r = console("schema", "positoin")
    assert r.returncode == 2 and "positoin" in r.stderr and r.stdout == ""


def _out(tmp_path):
    return ["--out", str(tmp_path / "runs")]


@pytest.mark.parametrize("args", [
    ("pulse",), ("pulse", "--dry-run"),
    ("position", "--target", "10um"), ("position", "--target", "10um", "--dry-run"),
    ("position", "--target", "10um", "--runs", "2", "--workers", "1"),
    ("sweep", "--widths", "5ms,20ms", "--repeats", "2"), ("sweep", "--dry-run"),
    ("identify", "--positions", "2"), ("identify", "--dry-run"),
    ("identify", "--data", "DATA/emps/emps_estimation.csv"),
    ("presliding",), ("presliding", "--dry-run"),
    ("track",), ("track", "--dry-run"),
    ("breakaway", "--dry-run"),
    ("validate", "EXP/position.yaml"), ("validate", "EXP/stages/paper.yaml"),
    ("bench", "--repeats", "1", "--no-serial"),
    ("campaign", "EXP/campaign-scatter-noise.yaml", "--dry-run"),
    ("commission", "--draft", "paper", "--dry-run"),
    ("schema",),
])
def test_every_command_json_validates(args, tmp_path):
    args = [a.replace("DATA", str(ROOT / "data")).replace("EXP", str(ROOT / "experiments"))
            for a in args]
    r = nanopos(*args, *_out(tmp_path), "--json") if args[0] not in ("validate", "schema",
                                                                      "bench") \
        else nanopos(*args, "--json")
    assert r.returncode == 0, r.stderr
    from nanopos_cli.results import schema
    jsonschema.validate(json.loads(r.stdout), schema(args[0]))


def test_a_renamed_field_fails_validation(tmp_path):
    """The schema is strict: a key the result type does not declare (a field renamed on one
    side only) is refused, and so is a missing one."""
    from nanopos_cli.results import schema
    r = nanopos("pulse", *_out(tmp_path), "--json")
    data = json.loads(r.stdout)
    s = schema("pulse")
    jsonschema.validate(data, s)
    renamed = dict(data)
    renamed["pulse_width_s"] = renamed.pop("width_s")
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(renamed, s)
    wrong = dict(data, rested="yes")
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, s)


def test_emulate_json_names_its_address():
    p = subprocess.Popen([NANOPOS, "emulate", "--tcp", "0", "--json"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(10)
    from nanopos_cli.results import schema
    data = json.loads(line)
    jsonschema.validate(data, schema("emulate"))
    assert data["address"].startswith("socket://127.0.0.1:") and data["transport"] == "tcp"


def test_the_json_results_page_is_the_schema():
    """The docs site's table of --json fields is generated from the schemas at build time
    (docs/reference_pages.py): it holds every field of every result type."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("reference_pages",
                                                  ROOT / "docs" / "reference_pages.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    page = mod.results_page()
    from nanopos_cli.results import RESULTS
    for command, types in RESULTS.items():
        for t in types:
            for name in t.model_fields:
                field = t.model_fields[name]
                assert f"`{field.alias or name}`" in page, (command, t.__name__, name)
