"""What every diagnosis shares: least squares, interleaved blocked cross-validation (honest
under coloured noise: folds are contiguous segments, not samples), BIC, and forward selection of
candidate effects that must each lower the held-out error."""

from __future__ import annotations

import math

import numpy as np

# below this reciprocal condition (LAPACK's 1-norm estimate, of the unit-diagonal Gram matrix)
# the normal equations are solved by SVD with numpy's minimum-norm rule.  Above it Cholesky is
# used: as backward stable as the SVD, a fifteenth of its cost (a 240-column solve 0.5 against
# 11 ms; a diagnosis of the EMPS record makes about 1 900).  The estimate may exceed the 2-norm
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
    """A context in which BLAS and LAPACK run on one thread.  A diagnosis makes some 1 900
    solves of 4 to 270 columns and products of 25 k to 100 k rows by 50 to 250; OpenBLAS's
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
    """The design of one selection round, X, with its Gram matrix per fold formed once: the
    columns Z of candidates are then scored from the cross products X^T Z and Z^T Z alone
    (``rss`` and ``cv`` equal lstsq and cv_rms of [X, Z] to rounding), so the round's 50 to 250
    columns are not multiplied again for each of some 250 trial shapes.  X is copied once,
    its rows fold after fold (each fold's segments side by side: a fold's products are one
    product each), and the shapes of one candidate are scored together (``rss_many``,
    ``cv_many``): X is read once for all of them, where reading it is most of the cost (a
    product with a few columns is bound by memory, not arithmetic).  ``extended`` gives the
    next round (X and a chosen Z) from Z's products (formed again where Z is not in the last
    batch) and the round's own Gram matrices."""

    def __init__(self, X, y, k):
        X, y = np.asarray(X, float), np.asarray(y, float)
        self._X, self.y, self.p = X, y, X.shape[1]
        self.folds = _segments(len(y), k)
        self._order = np.concatenate([np.arange(a, b) for f in self.folds for a, b in f])
        sizes = [sum(b - a for a, b in f) for f in self.folds]
        self._bounds = list(zip(np.cumsum([0] + sizes[:-1]), np.cumsum(sizes)))
        self._Xo, self._yo = X[self._order], y[self._order]
        self.gf = [self._Xo[a:b].T @ self._Xo[a:b] for a, b in self._bounds]
        self.cf = [self._Xo[a:b].T @ self._yo[a:b] for a, b in self._bounds]
        self._sums()

    def _sums(self):
        self.G, self.c = sum(self.gf), sum(self.cf)
        self._last = None       # the last batch of Z asked about, with its products

    @property
    def X(self) -> np.ndarray:
        """The design in the record's order (an extended round's built when first asked)."""
        if self._X is None:
            self._X = np.empty_like(self._Xo)
            self._X[self._order] = self._Xo
        return self._X

    def coef(self) -> np.ndarray:
        """lstsq(X, y)."""
        return gram_solve(self.G, self.c)

    def residual(self) -> np.ndarray:
        """y - X lstsq(X, y), in the record's order."""
        r = np.empty(len(self.y))
        r[self._order] = self._yo - self._Xo @ self.coef()
        return r

    def _batch(self, Zs) -> dict:
        """The cross products of the columns Zs with X, y and themselves, per fold, formed in
        one pass over X (kept for the last batch: rss, cv and beta of one Z form them once)."""
        last = self._last
        if last is None or len(last["given"]) != len(Zs) or \
                any(a is not b for a, b in zip(last["given"], Zs)):
            given, Zs = list(Zs), [np.asarray(Z, float) for Z in Zs]
            edges = np.cumsum([0] + [Z.shape[1] for Z in Zs])
            spans = list(zip(edges[:-1], edges[1:]))
            Zo = np.empty((len(self.y), int(edges[-1])))    # in fold order, filled block by
            for Z, (e0, e1) in zip(Zs, spans):                # block (no stacked copy first)
                Zo[:, e0:e1] = Z[self._order]
            folds = [(self._Xo[a:b].T @ Zo[a:b], Zo[a:b].T @ self._yo[a:b],
                      [Zo[a:b, e0:e1].T @ Zo[a:b, e0:e1] for e0, e1 in spans])
                     for a, b in self._bounds]
            self._last = {"given": given, "Zo": Zo, "spans": spans, "folds": folds,
                          "beta": {}}
        return self._last

    def _find(self, Z) -> tuple[dict, int]:
        """The batch holding Z (the last one, else a batch of Z alone) and Z's index in it."""
        last = self._last
        if last is not None:
            for j, z in enumerate(last["given"]):
                if z is Z:
                    return last, j
        return self._batch([Z]), 0

    @staticmethod
    def _z_parts(bt, j) -> tuple[list, list]:
        """Z_j's cross products (X^T Z, Z^T Z, Z^T y) per fold, and their sums."""
        e0, e1 = bt["spans"][j]
        parts = [(f[0][:, e0:e1], f[2][j], f[1][e0:e1]) for f in bt["folds"]]
        return parts, [sum(t[k] for t in parts) for k in range(3)]

    def _system(self, z_parts, fold=None):
        """The normal equations of [X, Z] from ``_z_parts``: of all rows, or of all but one
        fold's."""
        parts, (XZ, ZZ, Zy) = z_parts
        G, c = self.G, self.c
        if fold is not None:
            G, c = G - self.gf[fold], c - self.cf[fold]
            XZ, ZZ, Zy = (a - b for a, b in zip((XZ, ZZ, Zy), parts[fold]))
        return np.block([[G, XZ], [XZ.T, ZZ]]), np.concatenate([c, Zy])

    def _beta(self, bt, j):
        if j not in bt["beta"]:
            bt["beta"][j] = gram_solve(*self._system(self._z_parts(bt, j)))
        return bt["beta"][j]

    def beta(self, Z) -> np.ndarray:
        return self._beta(*self._find(Z))

    def rss_many(self, Zs) -> list[float]:
        """The training RSS of [X, Z] for each Z in Zs."""
        bt = self._batch(Zs)
        return self._rss(bt, range(len(Zs)))

    def _rss(self, bt, js) -> list[float]:
        if not js:
            return []
        p = self.p
        betas = [self._beta(bt, j) for j in js]
        R = self._yo[:, None] - self._Xo @ np.column_stack([b[:p] for b in betas])
        for k, (j, b) in enumerate(zip(js, betas)):
            e0, e1 = bt["spans"][j]
            R[:, k] -= bt["Zo"][:, e0:e1] @ b[p:]
        return [float(v) for v in np.einsum("ij,ij->j", R, R)]

    def rss(self, Z) -> float:
        bt, j = self._find(Z)
        return self._rss(bt, [j])[0]

    def cv_many(self, Zs) -> list[float]:
        """cv_rms of [X, Z] for each Z in Zs."""
        bt = self._batch(Zs)
        return self._cv(bt, range(len(Zs)))

    def _cv(self, bt, js) -> list[float]:
        if not js:
            return []
        p = self.p
        sse = np.zeros(len(js))
        z_parts = [self._z_parts(bt, j) for j in js]
        for i, (a, b) in enumerate(self._bounds):
            betas = [gram_solve(*self._system(zp, fold=i)) for zp in z_parts]
            E = self._yo[a:b, None] - self._Xo[a:b] @ np.column_stack([v[:p] for v in betas])
            for k, (j, v) in enumerate(zip(js, betas)):
                e0, e1 = bt["spans"][j]
                E[:, k] -= bt["Zo"][a:b, e0:e1] @ v[p:]
            sse += np.einsum("ij,ij->j", E, E)
        return [math.sqrt(float(v) / len(self.y)) for v in sse]

    def cv(self, Z) -> float:
        """cv_rms of [X, Z]."""
        bt, j = self._find(Z)
        return self._cv(bt, [j])[0]

    def cv_columns(self, keep) -> float:
        """cv_rms of X's columns ``keep`` alone (indices), from the Gram matrices' parts."""
        keep = np.asarray(keep, int)
        ix = np.ix_(keep, keep)
        G, c = self.G[ix], self.c[keep]
        sse = 0.0
        for i, (a, b) in enumerate(self._bounds):
            v = np.zeros(self.p)
            v[keep] = gram_solve(G - self.gf[i][ix], c - self.cf[i][keep])
            e = self._yo[a:b] - self._Xo[a:b] @ v
            sse += float(e @ e)
        return math.sqrt(sse / len(self.y))

    def extended(self, Z) -> "Round":
        """The round of [X, Z]."""
        bt, j = self._find(Z)
        e0, e1 = bt["spans"][j]
        new = object.__new__(Round)
        new._X, new.y, new.folds, new.p = None, self.y, self.folds, self.p + e1 - e0
        new._order, new._bounds, new._yo = self._order, self._bounds, self._yo
        new._Xo = np.column_stack([self._Xo, bt["Zo"][:, e0:e1]])
        new.gf = [np.block([[g, f[0][:, e0:e1]], [f[0][:, e0:e1].T, f[2][j]]])
                  for g, f in zip(self.gf, bt["folds"])]
        new.cf = [np.concatenate([c, f[1][e0:e1]]) for c, f in zip(self.cf, bt["folds"])]
        new._sums()
        return new


