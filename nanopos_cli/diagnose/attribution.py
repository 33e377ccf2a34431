"""Where a residual lives, without a named form: the held-out share of its variance that smooth
functions of the motion's variables explain.

Each term is a smooth function of one variable (piecewise-linear hat functions on knots at the
variable's quantiles), times the direction of motion where the term says so:

* position (direction-independent) and position x direction (a friction map per direction:
  friction changes sign with the motion, so its position dependence does too);
* speed x direction (a speed-dependent friction law beyond the declared one) and speed;
* time since the start of the record x direction (friction that changes with time) and time;
* dwell x direction: the time at rest before the present motion started (rising static
  friction, frictional memory);
* acceleration (a mass error or a compliant coupling);
* the motion's history: the travel since the last reversal x direction (friction that builds up
  over the first millimetres of a slide) and the speed 100 ms earlier x direction (friction
  that follows the speed late);
* pairs, x direction: position x speed, time x speed, position x time, and speed x the speed
  100 ms earlier: a tensor product of the two variables' hat functions (4 or 6 knots each),
  so that an effect of two variables at once (friction along the travel that changes with the
  speed or with time) is placed where it lives, not spread over the one-variable terms.

Non-linear functions of the motion are computed at full rate and pass through the force's
filter, like every regressor of the diagnosis.  A term's score is its held-out explained
fraction under blocked cross-validation (the record cut into 25 contiguous segments, segment i
in fold i mod 5): 1 - MSE(held out, term) / MSE(held out, mean), against the variance of the
residual before any effect was added.  Contiguous folds keep coloured noise (correlated over a
few samples) from leaking into the held-out error; no per-sample test is used, so a long
record of correlated noise is not "significant" by its length.  The basis size (4 to 32
knots) is the one with the best held-out score (a choice among four: a small optimism, which
the fold-consistency rule of ``structured`` does not rely on).
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.selection import fold_blocks
from nanopos_cli.physics.interpolation import hats

TERMS = (("position", "direction"), ("position",), ("speed", "direction"), ("speed",),
         ("time", "direction"), ("time",), ("dwell", "direction"), ("acceleration",),
         ("travel_since_reversal", "direction"), ("speed_100ms_before", "direction"))
PAIRS = (("position", "speed", "direction"), ("time", "speed", "direction"),
         ("position", "time", "direction"), ("speed", "speed_100ms_before", "direction"))
KNOTS = (4, 8, 16, 32)
PAIR_KNOTS = (4, 6)
# a mass error is linear in the acceleration; a flexible function of it would stand in for any
# effect the tracking loop answers with an acceleration (a friction ripple makes one)
TERM_KNOTS = {"acceleration": (2,)}
MIN_FRACTION = 0.02      # a term explains at least this much, held out, in every fold ...
MIN_FOLDS = 5            # ... (of 5) to count as structure,
FLOOR_FRACTION = 0.01    # and at least this fraction of the Coulomb friction in RMS


def dwell_full(t: np.ndarray, sgn: np.ndarray) -> np.ndarray:
    """Per sample in motion: how long the stage rested before this motion started (from the
    record's start for a record that starts at rest; 0 for a motion under way at the start).
    0 at rest."""
    moving = np.asarray(sgn) != 0
    n = len(moving)
    prev = np.concatenate([[moving[0]], moving[:-1]])
    rest_start = ~moving & prev
    rest_start[0] = True                      # the record's start counts as a rest start
    last_rest = np.maximum.accumulate(np.where(rest_start, np.arange(n), 0))
    starts = moving & ~prev
    starts[0] = False
    at_start = np.zeros(n)
    idx = np.flatnonzero(starts)
    at_start[idx] = t[idx] - t[last_rest[idx - 1]]
    segment = np.cumsum(starts)               # 0: the motion under way at the start
    per_segment = np.concatenate([[0.0], at_start[idx]])
    return np.where(moving, per_segment[segment], 0.0)


def history(t: np.ndarray, q: np.ndarray, sgn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sample: the travel since the last change of the friction state (a reversal, a
    start from rest) and the time since then."""
    n = len(t)
    change = np.concatenate([[True], sgn[1:] != sgn[:-1]])
    start = np.maximum.accumulate(np.where(change, np.arange(n), 0))
    return np.abs(q - q[start]), t - t[start]


def variables_full(s) -> dict:
    """The variables at full rate (the raw position, as the effects use it), over the
    stretch the columns are filtered on (``Signals.win``)."""
    t, v = s.t_full, s.v_full
    travel, in_motion = history(t, s.q_raw_full, s.sgn_full)
    return {"position": s.win(s.q_raw_full), "speed": np.abs(s.win(v)),
            "direction": s.win(s.sgn_full),
            "time": s.win(t), "dwell": s.win(dwell_full(t, s.sgn_full)),
            "acceleration": s.win(s.a_full), "travel_since_reversal": s.win(travel),
            "time_in_motion": s.win(in_motion),
            "speed_30ms_before": s.win(np.abs(np.interp(t - 0.03, t, v))),
            "speed_100ms_before": s.win(np.abs(np.interp(t - 0.1, t, v)))}


def _hats_of(s, x, k):
    knots = np.unique(np.quantile(x[s.idx - s.lo], np.linspace(0, 1, k)))
    return hats(x, knots) if len(knots) >= 2 else None


def term_columns(s, term: tuple, k: int, full: dict) -> np.ndarray:
    names = [v for v in term if v != "direction"]
    bases = [_hats_of(s, full[v], k) for v in names]
    if any(b is None for b in bases):
        return np.zeros((len(s.idx), 0))
    cols = bases[0]
    if len(bases) == 2:           # a tensor product: every pair of the two bases' functions
        cols = (bases[0][:, :, None] * bases[1][:, None, :]).reshape(len(cols), -1)
    if "direction" in term:
        cols = cols * s.win(s.sgn_full)[:, None]
    return s.project(cols)


def _cv_fractions(X: np.ndarray, rs: list, folds: list) -> list[tuple[float, list[float]]]:
    """Held-out explained fraction of each residual in ``rs`` by X (with an intercept), pooled
    and per fold.  Normal equations on the training part (the Gram matrix less the fold's),
    solved by least squares: the bases are small (at most 33 columns).  The Gram matrices
    depend on X alone, so they are formed once for all the residuals."""
    Xi = np.column_stack([np.ones(len(X)), X])
    G = Xi.T @ Xi
    parts = [(test, Xi[test]) for test in folds]
    grams = [G - Xt.T @ Xt for _test, Xt in parts]
    out = []
    for r in rs:
        g = Xi.T @ r
        n, total = len(r), float(r.sum())
        sse_m = sse_0 = 0.0
        per = []
        for (test, Xt), Gt in zip(parts, grams):
            rt = r[test]
            beta = np.linalg.lstsq(Gt, g - Xt.T @ rt, rcond=None)[0]
            e = rt - Xt @ beta
            e0 = rt - (total - float(rt.sum())) / (n - len(rt))
            sse_m += float(e @ e)
            sse_0 += float(e0 @ e0)
            per.append(1 - float(e @ e) / max(float(e0 @ e0), 1e-300))
        out.append((1 - sse_m / max(sse_0, 1e-300), per))
    return out


def attribute(s, rs: list, folds: int = 5, terms=TERMS + PAIRS, knots=KNOTS,
              reference: np.ndarray | None = None, full: dict | None = None) -> list[list]:
    """The ranked attribution tables (best first) of the residuals ``rs`` of one record, each
    term's basis built and filtered once for all.  Fractions are of the variance of
    ``reference`` (default: each residual's own).  ``full``: variables_full(s), when the caller
    has it already."""
    full = full if full is not None else variables_full(s)
    blocks = fold_blocks(len(rs[0]), folds)
    best: list[dict] = [{} for _ in rs]
    for term in terms:
        sizes = PAIR_KNOTS if term in PAIRS else TERM_KNOTS.get(term[0], knots)
        for k in sizes:
            X = term_columns(s, term, k, full)
            if X.shape[1] == 0:
                continue
            for j, (frac, per) in enumerate(_cv_fractions(X, rs, blocks)):
                b = best[j].get(term)
                if b is None or frac > b[0]:
                    best[j][term] = (frac, per, k)
    tables = []
    for r, bj in zip(rs, best):
        scale = float(np.var(r)) / max(float(np.var(reference)), 1e-300) \
            if reference is not None else 1.0
        rows = []
        for term in terms:
            if term not in bj:
                continue
            frac, per, k = bj[term]
            rows.append({"variables": list(term),
                         "explained_rms": float(np.sqrt(max(frac, 0.0) * np.var(r))),
                         "heldout_explained_fraction": float(max(frac, 0.0) * scale),
                         "heldout_explained_fraction_raw": float(frac),
                         "folds_explaining": int(sum(p >= MIN_FRACTION for p in per)),
                         "knots": int(k)})
        rows.sort(key=lambda d: d["heldout_explained_fraction"], reverse=True)
        tables.append(rows)
    return tables


def structured(rows: list[dict], floor_N: float = 0.0) -> bool:
    """Structure beyond the noise: a term that explains MIN_FRACTION of the residual, held
    out, in MIN_FOLDS of the folds, and at least ``floor_N`` RMS (below it, what the
    processing of a quantised record leaves is structured but no friction effect)."""
    return any(r["heldout_explained_fraction_raw"] >= MIN_FRACTION
               and r["folds_explaining"] >= MIN_FOLDS and r["explained_rms"] >= floor_N
               for r in rows)
