"""The plant's step compiled (numba): the same arithmetic as physics/plant.py, every effect but
backlash.

``Plant`` in plant.py is the reference: readable, every effect.  This module repeats its
``step`` with the state in flat arrays, without reference counts (jit.njit), small helpers
inlined (numba cannot inline across its compiled functions): a paper-stage slip step costs
0.35 us (1.4 us with the counts, not inlined), a stick step 0.05 us (0.4), instead of 30.
tests/test_kernel.py requires the reference's trajectory (to rounding, 1e-15 of a value: the
compiled code may order a sum differently from numpy's BLAS).  fast_plant.py wraps the state.

State ``S`` (float64): see the S_* indices.  Parameters ``P``: the P_* indices.  The friction
scatter's four smooth functions (physics/variability.py) are the rows of W, FR, PH (weights,
angular frequencies, phases); their caches live in S, as Variability keeps them.  The
undeclared effects' numbers are in P (P_PP .. P_FORCE_N), their knot tables in KN.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from nanopos_cli.physics.jit import njit

# state
S_T, S_X, S_XS, S_V, S_MODE, S_DIR, S_LAST_DIR, S_LAST_STOP, S_BREAKAWAYS = range(9)
S_XE_LAST, S_PLASTIC, S_EXCURSION, S_EXC_SIGN, S_XREF = range(9, 14)
S_MACRO_OK, S_MACRO_X, S_MACRO_T, S_MACRO_V = range(14, 18)
S_MICRO_OK, S_MICRO_X, S_MICRO_T, S_MICRO_V = range(18, 22)
S_V_LAST = 22          # the velocity at the start of the last step (the motor reads it)
S_SIZE = 23
# parameters
P_M, P_C, P_STATIC, P_COULOMB, P_VS, P_VS_EXP, P_HAS_PS, P_CS = range(8)
P_LAMBDA, P_N, P_ALPHA, P_MACRO_A, P_MICRO_A, P_SLIP_TRAVEL = range(8, 14)
P_STICK_DT, P_SLIP_DT, P_QUIET, P_SMOOTH, P_STATIC_MIN, P_KSUM = range(14, 20)
# the undeclared effects (physics/effects.py): a flag, then the effect's numbers
P_PP, P_PP_A, P_PP_PERIOD, P_PP_PHASE = range(20, 24)
P_COG, P_COG_A, P_COG_PERIOD, P_COG_PHASE = range(24, 28)
P_SPRING, P_SPRING_K, P_SPRING_X0 = range(28, 31)
P_RISE, P_RISE_EXTRA, P_RISE_V = range(31, 34)
P_DWELL, P_DWELL_EXTRA, P_DWELL_TAU, P_DWELL_LOG, P_DWELL_REV = range(34, 39)
P_FMAP, P_FMAP_N, P_FDRIFT, P_FDRIFT_N, P_FORCE, P_FORCE_N = range(39, 45)
P_SIZE = 45
# the knot table KN, three rows per map (knots, values, the spline's second derivatives):
# friction map, friction drift, force map; row lengths in P_*_N

VAR_DX, VAR_DT = 0.5e-6, 0.05     # Variability.DX, .DT


@njit(cache=True, refcounts=False)
def _smooth(W, FR, PH, row, u):
    s = 0.0
    for j in range(W.shape[1]):
        s += W[row, j] * math.cos(FR[row, j] * u + PH[row, j])
    return s


@njit(cache=True, inline="always", refcounts=False)
def _scatter(S, a, slot, W, FR, PH, row, x, t):
    """1 + a (0.7 p(x) + 0.3 q(t)) with p, q the rows ``row`` and ``row + 1``, cached in S
    from ``slot`` on (valid, x, t, value) as Variability caches it: reused while x moved
    less than VAR_DX and t less than VAR_DT since it was computed."""
    if a == 0:
        return 1.0
    if S[slot] != 0 and abs(x - S[slot + 1]) < VAR_DX and abs(t - S[slot + 2]) < VAR_DT:
        return S[slot + 3]
    v = 1.0 + a * (0.7 * _smooth(W, FR, PH, row, x) + 0.3 * _smooth(W, FR, PH, row + 1, t))
    S[slot], S[slot + 1], S[slot + 2], S[slot + 3] = 1.0, x, t, v
    return v


@njit(cache=True, inline="always", refcounts=False)
def macro_factor(S, P, W, FR, PH, KN, x, t):
    """Variability.macro (with its cache); no undeclared effects here."""
    return _scatter(S, P[P_MACRO_A], S_MACRO_OK, W, FR, PH, 0, x, t)


@njit(cache=True, inline="always", refcounts=False)
def micro_factor(S, P, W, FR, PH, KN, x, t):
    """Variability.micro, with its cache."""
    return _scatter(S, P[P_MICRO_A], S_MICRO_OK, W, FR, PH, 2, x, t)


@njit(cache=True, refcounts=False)
def _spline(KN, row, count, x):
    """interpolation.Spline on the knots KN[row, :count], values KN[row + 1] and second
    derivatives KN[row + 2] (a natural cubic spline, constant beyond the ends)."""
    n = int(count)
    if x <= KN[row, 0]:
        return KN[row + 1, 0]
    if x >= KN[row, n - 1]:
        return KN[row + 1, n - 1]
    j = np.searchsorted(KN[row, :n], x, side="right") - 1
    h = KN[row, j + 1] - KN[row, j]
    t = (x - KN[row, j]) / h
    r = 1.0 - t
    m0, m1 = KN[row + 2, j], KN[row + 2, j + 1]
    return (r * KN[row + 1, j] + t * KN[row + 1, j + 1]
            + h * h / 6 * ((r * r * r - r) * m0 + (t * t * t - t) * m1))


@njit(cache=True, inline="always", refcounts=False)
def friction_factor(S, P, W, FR, PH, KN, x, t):
    """Plant.friction_factor: the scatter times the position-periodic friction, the friction
    map along the travel and the friction drift in time."""
    f = macro_factor(S, P, W, FR, PH, KN, x, t)
    if P[P_PP] != 0:
        f *= 1.0 + P[P_PP_A] * math.cos(2 * math.pi * x / P[P_PP_PERIOD] + P[P_PP_PHASE])
    if P[P_FMAP] != 0:
        f *= _spline(KN, 0, P[P_FMAP_N], x)
    if P[P_FDRIFT] != 0:
        f *= _spline(KN, 3, P[P_FDRIFT_N], t)
    return f


@njit(cache=True, inline="always", refcounts=False)
def _external_force(P, KN, x):
    """Plant.external_force: cogging, the preload spring and the force map."""
    f = 0.0
    if P[P_COG] != 0:
        f += -P[P_COG_A] * math.sin(2 * math.pi * x / P[P_COG_PERIOD] + P[P_COG_PHASE])
    if P[P_SPRING] != 0:
        f += -P[P_SPRING_K] * (x - P[P_SPRING_X0])
    if P[P_FORCE] != 0:
        f += _spline(KN, 6, P[P_FORCE_N], x)
    return f


@njit(cache=True, refcounts=False)
def _static_friction(S, P, W, FR, PH, KN, direction):
    """Plant.static_friction: what holds the stage against a drive in ``direction``."""
    f = P[P_STATIC] * friction_factor(S, P, W, FR, PH, KN, S[S_X], S[S_T])
    if P[P_RISE] != 0:
        f += P[P_RISE_EXTRA]
    if P[P_DWELL] != 0 and S[S_MODE] == 0:
        dwell = max(S[S_T] - S[S_LAST_STOP], 0.0)
        if P[P_DWELL_LOG] != 0:
            rise = P[P_DWELL_EXTRA] * math.log10(1.0 + dwell / P[P_DWELL_TAU])
        else:
            rise = P[P_DWELL_EXTRA] * dwell / (dwell + P[P_DWELL_TAU])
        f += rise + (P[P_DWELL_REV] if direction * S[S_LAST_DIR] < 0 else 0.0)
    return f


@njit(cache=True, refcounts=False)
def static_friction(S, z, P, k, d, d_in, W, FR, PH, KN, direction):
    """``_static_friction`` with the plant's arrays in kernel_state order."""
    return _static_friction(S, P, W, FR, PH, KN, direction)