def stored_columns(made: dict, cand, data, shape) -> np.ndarray:
    """``cand.columns(data, shape)``, built once into ``made`` ((id(candidate), shape) ->
    (candidate, columns); the candidate kept with them, so an id is never taken for
    another's)."""
    key = (id(cand), shape)
    if key not in made or made[key][0] is not cand:
        made[key] = (cand, cand.columns(data, shape))
    return made[key][1]


def forward_select(data, X0, y, library, hints, min_gain=0.05, folds=5, base_names=(),
                   floor=0.0, made: dict | None = None):
    """Forward stepwise selection (the rule in the module docstring).  ``data`` is what the
    candidates read (their ``shapes(data, residual, hints)`` and ``columns(data, shape)``).
    Returns the final design, the chosen [(candidate, shape, cv_before, cv_after, bic_before,
    bic_after)], the best rejected candidate (or None) and the final held-out RMS.  A residual
    already at ``floor`` (the numbers' own precision) has nothing left to explain.  ``made``:
    a store of basis-size candidates' columns to share with other selections on ``data``
    ((id(candidate), shape) -> (candidate, columns)).

    Long by design: the stepwise loop with its held-out and BIC tests in one place, so
    the acceptance rule reads as it is applied."""
    chosen: list[tuple] = []
    rnd = Round(X0, y, folds)
    r0 = rnd.residual()
    cur_cv = rnd.cv(np.empty((len(y), 0)))
    cur_bic = bic(float(r0 @ r0), len(y), X0.shape[1])
    resid, rejected = r0, None
    remaining = list(library)
    # a basis-size candidate's columns depend on the data and the size only: built and
    # filtered once, not again in every round (they are the costly ones: up to 48 columns)
    made = {} if made is None else made

    def columns(cand, shape):
        if not getattr(cand, "shape_by_cv", False):
            return cand.columns(data, shape)
        return stored_columns(made, cand, data, shape)

    while remaining and math.sqrt(float(resid @ resid) / len(y)) > floor:
        # each candidate's shape by the training fit (RSS), then all scored held out
        scored = []
        for cand in remaining:
            best = None
            by_cv = getattr(cand, "shape_by_cv", False)    # a basis size: held out, not RSS
            shapes = list(cand.shapes(data, resid, hints))
            Zs = [columns(cand, shape) for shape in shapes]
            for crit, shape, Z in zip(rnd.cv_many(Zs) if by_cv else rnd.rss_many(Zs), shapes,
                                      Zs):
                if best is None or crit < best[0]:
                    best = (crit, shape, Z)
            if best is None:
                continue
            if by_cv:                          # a basis size: a finer grid beside the best
                shapes = list(cand.neighbours(data, hints, best[1]))
                Zs = [columns(cand, shape) for shape in shapes]
                for crit, shape, Z in zip(rnd.cv_many(Zs) if Zs else [], shapes, Zs):
                    if crit < best[0]:
                        best = (crit, shape, Z)
            crit, shape, Z = best
            rss = rnd.rss(Z) if by_cv else crit
            if shape is not None and cand.refine_span > 1:
                rss, shape, Z = _refine(cand, data, rnd, shape, rss, Z, cand.refine_span)
            held_out = crit if by_cv and Z is best[2] else rnd.cv(Z)
            scored.append((held_out, bic(rss, len(y), rnd.p + Z.shape[1]), cand, shape, Z))
        if not scored:
            break
        scored.sort(key=lambda x: x[0])
        cv_new, bic_new, cand, shape, Z = scored[0]
        if not (cv_new < cur_cv * (1 - min_gain) and bic_new < cur_bic):
            # the best of the rest, for the report: what fell below the bar, and by how much
            beta = rnd.beta(Z)
            rejected = {"name": cand.name,
                        "params": cand.params(beta[rnd.p:], np.eye(param_count(cand, shape)),
                                              shape,
                                              dict(zip(base_names, map(float, beta))))[0],
                        "heldout_gain": 1 - cv_new / cur_cv, "bic_change": bic_new - cur_bic}
            break
        chosen.append((cand, shape, cur_cv, cv_new, cur_bic, bic_new))
        rnd = rnd.extended(Z)
        cur_cv, cur_bic = cv_new, bic_new
        resid = rnd.residual()
        remaining = [c for c in remaining if c is not cand]
    return rnd.X, chosen, rejected, cur_cv


def _segments(n, k=5, per_fold=5) -> list[list[tuple[int, int]]]:
    """The folds of ``_blocks`` as (start, stop) row ranges: segment i of k * per_fold
    equal ones goes to fold i mod k."""
    edges = np.linspace(0, n, k * per_fold + 1).astype(int)
    return [[(int(edges[i]), int(edges[i + 1])) for i in range(f, k * per_fold, k)]
            for f in range(k)]


def cv_rms(X, y, k=5) -> float:
    """Held-out RMS over the interleaved blocked folds: each fold's coefficients from the
    normal equations of the other folds (the Gram matrix less the fold's own), its error from
    its own rows (``Round.cv`` with no columns added)."""
    X = np.asarray(X, float)
    return Round(X, y, k).cv(np.empty((len(y), 0)))


def bic(rss: float, n: int, k: int) -> float:
    return n * math.log(rss / n) + k * math.log(n)


fold_segments = _segments
