"""A positioning run on the simulator compiled (numba): procedures/position.py's run with the
predict rule, from the first reading to the stop, in one call (issue 15: the Python between
the compiled parts cost 0.4 ms of a 2.8 s run on the paper stage).

It is the Python run's steps in the same order on the same kernels: the stage's operations as
backends/sim.py does them (``p_loop``, ``ticks``, the watch's holds of rest_watch_kernel.py and
their block reads), the rest model's pulse response (control/rest.py), the adaptive law
(control/adaptive_kernel.py) and the rest rule (control/rest_fit.py).  It runs on copies of
the plant's and the law's state with the sensor's noise drawn ahead; where it meets what it does
not take (a limit, the travel's end, a deadline, more noise than was drawn, more records than
it has room for) it declines, and the Python run takes the whole run from the untouched state.
procedures/position_fast.py prepares and commits it; tests/test_position_kernel.py holds it
equal to the Python run, field for field.
"""

from __future__ import annotations

import math

from nanopos_cli.backends.p_loop import DEADLINE, NEED_NOISE, RESTED, TRAVEL
from nanopos_cli.backends.p_loop_kernel import (
    C_T_END,
    I_BUF,
    I_REC,
    T_END,
    T_FORCE,
    T_SETTLE,
    T_TICK,
    p_loop,
    ticks,
)
from nanopos_cli.control import adaptive_kernel as law
from nanopos_cli.control.rest_fit import PULSE, READ_ON, decide_code
from nanopos_cli.physics.exact import round_sig
from nanopos_cli.physics.jit import njit
from nanopos_cli.physics.kernel import S_T, S_V, S_V_LAST, S_XS
from nanopos_cli.physics.kernel_response import pulse_response
from nanopos_cli.procedures.rest_watch_kernel import block_mean, next_buffer, room, watch

# the run's configuration (position_fast.py fills it)
(X_TARGET, X_START, X_TOL, X_P_THR, X_MAX_PULSES, X_MAX_TIME, X_AVG, X_GUARD, X_SET_TIMEOUT,
 X_BIAS, X_P_TIMEOUT, X_COULOMB, X_MAX_AMP, X_REC_DT, X_LO, X_HI, X_F_LIMIT, X_W_MIN,
 X_W_MAX, X_Q, X_NOISY, X_F_PER_A, X_R, X_KE_G, X_M_BIAS, X_HORIZON, X_OBSERVE, X_SD,
 X_PATIENCE, X_CHUNK, X_ESCALATE, X_READS, X_K_SIGMA, X_PLAN_PREC) = range(34)
X_SIZE = 34
# its results
(O_DONE, O_DECLINED, O_X, O_PULSES, O_STOP, O_P_USED, O_P_RESTED, O_P_TIME, O_P_ERR_AFTER,
 O_ESC, O_OBS, O_DECIDED, O_FALLBACKS, O_PEAK, O_MOTOR, O_V_MOTOR, O_T) = range(17)
O_SIZE = 17
STOP_WITHIN, STOP_MAX_PULSES, STOP_MAX_TIME = 1, 2, 3
# why it declined: the noise drawn ran out; records full (or a deadline); the travel's end;
# a limit; the watch's buffers full
(D_NOISE, D_SPACE, D_TRAVEL, D_LIMIT, D_WATCH) = range(1, 6)


@njit(cache=True, refcounts=False)
def _peak(peak, xs, n, up):
    """The overshoot's extreme so far over n true positions."""
    for i in range(n):
        peak = max(peak, xs[i]) if up else min(peak, xs[i])
    return peak


@njit(cache=True, refcounts=False)
def _spring(mS, mz, mP, mk, md, md_in, mW, mFR, mPH, mKN, cS, cz, force, width, bias,
            horizon, tau, times, xs, shape):
    """RestModel._simulate on a clone of the model's virgin plant: (the coast to the stop, the
    shape's length (0: no spring-back), the spring-back's amplitude); the shape in ``shape``."""
    for i in range(mS.size):
        cS[i] = mS[i]
    for i in range(mz.size):
        cz[i] = mz[i]
    t_end, t_stop, x_rest = pulse_response(cS, cz, mP, mk, md, md_in, mW, mFR, mPH, mKN,
                                           force + bias, width, tau, times, xs, horizon)
    amp = xs[0] - x_rest
    if abs(amp) < 1e-15:
        return t_stop - t_end, 0, amp
    for j in range(tau.size):
        shape[j] = (xs[j] - x_rest) / amp
    return t_stop - t_end, tau.size, amp


@njit(cache=True, refcounts=False)
def _read(S, noise, N, n, C):
    """stage.read_position(n); NaN where the noise drawn cannot hold it."""
    noisy = C[X_NOISY] != 0
    if not room(N, n, noisy):
        return math.nan
    mean, N[2] = block_mean(S[S_XS], noise[N[0]:N[0] + N[1]], N[2], n, noisy, C[X_Q])
    return mean


