"""Nothing lost: runs killed with SIGKILL at random points (drawn from a seed) keep every
journaled point, and --resume completes them with results equal, point for point, to an
uninterrupted run of the same seed; refusals when the spec or the profile changed; recover."""
import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clirun import NANOPOS, nanopos

pytestmark = pytest.mark.slow
VOLATILE = {"planning_s", "run_dir", "wall_s", "profile_fragment_file", "samples_file",
            "plots"}
SWEEP = ["sweep", "--widths", "5ms:200ms:8", "--repeats", "6", "--workers", "1"]
IDENTIFY = ["identify", "--positions", "3"]


def _journal_rows(run: Path) -> int:
    p = run / "samples.csv"
    if not p.exists():
        return 0
    return max(p.read_bytes().count(b"\n") - 1, 0)


def _kill_at(args, rows: int, out: Path, resume: Path | None = None) -> Path:
    """Run ``args`` (or resume ``resume``), SIGKILL it once its journal holds ``rows`` rows
    (or when it ends by itself); the run directory.  A resume is killed only once it has
    journaled a row of its own: the simulator is fast enough that the run killed before may
    already have journaled past ``rows`` in the 1 ms between two looks."""
    cmd = [NANOPOS, *args, "--out", str(out)] if resume is None else \
        [NANOPOS, args[0], "--resume", str(resume)]
    if resume is not None:
        rows = max(rows, _journal_rows(resume) + 1)
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=out)
    deadline = time.monotonic() + 120
    run = resume
    while p.poll() is None and time.monotonic() < deadline:
        if run is None:
            found = sorted(out.glob(f"*-{args[0]}-*"))
            run = found[0] if found else None
        if run is not None and _journal_rows(run) >= rows:
            p.send_signal(signal.SIGKILL)
            break
        time.sleep(0.001)
    p.wait(30)
    return run


def _uninterrupted(args, out: Path) -> dict:
    r = nanopos(*args, "--json", "--out", out)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _strip(d: dict) -> dict:
    return {k: v for k, v in d.items() if k not in VOLATILE}


def _canonical(run: Path, key: list[str]) -> pd.DataFrame:
    df = pd.read_csv(run / "samples.csv")
    return df.sort_values(key, kind="stable").reset_index(drop=True)


@pytest.mark.parametrize("args,key", [(SWEEP, ["start_index", "repeat", "width_s", "direction"]),
                                      (IDENTIFY, ["position_index", "direction", "row_kind",
                                                  "time_s"])],
                         ids=["sweep", "identify"])
def test_killed_and_resumed_equals_uninterrupted(args, key, tmp_path):
    full = _uninterrupted(args, tmp_path / "full")
    full_rows = _canonical(Path(full["run_dir"]), key)
    rng = np.random.default_rng([13, len(args)])
    # in the first 60 % of the rows: the simulator finishes the last rows of a sweep within
    # a few ms, and a run that ends before it is killed is no test of a kill
    kills = sorted(rng.integers(1, int(0.6 * len(full_rows)), size=3))
    work = tmp_path / "killed"
    work.mkdir()
    run = None
    for n in kills:                                   # kill, resume and kill again, ...
        run = _kill_at(args, int(n), work, resume=run)
        assert json.loads((run / "metadata.json").read_text())["status"] == "running"
        kept = pd.read_csv(run / "samples.csv")
        # every journaled row is a point of the uninterrupted run, none twice
        merged = kept.merge(full_rows, how="left", indicator=True)
        assert (merged["_merge"] == "both").all()
        assert not kept.duplicated().any()
        assert len(kept) >= n
    r = nanopos(args[0], "--resume", run, "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    resumed = json.loads(r.stdout)
    assert _strip(resumed) == _strip(full)
    assert _canonical(run, key).equals(full_rows)
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "ok" and len(meta["resumed_utc"]) == len(kills)


def test_position_runs_resume(tmp_path):
    args = ["position", "--target", "10um", "--runs", "6", "--controller", "all",
            "--workers", "1"]
    full = _uninterrupted(args, tmp_path / "full")
    (tmp_path / "k").mkdir()
    run = _kill_at(args, 7, tmp_path / "k")
    r = nanopos("position", "--resume", run, "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    assert _strip(json.loads(r.stdout)) == _strip(full)
    assert len(pd.read_csv(run / "samples.csv")) == 18


@pytest.mark.parametrize("command,rows", [("presliding", 150), ("track", 1)])
def test_presliding_and_track_resume(command, rows, tmp_path):
    args = [command]
    full = _uninterrupted(args, tmp_path / "full")
    (tmp_path / "k").mkdir()
    run = _kill_at(args, rows, tmp_path / "k")
    r = nanopos(command, "--resume", run, "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    assert _strip(json.loads(r.stdout)) == _strip(full)


def test_resume_refusals(tmp_path):
    from nanopos_cli.config.loading import packaged_experiments
    own = tmp_path / "mine.yaml"
    own.write_text((packaged_experiments() / "stages" / "paper.yaml").read_text())
    (tmp_path / "k").mkdir()
    run = _kill_at([*SWEEP, "--stage", str(own)], 10, tmp_path / "k")
    # a different spec or stage than the run's
    spec = tmp_path / "other.yaml"
    spec.write_text("kind: sweep\nrepeats: 2\n")
    for extra, word in ((["--spec", spec], "--spec"), (["--stage", "paper-macro"], "--stage")):
        r = nanopos("sweep", "--resume", run, *extra)
        assert r.returncode == 2 and word in r.stderr and len(r.stderr.splitlines()) == 1
    # the profile file changed on disk since the run
    own.write_text(own.read_text().replace("static: 274 N", "static: 280 N"))
    r = nanopos("sweep", "--resume", run)
    assert r.returncode == 2 and "changed since the run" in r.stderr
    # another command's run; a complete run
    r = nanopos("identify", "--resume", run)
    assert r.returncode == 2 and "is a 'sweep' run" in r.stderr
    done = _uninterrupted(["pulse"], tmp_path / "p")
    r = nanopos("pulse", "--resume", done["run_dir"])
    assert r.returncode == 2


def test_recover_a_killed_run(tmp_path):
    (tmp_path / "k").mkdir()
    run = _kill_at(SWEEP, 20, tmp_path / "k")
    r = nanopos("recover", run, "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "aborted" and s["rows"] >= 20
    assert len(pd.read_parquet(run / "samples.parquet")) == s["rows"]
    assert json.loads((run / "metadata.json").read_text())["status"] == "aborted"
    assert json.loads((run / "summary.json").read_text())["rows"] == s["rows"]


def test_a_killed_parallel_run_leaves_no_worker_behind(tmp_path):
    """SIGKILL to a sweep running on 2 worker processes: its workers leave by themselves."""
    (tmp_path / "k").mkdir()
    p = subprocess.Popen([NANOPOS, "sweep", "--widths", "5ms:200ms:8", "--repeats", "30",
                          "--workers", "2", "--out", str(tmp_path / "k")],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        runs = list((tmp_path / "k").glob("*-sweep-*"))
        if runs and _journal_rows(runs[0]) > 5:
            break
        time.sleep(0.02)
    children = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True,
                              text=True).stdout.split()
    assert children                                   # it did run workers
    p.send_signal(signal.SIGKILL)
    p.wait(10)
    # each worker checks its parent every 0.5 s; under load it may be busy a while longer
    deadline = time.monotonic() + 30
    alive = children
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [c for c in children if Path(f"/proc/{c}").exists()]
    assert not alive, alive
