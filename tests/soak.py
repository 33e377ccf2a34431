"""A soak over the emulator with faults: commands run over a pseudo-terminal against a device
that drops, garbles and delays replies, stops answering, or faults half-way through an
operation, each against the same command on a fault-free device.

Every episode must end one of two ways:
  identical   exit 0, the same summary, journal and operations as the fault-free run;
  clean stop  exit 1 with one line on stderr, the run marked "error", the stage stopped (no
              force, not busy), the device's operations a prefix of the fault-free run's
              (none executed twice, none the host did not ask for) and the journal a prefix
              of its journal, short by at most the operation the fault cut.
Anything else is a violation.

    python tests/soak.py --episodes 200 --seed 0      # the long form (a few minutes)

tests/test_soak.py runs a short form in CI.  The installed nanopos is run, in this process
(tests/clirun.py), from an empty folder.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from clirun import nanopos  # noqa: E402
from emulated import VOLATILE, emulator, strip  # noqa: E402
from nanopos_cli.backends.emulator import Faults  # noqa: E402
from nanopos_cli.io.records import read_journal  # noqa: E402

COMMANDS = {
    "pulse": ["pulse"],
    "position": ["position", "--target", "10um"],
    "position-1mm": ["position", "--target", "1mm"],
    "position-runs": ["position", "--target", "10um", "--runs", "3", "--workers", "1"],
    "sweep": ["sweep", "--widths", "5ms:40ms:6", "--repeats", "3", "--workers", "1"],
    "identify": ["identify", "--positions", "2"],
    "breakaway": ["breakaway", "--dwells", "0.5s,2s", "--repeats", "2"],
}
REPLY_TIMEOUT = "?reply_timeout=50ms"     # a lost reply costs 50 ms (0.5 s by default)


@dataclass
class Reference:
    summary: dict
    journal: object
    history: list
    rows_at: list          # journal rows when each operation of the history began


def _count_rows(out: Path):
    def count() -> int:
        run = _run_dir(out)
        f = run / "samples.csv" if run else None
        return max(f.read_bytes().count(b"\n") - 1, 0) if f and f.exists() else 0
    return count


def _spy(device, count) -> list:
    """The journal's rows as each operation of ``device`` begins."""
    rows_at, start = [], device._start

    def spied(cmd, a, wall):
        n, before = count(), len(device.history)
        out = start(cmd, a, wall)
        if len(device.history) > before:
            rows_at.append(n)
        return out
    device._start = spied
    return rows_at


@dataclass
class Report:
    episodes: int = 0
    operations: int = 0
    requests: int = 0
    faults: dict = field(default_factory=lambda: {"dropped": 0, "corrupted": 0,
                                                  "unanswered": 0, "delayed": 0,
                                                  "disconnects": 0, "device_faults": 0})
    outcomes: dict = field(default_factory=lambda: {"identical": 0, "clean_stop": 0,
                                                    "violation": 0})
    journal_rows: int = 0
    violations: list = field(default_factory=list)
    wall_s: float = 0.0

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("episodes", "operations", "requests", "faults",
                                              "outcomes", "journal_rows", "wall_s")} | {
            "violations": self.violations[:20]}


def _run_dir(out: Path) -> Path | None:
    dirs = [d for d in out.iterdir() if d.is_dir()] if out.exists() else []
    return dirs[0] if len(dirs) == 1 else None


def reference(name: str, work: Path) -> Reference:
    out = work / f"ref-{name}"
    with emulator() as (address, device):
        rows_at = _spy(device, _count_rows(out))
        r = nanopos(*COMMANDS[name], "--backend", address + REPLY_TIMEOUT, "--json",
                    "--out", out)
        assert r.returncode == 0, r.stderr[-2000:]
        history = list(device.history)
    summary = json.loads(r.stdout)
    return Reference(summary, read_journal(_run_dir(out)), history, rows_at)


def draw_faults(rng: np.random.Generator, seed: int, ops: int) -> Faults:
    """A random mix: lost and garbled replies, late ones, and in some episodes a pulled cable
    or a device fault somewhere in the run."""
    f = Faults(drop=float(rng.choice([0.0, 0.01, 0.03, 0.1])),
               corrupt=float(rng.choice([0.0, 0.01, 0.03, 0.1])),
               delay_s=float(rng.choice([0.0, 0.0, 0.0005, 0.002])), seed=seed)
    u = rng.random()
    if u < 0.2:
        f.disconnect_after = int(rng.integers(5, 40 + 12 * ops))
    elif u < 0.4:
        f.fault_after = int(rng.integers(1, max(2, ops + 1)))
    return f


