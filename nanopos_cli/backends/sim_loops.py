"""The simulator's inner loops compiled (numba), private to backends/sim.py's SimStage: the P
loop (``pmove``), the tick loop at a constant force or voltage (holds, pulses, settling), the
breakaway ramp, the tracking loop and the fine capture, each on the plant of physics/kernel.py
and reading the sensor as physics/sensor.py does.  The sensor's noise is drawn for the whole
operation before the loop starts, by the stage's numpy Generator (as many values as the
operation could read; what an operation that ends early leaves is not used).

Each loop's settings are a record (its dtype beside it), passed with the plant's state and
parameters, the sensor and the motor as arrays of one record; each fills record rows ``rec`` (time,
reading, true position, force, current, voltage), sized for the whole operation by its
caller, and returns its status and the rows filled.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import advance, advance_within, step
from nanopos_cli.physics.kernel_response import capture

TIMEOUT, RESTED, DEADLINE, TRAVEL, BROKE = range(5)
F8 = np.float64
FIRST = np.int64(0)     # the first noise value (a numpy integer: no literal to compile apart)


def settings_array(dtype: np.dtype, **values) -> np.ndarray:
    """A loop's settings, every field given, as an array of one record: every loop takes its
    records so (numba takes an array from Python in 0.4 us, a record in 2.5)."""
    names = dtype.names
    try:
        if len(values) != len(names):
            raise KeyError
        row = [values[n] for n in names]
    except KeyError:
        raise TypeError(f"settings for {sorted(names)}, given {sorted(values)}") from None
    if dtype in _ALL_F8:                # a float array viewed as the record: 3x faster
        return np.array(row, F8).view(dtype)
    return np.array([tuple(row)], dtype)


@njit(cache=True)
def _reading(sen, noise, i, x, t):
    """One reading of true position x at time t: drift, the noise value noise[i] (where the
    sensor has noise), quantiser; returns (the reading, the next noise index)."""
    if sen.drift_m_per_s != 0:
        if sen.drift_tau_s > 0:
            x += sen.drift_m_per_s * sen.drift_tau_s * -math.expm1(-t / sen.drift_tau_s)
        else:
            x += sen.drift_m_per_s * t
    if sen.noise_m > 0:
        x += noise[i]
        i += 1
    q = sen.resolution_m
    return (np.rint(x / q) * q if q > 0 else x), i


@njit(cache=True)
def _block(sen, noise, i, x, t, n):
    """(mean, last, the next noise index) of n readings of x at t."""
    total, r = 0.0, 0.0
    for _ in range(n):
        r, i = _reading(sen, noise, i, x, t)
        total += r
    return total / n, r, i


@njit(cache=True)
def read_block(sena, noise, x, t, n):
    """The mean of n readings of true position x at time t (the sensor as an array of one
    record, ``noise`` the readings' noise as drawn by the stage)."""
    return _block(sena[0], noise, FIRST, x, t, n)[0]


@njit(cache=True)
def _row(rec, r, t, xm, xs, f, i, u):
    rec[0, r], rec[1, r], rec[2, r], rec[3, r], rec[4, r], rec[5, r] = t, xm, xs, f, i, u


# the motor as the loops need it: force per amp, resistance, back-EMF per slide speed
MOTOR = np.dtype([("f_per_a", F8), ("r_ohm", F8), ("ke_g", F8), ("l_h", F8), ("v_max", F8),
                  ("stiff", F8), ("c_emf", F8)])


@njit(cache=True)
def _force_row(rec, r, S, xm, f, mot, v_before):
    """A record row in force mode: the amplifier sets the current for f; the voltage drives it
    at the speed before the step."""
    i = f / mot.f_per_a
    _row(rec, r, S.t, xm, S.xs, f, i, mot.r_ohm * i + mot.ke_g * v_before)


PMOVE = np.dtype([(n, F8) for n in (
    "target", "gain", "max_f", "t_end", "deadline", "dt", "damping", "brake", "decel",
    "brake_gain", "standoff", "lag", "n_window", "check_every", "record_every", "tol",
    "spread_tol", "lo", "hi")])


@njit(cache=True)
def _braked(u, e, v, decel, gain, standoff):
    """backends/base.braked."""
    s = 1.0 if e >= 0 else -1.0
    reach = abs(e) - standoff
    if reach <= 0:
        return -gain * v
    v_curve = math.sqrt(2.0 * decel * reach)
    if s * v <= v_curve:
        return u
    return s * min(s * u, gain * (v_curve - s * v))


@njit(cache=True)
def p_loop(Sa, z, Pa, k, d, d_in, W, FR, PH, KN, sena, noise, mota, ca, hist, rec):
    """Every period read, apply the P law (with the approach's damping and braking curve),
    advance the plant one period; every check_every periods, stuck, test the rest window (the
    means of its two halves within tol, its spread within spread_tol).  ``hist`` holds a
    reading per period (sized for the whole timeout).  Returns (status, rows)."""
    S, P, sen, mot, c = Sa[0], Pa[0], sena[0], mota[0], ca[0]
    lag, n_window = int(c.lag), int(c.n_window)
    check_every, record_every = int(c.check_every), int(c.record_every)
    kk, r, ni = 0, 0, 0
    while S.t < c.t_end and kk < hist.size:
        if S.t >= c.deadline:
            return DEADLINE, r
        xm, ni = _reading(sen, noise, ni, S.xs, S.t)
        u = c.gain * (c.target - xm)
        if (c.damping > 0 or c.brake != 0) and kk >= lag:
            v = (xm - hist[kk - lag]) / (lag * c.dt)
            # the approach only: near the target (|K e| within the force limit) the law is
            # the paper's P, which stalls once
            if c.damping > 0 and abs(u) > c.max_f:
                u -= c.damping * v
            if c.brake != 0:
                u = _braked(u, c.target - xm, v, c.decel, c.brake_gain, c.standoff)
        hist[kk] = xm
        f = max(-c.max_f, min(c.max_f, u))
        v_before = S.v
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, c.dt)
        kk += 1
        if S.xs < c.lo or S.xs > c.hi:
            return TRAVEL, r
        if kk % record_every == 0 and r < rec.shape[1]:
            _force_row(rec, r, S, xm, f, mot, v_before)
            r += 1
        if kk % check_every != 0 or S.mode != 0 or kk < n_window:
            continue
        h = n_window // 2
        first, second = 0.0, 0.0
        lo, hi = hist[kk - n_window], hist[kk - n_window]
        for j in range(kk - n_window, kk):
            xj = hist[j]
            if j < kk - n_window + h:
                first += xj
            else:
                second += xj
            lo, hi = min(lo, xj), max(hi, xj)
        if abs(second / (n_window - h) - first / h) <= c.tol and hi - lo <= c.spread_tol:
            return RESTED, r
    return TIMEOUT, r


