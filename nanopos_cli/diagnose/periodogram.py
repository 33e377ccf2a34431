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
    for i in range(0, len(w), block):
        wb = w[i:i + block]
        arg = np.outer(x, wb)                                   # n x b
        c, s = np.cos(arg), np.sin(arg)
        # tau: tan(2 w tau) = sum sin(2 w x) / sum cos(2 w x)
        s2, c2 = 2 * (s * c).sum(0), (c * c - s * s).sum(0)
        wt = 0.5 * np.arctan2(s2, c2)
        ct, st = np.cos(wt), np.sin(wt)
        cc = c * ct + s * st                                    # cos(w x - w tau)
        ss = s * ct - c * st                                    # sin(w x - w tau)
        yc, ys = y @ cc, y @ ss
        out[i:i + block] = 0.5 * (yc * yc / (cc * cc).sum(0) + ys * ys / (ss * ss).sum(0))
    return 2 * out / yy
