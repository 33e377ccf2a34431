"""What every diagnosis shares: least squares, interleaved blocked cross-validation (honest
under coloured noise: folds are contiguous segments, not samples), BIC, and forward selection of
candidate effects that must each lower the held-out error."""

from __future__ import annotations

import math

import numpy as np

# below this reciprocal condition (LAPACK's 1-norm estimate, of the unit-diagonal Gram matrix)
# the normal equations are solved by SVD with numpy's minimum-norm rule.  Above it Cholesky is
# used: as backward stable as the SVD, a fifteenth of its cost (a 240-column solve 0.5 against
# 11 ms; a diagnosis of the EMPS record makes about 1 700).  The estimate may exceed the 2-norm
# reciprocal condition by up to the column count, so near the threshold Cholesky may keep a
# direction the SVD's cutoff (about n eps) would drop: the two then differ by rounding in the
# design's worst-determined direction (on the EMPS record, where maps over time and travel
# leave reciprocal conditions of 1e-12: held-out RMS equal to 1e-8, map factors to 2e-6)
CHOLESKY_RCOND = 1e-13


def gram_solve(G: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The least-squares coefficients from the normal equations G b = c (G = X^T X,
    c = X^T y), the columns scaled to unit norm first (so that columns in different units
    weigh alike): by Cholesky where the scaled matrix is conditioned well enough
    (CHOLESKY_RCOND), else by SVD, where a direction the data cannot tell apart gets the
    minimum-norm share (numpy's lstsq's rule).  A column without data gets 0."""
    d = np.sqrt(np.clip(np.diag(G), 0.0, None))    # a difference of Gram matrices may round
    live = d > 0                                     # a column without data to -1e-18
    d[~live] = 1.0
    A, rhs = G / np.outer(d, d), c / d
    b = np.zeros_like(rhs)
    sub = _cholesky(A[np.ix_(live, live)], rhs[live]) if live.any() else b[live]
    if sub is None:
        b = np.linalg.lstsq(A, rhs, rcond=None)[0]
    else:
        b[live] = sub
    return b / d


def _cholesky(A, rhs):
    """A^-1 rhs by Cholesky, or None where A is not clearly positive definite."""
    from scipy.linalg import lapack
    L, info = lapack.dpotrf(A, lower=1, clean=0)
    if info != 0:
        return None
    rcond, info = lapack.dpocon(L, float(np.abs(A).sum(axis=0).max()), uplo="L")
    if info != 0 or not rcond > CHOLESKY_RCOND:
        return None
    x, info = lapack.dpotrs(L, rhs, lower=1)
    return x if info == 0 else None


def one_blas_thread():
    """A context in which BLAS and LAPACK run on one thread.  A diagnosis makes some 1 700
    solves of 4 to 270 columns and products of 25 k to 100 k rows by 50 to 150; OpenBLAS's
    threads cost more than they give there (a 240-column Cholesky 0.5 ms on one thread, 2.9 ms
    on two with the other core busy; the EMPS record's diagnosis, Cholesky in both and back to
    back with the other core busy, 33 to 34 s on one thread against 55 to 65 s on two)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=1, user_api="blas")


def lstsq(X, y):
    """Least squares by the scaled normal equations (``gram_solve``): forming X^T X costs one
    pass over the rows, a tenth of an SVD of X on the diagnosis' 100 k x 50 designs.  Their
    columns, scaled, are conditioned well enough (on the EMPS record the held-out RMS agrees
    with an SVD of X's to 1e-8, the maps' factors, in their worst-determined directions, to
    2e-6); the residuals are computed from X itself."""
    X = np.asarray(X, float)
    return gram_solve(X.T @ X, X.T @ y)


def _blocks(n, k=5, per_fold=5):
    """K folds, each made of ``per_fold`` contiguous segments spread over the record (segment
    i goes to fold i mod K).  Contiguous, so the residual's correlation does not leak into
    the held-out error; spread, so no fold holds one kind of motion alone (a fold of nothing
    but the fast moves would leave the mass undetermined by the others)."""
    return [np.concatenate([np.arange(a, b) for a, b in fold])
            for fold in _segments(n, k, per_fold)]


fold_blocks = _blocks


