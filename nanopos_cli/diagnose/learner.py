"""Whether a residual holds structure of any shape: a flexible learner (scikit-learn's
histogram gradient boosting) on every variable the residual could depend on, scored held out
by the diagnosis's blocked cross-validation, against what coloured noise of the residual's own
spectrum gives it.

Variables (at the fitted samples; the motion's, never the measured force's, whose noise is the
residual's own): position, speed, direction, acceleration, time since the record's start,
dwell (the rest before the present motion), and the motion's recent history: the speed 30 ms
and 100 ms earlier, the travel since the last reversal, the time since the present motion
started.

Score: 1 - SSE(held out) / SSE(held out, the training mean), pooled over the folds.  Null: the
same learner, variables and folds on surrogates of the residual: an autoregressive model of
order ``AR_ORDER`` fitted to it (Yule-Walker: the residual's spectrum, without its structure's
phase) driven by the residual's own whitened innovations drawn again with replacement (their
heavy tails kept).  Structured: the learner explains more than the highest of the surrogates
by ``MARGIN`` (calibrated on clean records with coloured and heavy-tailed noise:
tests/test_learner.py) and at least ``floor_N`` RMS.  Which variables it relies on:
permutation importance on the held-out folds (each variable's columns permuted together), as
the share of the held-out variance lost."""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.attribution import dwell_full, history
from nanopos_cli.diagnose.selection import fold_blocks

AR_ORDER = 30
SURROGATES = 2
MARGIN = 0.03
MAX_SAMPLES = 2000        # the learner sees every k-th fitted sample, at most this many
PARAMS = dict(max_iter=60, learning_rate=0.1, max_leaf_nodes=8, min_samples_leaf=20,
              l2_regularization=1.0, early_stopping=False, random_state=0)

GROUPS = {"position": ["position"], "speed": ["speed"], "direction": ["direction"],
          "acceleration": ["acceleration"], "time": ["time"], "dwell": ["dwell"],
          "history": ["speed_30ms_before", "speed_100ms_before", "travel_since_reversal",
                      "time_in_motion"]}


def variables(s) -> tuple[list[str], np.ndarray]:
    """The learner's variables at the fitted samples, named."""
    t, q, v = s.t_full, s.q_raw_full, s.v_full
    sgn = s.sgn_full
    travel, in_motion = history(t, q, sgn)
    i = s.idx
    cols = {"position": q[i], "speed": np.abs(v[i]), "direction": sgn[i],
            "acceleration": s.a_full[i], "time": t[i], "dwell": dwell_full(t, sgn)[i],
            "speed_30ms_before": np.abs(np.interp(t[i] - 0.03, t, v)),
            "speed_100ms_before": np.abs(np.interp(t[i] - 0.1, t, v)),
            "travel_since_reversal": travel[i], "time_in_motion": in_motion[i]}
    names = list(cols)
    return names, np.column_stack([cols[k] for k in names])


def _thin(n: int) -> np.ndarray:
    return np.arange(0, n, max(1, -(-n // MAX_SAMPLES)))


def _cv(X, y, folds, importance_groups=None, seed=0):
    """Pooled held-out explained fraction of y by the learner, at the number of boosting
    iterations (0: the training mean) that is best held out, pooled over the folds (a choice
    of one count: its small optimism is the surrogates' too); with ``importance_groups`` (name
    -> column indices) also each group's permutation importance at that count (held out)."""
    from sklearn.ensemble import HistGradientBoostingRegressor
    rng = np.random.default_rng(seed)
    sse = np.zeros(PARAMS["max_iter"] + 1)
    sse0 = 0.0
    models = []
    mask = np.zeros(len(y), bool)
    for test in folds:
        mask[:] = True
        mask[test] = False
        m = HistGradientBoostingRegressor(**PARAMS).fit(X[mask], y[mask])
        yt = y[test]
        e0 = yt - float(y[mask].mean())
        sse0 += float(e0 @ e0)
        sse[0] += float(e0 @ e0)
        for k, p in enumerate(m.staged_predict(X[test]), start=1):
            e = yt - p
            sse[k] += float(e @ e)
        models.append(m)
    best = int(np.argmin(sse))
    frac = 1.0 - sse[best] / max(sse0, 1e-300)
    lost = {}
    if importance_groups and best > 0:
        for m, test in zip(models, folds):
            yt = y[test]
            base = _at(m, X[test], best)
            e = yt - base
            for g, cols in importance_groups.items():
                Xp = X[test].copy()
                Xp[:, cols] = Xp[rng.permutation(len(test))][:, cols]
                ep = yt - _at(m, Xp, best)
                lost[g] = lost.get(g, 0.0) + float(ep @ ep) - float(e @ e)
    return frac, {g: v / max(sse0, 1e-300) for g, v in lost.items()}, best


def _at(model, X, iterations):
    for k, p in enumerate(model.staged_predict(X), start=1):
        if k == iterations:
            return p
    return p


def surrogate(r: np.ndarray, rng, order: int = AR_ORDER) -> np.ndarray:
    """Coloured noise of r's spectrum: an AR(order) model of r (Yule-Walker), driven by r's
    own whitened innovations drawn again with replacement."""
    from scipy.linalg import solve_toeplitz
    from scipy.signal import lfilter
    x = r - r.mean()
    n = len(x)
    ac = np.array([float(x[:n - k] @ x[k:]) / n for k in range(order + 1)])
    phi = solve_toeplitz(ac[:-1], ac[1:])
    a = np.concatenate([[1.0], -phi])
    innov = lfilter(a, [1.0], x)[order:]
    e = rng.choice(innov, n + 10 * order)
    return lfilter([1.0], a, e)[10 * order:]


def learn(s, residuals: list, floor_N: float = 0.0, seed: int = 0,
          null: tuple | None = None) -> list[dict]:
    """The learner's verdict on each residual of one record (at the fitted samples); the
    surrogates (the verdict) for the residuals whose index is in ``null`` (default: all)."""
    # one thread: on a few thousand samples OpenMP's threads only wait for each other, and
    # badly so when another process (a second diagnosis, a test worker) holds the other core
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="openmp"):
        return _learn(s, residuals, floor_N, seed, null)


def _learn(s, residuals, floor_N, seed, null):
    names, X = variables(s)
    keep = _thin(len(X))
    X = X[keep]
    folds = fold_blocks(len(keep), 5)
    groups = {g: [names.index(c) for c in cols] for g, cols in GROUPS.items()}
    out = []
    for j, r in enumerate(residuals):
        y = np.asarray(r, float)[keep]
        frac, imp, iterations = _cv(X, y, folds, groups, seed)
        rng = np.random.default_rng([seed, j])
        if null is not None and j not in null:
            out.append({"heldout_explained_fraction": float(frac), "iterations": iterations,
                        "importance": _ranked(imp)})
            continue
        nulls = [_cv(X, surrogate(y, rng), folds)[0] for _ in range(SURROGATES)]
        explained_rms = float(np.sqrt(max(frac, 0.0) * np.var(y)))
        out.append({"heldout_explained_fraction": float(frac),
                    "surrogate_explained_fraction": float(max(nulls)),
                    "explained_rms": explained_rms, "iterations": iterations,
                    "structured": bool(frac > max(nulls) + MARGIN and explained_rms >= floor_N),
                    "importance": _ranked(imp)})
    return out


def _ranked(imp: dict) -> dict:
    return dict(sorted(((g, float(v)) for g, v in imp.items()), key=lambda kv: -kv[1]))
