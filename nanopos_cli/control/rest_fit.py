"""The rest fit of control/rest.py compiled (numba): x = x_rest + D y(tau) by least squares
over the readings from ``start`` on, its standard error and its misfit check, in one call.

The watch (procedures/rest_watch.py) fits after every 0.1 s of readings, some 20 times per
positioning run on the paper stage; in numpy each fit is about fifteen array operations of
a few microseconds each.  The arithmetic is rest.py's, in loops: sums may round in a
different order from numpy's pairwise ones (1e-16 of a value).
"""

from __future__ import annotations

import math

from nanopos_cli.physics.exact import pow_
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
    of at least as many values; the first gets the shape's y): returns (the rest position,
    the fit's position at the last reading, the standard error, the readings, consistent);
    readings 0 (and the rest NaN) with fewer than 4."""
    n = x_all.size - start
    if n >= 4 and shape.size > 0:
        _interp(tau_all[start:], shape_tau, shape, work[0, :n])
    return fit_y(shape.size > 0, work[0, :n], x_all[start:], reading_sd, k_sigma)


@njit(cache=True, refcounts=False)
def fit_y(shaped, y, x, reading_sd, k_sigma):
    """``fit`` with the shape's y at the readings given (``shaped`` False: no shape, the
    mean).  Each sum adds in reading order."""
    n = x.size
    if n < 4:
        return math.nan, math.nan, math.nan, 0, False
    y0 = y[0] if shaped else 0.0
    sx, sy, lo, hi = _sums(shaped, y, x, 0, n, 0.0, 0.0, y0, y0)
    return _fit_from_sums(shaped, y, x, sx, sy, lo, hi, reading_sd, k_sigma)


# the look's first-pass sums kept between looks: of x, of y, y's least and largest, the
# readings summed, the reading they start from
ACC_SX, ACC_SY, ACC_LO, ACC_HI, ACC_N, ACC_START = range(6)
ACC_SIZE = 6


@njit(cache=True, refcounts=False, inline="always")
def _sums(shaped, y, x, start, end, sx, sy, lo, hi):
    """The sums of x and y and y's range, continued over readings [start, end) from those
    of the readings before: in reading order."""
    for i in range(start, end):
        sx += x[i]
    if shaped:
        for i in range(start, end):
            sy += y[i]
            lo, hi = min(lo, y[i]), max(hi, y[i])
    return sx, sy, lo, hi


@njit(cache=True, refcounts=False)
def _fit_from_sums(shaped, y, x, sx, sy, lo, hi, reading_sd, k_sigma):
    """The fit's second and third passes from the first's sums (``_sums`` over all n)."""
    n = x.size
    xm = sx / n
    flat = True
    ym = 0.0
    if shaped:
        flat = hi - lo < 1e-9
        ym = sy / n
    ss = 0.0
    # the misfit check's trend: the residuals' sum over the latest third (from n - m on)
    m = max(4, n // 3)
    tail = 0.0
    if flat:
        for i in range(n - m):
            r = x[i] - xm
            ss += r * r
        for i in range(n - m, n):
            r = x[i] - xm
            ss += r * r
            tail += r
        rest, now, var00, params = xm, xm, 1.0 / n, 1
    else:
        syy, sxy = 0.0, 0.0
        for i in range(n):
            dy = y[i] - ym
            syy += dy * dy
            sxy += dy * (x[i] - xm)
        slope = sxy / syy
        rest = xm - slope * ym
        for i in range(n - m):
            r = x[i] - (rest + slope * y[i])
            ss += r * r
        for i in range(n - m, n):
            r = x[i] - (rest + slope * y[i])
            ss += r * r
            tail += r
        now, var00, params = rest + slope * y[n - 1], 1.0 / n + ym * ym / syy, 2
    rms = math.sqrt(ss / max(1, n - params))
    floor = max(reading_sd, 1e-15)
    sd = max(rms, floor)
    trend_ok = abs(tail / m) <= k_sigma * sd / math.sqrt(m)
    return rest, now, sd * math.sqrt(var00), n, rms <= 1.5 * floor and trend_ok


# decide's answers as codes (rest.decide names them)
READ_ON, STOP, PULSE = 0, 1, 2


@njit(cache=True, refcounts=False)
def decide_code(fitted, rest, now, se, consistent, target, tolerance, guard, k_sigma,
                plan_precision, patient, se_at_end):
    """rest.decide on a fit's numbers (``fitted`` False: no fit yet; ``patient`` False: no
    se_at_end): READ_ON, STOP or PULSE."""
    if not fitted or not consistent:
        return READ_ON
    margin = k_sigma * se
    e_rest = abs(target - rest)
    e_now = abs(target - now)
    if e_rest + guard + margin <= tolerance and e_now + guard + margin <= tolerance:
        return STOP
    if margin > plan_precision * e_rest:
        return READ_ON
    if e_rest - margin > tolerance - guard:
        return PULSE
    if patient and e_rest + guard + k_sigma * se_at_end > tolerance:
        return PULSE
    return READ_ON


@njit(cache=True, refcounts=False)
def look(shape_tau, shape, t, x, n, ny, skip, reading_sd, k_sigma, work, acc, elapsed,
         patience, max_s, target, tolerance, guard, plan_precision):
    """One look of the watch (procedures/rest_watch.py) at its first n readings (t from the
    model's stop): the fit from the first reading at ``skip`` or later, the skip doubled
    while the fit is not consistent with the sensor (the stage may coast longer than the
    model), and the decision; after ``patience`` seconds from the pulse's end, with the
    standard error the readings would reach by ``max_s``.  work[0] holds the shape's y at the
    readings, the first ``ny`` of them computed before (each once); ``acc`` (ACC_*) the first
    pass's sums from the last look, continued where the fit starts at the same reading (the
    same sums in the same order; zeros: none kept).
    Returns (the decision code, the rest, now, the standard error, the readings fitted (0: no
    fit), consistent, the skip, ny)."""
    if shape.size > 0 and n > ny:
        _interp(t[ny:n], shape_tau, shape, work[0, ny:n])
    lo, hi = 0, n                        # np.searchsorted(t[:n], skip, side="left")
    while lo < hi:
        mid = (lo + hi) // 2
        if t[mid] < skip:
            lo = mid + 1
        else:
            hi = mid
    m, rest, now, se, consistent = 0, math.nan, math.nan, math.nan, False
    if n - lo >= 4:
        shaped = shape.size > 0
        y, xs = work[0, lo:n], x[lo:n]
        if acc[ACC_START] != lo or acc[ACC_N] == 0:      # a new start: the sums from it
            y0 = y[0] if shaped else 0.0
            acc[ACC_SX], acc[ACC_SY], acc[ACC_LO], acc[ACC_HI] = 0.0, 0.0, y0, y0
            acc[ACC_N], acc[ACC_START] = 0, lo
        (acc[ACC_SX], acc[ACC_SY], acc[ACC_LO], acc[ACC_HI]) = _sums(
            shaped, y, xs, int(acc[ACC_N]), n - lo, acc[ACC_SX], acc[ACC_SY], acc[ACC_LO],
            acc[ACC_HI])
        acc[ACC_N] = n - lo
        rest, now, se, m, consistent = _fit_from_sums(shaped, y, xs, acc[ACC_SX], acc[ACC_SY],
                                                      acc[ACC_LO], acc[ACC_HI], reading_sd,
                                                      k_sigma)
    if m > 0 and not consistent and t[n - 1] > 2 * skip:
        skip *= 2
    patient = m > 0 and elapsed >= patience
    se_end = se * pow_(elapsed / max_s, 0.5) if patient else 0.0    # libm: as Python
    d = decide_code(m > 0, rest, now, se, consistent, target, tolerance, guard, k_sigma,
                    plan_precision, patient, se_end)
    return d, rest, now, se, m, consistent, skip, n