TICKS = np.dtype([(n, F8) for n in (
    "force", "t_end", "tick", "deadline", "lo", "hi", "block", "settle", "window", "tol",
    "voltage", "volts")])
# the motor's electrical state in voltage mode: current, voltage, force on the slide
ELECTRIC = np.dtype([("current", F8), ("voltage", F8), ("force", F8)])


@njit(cache=True)
def _voltage_until(S, z, P, k, d, d_in, W, FR, PH, KN, volts, t_tick, mot, el, lo, hi):
    """A voltage held until t_tick in steps of at most 1 ms: the motor's current (exact for a
    constant speed) or, where the back-EMF is stiff, its quasi-static force with the EMF
    damping in the plant (physics/motor.py).  True if a step left [lo, hi]."""
    vc = max(-mot.v_max, min(mot.v_max, volts))
    while t_tick - S.t > 1e-12:
        dt = t_tick - S.t
        if mot.stiff != 0:
            f0 = mot.f_per_a * vc / mot.r_ohm
            step(S, z, P, k, d, d_in, W, FR, PH, KN, f0, min(dt, 1e-3), mot.c_emf)
            el.current, el.voltage = (vc - mot.ke_g * S.v) / mot.r_ohm, vc
            el.force = f0 - mot.c_emf * S.v
        else:
            dt = min(dt, 1e-3)
            i_inf = (vc - mot.ke_g * S.v) / mot.r_ohm
            if mot.l_h > 0:
                el.current = i_inf + (el.current - i_inf) * math.exp(-dt * mot.r_ohm / mot.l_h)
            else:
                el.current = i_inf
            el.voltage = vc
            el.force = mot.f_per_a * el.current
            step(S, z, P, k, d, d_in, W, FR, PH, KN, el.force, dt, 0.0)
        if S.xs < lo or S.xs > hi:
            return True
    return False


@njit(cache=True)
def ticks(Sa, z, Pa, k, d, d_in, W, FR, PH, KN, sena, noise, mota, ela, ca, rec, means, last,
          pos):
    """A constant force (or voltage: c.voltage set) until c.t_end in ticks of c.tick, a block
    of readings at the end of each, recorded; with c.settle, ended once the block means over
    the last window lie within c.tol while the stage sticks.  last[0]: the last block's mean.
    ``pos``: the rows filled and the window's first row, from an earlier part of the same
    operation (zeros: none), updated.  The state, parameters, sensor, motor, electrical state
    and settings come as arrays of one record.  Returns (status, rows)."""
    S, P, sen, mot, el, c = Sa[0], Pa[0], sena[0], mota[0], ela[0], ca[0]
    n = int(c.block)
    r, head, ni = int(pos[0]), int(pos[1]), 0
    status = TIMEOUT
    while c.t_end - S.t > 1e-12 and r < rec.shape[1]:
        if S.t >= c.deadline:
            status = DEADLINE
            break
        t_tick = min(c.t_end, S.t + c.tick)
        if c.voltage != 0:
            left = _voltage_until(S, z, P, k, d, d_in, W, FR, PH, KN, c.volts, t_tick, mot,
                                  el, c.lo, c.hi)
        else:
            left = advance_within(S, z, P, k, d, d_in, W, FR, PH, KN, c.force, t_tick - S.t,
                                  c.lo, c.hi)
        if left:
            status = TRAVEL
            break
        mean, reading, ni = _block(sen, noise, ni, S.xs, S.t, n)
        last[0] = mean
        if c.voltage != 0:
            _row(rec, r, S.t, reading, S.xs, el.force, el.current, el.voltage)
        else:
            _force_row(rec, r, S, reading, c.force, mot, S.v_last)
        means[r] = mean
        r += 1
        if c.settle == 0:
            continue
        # the means of the last window: from the last one at or before its start
        t0 = S.t - c.window
        while r - 1 - head >= 1 and rec[0, head + 1] <= t0 + 1e-9:
            head += 1
        if rec[0, head] <= t0 + 1e-9 and S.mode == 0:
            lo, hi = means[head], means[head]
            for j in range(head, r):
                lo, hi = min(lo, means[j]), max(hi, means[j])
            if hi - lo <= c.tol:
                status = RESTED
                break
    pos[0], pos[1] = r, head
    return status, r


