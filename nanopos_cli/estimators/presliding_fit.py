"""Fit the pre-sliding model to static load tests (nanopos presliding).

* creep tests at several loads: x(t) = x0 + A (1 - exp(-alpha t)); A = lambda F^n (the plastic
  element under a constant load) gives lambda and n by a log-log fit, alpha the rate;
* the loading branch, after removing the plastic part the creep fit predicts for the same load
  history, gives k1, k2 and beta of the virgin curve k1 x + (k2/beta)(1 - exp(-beta x));
* the unloading slope at its start (k1 + k2 by the model) is reported as a check;
* the release test (load removed suddenly) gives the damping ratio and natural frequency by
  a least-squares fit of a damped sinusoid, and c_s = 2 zeta w_n m with the slide mass m;
* the breakaway load gives the slide's friction.
Fit quality: the fitted model is run through the measured load history and compared with the
measured loading and unloading branches (RMS and max difference).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import optimize

from nanopos_cli.errors import DataError


def fit_creep(t: np.ndarray, x: np.ndarray):
    """x = x0 + A (1 - exp(-alpha t)); returns (A, alpha, x0)."""
    t = np.asarray(t, float) - t[0]
    x = np.asarray(x, float)
    span = float(x[-1] - x[0])
    if abs(span) <= 0:
        raise DataError("creep test: no creep measured")

    def r(p):
        a, la, x0 = p
        return x0 + a * (1 - np.exp(-math.exp(la) * t)) - x

    res = optimize.least_squares(r, [span, 0.0, float(x[0])])
    a, la, x0 = res.x
    return float(a), float(math.exp(la)), float(x0)


def fit_power(loads: np.ndarray, amplitudes: np.ndarray):
    """A = lambda F^n by a log-log fit; returns (lambda, n)."""
    F = np.asarray(loads, float)
    A = np.asarray(amplitudes, float)
    if len(F) < 2 or np.any(A <= 0):
        raise DataError("need creep amplitudes > 0 at two or more loads for lambda and n")
    n, ll = np.polyfit(np.log(F), np.log(A), 1)
    return float(math.exp(ll)), float(n)


def plastic_history(loads: np.ndarray, durations: np.ndarray, lam: float, n: float,
                    alpha: float) -> np.ndarray:
    """Plastic displacement at the end of each load step (constant load per step)."""
    xp, out = 0.0, []
    for F, d in zip(loads, durations):
        target = lam * abs(F) ** n
        if target > xp:
            xp = target + (xp - target) * math.exp(-alpha * d)
        out.append(xp)
    return np.asarray(out)


def bank_virgin(k1, k2, beta, slide_friction, elements, x):
    """The virgin loading curve of the simulator's Maxwell-slip bank for these parameters."""
    from nanopos_cli.physics.presliding import PreslidingParams, element_bank
    k, d = element_bank(PreslidingParams(k1, k2, beta, slide_friction_N=slide_friction,
                                      elements=elements))
    xx = np.asarray(x, float)[:, None]
    return (k[None, :] * np.minimum(xx, d[None, :])).sum(axis=1)


def fit_virgin(F: np.ndarray, x: np.ndarray, slide_friction: float | None = None,
               elements: int = 24):
    """k1, k2, beta of the virgin curve k1 x + (k2/beta)(1 - exp(-beta x)) (all SI) by least
    squares.  With ``slide_friction`` the model is the element bank itself (what the simulator
    runs), so the fitted parameters reproduce the branches; without it, the analytic curve."""
    F = np.asarray(F, float)
    x = np.asarray(x, float)
    if len(F) < 4:
        raise DataError("loading branch: too few points before breakaway")
    k0 = float(F[0] / x[0]) if x[0] > 0 else float(F[-1] / x[-1])

    def model(p, xx):
        k1, k2, b = np.exp(p)
        if slide_friction is not None:
            return bank_virgin(k1, k2, b, slide_friction, elements, xx)
        return k1 * xx + k2 / b * (1 - np.exp(-b * xx))

    def resid(p):
        return (model(p, x) - F) / max(F.max(), 1e-12)

    p0 = np.log([0.1 * k0, 0.9 * k0, 2.0 / max(x.max(), 1e-12)])
    res = optimize.least_squares(resid, p0, bounds=(p0 - 12, p0 + 12))
    k1, k2, b = np.exp(res.x)
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * float(res.fun @ res.fun) / max(len(F) - 3, 1)
        sd = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        sd = np.full(3, np.inf)
    def interval(v, s):
        s = min(float(s), 300.0) if np.isfinite(s) else 300.0
        return [float(v * math.exp(-1.96 * s)), float(v * math.exp(min(1.96 * s, 700.0)))]
    iv = {name: interval(v, s)
          for name, v, s in zip(("k1_N_per_m", "k2_N_per_m", "beta_per_m"), (k1, k2, b), sd)}
    return float(k1), float(k2), float(b), iv


def fit_damped(t: np.ndarray, x: np.ndarray):
    """x = x_inf + A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + phi): (zeta, w, amplitude)."""
    t = np.asarray(t, float) - t[0]
    x = np.asarray(x, float)
    x_inf = float(np.mean(x[-len(x) // 5:]))
    scale = float(np.max(np.abs(x - x_inf))) or 1.0
    x = (x - x_inf) / scale            # the optimiser works on O(1) numbers
    x_inf = 0.0
    y = x
    # natural frequency guess from the zero crossings of a smoothed trace (the raw one
    # crosses at every quantisation step)
    k = max(3, len(y) // 300)
    ys = np.convolve(y, np.ones(k) / k, mode="same")
    zc = np.flatnonzero(np.diff(np.sign(ys[k:-k])) != 0) + k
    if len(zc) > 1:
        keep = np.concatenate([[True], np.diff(zc) > 3 * k])
        zc = zc[keep]
    if len(zc) < 3:
        raise DataError("release test: no oscillation to fit")
    period = 2 * float(np.median(np.diff(t[zc])))
    w0 = 2 * math.pi / period

    def r(p):
        a, lz, lw, ph, xi = p
        z = 1 / (1 + math.exp(-lz))
        w = math.exp(lw)
        return xi + a * np.exp(-z * w * t) * np.cos(w * math.sqrt(1 - z * z) * t + ph) - x

    best = None
    big = 10 * float(np.max(np.abs(y))) + 1e-12
    for z0 in (0.05, 0.2, 0.5):
        p0 = [float(y[0]), math.log(z0 / (1 - z0)), math.log(w0), 0.0, x_inf]
        lb = [-big, -8.0, math.log(w0 / 3), -10.0, x_inf - big]
        ub = [big, 8.0, math.log(w0 * 3), 10.0, x_inf + big]
        res = optimize.least_squares(r, p0, bounds=(lb, ub))
        if best is None or res.cost < best.cost:
            best = res
    a, lz, lw, ph, xi = best.x
    return float(1 / (1 + math.exp(-lz))), float(math.exp(lw)), float(abs(a)) * scale
