"""Lomb-Scargle periodogram of unevenly spaced samples (here: against position), vectorised
over blocks of frequencies.  Normalised as scipy.signal.lombscargle(normalize=True): the power
at each angular frequency is 2 P / sum(y^2), between 0 and 1 for a mean-free y."""

from __future__ import annotations

import numpy as np


def lombscargle(x, y, w, block: int = 256) -> np.ndarray:
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    w = np.asarray(w, float)
    yy = float(y @ y)
    out = np.empty(len(w))
    if yy <= 0:
        out[:] = 0.0
        return out
    n = len(x)
    for i in range(0, len(w), block):
        wb = w[i:i + block]
        arg = np.outer(x, wb)                                   # n x b
        c, s = np.cos(arg), np.sin(arg)
        # tau: tan(2 w tau) = sum sin(2 w x) / sum cos(2 w x)
        s2, c2 = 2 * (s * c).sum(0), (c * c - s * s).sum(0)
        wt = 0.5 * np.arctan2(s2, c2)
        ct, st = np.cos(wt), np.sin(wt)
        # with u = w x - w tau: sum y cos u and sum y sin u from y.c and y.s (the rotation by
        # w tau), and sum cos^2 u = (n + cos(2 w tau) c2 + sin(2 w tau) s2) / 2, so no n x b
        # array beyond c and s is formed
        yc0, ys0 = y @ c, y @ s
        yc, ys = yc0 * ct + ys0 * st, ys0 * ct - yc0 * st
        ccs = 0.5 * (n + (ct * ct - st * st) * c2 + 2 * st * ct * s2)
        sss = n - ccs
        out[i:i + block] = 0.5 * (yc * yc / ccs + ys * ys / sss)
    return 2 * out / yy
