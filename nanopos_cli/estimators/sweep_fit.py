"""Fits to a pulse-width sweep: b of eq. (2), eq. (3) with (M, F_c, c), departure widths."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, special

from nanopos_cli.errors import DataError
from nanopos_cli.physics import pulse as closed


def width_statistics(width_s: np.ndarray, displacement_m: np.ndarray, confidence: float = 0.95):
    """Per distinct width: n, mean, standard deviation and the confidence half-width of the mean
    (Student t) of |displacement|."""
    width_s = np.asarray(width_s, float)
    d = np.abs(np.asarray(displacement_m, float))
    out = {"width_s": [], "n": [], "mean_m": [], "std_m": [], "ci_half_m": []}
    for w in np.unique(width_s):
        x = d[width_s == w]
        n = len(x)
        sd = float(np.std(x, ddof=1)) if n > 1 else 0.0
        half = float(special.stdtrit(n - 1, 0.5 + confidence / 2) * sd / math.sqrt(n)) if n > 1 else 0.0
        out["width_s"].append(float(w))
        out["n"].append(n)
        out["mean_m"].append(float(np.mean(x)))
        out["std_m"].append(sd)
        out["ci_half_m"].append(half)
    return {k: np.asarray(v) for k, v in out.items()}


def fit_b(width_s, mean_m, max_width_s: float | None = 0.2, min_width_s: float | None = None):
    """b of X = b t^2 by relative least squares over a width range; (b, standard error, n)."""
    t = np.asarray(width_s, float)
    x = np.asarray(mean_m, float)
    sel = (x > 0) & np.isfinite(x)
    if max_width_s is not None:
        sel &= t <= max_width_s * (1 + 1e-9)
    if min_width_s is not None:
        sel &= t >= min_width_s * (1 - 1e-9)
    if sel.sum() < 2:
        raise DataError("fewer than 2 widths with positive mean displacement in the b-fit range")
    t, x = t[sel], x[sel]
    # minimise sum ((x - b t^2) / x)^2
    a = t ** 2 / x
    b = float(np.sum(a) / np.sum(a * a))
    r = 1 - b * a
    se = float(math.sqrt(np.sum(r * r) / max(len(r) - 1, 1) / np.sum(a * a)))
    return b, se, int(sel.sum())


MAX_LOG_HALF_WIDTH = 700.0      # exp() of more overflows a float


@dataclass
class Eq3Fit:
    """Fit eq. (3) to mean displacement vs width with the amplitude known: M, F_c, c."""
    force_N: float
    mass_kg_: float = field(init=False, default=float("nan"))
    coulomb_N_: float = field(init=False, default=float("nan"))
    viscous_Ns_per_m_: float = field(init=False, default=float("nan"))
    intervals_: dict = field(init=False, default_factory=dict)
    rms_rel_: float = field(init=False, default=float("nan"))

    def fit(self, width_s, mean_m, guess: tuple[float, float, float] | None = None):
        t = np.asarray(width_s, float)
        x = np.asarray(mean_m, float)
        sel = (x > 0) & np.isfinite(x)
        t, x = t[sel], x[sel]
        if len(t) < 4:
            raise DataError("eq. (3) fit needs at least 4 widths with positive displacement")
        F = abs(self.force_N)
        if guess is None:
            b, _, _ = fit_b(t, x, max_width_s=float(np.percentile(t, 30)))
            k = np.argsort(t)[-2:]
            slope = (x[k[1]] - x[k[0]]) / (t[k[1]] - t[k[0]]) if t[k[1]] > t[k[0]] else x[k[1]] / t[k[1]]
            fc = 0.5 * F
            c = (F - fc) / max(slope, 1e-12)
            m = F * (F - fc) / (2 * b * fc)
            guess = (m, fc, c)

        def model(p, tt):
            m, fc, c = np.exp(p)
            try:
                return np.array([closed.eq3_displacement(F, ti, m, fc, c) for ti in tt])
            except (OverflowError, ValueError, ZeroDivisionError):
                return np.full(len(tt), np.inf)

        def resid(p):
            m, fc, c = np.exp(p)
            if fc >= F:
                return np.full_like(x, 10.0)
            r = model(p, t) / x - 1.0
            return np.where(np.isfinite(r), r, 10.0)

        p0 = np.log(np.asarray(guess, float))
        with np.errstate(all="ignore"):
            res = optimize.least_squares(resid, p0, method="trf", bounds=(p0 - 8, p0 + 8),
                                         max_nfev=4000)
        m, fc, c = np.exp(res.x)
        self.mass_kg_, self.coulomb_N_, self.viscous_Ns_per_m_ = float(m), float(fc), float(c)
        dof = max(len(t) - 3, 1)
        s2 = float(np.sum(res.fun ** 2) / dof)
        self.rms_rel_ = float(np.sqrt(np.mean(res.fun ** 2)))
        try:
            cov = np.linalg.inv(res.jac.T @ res.jac) * s2
            sd = np.sqrt(np.diag(cov))          # of the log parameters
        except np.linalg.LinAlgError:
            sd = np.full(3, np.inf)
        z = 1.96
        names = ("mass_kg", "coulomb_friction_N", "viscous_Ns_per_m")
        for name, val, s in zip(names, (m, fc, c), sd):
            # a log-parameter so poorly determined that exp(z s) overflows: unbounded above
            half = z * s if np.isfinite(s) else math.inf
            hi = float(val * math.exp(half)) if half < MAX_LOG_HALF_WIDTH else math.inf
            lo = float(val * math.exp(-half)) if half < MAX_LOG_HALF_WIDTH else 0.0
            self.intervals_[name] = [lo, hi]
        return self

    @property
    def b_(self) -> float:
        return closed.b_coefficient(self.force_N, self.mass_kg_, self.coulomb_N_)


def departure_width(width_s, mean_m, b: float, fraction: float) -> float | None:
    """Smallest width (log-interpolated) at which |X / (b t^2) - 1| first reaches ``fraction``,
    scanning up from the shortest width.  0.0 if the shortest width already departs; None if
    the data never depart within the range."""
    t = np.asarray(width_s, float)
    x = np.asarray(mean_m, float)
    order = np.argsort(t)
    t, x = t[order], x[order]
    dev = np.abs(x / (b * t ** 2) - 1.0)
    if dev[0] >= fraction:
        return 0.0
    for i in range(1, len(t)):
        if dev[i] >= fraction:
            f = (fraction - dev[i - 1]) / (dev[i] - dev[i - 1])
            return float(math.exp(math.log(t[i - 1]) + f * (math.log(t[i]) - math.log(t[i - 1]))))
    return None


def agreement_window(width_s, mean_m, b: float, fraction: float):
    """The longest contiguous range of widths over which |X / (b t^2) - 1| < fraction, with
    log-interpolated ends; None when no width agrees.  A pre-sliding stage departs at both
    ends: short pulses spring back, long ones feel the viscous term."""
    t = np.asarray(width_s, float)
    x = np.asarray(mean_m, float)
    o = np.argsort(t)
    t, x = t[o], x[o]
    dev = np.abs(x / (b * t ** 2) - 1.0)
    ok = dev < fraction
    best, cur = None, None
    for i, flag in enumerate(ok):
        if flag:
            cur = (cur[0], i) if cur else (i, i)
            if best is None or cur[1] - cur[0] > best[1] - best[0]:
                best = cur
        else:
            cur = None
    if best is None:
        return None

    def cross(i, j):
        f = (fraction - dev[i]) / (dev[j] - dev[i])
        return float(math.exp(math.log(t[i]) + f * (math.log(t[j]) - math.log(t[i]))))
    lo = float(t[0]) if best[0] == 0 else cross(best[0], best[0] - 1)
    hi = float(t[-1]) if best[1] == len(t) - 1 else cross(best[1], best[1] + 1)
    return [lo, hi]
