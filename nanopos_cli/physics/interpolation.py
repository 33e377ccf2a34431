"""Interpolation the layers share.

Reading a stepped trajectory between its steps: the plant integrates each step exactly and
knows position and velocity at the step's ends; a cubic Hermite through both ends gives the
positions in between (on the paper stage's spring-back, period 3.8 s, a 0.2 s step's error is
1e-3 nm).  Piecewise-linear hat functions: the basis of the attribution and the breakaway
fit's drift.  Natural cubic splines through knot values: the maps of the data-driven effects
(friction and force along the travel, friction against time), as the simulator runs them and
as ``diagnose`` fits them (a spline is linear in its knot values, so the fit is least squares
in the same numbers the profile stores)."""

from __future__ import annotations

import bisect
from functools import lru_cache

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


@lru_cache(maxsize=64)
def _second_derivative_map(knots: tuple) -> np.ndarray:
    """S with M = S y: a natural cubic spline's second derivatives at its knots from the
    values there (the tridiagonal continuity equations, M = 0 at both ends)."""
    k = len(knots)
    S = np.zeros((k, k))
    if k < 3:
        return S
    h = np.diff(np.asarray(knots, float))
    A = np.zeros((k - 2, k - 2))
    B = np.zeros((k - 2, k))
    for i in range(1, k - 1):
        A[i - 1, i - 1] = (h[i - 1] + h[i]) / 3
        if i > 1:
            A[i - 1, i - 2] = h[i - 1] / 6
        if i < k - 2:
            A[i - 1, i] = h[i] / 6
        B[i - 1, i - 1:i + 2] = (1 / h[i - 1], -1 / h[i - 1] - 1 / h[i], 1 / h[i])
    S[1:-1] = np.linalg.solve(A, B)
    S.setflags(write=False)
    return S


def second_derivatives(knots, values) -> np.ndarray:
    """A natural cubic spline's second derivatives at its knots (0 at both ends)."""
    return _second_derivative_map(tuple(float(v) for v in knots)) @ np.asarray(values, float)


def splines(x: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """The cardinal basis of natural cubic splines on ``knots`` (sorted, >= 2): column j is the
    spline that is 1 at knot j and 0 at the others; constant beyond the ends."""
    knots = np.asarray(knots, float)
    x = np.clip(np.asarray(x, float), knots[0], knots[-1])
    H = hats(x, knots)
    if len(knots) < 3:
        return H
    j = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    h = knots[j + 1] - knots[j]
    t = (x - knots[j]) / h
    # each row's two curvature terms times the rows of S (M = S y) at its interval's ends
    S = _second_derivative_map(tuple(float(v) for v in knots))
    H += (h * h / 6 * ((1 - t) ** 3 - (1 - t)))[:, None] * S[j]
    H += (h * h / 6 * (t ** 3 - t))[:, None] * S[j + 1]
    return H


class Spline:
    """A natural cubic spline through (knots, values), evaluated one point at a time (the
    simulator's reference plant and the controller); constant beyond the ends."""

    def __init__(self, knots, values):
        self.x = tuple(float(v) for v in knots)
        self.y = tuple(float(v) for v in values)
        self.m = tuple(float(v) for v in second_derivatives(self.x, self.y))

    def __call__(self, u: float) -> float:
        xs, ys = self.x, self.y
        if u <= xs[0]:
            return ys[0]
        if u >= xs[-1]:
            return ys[-1]
        j = bisect.bisect_right(xs, u) - 1
        h = xs[j + 1] - xs[j]
        t = (u - xs[j]) / h
        r = 1.0 - t
        return (r * ys[j] + t * ys[j + 1]
                + h * h / 6 * ((r * r * r - r) * self.m[j] + (t * t * t - t) * self.m[j + 1]))

    def minimum(self, per_interval: int = 64) -> float:
        """A lower bound over the knots' span: the least of 64 points per interval, less what
        a cubic can dip between them ((h/64)^2 max |s''| / 8; s'' is linear between the
        knots, so its largest magnitude is at one)."""
        u = np.concatenate([np.linspace(a, b, per_interval, endpoint=False)
                            for a, b in zip(self.x[:-1], self.x[1:])] + [[self.x[-1]]])
        lowest = min(self(float(w)) for w in u)
        h = max(b - a for a, b in zip(self.x[:-1], self.x[1:]))
        return float(lowest) - (h / per_interval) ** 2 * max(abs(m) for m in self.m) / 8
