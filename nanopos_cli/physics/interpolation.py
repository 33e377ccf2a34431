"""Reading a stepped trajectory between its steps: the plant integrates each step exactly and
knows position and velocity at the step's ends; a cubic Hermite through both ends gives the
positions in between (on the paper stage's spring-back, period 3.8 s, a 0.2 s step's error is
1e-3 nm)."""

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
