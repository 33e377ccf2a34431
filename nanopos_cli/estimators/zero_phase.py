"""The zero-phase filter of many columns at once, compiled (numba): scipy's filtfilt
(``padtype="odd"``, ``method="pad"``) done with the same arithmetic, in the same order, so the
numbers are scipy's; and island by island where a column is zero over long stretches
(``inverse_dynamics.zero_phase_filter_islands``, the reference, explains why).

A diagnosis filters a few thousand columns of 100 000 samples: a spline's hats, a periodic
candidate's cosines at each trial period.  In scipy each is several Python calls and copies
(the odd extension, the initial state, two ``lfilter`` passes, the reversals, the search for
islands); here it is one pass of compiled code per column.
"""

from __future__ import annotations

import functools

import numpy as np

from nanopos_cli.physics.jit import njit


@functools.lru_cache(maxsize=16)
def _coefficients(b: tuple, a: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """b and a of equal length, normalised to a[0] = 1 (as lfilter does), and filtfilt's
    initial state for a unit step (lfilter_zi)."""
    bb, aa = np.asarray(b, float), np.asarray(a, float)
    n = max(len(bb), len(aa))
    bb = np.concatenate([bb, np.zeros(n - len(bb))])
    aa = np.concatenate([aa, np.zeros(n - len(aa))])
    from scipy import signal
    zi = signal.lfilter_zi(bb, aa)
    return bb / aa[0], aa / aa[0], np.asarray(zi, float)


def filter_columns(b, a, X: np.ndarray, tail: int) -> np.ndarray:
    """Each column of X (n x k) zero-phase filtered: ``zero_phase_filter_islands`` column by
    column (``tail``: the samples a response needs to decay by 1e-200, 0 to filter whole)."""
    bn, an, zi = _coefficients(tuple(float(v) for v in np.atleast_1d(b)),
                               tuple(float(v) for v in np.atleast_1d(a)))
    X = np.asfortranarray(X, dtype=float)
    out = np.zeros(X.shape, order="F")
    _columns(bn, an, zi, X, out, int(tail), 3 * (len(bn) - 1))
    return out


def _lfilter(b, a, x, z, y):
    """y = lfilter(b, a, x, zi=z) (direct form II transposed, scipy's loop); z is consumed."""
    m = b.size
    for k in range(x.size):
        xn = x[k]
        yn = z[0] + b[0] * xn
        for j in range(m - 2):
            z[j] = z[j + 1] + xn * b[j + 1] - yn * a[j + 1]
        z[m - 2] = xn * b[m - 1] - yn * a[m - 1]
        y[k] = yn


def _filtfilt(b, a, zi, x, pad, out):
    """out += filtfilt(b, a, x, padtype="odd", padlen=pad): the odd extension, forward from
    zi * ext[0], backward from zi * y[-1]."""
    n = x.size
    m = n + 2 * pad
    ext = np.empty(m)
    for i in range(pad):
        ext[i] = 2.0 * x[0] - x[pad - i]
        ext[n + pad + i] = 2.0 * x[n - 1] - x[n - 2 - i]
    for i in range(n):
        ext[pad + i] = x[i]
    y = np.empty(m)
    z = np.empty(zi.size)
    for j in range(zi.size):          # loops, not array expressions: 4 times faster to compile
        z[j] = zi[j] * ext[0]
    _lfilter(b, a, ext, z, y)
    for i in range(m):                # the reversed forward pass, into ext
        ext[i] = y[m - 1 - i]
    for j in range(zi.size):
        z[j] = zi[j] * ext[0]
    _lfilter(b, a, ext, z, y)
    for i in range(n):
        out[i] += y[n + pad - 1 - i]


def _column(b, a, zi, x, out, tail, pad):
    n = x.size
    if tail == 0:
        _filtfilt(b, a, zi, x, pad, out)
        return
    nz = np.flatnonzero(x)
    if nz.size == 0:
        return
    # islands: non-zero samples closer than 2 tail belong together
    starts = [nz[0]]
    ends = []
    for i in range(1, nz.size):
        if nz[i] - nz[i - 1] > 2 * tail:
            ends.append(nz[i - 1] + 1)
            starts.append(nz[i])
    ends.append(nz[-1] + 1)
    covered = 0
    for i in range(len(starts)):
        covered += min(ends[i] + tail, n) - max(starts[i] - tail, 0)
    if covered > 0.8 * n:
        _filtfilt(b, a, zi, x, pad, out)
        return
    for i in range(len(starts)):
        wa, wb = max(starts[i] - tail, 0), min(ends[i] + tail, n)
        _filtfilt(b, a, zi, x[wa:wb], pad, out[wa:wb])


def _columns_py(b, a, zi, X, out, tail, pad):
    for j in range(X.shape[1]):
        _column(b, a, zi, X[:, j], out[:, j], tail, pad)


_lfilter = njit(cache=True)(_lfilter)
_filtfilt = njit(cache=True)(_filtfilt)
_column = njit(cache=True)(_column)
_columns = njit(cache=True)(_columns_py)


def compile_kernels() -> None:
    """Compile (or load) the filter's kernels on small data with given coefficients (no scipy:
    the package's build runs it, procedures/kernels.py)."""
    b, a, zi = np.array([0.2, 0.2]), np.array([1.0, -0.6]), np.array([0.8])
    X = np.asfortranarray(np.outer(np.sin(np.arange(64.0)), np.ones(3)))
    _columns(b, a, zi, X, np.zeros(X.shape, order="F"), 5, 6)
