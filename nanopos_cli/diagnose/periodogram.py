"""Lomb-Scargle periodogram of unevenly spaced samples (here: against position).  Normalised
as scipy.signal.lombscargle(normalize=True): the power at each angular frequency is
2 P / sum(y^2), between 0 and 1 for a mean-free y.

Computed (numba) on ``block_grid`` frequencies: blocks of equal steps whose step grows with
the block's frequency, as a geometric grid's does; inside a block each sample's cosine and sine
advance by one rotation per step instead of two library calls (5 times faster than a call per
frequency and sample on the diagnosis' 5 000 samples x 3 000 frequencies; the tests hold it to
scipy's to 1e-12)."""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.physics.jit import njit

BLOCK = 100            # frequencies per block of equal steps


def block_grid(w_lo: float, w_hi: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """About n angular frequencies from w_lo up to w_hi, increasing: blocks of BLOCK equal steps,
    each block's step its first frequency times a constant (a geometric grid's resolution).
    Returns the frequencies, the blocks' first frequencies and their steps."""
    k = max(1, int(math.ceil(n / BLOCK)))
    ratio = (w_hi / w_lo) ** (1.0 / k)
    starts = w_lo * ratio ** np.arange(k)
    steps = starts * (ratio - 1.0) / BLOCK
    w = (starts[:, None] + steps[:, None] * np.arange(BLOCK)[None, :]).ravel()
    return w, starts, steps


def lombscargle_grid(x, y, w_lo: float, w_hi: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The periodogram on ``block_grid(w_lo, w_hi, n)``: (frequencies, power)."""
    w, starts, steps = block_grid(w_lo, w_hi, n)
    x = np.ascontiguousarray(x, dtype=float)
    y = np.ascontiguousarray(y, dtype=float)
    yy = float(y @ y)
    if yy <= 0:
        return w, np.zeros(len(w))
    return w, _blocks(x, y, starts, steps, BLOCK) * (2.0 / yy)


@njit(cache=True)
def _blocks(x, y, starts, steps, m):
    """The un-normalised power on block_grid's frequencies: per sample and block, the cosine and sine of the
    block's first frequency and of its step, then one rotation per frequency."""
    n, nw = x.size, starts.size * m
    s2, c2, yc0, ys0 = np.zeros(nw), np.zeros(nw), np.zeros(nw), np.zeros(nw)
    for j in range(n):
        xj, yj = x[j], y[j]
        for b in range(starts.size):
            a, d = starts[b] * xj, steps[b] * xj
            c, s = math.cos(a), math.sin(a)
            cd, sd = math.cos(d), math.sin(d)
            base = b * m
            for k in range(m):
                i = base + k
                s2[i] += s * c
                c2[i] += c * c - s * s
                yc0[i] += yj * c
                ys0[i] += yj * s
                c, s = c * cd - s * sd, s * cd + c * sd
    out = np.empty(nw)
    for i in range(nw):
        sc = 2.0 * s2[i]
        wt = 0.5 * math.atan2(sc, c2[i])
        ct, st = math.cos(wt), math.sin(wt)
        yc, ys = yc0[i] * ct + ys0[i] * st, ys0[i] * ct - yc0[i] * st
        ccs = 0.5 * (n + (ct * ct - st * st) * c2[i] + 2 * st * ct * sc)
        sss = n - ccs
        out[i] = 0.5 * (yc * yc / ccs + ys * ys / sss)
    return out
