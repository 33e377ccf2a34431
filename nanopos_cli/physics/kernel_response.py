"""The rest model's pulse response compiled (numba): ``Plant.pulse_response`` of
physics/plant.py in one call, the steps of kernel.py (the same steps in the same order, so the
same numbers; tests/test_kernel.py checks it).  In Python the coast to the stop is a loop of
single steps, each a call into the kernel: 40 of them after a 0.2 s pulse on the paper stage."""

from __future__ import annotations

import math

from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import S_MODE, S_T, S_XS, advance, capture, step


@njit(cache=True, refcounts=False)
def pulse_response(S, z, P, k, d, d_in, W, FR, PH, KN, force, width, tau, times, xs,
                   rest_after):
    """Plant.pulse_response; fills ``xs`` (the size of ``tau``; ``times``, as large, holds
    the capture times) and returns (the pulse's end, the stop, the rest position)."""
    advance(S, z, P, k, d, d_in, W, FR, PH, KN, force, width)
    t_end = S[S_T]
    limit = t_end + 100 * max(width, 1e-3) + 10.0
    while S[S_MODE] != 0 and S[S_T] < limit:
        step(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, limit - S[S_T], 0.0)
    t_stop = S[S_T]
    for j in range(tau.size):
        xs[j] = S[S_XS]
        times[j] = t_stop + tau[j]
    if tau.size > 1:
        capture(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, times, xs, 0, math.inf, -math.inf,
                math.inf)
    advance(S, z, P, k, d, d_in, W, FR, PH, KN, 0.0, rest_after - (S[S_T] - t_stop))
    return t_end, t_stop, S[S_XS]
