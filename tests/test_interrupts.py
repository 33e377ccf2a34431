"""Ctrl-C and SIGTERM end every command at once and quietly, keeping the journal.

Each case starts the installed console script from an empty folder, in a process group of
its own (as a terminal's Ctrl-C reaches the command and all its workers), signals it at a
moment drawn at random, and checks: the exit code (130 for SIGINT, 143 for SIGTERM), the time
to exit, one line on stderr and no traceback, the run marked ``interrupted``, and a journal
whose rows are the ones metadata counts, every line complete."""
import copy
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from clirun import NANOPOS

EXIT_WITHIN_S = 2.0        # the promise: the command is gone this soon after the signal
STARTED_S = 60.0           # the longest a case may take to journal its first row

CASES = {
    "sweep-parallel": ["sweep", "--repeats", "1500", "--workers", "2"],
    "campaign": ["campaign", "CAMPAIGN", "--workers", "2"],
    "identify": ["identify", "--positions", "80"],
    "position-runs": ["position", "--target", "1mm", "--runs", "4000", "--workers", "2"],
}


def _campaign_spec(folder: Path) -> Path:
    import yaml
    spec = folder / "campaign.yaml"
    spec.write_text(yaml.safe_dump({
        "kind": "campaign", "base": "position", "stage": "paper", "seeds": 1500, "seed": 1,
        "spec": {"target": "10 um"},
        "design": {"kind": "grid", "factors": {"stage.sensor.noise_rms": ["3 nm", "6 nm"]}},
        "output": {"plot": False}}))
    return spec


def _journal_rows(run: Path) -> int:
    data = (run / "samples.csv").read_bytes() if (run / "samples.csv").exists() else b""
    return max(data.count(b"\n") - 1, 0)


def _start(args, folder: Path):
    return subprocess.Popen([NANOPOS, *args, "--out", str(folder / "runs")], cwd=folder,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _run_dir(folder: Path) -> Path | None:
    runs = sorted((folder / "runs").glob("*")) if (folder / "runs").exists() else []
    return runs[-1] if runs else None


def _wait_for_rows(p, folder: Path) -> Path:
    t0 = time.monotonic()
    while time.monotonic() - t0 < STARTED_S:
        run = _run_dir(folder)
        if run is not None and _journal_rows(run) > 0:
            return run
        assert p.poll() is None, p.stderr.read()[-2000:]
        time.sleep(0.05)
    raise AssertionError("no journal row within a minute")


@pytest.mark.parametrize("case,sig", [("sweep-parallel", signal.SIGINT),
                                      ("sweep-parallel", signal.SIGTERM),
                                      ("campaign", signal.SIGINT),
                                      ("identify", signal.SIGTERM),
                                      ("identify", signal.SIGINT),
                                      ("position-runs", signal.SIGTERM)],
                         ids=lambda v: v if isinstance(v, str) else v.name)
def test_an_interrupt_ends_the_command_at_once_and_keeps_the_journal(case, sig, tmp_path):
    args = [str(_campaign_spec(tmp_path)) if a == "CAMPAIGN" else a for a in CASES[case]]
    rng = np.random.default_rng([len(case), int(sig)])
    p = _start(args, tmp_path)
    run = _wait_for_rows(p, tmp_path)
    time.sleep(float(rng.uniform(0.0, 1.5)))         # a random moment of the work
    if p.poll() is not None:
        pytest.fail(f"{case} ended before the signal: make its work longer")
    t0 = time.monotonic()
    os.killpg(p.pid, sig)                             # the command and its workers, as Ctrl-C
    try:
        _out, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail(f"{case} still running 30 s after {sig.name}")
    took = time.monotonic() - t0
    assert p.returncode == (130 if sig == signal.SIGINT else 143), err[-2000:]
    assert took < EXIT_WITHIN_S, f"{case}: {took:.2f} s to exit after {sig.name}"
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    lines = [ln for ln in err.splitlines() if ln.startswith("nanopos:")]
    word = "interrupted" if sig == signal.SIGINT else "terminated"
    assert lines == [f"nanopos: {word}; the run directory keeps what was measured"], err
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted"
    data = (run / "samples.csv").read_bytes()
    assert data.endswith(b"\n")                       # every line complete
    assert meta["rows"] == _journal_rows(run) > 0


@pytest.mark.parametrize("case", list(CASES))
def test_the_journal_grows_all_the_time_and_a_kill_leaves_it_readable(case, tmp_path):
    """Each operation (a parallel worker's pulses and runs too, streamed to the parent) is
    journaled as it ends: the journal never stalls for a second (what a SIGKILL at any moment
    may lose), and a SIGKILL at a random moment leaves a journal `nanopos recover` reads."""
    args = [str(_campaign_spec(tmp_path)) if a == "CAMPAIGN" else a for a in CASES[case]]
    p = _start(args, tmp_path)
    run = _wait_for_rows(p, tmp_path)
    seen, t_last, longest = _journal_rows(run), time.monotonic(), 0.0
    t_end = time.monotonic() + float(np.random.default_rng(len(case)).uniform(2.0, 3.5))
    while time.monotonic() < t_end and p.poll() is None:
        time.sleep(0.05)
        n = _journal_rows(run)
        if n > seen:
            now = time.monotonic()
            longest, seen, t_last = max(longest, now - t_last), n, now
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL, f"{case} ended before the kill"
    assert seen > 20 and longest < 1.0, (seen, longest)
    r = subprocess.run([NANOPOS, "recover", str(run), "--json"], capture_output=True,
                       text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["rows"] >= seen


def test_a_deep_copy_of_a_plant_advances():
    """The emulator snapshots its stage with copy.deepcopy (to stop an operation part-way):
    the copy's kernels must advance the state its attributes read.  (A detached record
    once made the emulator's stop after an interrupted voltage step run without end.)"""
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.config.loading import load_profile
    stage = open_stage(load_profile("paper").model, "sim", 0)
    twin = copy.deepcopy(stage)
    t0 = twin.plant.t
    twin.plant.step(0.0, 1e-3)
    assert twin.plant.t == pytest.approx(t0 + 1e-3)
    assert stage.plant.t == t0                        # the original is untouched
    twin.hold_force(300.0, 0.2, record_dt_s=0.01)
    assert twin.plant.t > t0 + 0.2 and stage.plant.t == t0
