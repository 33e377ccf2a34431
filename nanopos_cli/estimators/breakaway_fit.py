"""Breakaway force against the dwell at rest (slide-hold-slide trials): the laws of
docs/diagnosis.md 1.1, chosen held out.

Model of trial i (|F_i| the breakaway force's magnitude):

    |F_i| = F_s,dir(i) + extra g(d_i; tau) + m reversed_i + drift(t_i) + e_i

* g: ``none`` (0), ``saturating`` d / (d + tau) (Armstrong-Helouvry), or ``log``
  log10(1 + d / tau) (Dieterich's log-time healing with a short-time cutoff; ``extra`` is then
  per decade of dwell);
* F_s,dir: the static friction at zero dwell, per ramp direction;
* m: the extra force to break away against the previous slide's direction (frictional memory
  of the last slide), fitted when both kinds of trial are present;
* drift: a quadratic in the trial's time (lubricant, temperature), so that slow changes of the
  friction over the experiment do not pass for a dwell law (the trials run in a random order).

tau comes from a grid from a tenth of the shortest to ten times the longest dwell, refined by a
bounded search of the RSS; the other parameters are linear.  A law is chosen by blocked
cross-validation over the trials in time order (contiguous folds: a friction drift cannot leak
from a trial into its neighbour's held-out error), against the model without a dwell term: it
must lower the held-out RMS by ``min_gain`` and its ``extra`` must exceed three standard
errors.  The time constant's range is the set of tau whose RSS is within a chi-square of 4 of the
best (about two standard errors); a range at a grid end means the dwells do not resolve it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.errors import DataError
from nanopos_cli.physics.interpolation import hats

LAWS = ("saturating", "log")
DRIFT_KNOTS = (2, 3, 5)      # the drift: linear between knots over the experiment


def law_column(law: str, dwell_s: np.ndarray, tau_s: float) -> np.ndarray:
    d = np.asarray(dwell_s, float)
    if law == "saturating":
        return d / (d + tau_s)
    if law == "log":
        return np.log10(1.0 + d / tau_s)
    raise ValueError(f"unknown dwell law {law!r}")


def _lstsq(X, y):
    return np.linalg.lstsq(X, y, rcond=None)[0]


def _rss(X, y) -> float:
    r = y - X @ _lstsq(X, y)
    return float(r @ r)


def _cv_rms(X, y, folds: int) -> float:
    """Held-out RMS over ``folds`` contiguous blocks of the trials (time order)."""
    n = len(y)
    edges = np.linspace(0, n, folds + 1).astype(int)
    sse = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        train = np.ones(n, bool)
        train[a:b] = False
        e = y[a:b] - X[a:b] @ _lstsq(X[train], y[train])
        sse += float(e @ e)
    return math.sqrt(sse / n)


@dataclass
class BreakawayFit:
    min_gain: float = 0.05
    folds: int = 5
    sigma: float = 3.0
    result_: dict = field(init=False, default_factory=dict)

    def fit(self, dwell_s, force_N, direction, reversed_, time_s) -> "BreakawayFit":
        d = np.asarray(dwell_s, float)
        f = np.abs(np.asarray(force_N, float))
        sgn = np.sign(np.asarray(direction, float))
        rev = np.asarray(reversed_, bool)
        t = np.asarray(time_s, float)
        ok = np.isfinite(f) & np.isfinite(d) & np.isfinite(t)
        if ok.sum() < 2 * self.folds + 4:
            raise DataError(f"{int(ok.sum())} trials broke away; the dwell fit needs at least "
                            f"{2 * self.folds + 4}")
        order = np.argsort(t[ok], kind="stable")
        d, f, sgn, rev, t = (a[ok][order] for a in (d, f, sgn, rev, t))
        if len(np.unique(d)) < 2:
            raise DataError("the trials have one dwell: no law against the dwell can be fitted")
        # the friction's drift over the experiment: the basis size with the best held-out RMS
        # of the model without a dwell term (the dwells are in a random order)
        knots = min(DRIFT_KNOTS, key=lambda k: _cv_rms(self._base(sgn, rev, t, k)[0], f,
                                                        self.folds))
        base, names = self._base(sgn, rev, t, knots)
        cv0 = _cv_rms(base, f, self.folds)
        laws = {"none": {"heldout_rms_N": cv0, "rss": _rss(base, f)}}
        for law in LAWS:
            laws[law] = self._law(law, base, d, f)
        best = min(LAWS, key=lambda k: laws[k]["heldout_rms_N"])
        b = laws[best]
        found = (b["heldout_rms_N"] < cv0 * (1 - self.min_gain)
                 and b["extra_N"] > self.sigma * b["extra_sd_N"])
        chosen = best if found else "none"
        X = base if chosen == "none" else np.column_stack(
            [base, law_column(chosen, d, b["time_constant_s"])])
        coef, sd = self._coef(X, f)
        params = {n: (float(coef[i]), float(sd[i])) for i, n in enumerate(names)}
        static = {k: v for k, v in params.items() if k.startswith("static")}
        s0 = float(np.mean([v[0] for v in static.values()]))
        rev_p = params.get("reversal_N")
        self.result_ = {
            "trials": int(len(f)), "ages_s": [float(d.min()), float(d.max())],
            "drift_knots": int(knots),
            "law": chosen, "best_law_tried": best,
            "laws": {k: {kk: vv for kk, vv in v.items() if kk != "rss"} for k, v in laws.items()},
            "static_at_zero_dwell_N": s0,
            "static_by_direction_N": {k: v[0] for k, v in static.items()},
            "extra_N": b["extra_N"] if found else 0.0,
            "extra_sd_N": b["extra_sd_N"] if found else None,
            "time_constant_s": b["time_constant_s"] if found else None,
            "time_constant_range_s": b["time_constant_range_s"] if found else None,
            "reversal_N": rev_p[0] if rev_p else None,
            "reversal_sd_N": rev_p[1] if rev_p else None,
            "reversal_found": bool(rev_p and rev_p[0] > self.sigma * rev_p[1]),
            # what the trials determine best: the rise over the measured ages (extra and tau
            # trade against each other when tau is near the shortest age)
            "rise_over_ages_N": (float(np.ptp(b["extra_N"] * law_column(
                chosen, np.array([d.min(), d.max()]), b["time_constant_s"]))) if found else 0.0),
            "residual_rms_N": math.sqrt(_rss(X, f) / len(f)),
            "curve": self._curve(chosen, s0, b, d),
            "rule": f"a law must lower the held-out RMS ({self.folds} contiguous folds in time "
                    f"order) by {self.min_gain:.0%} and its extra exceed {self.sigma:g} "
                    "standard errors",
        }
        return self

    # -- pieces -------------------------------------------------------------------------
    @staticmethod
    def _curve(law, s0, b, d) -> dict:
        """The fitted law at zero drift, same direction, mean static friction (for plots)."""
        dd = np.geomspace(float(d.min()), float(d.max()), 60)
        extra = 0.0 if law == "none" else b["extra_N"] * law_column(law, dd, b["time_constant_s"])
        return {"dwell_s": dd.tolist(), "force_N": (s0 + extra + 0 * dd).tolist()}

    @staticmethod
    def _base(sgn, rev, t, knots: int = 3):
        cols, names = [], []
        for s, name in ((1.0, "static_positive_N"), (-1.0, "static_negative_N")):
            if np.any(sgn == s):
                cols.append((sgn == s).astype(float))
                names.append(name)
        if rev.any() and (~rev).any():
            cols.append(rev.astype(float))
            names.append("reversal_N")
        span = float(np.ptp(t))
        if span > 0 and len(t) >= 12:
            u = (t - t.min()) / span
            # the first hat is in the intercepts; the others centred
            for j, c in enumerate(hats(u, np.linspace(0.0, 1.0, knots))[:, 1:].T):
                cols.append(c - float(c.mean()))
                names.append(f"drift_{j}_N")
        return np.column_stack(cols), names

    @staticmethod
    def _coef(X, y):
        beta = _lstsq(X, y)
        r = y - X @ beta
        dof = max(len(y) - X.shape[1], 1)
        cov = float(r @ r) / dof * np.linalg.pinv(X.T @ X)
        return beta, np.sqrt(np.maximum(np.diag(cov), 0.0))

    def _law(self, law, base, d, f) -> dict:
        from scipy.optimize import minimize_scalar
        lo, hi = 0.1 * float(d.min()), 10.0 * float(d.max())
        grid = np.geomspace(lo, hi, 41)

        def rss(tau):
            return _rss(np.column_stack([base, law_column(law, d, tau)]), f)
        scores = np.array([rss(tau) for tau in grid])
        i = int(np.argmin(scores))
        a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        r = minimize_scalar(lambda lt: rss(math.exp(lt)), bounds=(math.log(a), math.log(b)),
                            method="bounded", options={"xatol": 1e-4})
        tau = float(math.exp(r.x)) if r.fun < scores[i] else float(grid[i])
        best = min(float(r.fun), float(scores[i]))
        X = np.column_stack([base, law_column(law, d, tau)])
        coef, sd = self._coef(X, f)
        dof = max(len(f) - X.shape[1], 1)
        inside = grid[scores <= best * (1 + 4.0 / dof)]
        return {"heldout_rms_N": _cv_rms(X, f, self.folds), "rss": best,
                "extra_N": float(coef[-1]), "extra_sd_N": float(sd[-1]),
                "time_constant_s": tau,
                "time_constant_range_s": [float(min(inside.min(), tau)),
                                          float(max(inside.max(), tau))],
                "time_constant_at_grid_edge": bool(i in (0, len(grid) - 1))}

    def fragment(self) -> dict:
        """The stage-profile fragment: static friction at zero dwell and, when a law was
        found, ``effects: dwell_stiction``."""
        r = self.result_
        frag: dict = {"friction": {"static": f"{r['static_at_zero_dwell_N']:.6g} N"}}
        if r["law"] != "none":
            ds = {"extra": f"{r['extra_N']:.6g} N", "time_constant": f"{r['time_constant_s']:.6g} s",
                  "law": r["law"]}
            if r["reversal_found"]:
                ds["reversal"] = f"{r['reversal_N']:.6g} N"
            frag["effects"] = {"dwell_stiction": ds}
        return frag
