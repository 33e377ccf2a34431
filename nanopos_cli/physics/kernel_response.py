"""The plant's compound operations compiled (numba), on the step of kernel.py: the fine capture
(positions read between steps) and the rest model's pulse response (``Plant.pulse_response``
in one call: in Python the coast to the stop would be a loop of single steps, 40 of them after
a 0.2 s pulse on the paper stage)."""

from __future__ import annotations

import math

from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import advance, step


@njit(cache=True, refcounts=False)
def capture(S, z, P, k, d, d_in, W, FR, PH, KN, force, times, true, done, deadline, lo, hi):
    """The simulator's fine capture (backends/sim.py ``_capture``): plant steps at constant
    force until the last capture time, each capture read from its step's cubic Hermite (as
    physics/interpolation.hermite).  Returns (captures done, status): status 0 done, 1 the
    deadline came first, 2 a step left the travel [lo, hi] (its captures are not filled)."""
    n = times.size
    while done < n:
        if S.t >= deadline:
            return done, 1
        t0, x0, v0 = S.t, S.xs, S.v
        step(S, z, P, k, d, d_in, W, FR, PH, KN, force, times[n - 1] - S.t, 0.0)
        t1, x1, v1 = S.t, S.xs, S.v
        if x1 < lo or x1 > hi:
            return done, 2
        j = done
        while j < n and times[j] <= t1 + 1e-12:
            j += 1
        h = t1 - t0
        for m in range(done, j):
            s = (times[m] - t0) / h if h > 0 else 1.0
            s = min(max(s, 0.0), 1.0)
            s2, s3 = s * s, s * s * s
            true[m] = ((2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * h * v0
                       + (3 * s2 - 2 * s3) * x1 + (s3 - s2) * h * v1)
        done = j
        if times[n - 1] - S.t <= 1e-12:
            break
    return done, 0


@njit(cache=True, refcounts=False)
def pulse_response(S, z, P, k, d, d_in, W, FR, PH, KN, force, width, tau, times, xs,
                   rest_after):
    """Plant.pulse_response; fills ``xs`` (the size of ``tau``; ``times``, as large, holds
    the capture times) and returns (the pulse's end, the stop, the rest position)."""
    advance(S, z, P, k, d, d_in, W, FR, PH, KN, force, width)
    t_end = S.t
    limit = t_end + 100 * max(width, 1e-3) + 10.0
    while S.mode != 0 and S.t < limit:
        step(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, limit - S.t, 0.0)
    t_stop = S.t
    for j in range(tau.size):
        xs[j] = S.xs
        times[j] = t_stop + tau[j]
    if tau.size > 1:
        capture(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, times, xs, 0, math.inf, -math.inf,
                math.inf)
    advance(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, rest_after - (S.t - t_stop))
    return t_end, t_stop, S.xs
