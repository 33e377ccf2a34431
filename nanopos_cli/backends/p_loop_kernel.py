"""The simulator's 200 Hz P loop compiled (numba): the loop of backends/sim.py
``_p_move_impl`` (read, P law with its damping and braking curve, one plant advance per
period, the rest window) with the plant of physics/kernel.py.

The loop is resumable: it returns when the sensor's noise buffer is used up (status
NEED_NOISE; the caller draws the next buffer, as the sensor itself would, and calls again) or
its reading history is full (NEED_SPACE), so the random stream and every number are those of
the Python loop.  tests/test_kernel.py checks that.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.backends.p_loop import (
    C_BRAKE,
    C_BRAKE_GAIN,
    C_CHECK_EVERY,
    C_DAMPING,
    C_DEADLINE,
    C_DECEL,
    C_DT,
    C_F_PER_A,
    C_GAIN,
    C_HI,
    C_KE_G,
    C_LAG,
    C_LO,
    C_MAX_F,
    C_N_WINDOW,
    C_NOISE,
    C_Q,
    C_R,
    C_RECORD_EVERY,
    C_SPREAD_TOL,
    C_STANDOFF,
    C_T_END,
    C_TARGET,
    C_TOL,
    DEADLINE,
    NEED_NOISE,
    NEED_SPACE,
    RESTED,
    TIMEOUT,
    TRAVEL,
)
from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import (
    S_MODE,
    S_T,
    S_V,
    S_V_LAST,
    S_XS,
    advance,
    advance_within,
    quantised_stats,
    step,
)

# ints: readings so far, records so far, the noise buffer's index
I_K, I_REC, I_BUF = range(3)


@njit(cache=True, refcounts=False)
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


@njit(cache=True, refcounts=False)
def reading(x, buf, bi, noisy, q):
    """The sensor's ``scalar``: the true position x plus the next noise value buf[bi] (when
    noisy), quantised to q; returns (the reading, the next buffer index)."""
    if noisy:
        x += buf[bi]
        bi += 1
    return (np.rint(x / q) * q if q > 0 else x), bi


@njit(cache=True, refcounts=False)
def p_loop(S, z, P, k, d, d_in, W, FR, PH, KN, buf, hist, rec, ints, cfg):
    """Run the P loop from the state in ``ints`` until it ends or must be resumed; returns
    the status (TIMEOUT .. NEED_SPACE)."""
    target, gain, max_f, dt = cfg[C_TARGET], cfg[C_GAIN], cfg[C_MAX_F], cfg[C_DT]
    damping, brake = cfg[C_DAMPING], cfg[C_BRAKE] != 0
    lag, n_window = int(cfg[C_LAG]), int(cfg[C_N_WINDOW])
    check_every, record_every = int(cfg[C_CHECK_EVERY]), int(cfg[C_RECORD_EVERY])
    q, noisy = cfg[C_Q], cfg[C_NOISE] != 0
    kk, bi = ints[I_K], ints[I_BUF]
    while S[S_T] < cfg[C_T_END]:
        if S[S_T] >= cfg[C_DEADLINE]:
            ints[I_K], ints[I_BUF] = kk, bi
            return DEADLINE
        if kk >= hist.size or ints[I_REC] >= rec.shape[1]:
            ints[I_K], ints[I_BUF] = kk, bi
            return NEED_SPACE
        if noisy and bi >= buf.size:
            ints[I_K], ints[I_BUF] = kk, bi
            return NEED_NOISE
        xm, bi = reading(S[S_XS], buf, bi, noisy, q)
        u = gain * (target - xm)
        if (damping > 0 or brake) and kk >= lag:
            v = (xm - hist[kk - lag]) / (lag * dt)
            if damping > 0 and abs(u) > max_f:
                u -= damping * v
            if brake:
                u = _braked(u, target - xm, v, cfg[C_DECEL], cfg[C_BRAKE_GAIN],
                            cfg[C_STANDOFF])
        hist[kk] = xm
        f = max(-max_f, min(max_f, u))
        v_before = S[S_V]
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, dt)
        kk += 1
        if S[S_XS] < cfg[C_LO] or S[S_XS] > cfg[C_HI]:
            ints[I_K], ints[I_BUF] = kk, bi
            return TRAVEL
        if kk % record_every == 0:
            r = ints[I_REC]
            i = f / cfg[C_F_PER_A]
            rec[0, r], rec[1, r], rec[2, r], rec[3, r] = S[S_T], xm, S[S_XS], f
            rec[4, r], rec[5, r] = i, cfg[C_R] * i + cfg[C_KE_G] * v_before
            ints[I_REC] = r + 1
        if kk % check_every != 0 or S[S_MODE] != 0 or kk < n_window:
            continue
        # single samples carry noise: compare the means of the window's two halves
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
        if abs(second / (n_window - h) - first / h) <= cfg[C_TOL] and \
                hi - lo <= cfg[C_SPREAD_TOL]:
            ints[I_K], ints[I_BUF] = kk, bi
            return RESTED
    ints[I_K], ints[I_BUF] = kk, bi
    return TIMEOUT


def resume(call, sensor, ints: np.ndarray, at: int, grow=None, refill_n: int = 1) -> int:
    """Run a resumable loop, ``call(noise buffer)``, to its end: on NEED_NOISE the sensor
    draws its next buffer (as its own ``scalar``/``block`` would: the same random stream), on
    NEED_SPACE ``grow()`` enlarges the loop's arrays; ints[at] is the loop's index into the
    buffer, handed back to the sensor at the end.  Returns the loop's final status."""
    buf, ints[at] = sensor.noise_buffer()
    while True:
        status = call(buf)
        if status == NEED_NOISE:
            buf = sensor.refill(refill_n)
            ints[at] = 0
        elif status == NEED_SPACE:
            grow()
        else:
            sensor.used(int(ints[at]))
            return status


