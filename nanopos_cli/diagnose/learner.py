"""Whether a linear model of a record leaves structure of any shape: a flexible learner
(scikit-learn's histogram gradient boosting) on every variable the residual could depend on,
scored held out, jointly with the model, by the diagnosis's blocked cross-validation, against
what coloured noise of the residual's own spectrum gives it.

Variables (at the fitted samples; the motion's, never the measured force's, whose noise is the
residual's own): position, speed, direction, acceleration, time since the record's start,
dwell (the rest before the present motion), and the motion's recent history: the speed 30 ms
and 100 ms earlier, the travel since the last reversal, the time since the present motion
started.

Score, per fold of the blocked cross-validation: the model's coefficients from the other folds,
the learner fitted on the other folds' residual, both scored on the fold: the share of the
model's held-out squared error the learner removes, pooled.  Joint, because a model fitted on
the whole record has absorbed, inside every fold, what its flexible effects (a drift of 14
knots) can draw there: the residual it leaves is no fair target for a held-out learner.  Null:
the same on the model's fit plus surrogates of its residual: an autoregressive model of order
``AR_ORDER`` (Yule-Walker: the residual's spectrum, without its structure's phase) driven by
the residual's own whitened innovations drawn again with replacement (their heavy tails kept).
Structured: the learner removes more than with the better of the surrogates by ``MARGIN``
(calibrated on clean records with coloured and heavy-tailed noise: tests/diagnose_worlds.py)
and at least ``floor_N`` RMS.  Which variables it relies on: permutation importance on the
held-out folds (each variable's columns permuted together), as the share of the held-out
squared error lost."""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.attribution import variables_full

AR_ORDER = 30
SURROGATES = 2
MARGIN = 0.015           # over 40 clean records (tests/diagnose_worlds.py) the excess reached 0.011
MAX_SAMPLES = 2000        # the learner sees every k-th fitted sample, at most this many
PARAMS = dict(max_iter=60, learning_rate=0.1, max_leaf_nodes=8, min_samples_leaf=20,
              l2_regularization=1.0, early_stopping=False, random_state=0)

GROUPS = {"position": ["position"], "speed": ["speed"], "direction": ["direction"],
          "acceleration": ["acceleration"], "time": ["time"], "dwell": ["dwell"],
          "history": ["speed_30ms_before", "speed_100ms_before", "travel_since_reversal",
                      "time_in_motion"]}


def variables(s) -> tuple[list[str], np.ndarray]:
    """The learner's variables at the fitted samples, named (the attribution's, attribution.
    variables_full)."""
    full = variables_full(s)
    names = [v for group in GROUPS.values() for v in group]
    return names, np.column_stack([full[k][s.idx - s.lo] for k in names])


def _grams(D, folds):
    """The design's Gram matrix and each fold's share of it (formed once per design: the
    surrogates change only the force)."""
    parts = [sum(D[a:b].T @ D[a:b] for a, b in segs) for segs in folds]
    return sum(parts), parts


def _cv(D, y, F, folds, importance_groups=None, seed=0, grams=None):
    """What the learner adds to the linear model of design D, held out: for each fold the
    model's coefficients from the other folds (Gram matrices less the fold's), the learner fitted
    on the other folds' residual (every k-th sample, ``MAX_SAMPLES`` at most) and scored on the
    fold's residual.  The fraction of the model's held-out squared error the learner removes, at
    the number of boosting iterations (0: none) best over the pooled folds (one count chosen:
    its small optimism is the surrogates' too); with ``importance_groups`` (name -> column
    indices of F) each group's permutation importance at that count."""
    from sklearn.ensemble import HistGradientBoostingRegressor

    from nanopos_cli.diagnose.selection import gram_solve
    rng = np.random.default_rng(seed)
    n = len(y)
    step = max(1, -(-n // MAX_SAMPLES))
    G, parts = grams if grams is not None else _grams(D, folds)
    c = D.T @ y
    sse = np.zeros(PARAMS["max_iter"] + 1)
    kept = []
    mask = np.zeros(n, bool)
    for segs, Gt in zip(folds, parts):
        test = np.concatenate([np.arange(a, b) for a, b in segs])
        ct = sum(D[a:b].T @ y[a:b] for a, b in segs)
        r = y - D @ gram_solve(G - Gt, c - ct)
        mask[:] = True
        mask[test] = False
        train, held = np.flatnonzero(mask)[::step], test[::step]
        m = HistGradientBoostingRegressor(**PARAMS).fit(F[train], r[train])
        rt = r[held]
        sse[0] += float(rt @ rt)
        for k, p in enumerate(m.staged_predict(F[held]), start=1):
            e = rt - p
            sse[k] += float(e @ e)
        kept.append((m, held, rt))
    best = int(np.argmin(sse))
    frac = 1.0 - sse[best] / max(sse[0], 1e-300)
    lost = {}
    if importance_groups and best > 0:
        for m, held, rt in kept:
            Fh = F[held]
            e = rt - _at(m, Fh, best)
            for g, cols in importance_groups.items():
                Fp = Fh.copy()
                Fp[:, cols] = Fp[rng.permutation(len(held))][:, cols]
                ep = rt - _at(m, Fp, best)
                lost[g] = lost.get(g, 0.0) + float(ep @ ep) - float(e @ e)
    rms = float(np.sqrt(sse[0] / sum(len(h) for _m, h, _r in kept)))
    return frac, {g: v / max(sse[0], 1e-300) for g, v in lost.items()}, best, rms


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


def learn(s, designs: list, y: np.ndarray, floor_N: float = 0.0, seed: int = 0,
          null: tuple | None = None) -> list[dict]:
    """The learner's verdict beside each linear model (its design, at the fitted samples) of
    one record's force ``y``; the surrogates (the verdict) for the designs whose index is in
    ``null`` (default: all)."""
    # one thread: on a few thousand samples OpenMP's threads only wait for each other, and
    # badly so when another process (a second diagnosis, a test worker) holds the other core
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="openmp"):
        return _learn(s, designs, np.asarray(y, float), floor_N, seed, null)


def _learn(s, designs, y, floor_N, seed, null):
    from nanopos_cli.diagnose.selection import fold_segments, gram_solve
    names, F = variables(s)
    folds = fold_segments(len(y), 5)
    groups = {g: [names.index(c) for c in cols] for g, cols in GROUPS.items()}
    out = []
    for j, D in enumerate(designs):
        grams = _grams(D, folds)
        frac, imp, iterations, rms = _cv(D, y, F, folds, groups, seed, grams)
        row = {"heldout_explained_fraction": float(frac), "iterations": iterations,
               "importance": _ranked(imp)}
        if null is not None and j not in null:
            out.append(row)
            continue
        # the null: the model's fit plus coloured noise of its residual's spectrum
        fit = D @ gram_solve(grams[0], D.T @ y)
        rng = np.random.default_rng([seed, j])
        nulls = [_cv(D, fit + surrogate(y - fit, rng), F, folds, grams=grams)[0]
                 for _ in range(SURROGATES)]
        explained_rms = float(np.sqrt(max(frac, 0.0)) * rms)
        out.append({**row, "surrogate_explained_fraction": float(max(nulls)),
                    "explained_rms": explained_rms,
                    "structured": bool(frac > max(nulls) + MARGIN and explained_rms >= floor_N)})
    return out


def _ranked(imp: dict) -> dict:
    return dict(sorted(((g, float(v)) for g, v in imp.items()), key=lambda kv: -kv[1]))
