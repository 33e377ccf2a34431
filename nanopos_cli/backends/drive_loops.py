"""The simulator's force ramp, its tracking loop and its fine capture compiled (numba), with
the plant of physics/kernel.py: the loops of backends/sim.py ``_ramp_loop`` (the force raised
every millisecond, one reading after each, stopped at the breakaway or the ramp's end),
``_track_impl`` (a P-P loop on the reading, one force per sample of a reference) and
``_capture`` (a hold read at 1 kHz, the rest watch's: some 20 per positioning run).

Resumable as the P loop is (backends/p_loop_kernel.py): it returns NEED_NOISE where the
sensor's ``scalar`` would draw a fresh noise buffer, and NEED_SPACE when its records are full,
so the random stream and every number are the Python loop's (tests/test_kernel.py).
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.backends.p_loop import DEADLINE, NEED_NOISE, NEED_SPACE, TIMEOUT, TRAVEL
from nanopos_cli.backends.p_loop_kernel import reading, resume
from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import S_T, S_V, S_XS, advance, capture

# configuration
(R_RATE, R_MAX_F, R_DEADLINE, R_LO, R_HI, R_Q, R_NOISE, R_EVERY, R_TOL, R_X0, R_F_PER_A, R_R,
 R_KE_G) = range(13)
R_SIZE = 13
# state carried across resumptions: the force, the speed before its last step, the breakaway
O_F, O_V_BEFORE, O_BROKE = range(3)
# ints: buffer index, records so far, steps so far
I_BUF, I_REC, I_STEPS = range(3)
BROKE = 6                      # a status of its own: the reading moved by the tolerance


@njit(cache=True, refcounts=False)
def ramp(S, z, P, k, d, d_in, W, FR, PH, KN, buf, rec, ints, cfg, out):
    """``_ramp_impl``'s loop; the status: TIMEOUT (the ramp reached its end), BROKE,
    DEADLINE, TRAVEL (the plant state is after the step that left), NEED_NOISE, NEED_SPACE."""
    dt = 1e-3                   # the device updates the force every ms
    sign = 1.0 if cfg[R_RATE] > 0 else -1.0
    q, noisy, every = cfg[R_Q], cfg[R_NOISE] != 0, int(cfg[R_EVERY])
    bi = ints[I_BUF]
    f = out[O_F]
    while abs(f) < cfg[R_MAX_F]:
        if S[S_T] >= cfg[R_DEADLINE]:
            ints[I_BUF] = bi
            return DEADLINE
        if noisy and bi >= buf.size:
            ints[I_BUF] = bi
            return NEED_NOISE
        if ints[I_REC] >= rec.shape[1]:
            ints[I_BUF] = bi
            return NEED_SPACE
        f = min(cfg[R_MAX_F], abs(f) + abs(cfg[R_RATE]) * dt) * sign
        out[O_F], out[O_V_BEFORE] = f, S[S_V]
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, dt)
        if S[S_XS] < cfg[R_LO] or S[S_XS] > cfg[R_HI]:
            ints[I_BUF] = bi
            return TRAVEL
        ints[I_STEPS] += 1
        xm, bi = reading(S[S_XS], buf, bi, noisy, q)
        if ints[I_STEPS] % every == 0:
            r = ints[I_REC]
            i = f / cfg[R_F_PER_A]
            rec[0, r], rec[1, r], rec[2, r], rec[3, r] = S[S_T], xm, S[S_XS], f
            rec[4, r], rec[5, r] = i, cfg[R_R] * i + cfg[R_KE_G] * out[O_V_BEFORE]
            ints[I_REC] = r + 1
        if (xm - cfg[R_X0]) * sign >= cfg[R_TOL]:
            out[O_BROKE] = f
            ints[I_BUF] = bi
            return BROKE
    ints[I_BUF] = bi
    return TIMEOUT


def drive_ramp(plant, sensor, motor_params, rate: float, max_force: float, deadline_s: float,
               lo: float, hi: float, x0: float, motion_tol: float, every: int) -> tuple:
    """Run ``ramp`` on a compiled plant and a sensor without drift, resuming it; returns
    (status, records: rows as ``p_loop``'s, the last force, the speed before its step, the
    breakaway force or None)."""
    p = motor_params
    cfg = np.zeros(R_SIZE)
    cfg[:] = (rate, max_force, deadline_s, lo, hi, sensor.p.resolution_m,
              float(sensor.p.noise_rms_m > 0), every, motion_tol, x0, p.force_per_amp_N_per_A,
              p.resistance_ohm, p.emf_constant_Vs_per_rad * p.G_rad_per_m)
    steps = max_force / max(abs(rate), 1e-300) / 1e-3
    rec = np.empty((6, int(min(steps, 2.0 ** 16)) // every + 4))
    ints, out = np.zeros(3, dtype=np.int64), np.array([0.0, math.nan, math.nan])
    state = plant.kernel_state()

    def grow():
        nonlocal rec
        rec = np.concatenate([rec, np.empty_like(rec)], axis=1)
    status = resume(lambda buf: ramp(*state, buf, rec, ints, cfg, out), sensor, ints, I_BUF,
                    grow)
    broke = float(out[O_BROKE]) if status == BROKE else None
    return status, rec[:, :ints[I_REC]], float(out[O_F]), float(out[O_V_BEFORE]), broke


# ``follow``'s configuration
(F_DT, F_KP, F_KV, F_MAX_F, F_DEADLINE, F_LO, F_HI, F_Q, F_NOISE, F_F_PER_A, F_R,
 F_KE_G) = range(12)
F_SIZE = 12
# ints: buffer index, samples done; out: the last reading


@njit(cache=True, refcounts=False)
def follow(S, z, P, k, d, d_in, W, FR, PH, KN, buf, ref, rec, ints, cfg, last):
    """``_track_impl``'s loop from sample ints[1] of ``ref``: read, the P-P force on the
    reading (and its difference from the last), recorded, one advance; the status: TIMEOUT
    (the reference done), DEADLINE, TRAVEL (after the step that left) or NEED_NOISE."""
    dt, q, noisy, mf = cfg[F_DT], cfg[F_Q], cfg[F_NOISE] != 0, cfg[F_MAX_F]
    bi = ints[0]
    while ints[1] < ref.size:
        if S[S_T] >= cfg[F_DEADLINE]:
            ints[0] = bi
            return DEADLINE
        if noisy and bi >= buf.size:
            ints[0] = bi
            return NEED_NOISE
        xm, bi = reading(S[S_XS], buf, bi, noisy, q)
        v_est = (xm - last[0]) / dt
        last[0] = xm
        f = max(-mf, min(mf, cfg[F_KV] * (cfg[F_KP] * (ref[ints[1]] - xm) - v_est)))
        r = ints[1]
        i = f / cfg[F_F_PER_A]
        rec[0, r], rec[1, r], rec[2, r], rec[3, r] = S[S_T], xm, S[S_XS], f
        rec[4, r], rec[5, r] = i, cfg[F_R] * i + cfg[F_KE_G] * S[S_V]
        ints[1] = r + 1
        advance(S, z, P, k, d, d_in, W, FR, PH, KN, f, dt)
        if S[S_XS] < cfg[F_LO] or S[S_XS] > cfg[F_HI]:
            ints[0] = bi
            return TRAVEL
    ints[0] = bi
    return TIMEOUT


def drive_follow(plant, sensor, motor_params, ref, rate_Hz: float, kp: float, kv: float,
                 max_force: float, deadline_s: float, lo: float, hi: float,
                 x_prev: float) -> tuple:
    """Run ``follow`` on a compiled plant and a sensor without drift, resuming it; returns
    (status, records: rows as ``p_loop``'s)."""
    p = motor_params
    cfg = np.zeros(F_SIZE)
    cfg[:] = (1.0 / rate_Hz, kp, kv, max_force, deadline_s, lo, hi, sensor.p.resolution_m,
              float(sensor.p.noise_rms_m > 0), p.force_per_amp_N_per_A, p.resistance_ohm,
              p.emf_constant_Vs_per_rad * p.G_rad_per_m)
    ref = np.ascontiguousarray(ref, dtype=float)
    rec = np.empty((6, ref.size))
    ints, last = np.zeros(2, dtype=np.int64), np.array([float(x_prev)])
    state = plant.kernel_state()
    status = resume(lambda buf: follow(*state, buf, ref, rec, ints, cfg, last), sensor, ints, 0)
    return status, rec[:, :ints[1]]


@njit(cache=True, refcounts=False)
def capture_rows(S, z, P, k, d, d_in, W, FR, PH, KN, force, t_start, dt, duration, deadline,
                 lo, hi, buf, bi, noisy, q, rows):
    """sim.py ``_capture`` in one call: the capture times (``t_start`` + dt, 2 dt, ..., the
    last at ``t_start + duration``; n = rows' length) in rows[0], the true positions (the
    plant's fine capture, kernel.capture) in rows[2], and where the noise buffer ``buf``
    holds them from ``bi`` on, the readings (the sensor's ``measure``: the true position plus
    the noise, quantised to q) in rows[1].  Returns (captures done, the capture's status,
    True when the readings were filled)."""
    n = rows.shape[1]
    times, true = rows[0], rows[2]
    for j in range(n):
        times[j] = t_start + dt * (j + 1)
    times[n - 1] = t_start + duration
    done, status = capture(S, z, P, k, d, d_in, W, FR, PH, KN, force, times, true, 0,
                           deadline, lo, hi)
    if noisy and bi + done > buf.size:
        return done, status, False          # the sensor draws its next buffer first
    for j in range(done):
        rows[1, j], bi = reading(true[j], buf, bi, noisy, q)
    return done, status, True
