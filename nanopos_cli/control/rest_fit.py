"""The rest fit of control/rest.py compiled (numba): x = x_rest + D y(tau) by least squares
over the readings from ``start`` on, its standard error and its misfit check, in one call.

The watch (procedures/rest_watch.py) fits after every 0.1 s of readings, some 20 times per
positioning run on the paper stage; in numpy each fit is about fifteen array operations of
a few microseconds each.  The arithmetic is rest.py's, in loops: sums may round in a
different order from numpy's pairwise ones (1e-16 of a value).
"""

from __future__ import annotations

import math

from nanopos_cli.physics.jit import njit


@njit(cache=True, refcounts=False)
def _interp(xq, xp, fp, out):
    """np.interp(xq, xp, fp, left=1.0, right=0.0) for increasing xq, into ``out`` (the
    spring-back's shape: 1 before the stop, 0 after the tabulated range)."""
    n, j = xp.size, 0
    for i in range(xq.size):
        x = xq[i]
        if x < xp[0]:
            out[i] = 1.0
        elif x > xp[n - 1]:
            out[i] = 0.0
        elif x == xp[n - 1]:
            out[i] = fp[n - 1]
        else:
            while xp[j + 1] <= x:
                j += 1
            slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
            out[i] = slope * (x - xp[j]) + fp[j]


@njit(cache=True, refcounts=False)
def fit(shape_tau, shape, tau_all, x_all, start, reading_sd, k_sigma, work):
    """rest.fit_rest over tau_all[start:], x_all[start:] (tau increasing; ``work``: two rows
    of at least as many values, the shape's y and the residual): returns (the rest position,
    the fit's position at the last reading, the standard error, the readings, consistent);
    readings 0 (and the rest NaN) with fewer than 4."""
    tau, x = tau_all[start:], x_all[start:]
    n = x.size
    if n < 4:
        return math.nan, math.nan, math.nan, 0, False
    y, resid = work[0, :n], work[1, :n]
    xm = 0.0
    for i in range(n):
        xm += x[i]
    xm /= n
    flat = True
    if shape.size > 0:
        _interp(tau, shape_tau, shape, y)
        lo, hi = y[0], y[0]
        for i in range(n):
            lo, hi = min(lo, y[i]), max(hi, y[i])
        flat = hi - lo < 1e-9
    if flat:
        for i in range(n):
            resid[i] = x[i] - xm
        rest, now, var00, params = xm, xm, 1.0 / n, 1
    else:
        ym = 0.0
        for i in range(n):
            ym += y[i]
        ym /= n
        syy, sxy = 0.0, 0.0
        for i in range(n):
            dy = y[i] - ym
            syy += dy * dy
            sxy += dy * (x[i] - xm)
        slope = sxy / syy
        rest = xm - slope * ym
        for i in range(n):
            resid[i] = x[i] - (rest + slope * y[i])
        now, var00, params = rest + slope * y[n - 1], 1.0 / n + ym * ym / syy, 2
    ss = 0.0
    for i in range(n):
        ss += resid[i] * resid[i]
    rms = math.sqrt(ss / max(1, n - params))
    floor = max(reading_sd, 1e-15)
    sd = max(rms, floor)
    # the misfit check: no trend left in the latest third
    m = max(4, n // 3)
    tail = 0.0
    for i in range(n - m, n):
        tail += resid[i]
    trend_ok = abs(tail / m) <= k_sigma * sd / math.sqrt(m)
    return rest, now, sd * math.sqrt(var00), n, rms <= 1.5 * floor and trend_ok
