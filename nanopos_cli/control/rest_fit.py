"""The rest fit of control/rest.py: x = x_rest + D y(tau) by least squares over the readings,
its standard error and its misfit check; and the sequential decision on its numbers."""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.physics.jit import njit

# decide's answers as codes (rest.decide names them)
READ_ON, STOP, PULSE = 0, 1, 2


def fit(shape_tau: np.ndarray, shape: np.ndarray, tau: np.ndarray, x: np.ndarray,
        reading_sd: float, k_sigma: float) -> tuple[float, float, float, int, bool]:
    """The fit over readings x at tau (s after the model's stop, increasing): (the rest
    position, the fit's position at the last reading, the standard error, the readings,
    consistent); readings 0 (and the rest NaN) with fewer than 4.  Without a shape (or where
    y does not vary over the readings) the mean.  See ``fit_y``."""
    y = np.interp(tau, shape_tau, shape, left=1.0, right=0.0) if shape.size else tau[:0]
    return fit_y(shape.size > 0, y, np.ascontiguousarray(x, dtype=float), reading_sd,
                 k_sigma)


@njit(cache=True)
def fit_y(shaped, y, x, reading_sd, k_sigma):
    """``fit`` with the shape's y at the readings given (``shaped`` False: no shape, the mean;
    compiled: the watch fits after every 0.1 s of readings, a third of a simulated run's time
    in numpy).

    By the centred normal equations: D = S_xy / S_yy, x_rest = mean(x) - D mean(y), and the
    variance factor of x_rest 1 / n + mean(y)^2 / S_yy.  The standard error is the residual's,
    never below the sensor's own spread ``reading_sd``.  Consistent: the residual no larger
    than 1.5 times the sensor's spread, and no trend left in the latest third (the mean
    residual there within ``k_sigma`` of its standard error): no motion the model lacks."""
    n = x.size
    if n < 4:
        return math.nan, math.nan, math.nan, 0, False
    xm = 0.0
    for i in range(n):
        xm += x[i]
    xm /= n
    flat = True
    ym = 0.0
    if shaped:
        lo, hi = y[0], y[0]
        for i in range(n):
            ym += y[i]
            lo, hi = min(lo, y[i]), max(hi, y[i])
        ym /= n
        flat = hi - lo < 1e-9
    slope, rest = 0.0, xm
    var00, params = 1.0 / n, 1
    if not flat:
        syy, sxy = 0.0, 0.0
        for i in range(n):
            dy = y[i] - ym
            syy += dy * dy
            sxy += dy * (x[i] - xm)
        slope = sxy / syy
        rest = xm - slope * ym
        var00, params = 1.0 / n + ym * ym / syy, 2
    m = max(4, n // 3)
    ss, tail = 0.0, 0.0
    for i in range(n):
        r = x[i] - rest - (slope * y[i] if not flat else 0.0)
        ss += r * r
        if i >= n - m:
            tail += r
    now = rest + slope * y[n - 1] if not flat else rest
    rms = math.sqrt(ss / max(1, n - params))
    floor = max(reading_sd, 1e-15)
    sd = max(rms, floor)
    trend_ok = abs(tail / m) <= k_sigma * sd / math.sqrt(m)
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