RAMP = np.dtype([(n, F8) for n in (
    "rate", "max_f", "deadline", "lo", "hi", "every", "tol", "x0")])


@njit(cache=True)
def ramp(Sa, z, Pa, k, d, d_in, W, FR, PH, KN, sena, noise, mota, ca, rec, out):
    """The force raised by c.rate every ms from 0 to c.max_f, a reading after each step,
    stopped where the reading has moved by c.tol from c.x0 (BROKE; out: the last force, the
    speed before its step).  Returns (status, rows)."""
    S, P, sen, mot, c = Sa[0], Pa[0], sena[0], mota[0], ca[0]
    dt = 1e-3
    sign = 1.0 if c.rate > 0 else -1.0
    every = int(c.every)
    f, steps, r, ni = 0.0, 0, 0, 0
    while abs(f) < c.max_f:
        if S.t >= c.deadline:
            return DEADLINE, r
        f = min(c.max_f, abs(f) + abs(c.rate) * dt) * sign
        out[0], out[1] = f, S.v
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, dt)
        if S.xs < c.lo or S.xs > c.hi:
            return TRAVEL, r
        steps += 1
        xm, ni = _reading(sen, noise, ni, S.xs, S.t)
        if steps % every == 0 and r < rec.shape[1]:
            _force_row(rec, r, S, xm, f, mot, out[1])
            r += 1
        if (xm - c.x0) * sign >= c.tol:
            return BROKE, r
    return TIMEOUT, r


FOLLOW = np.dtype([(n, F8) for n in ("dt", "kp", "kv", "max_f", "deadline", "lo", "hi",
                                     "x_prev")])


@njit(cache=True)
def follow(Sa, z, Pa, k, d, d_in, W, FR, PH, KN, sena, noise, mota, ca, ref, rec):
    """One force per sample of ``ref``: read, the P-P law on the reading (and its difference
    from the last), record, advance one period.  Returns (status, rows)."""
    S, P, sen, mot, c = Sa[0], Pa[0], sena[0], mota[0], ca[0]
    x_prev, ni = c.x_prev, 0
    for r in range(ref.size):
        if S.t >= c.deadline:
            return DEADLINE, r
        xm, ni = _reading(sen, noise, ni, S.xs, S.t)
        v_est = (xm - x_prev) / c.dt
        x_prev = xm
        f = max(-c.max_f, min(c.max_f, c.kv * (c.kp * (ref[r] - xm) - v_est)))
        _force_row(rec, r, S, xm, f, mot, S.v)
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, c.dt)
        if S.xs < c.lo or S.xs > c.hi:
            return TRAVEL, r + 1
    return TIMEOUT, ref.size


@njit(cache=True)
def capture_rows(Sa, z, Pa, k, d, d_in, W, FR, PH, KN, sena, noise, force, t_start, dt,
                 duration, deadline, lo, hi, reads, rows, ends):
    """A hold as the device does it: ``reads`` readings averaged before (ends[0]), a force
    held with captures every dt (the last at t_start + duration: the capture times in
    rows[0], the true positions, the plant's fine capture, in rows[2], the readings in
    rows[1]), ``reads`` readings averaged after (ends[1]).  The state, parameters and sensor
    come as arrays of one record.  Returns (captures done, the capture's status)."""
    S, P, sen = Sa[0], Pa[0], sena[0]
    n = rows.shape[1]
    ends[0], _, ni = _block(sen, noise, FIRST, S.xs, S.t, reads)
    times, true = rows[0], rows[2]
    for j in range(n):
        times[j] = t_start + dt * (j + 1)
    times[n - 1] = t_start + duration
    done, status = capture(S, z, P, k, d, d_in, W, FR, PH, KN, force, times, true, 0,
                           deadline, lo, hi)
    for j in range(done):
        rows[1, j], ni = _reading(sen, noise, ni, true[j], times[j])
    ends[1], _, ni = _block(sen, noise, ni, S.xs, S.t, reads)
    return done, status


# the settings records whose fields are all float64 (settings_array builds them as a view)
_ALL_F8 = {d for d in (MOTOR, PMOVE, TICKS, ELECTRIC, RAMP, FOLLOW)
           if all(d.fields[n][0] == F8 for n in d.names)}