def drive(plant, sensor, cfg: np.ndarray, n_hint: int):
    """Run ``p_loop`` on a compiled plant (physics/fast_plant.CompiledPlant) and the sensor
    (physics/sensor.Interferometer, without drift), resuming it for noise and space; returns
    (status, records: rows time, reading, true position, force, current, voltage)."""
    hist = np.empty(max(16, n_hint))
    record_every = int(cfg[C_RECORD_EVERY])
    rec = np.empty((6, hist.size // record_every + 2))
    ints = np.zeros(3, dtype=np.int64)
    state = plant.kernel_state()

    def grow():
        nonlocal hist, rec
        hist = np.concatenate([hist, np.empty(hist.size)])
        rec = np.concatenate([rec, np.empty_like(rec)], axis=1)
    status = resume(lambda buf: p_loop(*state, buf, hist, rec, ints, cfg), sensor, ints, I_BUF,
                    grow)
    return status, rec[:, :ints[I_REC]]


# the motor's constants for ``voltage_ticks`` (physics/motor.py) and its state
M_R, M_L, M_KE_G, M_F_PER_A, M_V_MAX, M_STIFF, M_C_EMF = range(7)
MS_CURRENT, MS_VOLTAGE, MS_FORCE = range(3)


@njit(cache=True, refcounts=False)
def voltage_ticks(S, z, P, k, d, d_in, W, FR, PH, KN, volts, t_tick, mp, ms, lo, hi):
    """A voltage held until ``t_tick``, as backends/sim.py ``_advance`` steps it: the motor's
    current (Motor.voltage_mode, exact for a constant speed) or, for a drive whose back-EMF
    is stiff, its quasi-static force with the EMF damping in the plant (Motor.quasi_static),
    at most 1 ms per step.  Updates the motor state ``ms``; True if a step left [lo, hi]."""
    R, KeG, kF = mp[M_R], mp[M_KE_G], mp[M_F_PER_A]
    vc = max(-mp[M_V_MAX], min(mp[M_V_MAX], volts))
    while t_tick - S[S_T] > 1e-12:
        dt = t_tick - S[S_T]
        if mp[M_STIFF] != 0:
            c_emf = mp[M_C_EMF]
            f0 = kF * vc / R
            step(S, z, P, k, d, d_in, W, FR, PH, KN, f0, min(dt, 1e-3), c_emf)
            ms[MS_CURRENT], ms[MS_VOLTAGE] = (vc - KeG * S[S_V]) / R, vc
            ms[MS_FORCE] = f0 - c_emf * S[S_V]
        else:
            dt = min(dt, 1e-3)
            i_inf = (vc - KeG * S[S_V]) / R
            if mp[M_L] > 0:
                ms[MS_CURRENT] = i_inf + (ms[MS_CURRENT] - i_inf) * math.exp(-dt * R / mp[M_L])
            else:
                ms[MS_CURRENT] = i_inf
            ms[MS_VOLTAGE] = vc
            f = kF * ms[MS_CURRENT]
            step(S, z, P, k, d, d_in, W, FR, PH, KN, f, dt, 0.0)
            ms[MS_FORCE] = f
        if S[S_XS] < lo or S[S_XS] > hi:
            return True
    return False


def motor_arrays(motor, stiff: bool) -> tuple[np.ndarray, np.ndarray]:
    """A physics/motor.Motor's constants and state as ``voltage_ticks`` reads them."""
    p = motor.p
    mp = np.array([p.resistance_ohm, p.inductance_H, p.emf_constant_Vs_per_rad * p.G_rad_per_m,
                   p.force_per_amp_N_per_A, p.max_voltage_V, float(stiff),
                   p.emf_damping_Ns_per_m])
    return mp, np.array([motor.current_A, motor.voltage_V, 0.0])


def hold_voltage_tick(plant, motor, volts: float, t_tick: float, lo: float, hi: float,
                      stiff: bool) -> tuple[bool, float]:
    """``voltage_ticks`` on a compiled plant and a physics/motor.Motor; (left the travel,
    the force at the end)."""
    mp, ms = motor_arrays(motor, stiff)
    left = voltage_ticks(*plant.kernel_state(), float(volts), float(t_tick), mp, ms,
                         float(lo), float(hi))
    motor.current_A, motor.voltage_V = float(ms[MS_CURRENT]), float(ms[MS_VOLTAGE])
    return left, float(ms[MS_FORCE])


# ``ticks``' configuration and outputs
(T_FORCE, T_END, T_TICK, T_DEADLINE, T_LO, T_HI, T_BLOCK, T_Q, T_NOISE, T_SETTLE, T_WINDOW,
 T_TOL, T_F_PER_A, T_R, T_KE_G, T_VOLTAGE, T_VOLTS) = range(17)
T_SIZE = 17
I_MEAN_HEAD = 3          # ints: readings so far, records so far, buffer index, means' head


@njit(cache=True, refcounts=False)
def ticks(S, z, P, k, d, d_in, W, FR, PH, KN, buf, rec, means, ints, cfg, last, mp, ms):
    """backends/sim.py ``_advance`` at a constant force, or a constant voltage (cfg[T_VOLTAGE]
    set: ``voltage_ticks`` with the motor's ``mp`` and state ``ms``): a block of readings at
    the end of each tick, recorded; with a settle rule, ended once the block means over the window lie
    within the tolerance while the stage sticks.  Resumable like ``p_loop`` (NEED_NOISE before
    a tick whose block the buffer cannot hold, as the sensor draws a fresh one then).
    ``last``: the last block's mean.  Returns TIMEOUT (the duration ran out), RESTED,
    DEADLINE, TRAVEL, NEED_NOISE or NEED_SPACE."""
    force, n, q = cfg[T_FORCE], int(cfg[T_BLOCK]), cfg[T_Q]
    noisy, settle = cfg[T_NOISE] != 0, cfg[T_SETTLE] != 0
    bi = ints[I_BUF]
    while cfg[T_END] - S[S_T] > 1e-12:
        if S[S_T] >= cfg[T_DEADLINE]:
            ints[I_BUF] = bi
            return DEADLINE
        if ints[I_REC] >= rec.shape[1]:
            ints[I_BUF] = bi
            return NEED_SPACE
        if noisy and bi + n > buf.size:
            ints[I_BUF] = bi
            return NEED_NOISE
        t_tick = min(cfg[T_END], S[S_T] + cfg[T_TICK])
        if cfg[T_VOLTAGE] != 0:
            left = voltage_ticks(S, z, P, k, d, d_in, W, FR, PH, KN, cfg[T_VOLTS], t_tick, mp,
                                 ms, cfg[T_LO], cfg[T_HI])
        else:
            left = advance_within(S, z, P, k, d, d_in, W, FR, PH, KN, force, t_tick - S[S_T],
                                  cfg[T_LO], cfg[T_HI])
        if left:
            ints[I_BUF] = bi
            return TRAVEL
        off = S[S_XS]
        if noisy:
            mean, reading = quantised_stats(buf[bi:bi + n], off, q)
            bi += n
        else:
            mean = reading = np.rint(off / q) * q if q > 0 else off
        last[0] = mean
        r = ints[I_REC]
        rec[0, r], rec[1, r], rec[2, r] = S[S_T], reading, S[S_XS]
        if cfg[T_VOLTAGE] != 0:
            rec[3, r], rec[4, r], rec[5, r] = ms[MS_FORCE], ms[MS_CURRENT], ms[MS_VOLTAGE]
        else:
            i = force / cfg[T_F_PER_A]
            rec[3, r], rec[4, r] = force, i
            rec[5, r] = cfg[T_R] * i + cfg[T_KE_G] * S[S_V_LAST]
        ints[I_REC] = r + 1
        if not settle:
            continue
        # the means of the last window (the oldest kept is the last one at or before its
        # start), as sim.py keeps them in a list
        means[0, r], means[1, r] = S[S_T], mean
        t0 = S[S_T] - cfg[T_WINDOW]
        head = ints[I_MEAN_HEAD]
        while r - head >= 1 and means[0, head + 1] <= t0 + 1e-9:
            head += 1
        ints[I_MEAN_HEAD] = head
        if means[0, head] <= t0 + 1e-9 and S[S_MODE] == 0:
            lo, hi = means[1, head], means[1, head]
            for j in range(head, r + 1):
                lo, hi = min(lo, means[1, j]), max(hi, means[1, j])
            if hi - lo <= cfg[T_TOL]:
                ints[I_BUF] = bi
                return RESTED
    ints[I_BUF] = bi
    return TIMEOUT


def drive_ticks(plant, sensor, motor_params, force: float, duration_s: float, tick_s: float,
                deadline_s: float, lo: float, hi: float, block: int, settle,
                voltage=None) -> tuple:
    """Run ``ticks`` on a compiled plant and a sensor without drift, resuming it; returns
    (status, records: rows as ``p_loop``'s, the last block's mean).  ``voltage``: (volts,
    mp, ms) of ``motor_arrays`` to hold a voltage instead of ``force`` (``ms`` is updated)."""
    p = motor_params
    cfg = np.zeros(T_SIZE)
    mp, ms = (voltage[1], voltage[2]) if voltage is not None else (np.zeros(7), np.zeros(3))
    if voltage is not None:
        cfg[[T_VOLTAGE, T_VOLTS]] = (1.0, voltage[0])
    cfg[[T_FORCE, T_END, T_TICK, T_DEADLINE, T_LO, T_HI, T_BLOCK, T_Q, T_NOISE]] = (
        force, plant.t + duration_s, tick_s, deadline_s, lo, hi, block, sensor.p.resolution_m,
        float(sensor.p.noise_rms_m > 0))
    if settle is not None:
        cfg[[T_SETTLE, T_WINDOW, T_TOL]] = (1.0, settle.window_s, settle.tol_m)
    cfg[[T_F_PER_A, T_R, T_KE_G]] = (p.force_per_amp_N_per_A, p.resistance_ohm,
                                     p.emf_constant_Vs_per_rad * p.G_rad_per_m)
    size = int(duration_s / tick_s) + 4
    rec, means = np.empty((6, size)), np.empty((2, size))
    ints, last = np.zeros(4, dtype=np.int64), np.array([np.nan])
    state = plant.kernel_state()

    def grow():
        nonlocal rec, means
        rec = np.concatenate([rec, np.empty_like(rec)], axis=1)
        means = np.concatenate([means, np.empty_like(means)], axis=1)
    status = resume(lambda buf: ticks(*state, buf, rec, means, ints, cfg, last, mp, ms), sensor,
                    ints, I_BUF, grow, refill_n=block)
    return status, rec[:, :ints[I_REC]], float(last[0])
