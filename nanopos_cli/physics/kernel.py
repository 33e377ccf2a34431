"""The plant's step compiled (numba): the integrated model of eq. (4), every effect.

physics/plant.py describes the model and wraps this state; tests/reference_plant.py is the
same model written plainly in Python, the oracle tests/test_kernel.py holds this step to.
The state is one record (STATE), the parameters another (PARAMS); the pre-sliding bank's
element stiffnesses k, slip distances d (and d_in, a hair inside them) and deformations z are
arrays; the friction scatter's four smooth functions (physics/variability.py) are the rows of
W, FR, PH (weights, angular frequencies, phases); the maps' knot tables are KN.  No reference
counts (jit.njit): a paper-stage slip step costs about 0.35 us, a stick step 0.05 us."""

from __future__ import annotations

import cmath
import math

import numpy as np

from nanopos_cli.physics.jit import njit

# the plant's state, one record (``Plant.state``): time, the drive's and the slide's positions,
# the speed, slipping (1) or stuck (0) and the direction of slip, the last slide's direction and
# the time it stopped, the breakaways counted; the pre-sliding bank's bookkeeping (the elastic
# input last set, the plastic and creep offsets, the creep's sign, the reference position); the
# friction scatter's two caches (valid, x, t, value); the speed at the start of the last step
STATE = np.dtype([(name, np.float64) for name in (
    "t", "x", "xs", "v", "mode", "dir", "last_dir", "last_stop", "breakaways",
    "xe_last", "plastic", "excursion", "exc_sign", "xref",
    "macro_ok", "macro_x", "macro_t", "macro_v", "micro_ok", "micro_x", "micro_t", "micro_v",
    "v_last")])
# the plant's parameters, one record: mass, viscous, static and Coulomb friction, Stribeck
# speed and exponent; pre-sliding (has it, damping, creep lambda, n, alpha); the scatter's
# amplitudes; the step limits; the undeclared effects (a flag, then the effect's numbers); the
# knot tables' lengths (friction map, friction drift, force map: their rows in KN)
PARAMS = np.dtype([(name, np.float64) for name in (
    "mass", "viscous", "static", "coulomb", "vs", "vs_exp",
    "has_ps", "damping_ps", "lam", "n", "alpha", "macro_a", "micro_a",
    "slip_travel", "stick_dt", "slip_dt", "quiet", "smooth", "static_min", "ksum",
    "pp", "pp_a", "pp_period", "pp_phase", "cog", "cog_a", "cog_period", "cog_phase",
    "spring", "spring_k", "spring_x0", "rise", "rise_extra", "rise_v",
    "dwell", "dwell_extra", "dwell_tau", "dwell_log", "dwell_rev",
    "fmap", "fmap_n", "fdrift", "fdrift_n", "force", "force_n", "backlash", "gap",
    "vmap", "vmap_n", "vdrift", "vdrift_n")])
# KN: three rows per map (knots, values, second derivatives), row lengths in PARAMS' *_n; rows
# as numpy integers (numba compiles a function once for all, once per Python integer literal)
FMAP, FDRIFT, FORCE, VMAP, VDRIFT = (np.int64(r) for r in (0, 3, 6, 9, 12))
MACRO, MICRO = np.int64(0), np.int64(2)     # the scatter's rows in W, FR, PH

VAR_DX, VAR_DT = 0.5e-6, 0.05     # Variability.DX, .DT


@njit(cache=True, refcounts=False)
def _smooth(W, FR, PH, row, u):
    s = 0.0
    for j in range(W.shape[1]):
        s += W[row, j] * math.cos(FR[row, j] * u + PH[row, j])
    return s


@njit(cache=True, refcounts=False)
def _scatter_value(a, W, FR, PH, row, x, t):
    """1 + a (0.7 p(x) + 0.3 q(t)) with p, q the rows ``row`` and ``row + 1``."""
    return 1.0 + a * (0.7 * _smooth(W, FR, PH, row, x) + 0.3 * _smooth(W, FR, PH, row + 1, t))


@njit(cache=True, refcounts=False)
def macro_factor(S, P, W, FR, PH, KN, x, t):
    """Variability.macro, cached in S as Variability caches it: reused while x moved less
    than VAR_DX and t less than VAR_DT since it was computed."""
    if P.macro_a == 0:
        return 1.0
    if S.macro_ok != 0 and abs(x - S.macro_x) < VAR_DX and abs(t - S.macro_t) < VAR_DT:
        return S.macro_v
    v = _scatter_value(P.macro_a, W, FR, PH, MACRO, x, t)
    S.macro_ok, S.macro_x, S.macro_t, S.macro_v = 1.0, x, t, v
    return v


@njit(cache=True, refcounts=False)
def micro_factor(S, P, W, FR, PH, KN, x, t):
    """Variability.micro, with its cache."""
    if P.micro_a == 0:
        return 1.0
    if S.micro_ok != 0 and abs(x - S.micro_x) < VAR_DX and abs(t - S.micro_t) < VAR_DT:
        return S.micro_v
    v = _scatter_value(P.micro_a, W, FR, PH, MICRO, x, t)
    S.micro_ok, S.micro_x, S.micro_t, S.micro_v = 1.0, x, t, v
    return v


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


