"""What users install: the wheel holds every module and shipped YAML, and the installed
`nanopos` console script runs every command from an empty folder (no checkout in sight).

The console script itself (``console``, a process of its own) runs the shipped examples, the
diagnosis and plot of a track log, the bench, the top-level help and the working-folder test;
the rest call the installed entry point in this process (``nanopos``, clirun.py)."""
import json
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from clirun import console, nanopos

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = ["validate", "pulse", "position", "sweep", "identify", "presliding", "track",
            "breakaway", "recover", "diagnose", "paper", "bench", "plot", "emulate",
            "campaign", "commission", "schema"]


def _tracked(folder: str, pattern: str) -> list[Path]:
    """Files of the checkout under ``folder``: what git tracks or would track (not ignored),
    as the working tree has them; every file when this is not a git checkout."""
    try:
        out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard",
                              folder], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.split()
        files = [ROOT / f for f in out if Path(f).match(pattern) and (ROOT / f).is_file()]
    except (OSError, subprocess.CalledProcessError):
        files = []
    return files or sorted((ROOT / folder).rglob(pattern))


def _expected_in_wheel() -> set[str]:
    """Every tracked module, and every shipped YAML where the package looks for it."""
    mods = {f.relative_to(ROOT).as_posix() for f in _tracked("nanopos_cli", "*.py")}
    yamls = {"nanopos_cli/_experiments/" + f.relative_to(ROOT / "experiments").as_posix()
             for f in _tracked("experiments", "*.yaml")}
    assert len(mods) > 40 and len(yamls) >= 15
    return mods | yamls


def _clean_copy(dest: Path) -> Path:
    """The tracked files of the checkout, copied as a clean clone would have them: a stale
    build/ folder in the checkout (setuptools never empties it) cannot leak into the wheel."""
    try:
        files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                               cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        files = [p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*") if p.is_file()
                 and not {"build", ".git", "__pycache__"} & set(p.relative_to(ROOT).parts)]
    for f in files:
        if (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)
    return dest


