"""The record at rest: what the reading does while the stage stands still.

The declared model says a stage at rest, with the drive below breakaway, does not move: in
every rest segment the reading is a constant.  A drift of the reading (thermal expansion of the
metrology loop) is invisible in the force, which is what a motion diagnosis fits, but it is
plain here.  Candidates, each common to all rest segments:

- ``reading_drift``: position += rate t (linear drift);
- ``reading_drift_saturating``: position += rate tau (1 - exp(-t / tau)) (a loop warming up
  towards equilibrium); tau from a grid over the record's length, then polished.

Selection as in the motion diagnosis: blocked cross-validation over contiguous segments of the
rest samples (a candidate must lower the held-out RMS by ``min_gain`` and lower the BIC).  RMS
values are in metres.  Rest segments: the filtered speed below the standstill threshold for at
least ``min_rest_s``, ``trim_s`` cut from either end (the last of the approach, the first of
the next move).
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.diagnose.selection import bic, cv_rms, lstsq


def rest_segments(t, v, v_rest, min_rest_s=2.0, trim_s=0.5) -> list[tuple[int, int]]:
    """[start, stop) index ranges where |v| < v_rest for at least min_rest_s after trimming."""
    still = np.abs(np.asarray(v)) < v_rest
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(int), [0]])))
    out = []
    for i0, i1 in zip(edges[::2], edges[1::2]):
        a = int(np.searchsorted(t, t[i0] + trim_s))
        b = int(np.searchsorted(t, t[i1 - 1] - trim_s))
        if b > a and t[b - 1] - t[a] >= min_rest_s:
            out.append((a, b))
    return out


def _drift_column(t, tau):
    return t[:, None] if tau is None else (tau * -np.expm1(-t / tau))[:, None]


def diagnose_rest(t, q, segments, min_gain=0.05, folds=5) -> dict | None:
    """Fit the rest segments; None when there is no rest segment.

    Long by design: each rest law's fit and its held-out test side by side, so the
    comparison reads as one rule."""
    if not segments:
        return None
    idx = np.concatenate([np.arange(a, b) for a, b in segments])
    tt, y = np.asarray(t, float)[idx], np.asarray(q, float)[idx]
    seg = np.concatenate([np.full(b - a, k) for k, (a, b) in enumerate(segments)])
    X0 = (seg[:, None] == np.arange(len(segments))[None, :]).astype(float)
    r0 = y - X0 @ lstsq(X0, y)
    rss0 = float(r0 @ r0)
    out = {"quantity": "position_m", "segments": len(segments),
           "rest_time_s": float(sum(t[b - 1] - t[a] for a, b in segments)),
           "samples": int(len(y)), "rms_before": math.sqrt(rss0 / len(y)), "effects": []}
    out["rms_after"] = out["rms_before"]
    if rss0 <= 0.0:                                  # a constant reading: nothing to explain
        out["heldout_rms_before"] = out["heldout_rms_after"] = 0.0
        return out
    cv0 = cv_rms(X0, y, folds)
    out["heldout_rms_before"] = out["heldout_rms_after"] = cv0
    span = float(tt.max() - tt.min()) or 1.0
    best = None
    for tau in [None] + list(np.geomspace(span / 50, 10 * span, 40)):
        X = np.column_stack([X0, _drift_column(tt, tau)])
        rss = float(np.sum((y - X @ lstsq(X, y)) ** 2))
        if best is None or rss < best[0]:
            best = (rss, tau)
    rss, tau = best
    if tau is not None:
        from scipy.optimize import minimize_scalar

        def f(lt):
            X = np.column_stack([X0, _drift_column(tt, math.exp(lt))])
            return float(np.sum((y - X @ lstsq(X, y)) ** 2))
        r = minimize_scalar(f, bounds=(math.log(tau / 1.2), math.log(tau * 1.2)),
                            method="bounded", options={"xatol": 1e-4})
        if r.fun < rss:
            rss, tau = float(r.fun), math.exp(r.x)
    # the saturating form must earn its extra shape parameter against the linear one
    X_lin = np.column_stack([X0, tt])
    rss_lin = float(np.sum((y - X_lin @ lstsq(X_lin, y)) ** 2))
    n = len(y)
    if tau is not None and not (bic(rss, n, X0.shape[1] + 2) < bic(rss_lin, n, X0.shape[1] + 1)
                                and cv_rms(np.column_stack([X0, _drift_column(tt, tau)]), y,
                                           folds) < (1 - min_gain) * cv_rms(X_lin, y, folds)):
        tau, rss = None, rss_lin
    X = np.column_stack([X0, _drift_column(tt, tau)])
    cv1 = cv_rms(X, y, folds)
    k = X0.shape[1] + (1 if tau is None else 2)
    b0, b1 = bic(rss0, n, X0.shape[1]), bic(rss, n, k)
    if not (cv1 < (1 - min_gain) * cv0 and b1 < b0):
        return out
    beta = lstsq(X, y)
    res = y - X @ beta
    cov = float(res @ res) / max(n - k, 1) * np.linalg.pinv(X.T @ X)
    rate, sd = float(beta[-1]), math.sqrt(max(cov[-1, -1], 0.0))
    rms1 = math.sqrt(float(res @ res) / n)
    name = "reading_drift" if tau is None else "reading_drift_saturating"
    params = {"rate_m_per_s": rate}
    if tau is not None:
        params["time_constant_s"] = float(tau)
    out["effects"].append({"name": name, "quantity": "position_m", "params": params,
                           "sd": {"rate_m_per_s": sd}, "rms_after": rms1,
                           "heldout_rms_before": cv0, "heldout_rms_after": cv1,
                           "bic_change": b1 - b0})
    out["rms_after"], out["heldout_rms_after"] = rms1, cv1
    return out


def drift_fragment(effect: dict) -> dict:
    p = effect["params"]
    frag = {"rate": f"{p['rate_m_per_s'] * 1e9:.6g} nm/s"}
    if "time_constant_s" in p:
        frag["time_constant"] = f"{p['time_constant_s']:.6g} s"
    return frag