@njit(cache=True, refcounts=False)
def _propagate(x0, v0, A, K, c, M, t):
    """plant._propagate: M x'' + c x' + K (x - x0) = A after time t from (x0, v0)."""
    if K <= 1e-9 * (c * c / M + 1.0):
        if c <= 0:
            return x0 + v0 * t + 0.5 * A / M * t * t, v0 + A / M * t
        tau = M / c
        v_inf = A / c
        e = math.exp(-t / tau)
        return x0 + v_inf * t + (v0 - v_inf) * tau * (1 - e), v_inf + (v0 - v_inf) * e
    y0 = -A / K
    disc = c * c - 4 * M * K
    if abs(disc) < 1e-12 * c * c:
        disc = -1e-12 * c * c
    root = cmath.sqrt(complex(disc, 0.0))
    l1, l2 = (-c + root) / (2 * M), (-c - root) / (2 * M)
    a = (v0 - l2 * y0) / (l1 - l2)
    b = y0 - a
    e1, e2 = cmath.exp(l1 * t), cmath.exp(l2 * t)
    y = (a * e1 + b * e2).real
    v = (a * l1 * e1 + b * l2 * e2).real
    return x0 + A / K + y, v


@njit(cache=True, inline="always", refcounts=False)
def _elastic(k, z):
    return np.dot(k, z)


