"""Diagnose on test worlds of its own (tests/worlds.py): every record with an effect must be
modelled to within 10 % of its own floor (held out) or flagged structured; every clean record
must be clean.  Prints one row per record and a summary; exit 1 on a miss.

    python tests/diagnose_worlds.py --seeds 5 --clean 20
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from nanopos_cli.diagnose.core import Diagnosis  # noqa: E402
from worlds import KINDS, floor, world  # noqa: E402


def judge(kind, seed, noise_kind):
    w = world(kind, seed, noise_kind)
    t0 = time.perf_counter()
    d = Diagnosis().fit(w["time_s"], w["position_m"], w["force_N"])
    r = d.report()
    wall = time.perf_counter() - t0
    fl = floor(d, w)
    ratio = r["heldout_rms_after"] / fl
    if kind is None:
        ok = not r["structured"]
    else:
        ok = ratio <= 1.10 or r["structured"]
    return {"kind": kind or "clean", "seed": seed, "noise": noise_kind, "ok": ok,
            "ratio": ratio, "before_ratio": r["heldout_rms_before"] / fl,
            "structured": r["structured"], "by": r["structured_by"],
            "learner_after": r["learner_heldout_explained_fraction"]["after"],
            "effects": [e["name"] for e in r["effects"]], "wall_s": wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--clean", type=int, default=20)
    ap.add_argument("--kinds", default=",".join(KINDS))
    a = ap.parse_args(argv)
    rows = []
    cases = [(k, s, n) for k in a.kinds.split(",") if k for s in range(a.seeds)
             for n in ("coloured", "heavy")]
    cases += [(None, s, n) for s in range(a.clean) for n in ("coloured", "heavy")]
    for kind, seed, noise_kind in cases:
        r = judge(kind, seed, noise_kind)
        rows.append(r)
        print(f"{r['kind']:15s} {seed:3d} {noise_kind:8s} {'ok  ' if r['ok'] else 'MISS'} "
              f"floor x{r['before_ratio']:.2f} -> x{r['ratio']:.2f} structured "
              f"{r['structured']!s:5s} {','.join(r['by']):20s} learner {r['learner_after']:.3f} "
              f"{r['wall_s']:.1f} s {r['effects']}", flush=True)
    miss = [r for r in rows if not r["ok"]]
    eff = [r for r in rows if r["kind"] != "clean"]
    clean = [r for r in rows if r["kind"] == "clean"]
    print(f"\n{len(eff)} records with an effect: {sum(r['ok'] for r in eff)} modelled or "
          f"flagged ({sum(r['ratio'] <= 1.1 for r in eff)} modelled within 10 % of the floor, "
          f"{sum(r['structured'] for r in eff)} flagged); {len(clean)} clean records: "
          f"{sum(not r['structured'] for r in clean)} clean; "
          f"{sum(r['wall_s'] for r in rows):.0f} s of diagnosis")
    return 1 if miss else 0


if __name__ == "__main__":
    raise SystemExit(main())
