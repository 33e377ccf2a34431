"""Interpolation the layers share.

Reading a stepped trajectory between its steps: the plant integrates each step exactly and
knows position and velocity at the step's ends; a cubic Hermite through both ends gives the
positions in between (on the paper stage's spring-back, period 3.8 s, a 0.2 s step's error is
1e-3 nm).  Piecewise-linear hat functions: the basis of the data-driven effects, the
attribution and the breakaway fit's drift."""

from __future__ import annotations

import numpy as np


def hermite(tk, xk, vk, t) -> np.ndarray:
    """Positions at times t from knots (times tk, increasing; positions xk; velocities vk),
    a cubic Hermite per interval (the end values beyond the knots)."""
    tk, xk, vk = (np.asarray(a, float) for a in (tk, xk, vk))
    t = np.asarray(t, float)
    if tk.size == 1:
        return np.full(t.shape, xk[0])
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    h = tk[i + 1] - tk[i]
    s = np.clip(np.where(h > 0, (t - tk[i]) / np.where(h > 0, h, 1.0), 1.0), 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * xk[i] + (s3 - 2 * s2 + s) * h * vk[i]
            + (3 * s2 - 2 * s3) * xk[i + 1] + (s3 - s2) * h * vk[i + 1])


def hats(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Piecewise-linear hat functions on ``knots`` (sorted): a smooth-enough basis whose
    columns are local, so a function along the travel is fitted where the data are."""
    x = np.clip(np.asarray(x, float), knots[0], knots[-1])
    out = np.zeros((len(x), len(knots)))
    j = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    lo, hi = knots[j], knots[j + 1]
    w = np.where(hi > lo, (x - lo) / np.where(hi > lo, hi - lo, 1.0), 0.0)
    rows = np.arange(len(x))
    out[rows, j] = 1 - w
    out[rows, j + 1] += w
    return out