@njit(cache=True, refcounts=False)
def friction_factor(S, P, W, FR, PH, KN, x, t):
    """Plant.friction_factor: the scatter times the position-periodic friction, the friction
    map along the travel and the friction drift in time."""
    f = macro_factor(S, P, W, FR, PH, KN, x, t)
    if P.pp != 0:
        f *= 1.0 + P.pp_a * math.cos(2 * math.pi * x / P.pp_period + P.pp_phase)
    if P.fmap != 0:
        f *= _spline(KN, FMAP, P.fmap_n, x)
    if P.fdrift != 0:
        f *= _spline(KN, FDRIFT, P.fdrift_n, t)
    return f


@njit(cache=True, refcounts=False)
def viscous(P, KN, x, t):   # the viscous coefficient times the viscous map at x, drift at t
    c = P.viscous
    if P.vmap != 0:
        c *= _spline(KN, VMAP, P.vmap_n, x)
    if P.vdrift != 0:
        c *= _spline(KN, VDRIFT, P.vdrift_n, t)
    return c


@njit(cache=True, refcounts=False)
def _external_force(P, KN, x):
    """Plant.external_force: cogging, the preload spring and the force map."""
    f = 0.0
    if P.cog != 0:
        f += -P.cog_a * math.sin(2 * math.pi * x / P.cog_period + P.cog_phase)
    if P.spring != 0:
        f += -P.spring_k * (x - P.spring_x0)
    if P.force != 0:
        f += _spline(KN, FORCE, P.force_n, x)
    return f


@njit(cache=True, refcounts=False)
def _static_friction(S, P, W, FR, PH, KN, direction):
    """Plant.static_friction: what holds the stage against a drive in ``direction``."""
    f = P.static * friction_factor(S, P, W, FR, PH, KN, S.x, S.t)
    if P.rise != 0:
        f += P.rise_extra
    if P.dwell != 0 and S.mode == 0:
        dwell = max(S.t - S.last_stop, 0.0)
        if P.dwell_log != 0:
            rise = P.dwell_extra * math.log10(1.0 + dwell / P.dwell_tau)
        else:
            rise = P.dwell_extra * dwell / (dwell + P.dwell_tau)
        f += rise + (P.dwell_rev if direction * S.last_dir < 0 else 0.0)
    return f


@njit(cache=True, refcounts=False)
def external_force(P, KN, x):
    """The conservative and mapped forces at x (``_external_force``), for Python."""
    return _external_force(P, KN, x)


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


@njit(cache=True, refcounts=False)
def _elastic(k, z):
    s = 0.0
    for j in range(z.size):
        s += k[j] * z[j]
    return s


@njit(cache=True, refcounts=False)
def _tangent_for(P, k, d_in, z, direction):
    held = 0.0
    for j in range(z.size):
        if (z[j] >= d_in[j]) if direction > 0 else (z[j] <= -d_in[j]):
            held += k[j]
    return P.ksum - held


@njit(cache=True, refcounts=False)
def _set_position(S, z, d, x):
    xe = x - (S.plastic + S.excursion)
    dx = xe - S.xe_last
    if dx != 0.0:
        for j in range(z.size):
            zj = z[j] + dx
            if zj > d[j]:
                zj = d[j]
            if zj < -d[j]:
                zj = -d[j]
            z[j] = zj
        S.xe_last = xe


@njit(cache=True, refcounts=False)
def _creep(S, P, k, z, dt):
    lam, alpha = P.lam, P.alpha
    if lam <= 0 or alpha <= 0:
        return False
    sigma = _elastic(k, z)
    if sigma == 0.0:
        return False
    s = 1.0 if sigma > 0 else -1.0
    if s != S.exc_sign:
        S.plastic += S.excursion
        S.excursion = 0.0
        S.exc_sign = s
    target = lam * abs(sigma) ** P.n
    done = abs(S.excursion)
    if target <= done * (1 + 1e-9):
        return False
    step = (target - done) * -math.expm1(-alpha * dt)
    S.excursion += s * step
    return step > 1e-15


@njit(cache=True, refcounts=False)
def _commit(S, P, k, d, z, x1, v1, dt):
    S.x, S.v = x1, v1
    S.t += dt
    if P.backlash == 0:
        S.xs = x1
    else:                               # the slide follows once the drive crosses the gap
        half = 0.5 * P.gap
        if S.x - S.xs > half:
            S.xs = S.x - half
        elif S.xs - S.x > half:
            S.xs = S.x + half
    if P.has_ps != 0:
        _set_position(S, z, d, S.xs - S.xref)
        if _creep(S, P, k, z, dt):
            _set_position(S, z, d, S.xs - S.xref)


@njit(cache=True, refcounts=False)
def _in_contact(S, P):
    """The drive pushes the slide (always, without backlash)."""
    return P.backlash == 0 or abs(S.x - S.xs) >= 0.5 * P.gap * (1 - 1e-9)