def param_count(cand, shape) -> int:
    """Columns a candidate adds for ``shape`` (a data-driven map: its basis size)."""
    f = getattr(cand, "n_params_for", None)
    return f(shape) if f is not None else cand.n_params


def _refine(cand, s, rnd, shape, rss, Z, span):
    """Polish a shape parameter found on a grid: bounded scalar search of the training RSS in
    log(shape) within a grid step either side.  Returns (rss, shape, the columns)."""
    from scipy.optimize import minimize_scalar

    def f(logp):
        return rnd.rss(cand.columns(s, float(np.exp(logp))))
    lo, hi = math.log(shape / span), math.log(shape * span)
    r = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-4, "maxiter": 30})
    if r.fun < rss:
        shape = float(np.exp(r.x))
        return r.fun, shape, cand.columns(s, shape)
    return rss, shape, Z


class Round:
    """The design of one selection round, X, with its Gram matrix per fold segment formed once:
    a candidate's columns Z are then scored from the cross products X^T Z and Z^T Z alone
    (``rss`` and ``cv`` equal lstsq and cv_rms of [X, Z] to rounding), so the round's 50 or
    so columns are neither copied nor multiplied again for each of some 250 trial shapes."""

    def __init__(self, X, y, k):
        self.X, self.y = X, y
        self.folds = _segments(len(y), k)
        parts = [[(X[a:b].T @ X[a:b], X[a:b].T @ y[a:b]) for a, b in f] for f in self.folds]
        self.gf = [sum(g for g, _c in p) for p in parts]
        self.cf = [sum(c for _g, c in p) for p in parts]
        self.G, self.c = sum(self.gf), sum(self.cf)
        self._last = (None, None, None)     # the last Z asked about: its products, its beta

    @staticmethod
    def _join(G, c, XZ, ZZ, Zy):
        return np.block([[G, XZ], [XZ.T, ZZ]]), np.concatenate([c, Zy])

    def _products(self, Z):
        """Z's cross products with X, itself and y, per fold (sums of its segments'), for
        the last Z asked about: rss, beta and cv of one Z form them once."""
        if self._last[0] is not Z:
            X, y = self.X, self.y
            seg = [[(X[a:b].T @ Z[a:b], Z[a:b].T @ Z[a:b], Z[a:b].T @ y[a:b]) for a, b in f]
                   for f in self.folds]
            per_fold = [tuple(sum(t[j] for t in f) for j in range(3)) for f in seg]
            self._last = (Z, per_fold, None)
        return self._last[1]

    def beta(self, Z) -> np.ndarray:
        per_fold = self._products(Z)
        if self._last[2] is None:
            xz, zz, zy = (sum(t[j] for t in per_fold) for j in range(3))
            self._last = (Z, per_fold, gram_solve(*self._join(self.G, self.c, xz, zz, zy)))
        return self._last[2]

    def rss(self, Z) -> float:
        b = self.beta(Z)
        p = self.X.shape[1]
        r = self.y - self.X @ b[:p] - Z @ b[p:]
        return float(r @ r)

    def cv(self, Z) -> float:
        """cv_rms of [X, Z]."""
        X, y = self.X, self.y
        p = X.shape[1]
        per_fold = self._products(Z)
        G, c = self._join(self.G, self.c, *(sum(t[j] for t in per_fold) for j in range(3)))
        sse = 0.0
        for i, f in enumerate(self.folds):
            g_test, c_test = self._join(self.gf[i], self.cf[i], *per_fold[i])
            b = gram_solve(G - g_test, c - c_test)
            for a, e_ in f:
                e = y[a:e_] - X[a:e_] @ b[:p] - Z[a:e_] @ b[p:]
                sse += float(e @ e)
        return math.sqrt(sse / len(y))