@njit(cache=True, refcounts=False)
def _ticks(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans, tints, tlast,
           mp, ms, force, duration, tick, settle):
    """sim._advance at a constant force through ``ticks``, the noise switched to the next
    buffer drawn where it asks for one; the status, or -1 where none is drawn or its records
    run out."""
    tcfg[T_FORCE], tcfg[T_END], tcfg[T_TICK] = force, S[S_T] + duration, tick
    tcfg[T_SETTLE] = 1.0 if settle else 0.0
    for i in range(tints.size):
        tints[i] = 0
    tints[I_BUF] = N[2]
    while True:
        status = ticks(S, z, P, k, d, d_in, W, FR, PH, KN, noise[N[0]:N[0] + N[1]], trec,
                       tmeans, tints, tcfg, tlast, mp, ms)
        N[2] = tints[I_BUF]
        if status != NEED_NOISE:
            return status if status <= TRAVEL else -1
        if not next_buffer(N):
            return -1
        tints[I_BUF] = 0


@njit(cache=True, refcounts=False)
def _settle(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans, tints, tlast,
            mp, ms, C, out):
    """stage.settle(plan.settle): a read, no drive until a rest window (the tick loop), a
    read.  0, or the reason to decline."""
    if math.isnan(_read(S, noise, N, int(C[X_READS]), C)):
        return D_NOISE
    status = _ticks(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans, tints,
                    tlast, mp, ms, 0.0, C[X_SET_TIMEOUT], 0.2, True)
    if status < 0 or status == DEADLINE or status == TRAVEL:
        return D_TRAVEL if status == TRAVEL else D_SPACE
    if tints[I_REC] > 0:                        # the amplifier as the last tick left it
        out[O_MOTOR], out[O_V_MOTOR] = 1.0, S[S_V_LAST]
    if math.isnan(_read(S, noise, N, int(C[X_READS]), C)):
        return D_NOISE
    return 0


