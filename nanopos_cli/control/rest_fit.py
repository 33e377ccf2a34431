"""The rest fit of control/rest.py: x = x_rest + D y(tau) by least squares over the readings,
its standard error and its misfit check; and the sequential decision on its numbers."""

from __future__ import annotations

import math

import numpy as np

# decide's answers as codes (rest.decide names them)
READ_ON, STOP, PULSE = 0, 1, 2


def fit(shape_tau: np.ndarray, shape: np.ndarray, tau: np.ndarray, x: np.ndarray,
        reading_sd: float, k_sigma: float) -> tuple[float, float, float, int, bool]:
    """The fit over readings x at tau (s after the model's stop, increasing): (the rest
    position, the fit's position at the last reading, the standard error, the readings,
    consistent); readings 0 (and the rest NaN) with fewer than 4.  Without a shape (or where
    y does not vary over the readings) the mean.

    By the centred normal equations: D = S_xy / S_yy, x_rest = mean(x) - D mean(y), and the
    variance factor of x_rest 1 / n + mean(y)^2 / S_yy.  The standard error is the residual's,
    never below the sensor's own spread ``reading_sd``.  Consistent: the residual no larger
    than 1.5 times the sensor's spread, and no trend left in the latest third (the mean
    residual there within ``k_sigma`` of its standard error): no motion the model lacks."""
    n = x.size
    if n < 4:
        return math.nan, math.nan, math.nan, 0, False
    xm = float(x.mean())
    y = np.interp(tau, shape_tau, shape, left=1.0, right=0.0) if shape.size else None
    if y is None or float(y.max() - y.min()) < 1e-9:
        r = x - xm
        rest = now = xm
        var00, params = 1.0 / n, 1
    else:
        ym = float(y.mean())
        dy = y - ym
        syy = float(dy @ dy)
        slope = float(dy @ (x - xm)) / syy
        rest = xm - slope * ym
        r = x - (rest + slope * y)
        now, var00, params = rest + slope * float(y[-1]), 1.0 / n + ym * ym / syy, 2
    m = max(4, n // 3)
    rms = math.sqrt(float(r @ r) / max(1, n - params))
    floor = max(reading_sd, 1e-15)
    sd = max(rms, floor)
    trend_ok = abs(float(r[n - m:].sum()) / m) <= k_sigma * sd / math.sqrt(m)
    return rest, now, sd * math.sqrt(var00), n, rms <= 1.5 * floor and trend_ok


def decide_code(rest: float, now: float, se: float, consistent: bool, target: float,
                tolerance: float, guard: float, k_sigma: float, plan_precision: float,
                se_at_end: float | None = None) -> int:
    """rest.decide on a fit's numbers: READ_ON, STOP or PULSE (``se_at_end``: see decide)."""
    if not consistent:
        return READ_ON
    margin = k_sigma * se
    e_rest, e_now = abs(target - rest), abs(target - now)
    if e_rest + guard + margin <= tolerance and e_now + guard + margin <= tolerance:
        return STOP
    if margin > plan_precision * e_rest:
        return READ_ON
    if e_rest - margin > tolerance - guard:
        return PULSE
    if se_at_end is not None and e_rest + guard + k_sigma * se_at_end > tolerance:
        return PULSE
    return READ_ON