def forward_select(data, X0, y, library, hints, min_gain=0.05, folds=5, base_names=(),
                   floor=0.0):
    """Forward stepwise selection (the rule in the module docstring).  ``data`` is what the
    candidates read (their ``shapes(data, residual, hints)`` and ``columns(data, shape)``).
    Returns the final design, the chosen [(candidate, shape, cv_before, cv_after, bic_before,
    bic_after)], the best rejected candidate (or None) and the final held-out RMS.  A residual
    already at ``floor`` (the numbers' own precision) has nothing left to explain.

    Long by design: the stepwise loop with its held-out and BIC tests in one place, so
    the acceptance rule reads as it is applied."""
    chosen: list[tuple] = []
    X = X0
    r0 = y - X0 @ lstsq(X0, y)
    cur_cv, cur_bic = cv_rms(X0, y, folds), bic(float(r0 @ r0), len(y), X0.shape[1])
    resid, rejected = r0, None
    remaining = list(library)
    # a basis-size candidate's columns depend on the data and the size only: built and
    # filtered once, not again in every round (they are the costly ones: up to 48 columns)
    made: dict = {}

    def columns(cand, shape):
        if not getattr(cand, "shape_by_cv", False):
            return cand.columns(data, shape)
        key = (id(cand), shape)
        if key not in made:
            made[key] = cand.columns(data, shape)
        return made[key]

    while remaining and math.sqrt(float(resid @ resid) / len(y)) > floor:
        # each candidate's shape by the training fit (RSS), then all scored held out
        scored = []
        rnd = Round(X, y, folds)
        for cand in remaining:
            best = None
            by_cv = getattr(cand, "shape_by_cv", False)    # a basis size: held out, not RSS
            for shape in cand.shapes(data, resid, hints):
                Z = columns(cand, shape)
                crit = rnd.cv(Z) if by_cv else rnd.rss(Z)
                if best is None or crit < best[0]:
                    best = (crit, shape, Z)
            if best is None:
                continue
            if by_cv:                          # a basis size: a finer grid beside the best
                for shape in cand.neighbours(data, hints, best[1]):
                    Z = columns(cand, shape)
                    crit = rnd.cv(Z)
                    if crit < best[0]:
                        best = (crit, shape, Z)
            crit, shape, Z = best
            rss = rnd.rss(Z) if by_cv else crit
            if shape is not None and cand.refine_span > 1:
                rss, shape, Z = _refine(cand, data, rnd, shape, rss, Z, cand.refine_span)
            held_out = crit if by_cv and Z is best[2] else rnd.cv(Z)
            scored.append((held_out, bic(rss, len(y), X.shape[1] + Z.shape[1]), cand, shape,
                           Z))
        if not scored:
            break
        scored.sort(key=lambda x: x[0])
        cv_new, bic_new, cand, shape, Z = scored[0]
        if not (cv_new < cur_cv * (1 - min_gain) and bic_new < cur_bic):
            # the best of the rest, for the report: what fell below the bar, and by how much
            beta = rnd.beta(Z)
            rejected = {"name": cand.name,
                        "params": cand.params(beta[X.shape[1]:], np.eye(param_count(cand, shape)),
                                              shape,
                                              dict(zip(base_names, map(float, beta))))[0],
                        "heldout_gain": 1 - cv_new / cur_cv, "bic_change": bic_new - cur_bic}
            break
        chosen.append((cand, shape, cur_cv, cv_new, cur_bic, bic_new))
        X, cur_cv, cur_bic = np.column_stack([X, Z]), cv_new, bic_new
        resid = y - X @ lstsq(X, y)
        remaining = [c for c in remaining if c is not cand]
    return X, chosen, rejected, cur_cv


def _segments(n, k=5, per_fold=5) -> list[list[tuple[int, int]]]:
    """The folds of ``_blocks`` as (start, stop) row ranges: segment i of k * per_fold
    equal ones goes to fold i mod k."""
    edges = np.linspace(0, n, k * per_fold + 1).astype(int)
    return [[(int(edges[i]), int(edges[i + 1])) for i in range(f, k * per_fold, k)]
            for f in range(k)]


def cv_rms(X, y, k=5) -> float:
    """Held-out RMS over the interleaved blocked folds: each fold's coefficients from the
    normal equations of the other folds (the Gram matrix less the fold's own, from row
    ranges: no copies of X), its error from its own rows (``Round.cv`` with no columns
    added)."""
    X = np.asarray(X, float)
    return Round(X, y, k).cv(np.empty((len(y), 0)))


def bic(rss: float, n: int, k: int) -> float:
    return n * math.log(rss / n) + k * math.log(n)


fold_segments = _segments