@njit(cache=True, refcounts=False)
def run(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, mS, mz, mP, mk, md, md_in, mW, mFR, mPH,
        mKN, cS, cz, A, H, C, pcfg, hist, prec, pints, tcfg, trec, tmeans, tints, tlast, mp, ms,
        wt, wx, wwork, wacc, wrec, wends, tau, rtimes, rxs, shape, out):
    """The run (position.run_position's steps); ``out`` gets its results (O_*), H the law's
    record of each pulse.  Returns 0, or the reason it declined (D_*)."""
    noisy, q, reads = C[X_NOISY] != 0, C[X_Q], int(C[X_READS])
    avg = int(C[X_AVG])
    t_start, target = S[S_T], C[X_TARGET]
    up = target >= C[X_START]
    out[O_MOTOR] = 0.0
    x = _read(S, noise, N, avg, C)
    if math.isnan(x):
        return D_NOISE
    peak = x
    out[O_P_USED], pulses, esc, must = 0.0, 0, 0, False
    obs, decided, fallbacks = 0.0, 0, 0
    if abs(target - x) > C[X_P_THR]:
        if math.isnan(_read(S, noise, N, reads, C)):          # the move's first read
            return D_NOISE
        pcfg[C_T_END] = S[S_T] + C[X_P_TIMEOUT]
        for i in range(pints.size):
            pints[i] = 0
        pints[I_BUF] = N[2]
        while True:
            status = p_loop(S, z, P, k, d, d_in, W, FR, PH, KN, noise[N[0]:N[0] + N[1]], hist,
                            prec, pints, pcfg)
            N[2] = pints[I_BUF]
            if status != NEED_NOISE:
                break
            if not next_buffer(N):
                return D_NOISE
            pints[I_BUF] = 0
        if status == DEADLINE or status > TRAVEL:
            return D_SPACE
        if status == TRAVEL:
            return D_TRAVEL
        out[O_MOTOR], out[O_V_MOTOR] = 1.0, S[S_V]                  # the drive off
        if math.isnan(_read(S, noise, N, reads, C)):
            return D_NOISE
        peak = _peak(peak, prec[2], pints[I_REC], up)
        out[O_P_USED], out[O_P_RESTED] = 1.0, 1.0 if status == RESTED else 0.0
        out[O_P_TIME] = S[S_T] - t_start
        # the rest known after the P phase (position._rest_known_after_p)
        x = _read(S, noise, N, avg, C)
        if math.isnan(x):
            return D_NOISE
        _, _, amp = _spring(mS, mz, mP, mk, md, md_in, mW, mFR, mPH, mKN, cS, cz,
                            round_sig(abs(A[law.G_AMP]), 4), round_sig(A[law.G_MAX_W], 3),
                            C[X_M_BIAS], C[X_HORIZON], tau, rtimes, rxs, shape)
        known = decide_code(True, x, x, abs(amp) / C[X_K_SIGMA], True, target,
                            C[X_TOL], C[X_GUARD], C[X_K_SIGMA], C[X_PLAN_PREC], False,
                            0.0) == PULSE
        if not known:
            why = _settle(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans,
                          tints, tlast, mp, ms, C, out)
            if why:
                return why
        x = _read(S, noise, N, avg, C)
        if math.isnan(x):
            return D_NOISE
        out[O_P_ERR_AFTER] = target - x
    stop = 0
    while True:
        e = target - x
        if abs(e) + C[X_GUARD] <= C[X_TOL] and not must:
            stop = STOP_WITHIN
            break
        if pulses >= int(C[X_MAX_PULSES]):
            stop = STOP_MAX_PULSES
            break
        if S[S_T] - t_start > C[X_MAX_TIME]:
            stop = STOP_MAX_TIME
            break
        direction, width, force = law.command(A, e)
        pulses += 1
        # stage.pulse(force + bias, width, None)
        f = force + C[X_BIAS]
        if not math.isfinite(f) or abs(f) > C[X_F_LIMIT] or not math.isfinite(width) or \
                not (C[X_W_MIN] <= width <= C[X_W_MAX]):
            return D_LIMIT
        if math.isnan(_read(S, noise, N, reads, C)):
            return D_NOISE
        status = _ticks(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans,
                        tints, tlast, mp, ms, f, width, min(5e-3, width), False)
        if status < 0 or status == DEADLINE or status == TRAVEL:
            return D_TRAVEL if status == TRAVEL else D_SPACE
        peak = _peak(peak, trec[2], tints[I_REC], up)
        out[O_MOTOR], out[O_V_MOTOR] = 1.0, S[S_V]                  # the drive off
        if math.isnan(_read(S, noise, N, reads, C)):
            return D_NOISE
        # the rest model's spring-back after this pulse, and the watch
        stop_after, ns, amp = _spring(mS, mz, mP, mk, md, md_in, mW, mFR, mPH, mKN, cS, cz,
                                      round_sig(force, 4), round_sig(width, 3), C[X_M_BIAS],
                                      C[X_HORIZON], tau, rtimes, rxs, shape)
        pulse_end = S[S_T]
        t_stop = pulse_end + stop_after
        n, ny, skip = 0, 0, 0.3 * stop_after + 5e-3
        for i in range(wacc.size):
            wacc[i] = 0.0
        while True:
            (status, ended, n, ny, done, skip, code, rest, now, se, m, consistent,
             elapsed) = watch(S, z, P, k, d, d_in, W, FR, PH, KN, C[X_LO], C[X_HI], noise, N,
                              noisy, q, reads, C[X_F_PER_A], C[X_R], C[X_KE_G], C[X_CHUNK],
                              C[X_REC_DT], t_stop, pulse_end, wt, wx, n, ny, skip, wrec,
                              wends, tau[:ns], shape[:ns], C[X_SD], C[X_K_SIGMA], wwork,
                              wacc, C[X_PATIENCE], C[X_OBSERVE], target, C[X_TOL], C[X_GUARD],
                              C[X_PLAN_PREC])
            if status != 0:
                return D_TRAVEL
            for c in range(done):
                peak = _peak(peak, wrec[c, 2], wrec.shape[2], up)
            if done:
                out[O_MOTOR], out[O_V_MOTOR] = 1.0, S[S_V_LAST]
            if ended:
                break
            if not done:                        # more noise than was drawn, or no room
                return D_NOISE if noisy and N[3] == 0 else D_WATCH
        obs += elapsed
        if code != READ_ON:
            decided += 1
            x_new, must = rest, code == PULSE
        else:                                   # the window rule's rest, then a read
            fallbacks += 1
            why = _settle(S, z, P, k, d, d_in, W, FR, PH, KN, noise, N, tcfg, trec, tmeans,
                          tints, tlast, mp, ms, C, out)
            if why:
                return why
            peak = _peak(peak, trec[2], tints[I_REC], up)
            x_new, must = _read(S, noise, N, avg, C), False
            if math.isnan(x_new):
                return D_NOISE
        moved = x_new - x
        law.update(A, direction, width, moved, H[pulses - 1])
        if A[law.G_ADAPT] != 0 and moved * direction < A[law.G_DEAD] and \
                law.at_floor(A, direction, width):
            if law.escalate(A, C[X_ESCALATE], C[X_COULOMB], C[X_MAX_AMP]):
                esc += 1
        x = x_new
    out[O_X], out[O_PULSES], out[O_STOP], out[O_ESC] = x, pulses, stop, esc
    out[O_OBS], out[O_DECIDED], out[O_FALLBACKS], out[O_PEAK] = obs, decided, fallbacks, peak
    out[O_T] = S[S_T] - t_start
    return 0