@pytest.mark.slow
def test_built_wheel_holds_every_module_and_yaml(tmp_path):
    src = _clean_copy(tmp_path / "src")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w",
                        str(tmp_path / "dist"), str(src)], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("nanopos-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = sorted(_expected_in_wheel() - names)
    assert not missing, f"the wheel lacks {missing}"
    # the build compiled the kernels into the wheel (setup.py): the simulator's, with the
    # marker that says all of them are there, and the analyses'
    kernels = {n.split("/")[2] for n in names if n.startswith("nanopos_cli/_kernels/")}
    assert any(k.startswith("compiled-sim_loops-") for k in kernels), kernels
    assert {"nanopos_cli.physics.kernel", "nanopos_cli.backends.sim_loops",
            "nanopos_cli.estimators.zero_phase", "nanopos_cli.diagnose.periodogram"} <= kernels


def test_the_installed_simulator_starts_compiled(tmp_path):
    """An installed (not editable) nanopos runs its first simulation without compiling: an
    empty user cache, and no compile notice on stderr."""
    import os
    dist = metadata.distribution("nanopos")
    if json.loads(dist.read_text("direct_url.json") or "{}").get("dir_info", {}).get("editable"):
        pytest.skip("editable install: kernels compile into the user's cache")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    r = console("position", "--target", "10um", "--json", env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "compiling" not in r.stderr
    assert json.loads(r.stdout)["stop_reason"] == "within_tolerance"


def test_installed_distribution_holds_every_module_and_yaml():
    dist = metadata.distribution("nanopos")
    if json.loads(dist.read_text("direct_url.json") or "{}").get("dir_info", {}).get("editable"):
        pytest.skip("editable install: the checkout is the installed package")
    names = {f.as_posix() for f in dist.files}
    missing = sorted(_expected_in_wheel() - names)
    assert not missing, f"the installed package lacks {missing}"


def test_the_shipped_emps_record_is_read_by_name_from_an_empty_folder(tmp_path):
    r = console("identify", "--data", "emps", "--processing", "published", "--json",
                "--out", tmp_path / "runs", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-800:]
    s = json.loads(r.stdout)
    assert s["data"].endswith("emps_estimation.csv") and "site-packages" in s["data"]
    assert s["params"]["mass_kg"] == pytest.approx(95.1089, abs=5e-5)
    bad = console("identify", "--data", "no-such-record", cwd=tmp_path)
    assert bad.returncode != 0 and "shipped with nanopos" in bad.stderr and "emps" in bad.stderr


def test_every_module_imports_from_the_installed_package():
    import importlib
    import pkgutil

    import nanopos_cli
    assert not Path(nanopos_cli.__file__).resolve().is_relative_to(ROOT) or \
        "editable" in (metadata.distribution("nanopos").read_text("direct_url.json") or "")
    names = [m.name for m in pkgutil.walk_packages(nanopos_cli.__path__, "nanopos_cli.")
             if not m.name.endswith("__main__")]
    for name in names:
        importlib.import_module(name)
    assert len(names) > 40


def test_console_script_help_and_version_from_an_empty_folder():
    r = console("--help")
    assert r.returncode == 0, r.stderr
    assert "Example" in r.stdout and all(cmd in r.stdout for cmd in COMMANDS)
    v = console("--version")
    assert v.returncode == 0 and v.stdout.startswith("nanopos ")


@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_from_an_empty_folder(cmd):
    r = nanopos(cmd, "--help")
    assert r.returncode == 0, r.stderr
    assert "Example" in r.stdout and "nanopos " + cmd in r.stdout


# each experiment command with its shipped example spec (no --spec), from an empty folder
EXAMPLES = {
    "pulse": ["displacement_m", "eq2_m", "eq3_m", "width_s", "amplitude_N", "run_dir"],
    "position": ["final_error_m", "final_error_true_m", "pulses", "stop_reason", "run_dir"],
    "sweep": ["widths_s", "mean_displacement_m", "b_fit", "run_dir"],
    "identify": ["params", "intervals", "scatter", "profile_fragment", "run_dir"],
    "presliding": ["params", "fit_quality", "profile_fragment", "run_dir"],
    "track": ["samples", "duration_s", "tracking_error_rms_m", "samples_file", "run_dir"],
}


@pytest.fixture(scope="module")
def example_runs(tmp_path_factory):
    """Each shipped example, run once from its own empty folder; results by command."""
    out = {}
    for cmd in EXAMPLES:
        cwd = tmp_path_factory.mktemp(f"empty-{cmd}")
        out[cmd] = (cwd, console(cmd, "--json", cwd=cwd))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("cmd", list(EXAMPLES))
def test_shipped_example_runs_from_an_empty_folder(example_runs, cmd):
    cwd, r = example_runs[cmd]
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    for key in EXAMPLES[cmd]:
        assert key in s, key
    run = Path(s["run_dir"])
    run = run if run.is_absolute() else cwd / run
    assert run.is_relative_to(cwd / "data" / "runs")       # the spec's data/runs, under cwd
    resolved = json.loads((run / "spec.resolved.json").read_text())
    prov = resolved["provenance"]
    assert prov["stage_source"] == "shipped"
    assert not Path(prov["stage_file"]).resolve().is_relative_to(ROOT) or \
        "editable" in (metadata.distribution("nanopos").read_text("direct_url.json") or "")
    assert json.loads((run / "metadata.json").read_text())["status"] == "ok"


@pytest.mark.slow
def test_diagnose_and_plot_a_track_log(example_runs, tmp_path):
    cwd, r = example_runs["track"]
    assert r.returncode == 0, r.stderr[-2000:]
    log = Path(json.loads(r.stdout)["samples_file"])
    log = log if log.is_absolute() else cwd / log
    d = console("diagnose", "--data", log, "--json", "--out", tmp_path, "--plot")
    assert d.returncode == 0, d.stderr[-2000:]
    s = json.loads(d.stdout)
    for key in ("rms_before", "rms_after", "effects", "remaining_structure", "run_dir"):
        assert key in s
    p = console("plot", s["run_dir"], "--json")
    assert p.returncode == 0, p.stderr[-2000:]
    assert all(Path(x).is_file() for x in json.loads(p.stdout)["plots"])


def test_validate_every_shipped_yaml():
    from nanopos_cli.config.loading import packaged_experiments
    files = sorted(packaged_experiments().rglob("*.yaml"))
    assert len(files) >= 15
    for f in files:
        r = nanopos("validate", f, "--json")
        assert r.returncode == 0, (f, r.stderr)
        assert json.loads(r.stdout)["valid"] is True


def test_bench_from_an_empty_folder():
    r = console("bench", "--repeats", "1", "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    for key in ("realtime_factor_integrated", "realtime_factor_macro",
                "pulses_per_second_integrated", "pulses_per_second_macro", "kernel_start_s"):
        assert s[key] > 0
    for model in ("integrated", "macro"):
        w = s[model]
        for part in ("pulses", "position", "position_active", "position_simulator", "hold"):
            assert w[f"realtime_factor_{part}"] > 0, (model, part)
        # the positioning's check holds add stage time, and the controller's computing wall
        # time, to the simulator's own
        assert w["realtime_factor_position_active"] < w["realtime_factor_position"]
        assert w["realtime_factor_position_active"] < w["realtime_factor_position_simulator"]


def test_a_profile_name_is_never_shadowed_by_the_working_folder(tmp_path):
    """A bare name is the shipped profile even when ./experiments/stages/NAME.yaml exists; a
    path is that file; the run record and the human output name the file used."""
    from nanopos_cli.config.loading import packaged_experiments
    shipped = (packaged_experiments() / "stages" / "paper-macro.yaml").read_text()
    own = tmp_path / "experiments" / "stages"
    own.mkdir(parents=True)
    (own / "paper-macro.yaml").write_text(shipped.replace("name: paper-macro",
                                                          "name: my-macro"))
    assert "name: my-macro" in (own / "paper-macro.yaml").read_text()
    for ref, source, name in (("paper-macro", "shipped", "paper-macro"),
                              ("experiments/stages/paper-macro.yaml", "file", "my-macro")):
        r = console("pulse", "--stage", ref, "--out", tmp_path / "runs", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert f"({source} profile " in r.stderr
        run = sorted((tmp_path / "runs").iterdir())[-1]
        resolved = json.loads((run / "spec.resolved.json").read_text())
        assert resolved["provenance"]["stage_source"] == source
        assert resolved["stage_profile"]["name"] == name
        used = Path(resolved["provenance"]["stage_file"])
        used = used if used.is_absolute() else tmp_path / used
        assert (used.resolve() == (own / "paper-macro.yaml").resolve()) == (source == "file")


def test_unknown_profile_name_says_how_to_give_a_file(tmp_path):
    r = nanopos("pulse", "--stage", "my-stage", "--out", tmp_path / "runs")
    assert r.returncode == 2
    assert "no shipped stage profile named 'my-stage'" in r.stderr and "./my-stage.yaml" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_stage_path_in_a_spec_is_relative_to_the_spec(tmp_path):
    from nanopos_cli.config.loading import packaged_experiments
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab" / "mine.yaml").write_text(
        (packaged_experiments() / "stages" / "paper-macro.yaml").read_text())
    (tmp_path / "lab" / "pulse.yaml").write_text("kind: pulse\nstage: mine.yaml\nwidth: 50 ms\n")
    r = nanopos("pulse", "--spec", tmp_path / "lab" / "pulse.yaml", "--json",
                "--out", tmp_path / "runs")
    assert r.returncode == 0, r.stderr
    run = Path(json.loads(r.stdout)["run_dir"])
    prov = json.loads((run / "spec.resolved.json").read_text())["provenance"]
    assert Path(prov["stage_file"]).resolve() == (tmp_path / "lab" / "mine.yaml").resolve()


def test_in_process_calls_are_the_console_script():
    """clirun's in-process ``nanopos`` (most tests use it) gives what the console script
    gives: exit code, stdout's JSON, and the error line of bad input."""
    a = console("position", "--target", "10um", "--json", "--out", "runs")
    b = nanopos("position", "--target", "10um", "--json", "--out", "runs")
    assert a.returncode == b.returncode == 0, (a.stderr, b.stderr)
    sa, sb = json.loads(a.stdout), json.loads(b.stdout)
    volatile = {"run_dir", "wall_s"}
    assert {k: v for k, v in sa.items() if k not in volatile} == \
        {k: v for k, v in sb.items() if k not in volatile}
    bad = [f("position", "--target", "10 parsecs") for f in (console, nanopos)]
    assert bad[0].returncode == bad[1].returncode == 2
    assert bad[0].stderr == bad[1].stderr and bad[0].stdout == bad[1].stdout == ""


def test_shipped_examples_are_reached_by_name_from_any_folder(tmp_path):
    """The README's example paths (experiments/...) and bare names work from an empty folder,
    as the shipped stage profiles do; a missing spec names the shipped ones."""
    for args in (["campaign", "campaign-scatter-noise", "--dry-run"],
                 ["campaign", "experiments/campaign-scatter-noise.yaml", "--dry-run"],
                 ["position", "--spec", "experiments/paper/fig11-10um.yaml", "--dry-run"],
                 ["validate", "experiments/position.yaml"]):
        r = console(*args, cwd=tmp_path)
        assert r.returncode == 0, (args, r.stderr[-1000:])
    r = console("position", "--spec", "nosuch.yaml", cwd=tmp_path)
    assert r.returncode == 2 and "the shipped examples" in r.stderr
    assert "campaign-scatter-noise" in r.stderr and not any(tmp_path.iterdir())