def episode(k: int, name: str, faults: Faults, ref: Reference, work: Path, report: Report):
    out = work / f"ep{k:04d}-{name}"
    with emulator(faults=faults) as (address, device):
        r = nanopos(*COMMANDS[name], "--backend", address + REPLY_TIMEOUT, "--json",
                    "--out", out)
        stopped = device.force_N == 0.0 and not device.busy(math.inf)
    history = list(device.history)
    report.episodes += 1
    report.operations += len(history)
    report.requests += device.requests
    for key, n in device.injected.items():
        report.faults[key] += n
    report.faults["delayed"] += device.requests if faults.delay_s else 0
    report.faults["disconnects"] += bool(faults.disconnect_after and device.injected["unanswered"])
    report.faults["device_faults"] += bool(faults.fault_after and
                                           faults.fault_after <= device.motion_ops)
    run = _run_dir(out)
    journal = read_journal(run) if run else None
    rows = 0 if journal is None else len(journal)
    report.journal_rows += rows
    why = _judge(r, stopped, history, journal, run, ref)
    if why is None:
        report.outcomes["identical" if r.returncode == 0 else "clean_stop"] += 1
    else:
        report.outcomes["violation"] += 1
        report.violations.append(f"episode {k} ({name}, {faults!r}): {why}")


def _judge(r, stopped, history, journal, run, ref: Reference) -> str | None:
    if not stopped:
        return "the stage was left moving or driven"
    if history != ref.history[:len(history)]:
        return "operations differ from the fault-free run's (executed twice or not asked for)"
    if r.returncode == 0:
        if history != ref.history:
            return "exit 0 with operations missing"
        if strip(json.loads(r.stdout)) != strip(ref.summary):
            return "exit 0 with a summary unlike the fault-free run's"
        if not _same(journal, ref.journal):
            return "exit 0 with a journal unlike the fault-free run's"
        return None
    said = [ln for ln in r.stderr.splitlines() if ln.startswith("nanopos:")]
    if r.returncode != 1 or "Traceback" in r.stderr or len(said) != 1 or \
            not said[0].startswith("nanopos: error:"):
        return f"exit {r.returncode}, stderr {r.stderr.splitlines()[-3:]}"
    due = ref.rows_at[len(history) - 1] if history else 0
    if run is None:      # refused at open, before the run began: nothing measured, no folder
        return None if due == 0 else "no run directory"
    meta = json.loads((run / "metadata.json").read_text())
    rows = 0 if journal is None else len(journal)
    if meta["status"] == "ok":       # the run was measured whole; the end (a stop) failed
        return None if history == ref.history and _same(journal, ref.journal) else \
            "status 'ok' for a run cut short"
    if meta["status"] != "error":
        return f"status {meta['status']!r}"
    if rows and not _same(journal, ref.journal.iloc[:rows]):
        return "the journal is not a prefix of the fault-free run's"
    # what the operations before the last one measured is all journaled
    if rows < due:
        return f"journal rows lost: {rows} rows, {due} measured before the last operation"
    return None


def _same(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    keep = [c for c in a.columns if c not in VOLATILE]       # the wall clock's columns
    return list(a.columns) == list(b.columns) and \
        a[keep].reset_index(drop=True).equals(b[keep].reset_index(drop=True))


def soak(episodes: int, seed: int = 0, commands=None, progress=None) -> Report:
    rng = np.random.default_rng(seed)
    names = list(commands or COMMANDS)
    report = Report()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="nanopos-soak-") as tmp:
        work = Path(tmp)
        refs = {}
        for k in range(episodes):
            name = names[int(rng.integers(len(names)))]
            if name not in refs:
                refs[name] = reference(name, work)
            faults = draw_faults(rng, seed * 100_000 + k, len(refs[name].history))
            episode(k, name, faults, refs[name], work, report)
            if progress:
                progress(k + 1, report)
    report.wall_s = round(time.perf_counter() - t0, 1)
    return report


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    def progress(k, rep):
        if len(rep.violations) > progress.told:
            print(f"\n{rep.violations[-1]}", file=sys.stderr)
            progress.told = len(rep.violations)
        print(f"\r{k}/{a.episodes} episodes, {rep.operations} operations, "
              f"{rep.outcomes}", end="", file=sys.stderr, flush=True)
    progress.told = 0
    report = soak(a.episodes, a.seed, progress=progress)
    print(file=sys.stderr)
    print(json.dumps(report.as_dict(), indent=2))
    return 1 if report.outcomes["violation"] else 0


if __name__ == "__main__":
    sys.exit(main())