@njit(cache=True, inline="always", refcounts=False)
def _tangent_for(P, k, d_in, z, direction):
    held = 0.0
    for j in range(z.size):
        if (z[j] >= d_in[j]) if direction > 0 else (z[j] <= -d_in[j]):
            held += k[j]
    return P[P_KSUM] - held


@njit(cache=True, refcounts=False)
def _set_position(S, z, d, x):
    xe = x - (S[S_PLASTIC] + S[S_EXCURSION])
    dx = xe - S[S_XE_LAST]
    if dx != 0.0:
        for j in range(z.size):
            zj = z[j] + dx
            if zj > d[j]:
                zj = d[j]
            if zj < -d[j]:
                zj = -d[j]
            z[j] = zj
        S[S_XE_LAST] = xe


@njit(cache=True, refcounts=False)
def _creep(S, P, k, z, dt):
    lam, alpha = P[P_LAMBDA], P[P_ALPHA]
    if lam <= 0 or alpha <= 0:
        return False
    sigma = _elastic(k, z)
    if sigma == 0.0:
        return False
    s = 1.0 if sigma > 0 else -1.0
    if s != S[S_EXC_SIGN]:
        S[S_PLASTIC] += S[S_EXCURSION]
        S[S_EXCURSION] = 0.0
        S[S_EXC_SIGN] = s
    target = lam * abs(sigma) ** P[P_N]
    done = abs(S[S_EXCURSION])
    if target <= done * (1 + 1e-9):
        return False
    step = (target - done) * -math.expm1(-alpha * dt)
    S[S_EXCURSION] += s * step
    return step > 1e-15


@njit(cache=True, refcounts=False)
def _commit(S, P, k, d, z, x1, v1, dt):
    S[S_X], S[S_V] = x1, v1
    S[S_T] += dt
    S[S_XS] = x1
    if P[P_HAS_PS] != 0:
        _set_position(S, z, d, S[S_XS] - S[S_XREF])
        if _creep(S, P, k, z, dt):
            _set_position(S, z, d, S[S_XS] - S[S_XREF])


@njit(cache=True, inline="always", refcounts=False)
def _contact_force(S, P, W, FR, PH, KN, k, z):
    if P[P_HAS_PS] == 0:
        return 0.0
    return micro_factor(S, P, W, FR, PH, KN, S[S_XS], S[S_T]) * _elastic(k, z)


@njit(cache=True, inline="always", refcounts=False)
def _sliding_level(P, v):
    vs = P[P_VS]
    if vs != 0:
        r = abs(v) / vs
        return P[P_COULOMB] + (P[P_STATIC] - P[P_COULOMB]) * math.exp(-r ** P[P_VS_EXP])
    return P[P_COULOMB]


@njit(cache=True, refcounts=False)
def _slip_force(S, P, W, FR, PH, KN, force, x, v, t):
    """The drive, the external forces and the sliding friction against the slip, at (x, v, t)."""
    level = _sliding_level(P, v) * friction_factor(S, P, W, FR, PH, KN, x, t)
    if P[P_RISE] != 0:
        level += P[P_RISE_EXTRA] * math.exp(-(abs(v) / P[P_RISE_V]) ** 2)
    return force + _external_force(P, KN, x) - S[S_DIR] * level


@njit(cache=True, refcounts=False)
def _stop_time(S, A, K, c, M, dt):
    if K <= 1e-9 * (c * c / M + 1.0) and c > 0:
        v_inf = A / c
        if v_inf * S[S_DIR] < 0:
            t0 = (M / c) * math.log((S[S_V] - v_inf) / (-v_inf))
            return min(max(t0, 0.0), dt)
    lo, hi = 0.0, dt
    s = S[S_DIR]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _, vm = _propagate(S[S_X], S[S_V], A, K, c, M, mid)
        if vm * s > 0:
            lo = mid
        else:
            hi = mid
    return hi