@njit(cache=True, refcounts=False)
def _contact_force(S, P, W, FR, PH, KN, k, z):
    if P.has_ps == 0 or not _in_contact(S, P):
        return 0.0
    return micro_factor(S, P, W, FR, PH, KN, S.xs, S.t) * _elastic(k, z)


@njit(cache=True, refcounts=False)
def _sliding_level(P, v):
    vs = P.vs
    if vs != 0:
        r = abs(v) / vs
        return P.coulomb + (P.static - P.coulomb) * math.exp(-r ** P.vs_exp)
    return P.coulomb


@njit(cache=True, refcounts=False)
def _slip_force(S, P, W, FR, PH, KN, force, x, v, t):
    """The drive, the external forces and the sliding friction against the slip, at (x, v, t)."""
    level = _sliding_level(P, v) * friction_factor(S, P, W, FR, PH, KN, x, t)
    if P.rise != 0:
        level += P.rise_extra * math.exp(-(abs(v) / P.rise_v) ** 2)
    return force + _external_force(P, KN, x) - S.dir * level


@njit(cache=True, refcounts=False)
def _stop_time(S, A, K, c, M, dt):
    if K <= 1e-9 * (c * c / M + 1.0) and c > 0:
        v_inf = A / c
        if v_inf * S.dir < 0:
            t0 = (M / c) * math.log((S.v - v_inf) / (-v_inf))
            return min(max(t0, 0.0), dt)
    lo, hi = 0.0, dt
    s = S.dir
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _, vm = _propagate(S.x, S.v, A, K, c, M, mid)
        if vm * s > 0:
            lo = mid
        else:
            hi = mid
    return hi


@njit(cache=True, refcounts=False)
def step(S, z, P, k, d, d_in, W, FR, PH, KN, force, dt_max, extra_damping):
    """Plant.step (every effect but backlash); returns the time advanced."""
    S.v_last = S.v
    M, c = P.mass, viscous(P, KN, S.x, S.t) + extra_damping
    drive = force + _external_force(P, KN, S.x)
    has_ps = P.has_ps != 0
    if S.mode == 0:
        if abs(drive) > P.static_min and abs(drive) > _static_friction(
                S, P, W, FR, PH, KN, drive):
            S.mode, S.dir = 1.0, math.copysign(1.0, drive)
            S.breakaways += 1
        elif (not has_ps) or (abs(S.v) < 1e-10 and abs(
                _contact_force(S, P, W, FR, PH, KN, k, z)) < P.quiet):
            S.v = 0.0
            S.t += dt_max
            return dt_max
    touching = has_ps and _in_contact(S, P)
    cs = P.damping_ps if touching else 0.0
    Q = _contact_force(S, P, W, FR, PH, KN, k, z)
    micro = micro_factor(S, P, W, FR, PH, KN, S.xs, S.t) if touching else 0.0
    if S.mode == 0:
        if Q != 0:
            direction = -math.copysign(1.0, Q)
        else:
            direction = math.copysign(1.0, S.v) if S.v != 0 else 1.0
        K = micro * _tangent_for(P, k, d_in, z, direction) if touching else 0.0
        dt = min(dt_max, P.stick_dt)
        x1, v1 = _propagate(S.x, S.v, -Q, K, c + cs, M, dt)
        _commit(S, P, k, d, z, x1, v1, dt)
        return dt
    s = S.dir
    x, v, t = S.x, S.v, S.t
    A = _slip_force(S, P, W, FR, PH, KN, force, x, v, t) - Q
    K = micro * _tangent_for(P, k, d_in, z, s) if touching else 0.0
    dt = dt_max
    if P.smooth == 0:
        dt = min(dt, P.slip_dt)
        if abs(v) > 0:
            dt = min(dt, max(P.slip_travel / abs(v), 2e-4))
        a0 = (A - (c + cs) * v) / M
        A = _slip_force(S, P, W, FR, PH, KN, force, x + 0.5 * dt * v + 0.125 * a0 * dt * dt,
                        v + 0.5 * a0 * dt, t + 0.5 * dt) - Q
    x1, v1 = _propagate(x, v, A, K, c + cs, M, dt)
    if v1 * s <= 0.0:
        t0 = _stop_time(S, A, K, c + cs, M, dt)
        x1, _ = _propagate(x, v, A, K, c + cs, M, t0)
        _commit(S, P, k, d, z, x1, 0.0, t0)
        S.v = 0.0
        drive = force + _external_force(P, KN, S.x)
        if abs(drive) <= _static_friction(S, P, W, FR, PH, KN, 0.0):
            S.last_dir = S.dir
            S.mode, S.dir = 0.0, 0.0
            S.last_stop = S.t
        else:
            S.dir = math.copysign(1.0, drive)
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
    end = S.t + duration
    while end - S.t > 1e-12:
        step(S, z, P, k, d, d_in, W, FR, PH, KN, force, end - S.t, 0.0)
        if S.xs < lo or S.xs > hi:
            return True
    return False


@njit(cache=True, refcounts=False)
def contact_force(S, z, P, k, d, d_in, W, FR, PH, KN):
    """Q, the slide's pre-sliding reaction (its elastic part), for Python."""
    return _contact_force(S, P, W, FR, PH, KN, k, z)
