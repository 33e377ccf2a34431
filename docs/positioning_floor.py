"""What limits the true error of positioning, one term at a time, measured on the simulator.

For each case, ``nanopos position --runs 200`` (seeds from 1000, the installed console
script); from its runs table, per run:

* the rule: |estimate - target|, how far inside the tolerance the stop rule let the estimate
  lie (the estimate: the rest the watch predicted, or the mean of readings at rest);
* the estimate: |estimate - true position after the hold|, the error of the predicted rest
  (the spring-back model's shape, the sensor's noise and dither bias);
* the creep: |true after the hold - true at the stop|, the motion still to come at the stop,
  and how much of it the model predicted (|actual - predicted|);
* the held error, the sum of the first two with their signs.

    python docs/positioning_floor.py            # the table (about a minute on 2 cores)
"""

from __future__ import annotations

import glob
import json
import subprocess
import sys
import tempfile

import numpy as np
import pandas as pd

CASES = [("paper", "10um", "5nm"), ("paper", "1mm", "5nm"), ("nano-slide", "10um", "0.5nm"),
         ("paper", "10um", "2.5nm"), ("paper", "1mm", "2.5nm"),
         ("paper", "10um", None), ("paper", "1mm", None)]


def case(stage: str, target: str, tolerance: str | None, runs: int, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as out:
        args = ["nanopos", "position", "--stage", stage, "--target", target, "--runs",
                str(runs), "--seed", str(seed), "--json", "--out", out]
        if tolerance:
            args += ["--tolerance", tolerance]
        s = json.loads(subprocess.run(args, capture_output=True, text=True,
                                      check=True).stdout)["controllers"]["adaptive"]
        d = pd.read_parquet(glob.glob(f"{out}/*/runs.parquet")[0])
    tol = float(d.tolerance_m.iloc[0])
    rule = d.final_error_m.abs()
    estimate = (d.held_error_true_m - d.final_error_m).abs()
    moved = -(d.held_error_true_m - d.final_error_true_m)           # x_held - x_stop
    creep_miss = (moved - d.predicted_creep_m).abs()

    def p99(x):
        return float(np.nanpercentile(x, 99)) * 1e9

    return {"case": f"{stage} {target} at {tolerance or '1 step'}", "tol_nm": tol * 1e9,
            "stop_%": 100 * s["success_rate_tolerance"],
            "held_%": 100 * s["success_rate_tolerance_held"],
            "rule_p99": p99(rule), "estimate_p99": p99(estimate),
            "creep_p99": p99(moved.abs()), "creep_unpredicted_p99": p99(creep_miss),
            "held_p99": s["held_error_p99_m"] * 1e9,
            "pulses_p50": s["pulses_median"], "settle_p50_s": s["settle_time_median_s"]}


def main(runs: int = 200, seed: int = 1000) -> None:
    rows = [case(*c, runs, seed) for c in CASES]
    cols = list(rows[0])
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{v:.2f}" if isinstance(v, float) else str(v)
                                for v in r.values()) + " |")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