@njit(cache=True, refcounts=False)
def step(S, z, P, k, d, d_in, W, FR, PH, KN, force, dt_max, extra_damping):
    """Plant.step (every effect but backlash); returns the time advanced."""
    S[S_V_LAST] = S[S_V]
    M, c = P[P_M], P[P_C] + extra_damping
    drive = force + _external_force(P, KN, S[S_X])
    has_ps = P[P_HAS_PS] != 0
    if S[S_MODE] == 0:
        if abs(drive) > P[P_STATIC_MIN] and abs(drive) > _static_friction(
                S, P, W, FR, PH, KN, drive):
            S[S_MODE], S[S_DIR] = 1.0, math.copysign(1.0, drive)
            S[S_BREAKAWAYS] += 1
        elif (not has_ps) or (abs(S[S_V]) < 1e-10 and abs(
                _contact_force(S, P, W, FR, PH, KN, k, z)) < P[P_QUIET]):
            S[S_V] = 0.0
            S[S_T] += dt_max
            return dt_max
    cs = P[P_CS] if has_ps else 0.0
    Q = _contact_force(S, P, W, FR, PH, KN, k, z)
    micro = micro_factor(S, P, W, FR, PH, KN, S[S_XS], S[S_T]) if has_ps else 0.0
    if S[S_MODE] == 0:
        if Q != 0:
            direction = -math.copysign(1.0, Q)
        else:
            direction = math.copysign(1.0, S[S_V]) if S[S_V] != 0 else 1.0
        K = micro * _tangent_for(P, k, d_in, z, direction) if has_ps else 0.0
        dt = min(dt_max, P[P_STICK_DT])
        x1, v1 = _propagate(S[S_X], S[S_V], -Q, K, c + cs, M, dt)
        _commit(S, P, k, d, z, x1, v1, dt)
        return dt
    s = S[S_DIR]
    x, v, t = S[S_X], S[S_V], S[S_T]
    A = _slip_force(S, P, W, FR, PH, KN, force, x, v, t) - Q
    K = micro * _tangent_for(P, k, d_in, z, s) if has_ps else 0.0
    dt = dt_max
    if P[P_SMOOTH] == 0:
        dt = min(dt, P[P_SLIP_DT])
        if abs(v) > 0:
            dt = min(dt, max(P[P_SLIP_TRAVEL] / abs(v), 2e-4))
        a0 = (A - (c + cs) * v) / M
        A = _slip_force(S, P, W, FR, PH, KN, force, x + 0.5 * dt * v + 0.125 * a0 * dt * dt,
                        v + 0.5 * a0 * dt, t + 0.5 * dt) - Q
    x1, v1 = _propagate(x, v, A, K, c + cs, M, dt)
    if v1 * s <= 0.0:
        t0 = _stop_time(S, A, K, c + cs, M, dt)
        x1, _ = _propagate(x, v, A, K, c + cs, M, t0)
        _commit(S, P, k, d, z, x1, 0.0, t0)
        S[S_V] = 0.0
        drive = force + _external_force(P, KN, S[S_X])
        if abs(drive) <= _static_friction(S, P, W, FR, PH, KN, 0.0):
            S[S_LAST_DIR] = S[S_DIR]
            S[S_MODE], S[S_DIR] = 0.0, 0.0
            S[S_LAST_STOP] = S[S_T]
        else:
            S[S_DIR] = math.copysign(1.0, drive)
        return t0
    _commit(S, P, k, d, z, x1, v1, dt)
    return dt


@njit(cache=True, refcounts=False)
def advance(S, z, P, k, d, d_in, W, FR, PH, KN, force, duration):
    """Plant.advance: exactly ``duration`` at constant force."""
    advance_within(S, z, P, k, d, d_in, W, FR, PH, KN, force, duration, -math.inf, math.inf)


@njit(cache=True, refcounts=False)
def advance_within(S, z, P, k, d, d_in, W, FR, PH, KN, force, duration, lo, hi):
    """Plant.advance_within: stops after the first step that leaves [lo, hi]; True if so."""
    end = S[S_T] + duration
    while end - S[S_T] > 1e-12:
        step(S, z, P, k, d, d_in, W, FR, PH, KN, force, end - S[S_T], 0.0)
        if S[S_XS] < lo or S[S_XS] > hi:
            return True
    return False


@njit(cache=True, refcounts=False)
def capture(S, z, P, k, d, d_in, W, FR, PH, KN, force, times, true, done, deadline, lo, hi):
    """The simulator's fine capture (backends/sim.py ``_capture``): plant steps at constant
    force until the last capture time, each capture read from its step's cubic Hermite (as
    physics/interpolation.hermite).  Returns (captures done, status): status 0 done, 1 the
    deadline came first, 2 a step left the travel [lo, hi] (its captures are not filled)."""
    n = times.size
    while done < n:
        if S[S_T] >= deadline:
            return done, 1
        t0, x0, v0 = S[S_T], S[S_XS], S[S_V]
        step(S, z, P, k, d, d_in, W, FR, PH, KN, force, times[n - 1] - S[S_T], 0.0)
        t1, x1, v1 = S[S_T], S[S_XS], S[S_V]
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
        if times[n - 1] - S[S_T] <= 1e-12:
            break
    return done, 0


@njit(cache=True, refcounts=False)
def quantised_stats(noise, offset, q):
    """(mean, last) of the readings rint((noise + offset) / q) q: the sensor's block
    (physics/sensor.py); the readings are integers times q, so their sum is exact in any
    order and the mean equals numpy's."""
    inv = 1.0 / q
    total, r = 0.0, 0.0
    for j in range(noise.size):
        r = np.rint((noise[j] + offset) * inv)
        total += r
    return total / noise.size * q, r * q
