"""What a user waits for: the wall time of whole commands of the installed ``nanopos``, each run
from an empty folder, the median of several runs (the README's speed section).

    python docs/timings.py [--repeats 5] [--help-only]

Measured: the first ``position``, ``sweep`` and ``diagnose`` with an empty user kernel cache
(an installed nanopos ships its kernels compiled, so this is what a fresh install does), then
warm: ``position --target
10um``, ``position --runs 200`` at 10 um and 1 mm, ``sweep``, ``diagnose`` of the shipped EMPS
record, ``campaign`` of the shipped example (its runs per second in one process), ``--help``
and every command's ``--help`` (with, as the floor, the interpreter alone and a one-option
typer app's command help in the same environment).
The machine and the date are printed with the table; a Python loop's time is printed too, as a
gauge of how busy this (shared) machine was.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def nanopos_exe() -> str:
    exe = Path(sys.executable).parent / "nanopos"
    return str(exe) if exe.exists() else shutil.which("nanopos")


def run(args: list[str], env=None) -> tuple[float, str]:
    """Wall seconds and stdout of ``nanopos ARGS`` from a new empty folder."""
    cwd = tempfile.mkdtemp(prefix="nanopos-timing-")
    t0 = time.perf_counter()
    done = subprocess.run([nanopos_exe(), *args], cwd=cwd, env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    shutil.rmtree(cwd, ignore_errors=True)
    if done.returncode != 0:
        raise SystemExit(f"nanopos {' '.join(args)} failed: {done.stderr[-500:]}")
    return wall, done.stdout


def gauge() -> float:
    t0 = time.perf_counter()
    s = 0
    for i in range(10 ** 7):
        s += i
    return time.perf_counter() - t0


FLOOR_APP = """
import typer
app = typer.Typer(rich_markup_mode=None)
@app.command()
def a(x: int = typer.Option(1, help="y")): pass
@app.command()
def b(): pass
app()
"""


def _wall(argv: list[str]) -> float:
    cwd = tempfile.mkdtemp(prefix="nanopos-timing-")
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=cwd, capture_output=True, check=True)
    return time.perf_counter() - t0


def help_rows(n: int) -> list[tuple]:
    """``--help`` of nanopos and of each command: the median of n; the floor beside it."""
    out = json.loads(run(["schema", "--json"])[1])
    commands = list(out["commands"])
    rows = [("--help", statistics.median(run(["--help"])[0] for _ in range(n)))]
    each = {c: statistics.median(run([c, "--help"])[0] for _ in range(n)) for c in commands}
    slow = max(each, key=each.get)
    rows.append((f"COMMAND --help, {len(commands)} commands", statistics.median(each.values()),
                 f"slowest {slow} {each[slow]:.3f} s"))
    py = [sys.executable, "-c", "pass"]
    rows.append(("floor: the interpreter alone", statistics.median(_wall(py) for _ in range(n))))
    app = [sys.executable, "-c", FLOOR_APP, "a", "--help"]
    rows.append(("floor: a one-option typer app's command --help",
                 statistics.median(_wall(app) for _ in range(n))))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--help-only", action="store_true", help="Only the --help rows.")
    args = ap.parse_args()
    n = args.repeats
    if args.help_only:
        print(f"{platform.node()}: {os.cpu_count()} cores, Python "
              f"{platform.python_version()}, {datetime.date.today()}; a 10^7-step Python "
              f"loop took {gauge():.2f} s\n\n| --help | median of {n} | |\n|---|---|---|")
        for r in help_rows(n):
            print(f"| {r[0]} | {r[1]:.3f} s | {r[2] if len(r) > 2 else ''} |")
        return
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    emps = ROOT / "data" / "emps" / "emps_estimation.csv"
    firsts = [("position --target 10um", ["position", "--target", "10um", "--json"]),
              ("sweep", ["sweep", "--json"]),
              ("diagnose (EMPS record)", ["diagnose", "--data", str(emps), "--json"])]
    rows = []
    for name, args in firsts:       # each with a user cache of its own, empty
        env["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="nanopos-empty-cache-")
        rows.append((f"first {name}, empty user cache", f"{run(args, env=env)[0]:.2f} s", ""))
    cases = {
        "position --target 10um": ["position", "--target", "10um", "--json"],
        "position --target 10um --runs 200": ["position", "--target", "10um", "--runs", "200",
                                              "--json"],
        "position --target 1mm --runs 200": ["position", "--target", "1mm", "--runs", "200",
                                             "--json"],
        "sweep": ["sweep", "--json"],
        "diagnose (EMPS record)": ["diagnose", "--data", str(emps), "--json"],
        "campaign (shipped example)": ["campaign",
                                       str(ROOT / "experiments" / "campaign-scatter-noise.yaml"),
                                       "--workers", "1", "--json"],
        "--help": ["--help"],
    }
    for name, args in cases.items():
        if "diagnose" in name and not emps.exists():
            continue
        walls, extra = [], ""
        for _ in range(n):
            wall, out = run(args)
            walls.append(wall)
        if name.startswith("campaign"):
            s = json.loads(out)
            extra = f"its {s['runs']} runs at {s['runs_per_second']:.0f} runs/s (the plot after)"
        rows.append((name, f"{statistics.median(walls):.2f} s",
                     f"{min(walls):.2f} to {max(walls):.2f} s{'; ' + extra if extra else ''}"))
    print(f"{platform.node()}: {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"{datetime.date.today()}; a 10^7-step Python loop took {gauge():.2f} s")
    print(f"\n| command | median of {n} | range |\n|---|---|---|")
    for r in rows:
        print(f"| `nanopos {r[0]}` | {r[1]} | {r[2]} |" if not r[0].startswith("first")
              else f"| {r[0]} | {r[1]} | one run |")


if __name__ == "__main__":
    main()
