"""Lomb-Scargle periodogram of unevenly spaced samples (here: against position).  Normalised
as scipy.signal.lombscargle(normalize=True): the power at each angular frequency is
2 P / sum(y^2), between 0 and 1 for a mean-free y.

Compiled (numba): one pass over the samples per frequency, with no n x b arrays (3 times
faster than a vectorised numpy form on the diagnosis' 5 000 samples x 3 000 periods; the tests
hold it to scipy's to 1e-12)."""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.physics.jit import njit


def lombscargle(x, y, w) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    y = np.ascontiguousarray(y, dtype=float)
    w = np.ascontiguousarray(w, dtype=float)
    yy = float(y @ y)
    if yy <= 0:
        return np.zeros(len(w))
    return _compiled(x, y, w) * (2.0 / yy)


def _power(x, y, w):
    """The un-normalised power P(w) at each w (the loop ``_compiled`` compiles)."""
    n = x.size
    out = np.empty(w.size)
    for i in range(w.size):
        wi = w[i]
        s2 = c2 = yc0 = ys0 = 0.0
        for j in range(n):
            a = wi * x[j]
            c, s = math.cos(a), math.sin(a)
            s2 += s * c
            c2 += c * c - s * s
            yc0 += y[j] * c
            ys0 += y[j] * s
        s2 *= 2.0
        wt = 0.5 * math.atan2(s2, c2)
        ct, st = math.cos(wt), math.sin(wt)
        yc, ys = yc0 * ct + ys0 * st, ys0 * ct - yc0 * st
        ccs = 0.5 * (n + (ct * ct - st * st) * c2 + 2 * st * ct * s2)
        sss = n - ccs
        out[i] = 0.5 * (yc * yc / ccs + ys * ys / sss)
    return out


_compiled = njit(cache=True)(_power)
