"""The adaptive law's parameter adaptation step (control/adaptive.py) compiled (numba), with
numpy's arithmetic made explicit.

The law was written with numpy's 2-vector products.  Measured on 20 000 random cases on this
machine (numpy 2.4 with OpenBLAS 0.3.31, its Haswell kernels), ``a @ b`` of two 2-vectors is
``fma(a1, b1, a0 b0)``: one fused multiply-add, a single rounding; the 2x2 product ``P @ phi``
(phi0 = 1) and the elementwise operations round each product.  So this step uses ``fma``
where numpy's dot did and plain products elsewhere: the positioning tables measured with the
numpy law stay bit for bit (tests/test_controller.py checks the step against exact rational
arithmetic), and the law no longer depends on which BLAS kernel a machine picks.  ``fma`` is
LLVM's intrinsic: fused and correctly rounded on every CPU (in software where the CPU has no
FMA instruction; physics/exact.py).
"""

from __future__ import annotations

from nanopos_cli.physics.exact import fma
from nanopos_cli.physics.jit import njit


@njit(cache=True, refcounts=False)
def rls_step(th0, th1, p00, p01, p10, p11, phi1, y, lam, cap0, cap1, p_lo, p_hi, floor):
    """One step of recursive least squares with forgetting ``lam`` on theta = [ln b', p],
    regressor phi = [1, phi1], measurement y; then P bounded (where both its variances exceed
    the caps: P = min(P, diag(cap0, cap1))), p clipped to [p_lo, p_hi] with what the clip
    took put into ln b' (the model still passes through the measurement), ln b' at least
    ``floor``.  Returns (theta0, theta1, P00, P01, P10, P11)."""
    eps = y - fma(phi1, th1, th0)                  # y - phi . theta
    q0 = p00 + p01 * phi1                          # P phi
    q1 = p10 + p11 * phi1
    den = lam + fma(phi1, q1, q0)                  # lam + phi . P phi
    g0, g1 = q0 / den, q1 / den
    t0, t1 = th0 + g0 * eps, th1 + g1 * eps
    n00, n01 = (p00 - g0 * q0) / lam, (p01 - g0 * q1) / lam
    n10, n11 = (p10 - g1 * q0) / lam, (p11 - g1 * q1) / lam
    if n00 > cap0 and n11 > cap1:
        n00, n01, n10, n11 = min(n00, cap0), min(n01, 0.0), min(n10, 0.0), min(n11, cap1)
    p_free = t1
    t1 = min(max(t1, p_lo), p_hi)
    t0 += (p_free - t1) * phi1
    return max(t0, floor), t1, n00, n01, n10, n11
