"""The compiled positioning run (procedures/position_kernel.py): where it applies, what it is
given, and its results as run_position reports them.

It applies on the simulator (``SimStage.run_loop``) to the predict rule's runs of the adaptive
and fixed-pulse controllers without a sink or a progress callback (a Monte Carlo's, the bench's)
and without confirmation windows.  Elsewhere, and where it declines, the Python run runs.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from nanopos_cli.backends.p_loop import PLoop
from nanopos_cli.control import adaptive_kernel as law
from nanopos_cli.control.rest import K_SIGMA, PLAN_PRECISION, SHAPE_DT_S
from nanopos_cli.errors import LimitError
from nanopos_cli.physics.fast_plant import CompiledPlant
from nanopos_cli.procedures import position_kernel as pk
from nanopos_cli.procedures.frames import noop
from nanopos_cli.procedures.rest_watch import CHUNK_S, REC_HOLDS

AHEAD = (2, 16, 128)    # noise buffers drawn ahead: first, and again where they ran out
STOP_REASONS = {pk.STOP_WITHIN: "within_tolerance", pk.STOP_MAX_PULSES: "max_pulses",
                pk.STOP_MAX_TIME: "max_time"}
_SCRATCH = threading.local()       # the kernel's work arrays, per thread, kept between runs


def run_compiled(plan, stage, brake, escalate_factor: float, sink=noop,
                 progress=noop) -> dict | None:
    """The run's head of results (run_position's, before the simulator's truth), or None:
    not taken here, the Python run runs.  ``brake``: the P phase's braking curve
    (position.brake_of), ``escalate_factor``: position.ESCALATE_FACTOR."""
    if sink is not noop or progress is not noop or plan.adaptive is None or \
            plan.controller not in ("adaptive", "fixed-pulse") or plan.rest_rule != "predict" \
            or plan.rest_model is None or plan.confirm_windows or \
            not hasattr(stage, "run_loop") or not _p_move_allowed(plan, stage, brake):
        return None
    virgin = plan.rest_model._virgin()
    if not isinstance(virgin, CompiledPlant):
        return None
    args, A, H, out = _arguments(plan, stage, virgin, brake, escalate_factor)
    for ahead in AHEAD:
        A[:] = plan.adaptive.state              # each attempt from the law's state
        reason = stage.run_loop(plan.record_dt_s, ahead, pk.run, *args)
        if reason != pk.D_NOISE:
            break
    if reason != 0:
        return None
    ctrl = plan.adaptive
    ctrl.state[:] = A
    ctrl.amplitude_N = float(A[law.G_AMP])
    for i in range(int(out[pk.O_PULSES])):
        ctrl.record(H[i])
    if out[pk.O_MOTOR]:
        stage.drive_off_at(float(out[pk.O_V_MOTOR]))
    return _results(plan, out)


def _p_move_allowed(plan, stage, b) -> bool:
    """The P move's checks (Stage.p_move) pass: where they would not, the Python run raises
    them (if it gets there)."""
    p = plan.p
    try:
        stage.limits.check_position(plan.target_m)
        stage.limits.check_force(p.max_force_N, "P-control force limit")
    except LimitError:
        return False
    return p.gain_N_per_m > 0 and p.damping_Ns_per_m >= 0 and \
        (b is None or (b.decel_m_per_s2 > 0 and b.gain_Ns_per_m > 0 and b.standoff_m >= 0))


def _scratch(name: str, shape: tuple, dtype=float) -> np.ndarray:
    have = getattr(_SCRATCH, name, None)
    if have is None or have.shape != shape:
        have = np.empty(shape, dtype=dtype)
        setattr(_SCRATCH, name, have)
    return have


def _arguments(plan, stage, virgin, brake, escalate_factor: float) -> tuple:
    """pk.run's arguments after the stage's plant and noise (SimStage.run_loop's), and of
    them the law's state, its records and the results."""
    from nanopos_cli.backends.p_loop_kernel import (
        T_BLOCK,
        T_DEADLINE,
        T_F_PER_A,
        T_HI,
        T_KE_G,
        T_LO,
        T_NOISE,
        T_Q,
        T_R,
        T_SIZE,
        T_TOL,
        T_WINDOW,
    )
    k = stage.loop_constants()
    model, ctrl, p, ps = plan.rest_model, plan.adaptive, plan.p, plan.p_settle
    C = np.zeros(pk.X_SIZE)
    for i, v in ((pk.X_TARGET, plan.target_m), (pk.X_START, plan.start_m),
                 (pk.X_TOL, plan.tolerance_m), (pk.X_P_THR, plan.p_threshold_m),
                 (pk.X_MAX_PULSES, plan.max_pulses), (pk.X_MAX_TIME, plan.max_time_s),
                 (pk.X_AVG, plan.average_samples), (pk.X_GUARD, plan.guard_m),
                 (pk.X_SET_TIMEOUT, plan.settle.timeout_s), (pk.X_BIAS, plan.bias_N),
                 (pk.X_P_TIMEOUT, p.timeout_s), (pk.X_COULOMB, plan.coulomb_N),
                 (pk.X_MAX_AMP, plan.max_amplitude_N), (pk.X_REC_DT, plan.record_dt_s),
                 (pk.X_LO, k["lo_m"]), (pk.X_HI, k["hi_m"]), (pk.X_F_LIMIT, k["max_force_N"]),
                 (pk.X_W_MIN, k["min_width_s"]), (pk.X_W_MAX, k["max_width_s"]),
                 (pk.X_Q, k["resolution_m"]), (pk.X_NOISY, k["noisy"]),
                 (pk.X_F_PER_A, k["force_per_amp"]), (pk.X_R, k["resistance_ohm"]),
                 (pk.X_KE_G, k["ke_g"]), (pk.X_M_BIAS, model.bias_N),
                 (pk.X_HORIZON, model.horizon_s), (pk.X_OBSERVE, model.observe_s),
                 (pk.X_SD, model.reading_sd_m), (pk.X_PATIENCE, plan.settle.window_s),
                 (pk.X_CHUNK, CHUNK_S), (pk.X_ESCALATE, escalate_factor),
                 (pk.X_READS, k["reads"]), (pk.X_K_SIGMA, K_SIGMA),
                 (pk.X_PLAN_PREC, PLAN_PRECISION)):
        C[i] = v
    # the P move's loop as SimStage._p_move_impl configures it (its end set in the run)
    loop = PLoop(plan.target_m, p.gain_N_per_m, p.max_force_N, 0.0, math.inf, p.rate_Hz,
                 p.damping_Ns_per_m, brake, ps.window_s, ps.tol_m,
                 ps.tol_m + 8 * k["noise_rms_m"] + 2 * k["resolution_m"], k["lo_m"],
                 k["hi_m"])
    pcfg = loop.kernel_cfg(k["resolution_m"], k["noisy"], k["force_per_amp"],
                           k["resistance_ohm"], k["ke_g"])
    hist = _scratch("hist", (max(16, int(p.timeout_s * p.rate_Hz) + 2),))
    prec = _scratch("prec", (6, hist.size // loop.record_every + 2))
    pints = np.zeros(3, dtype=np.int64)
    # the tick loop as SimStage._advance configures it (force, end, tick, settle per call)
    tcfg = np.zeros(T_SIZE)
    for i, v in ((T_DEADLINE, math.inf), (T_LO, k["lo_m"]), (T_HI, k["hi_m"]),
                 (T_BLOCK, k["reads"]), (T_Q, k["resolution_m"]), (T_NOISE, k["noisy"]),
                 (T_WINDOW, plan.settle.window_s), (T_TOL, plan.settle.tol_m),
                 (T_F_PER_A, k["force_per_amp"]), (T_R, k["resistance_ohm"]),
                 (T_KE_G, k["ke_g"])):
        tcfg[i] = v
    n_ticks = int(max(plan.settle.timeout_s / 0.2, k["max_width_s"] / 5e-3)) + 8
    trec, tmeans = _scratch("trec", (6, n_ticks)), _scratch("tmeans", (2, n_ticks))
    tints, tlast = np.zeros(4, dtype=np.int64), np.full(1, np.nan)
    mp, ms = np.zeros(7), np.zeros(3)
    # the watch (rest_watch.watch_rest's buffers) and the rest model's pulse response
    size = int(min(model.observe_s, 60.0) / plan.record_dt_s) + 256
    n_chunk = max(1, int(round(CHUNK_S / plan.record_dt_s)))
    wt, wx, wwork = _scratch("wt", (size,)), _scratch("wx", (size,)), _scratch("ww", (2, size))
    wrec, wends = _scratch("wrec", (REC_HOLDS, 6, n_chunk)), _scratch("wends", (REC_HOLDS, 2))
    n = int(math.ceil(model.observe_s / SHAPE_DT_S))
    tau = np.arange(n + 1) * SHAPE_DT_S
    rtimes, rxs, shape = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    vs = virgin.kernel_state()
    cS, cz = np.empty_like(vs[0]), np.empty_like(vs[1])
    A = ctrl.state.copy()
    H = np.empty((plan.max_pulses, law.RECORD_SIZE))
    out = np.full(pk.O_SIZE, np.nan)
    return (*vs, cS, cz, A, H, C, pcfg, hist, prec, pints, tcfg, trec, tmeans, tints, tlast,
            mp, ms, wt, wx, wwork, wrec, wends, tau, rtimes, rxs, shape, out), A, H, out


def _results(plan, out: np.ndarray) -> dict:
    """run_position's results before the simulator's truth, from the kernel's."""
    target = plan.target_m
    p_phase = {"used": bool(out[pk.O_P_USED])}
    if p_phase["used"]:
        p_phase.update(rested=bool(out[pk.O_P_RESTED]), time_s=float(out[pk.O_P_TIME]),
                       error_after_m=float(out[pk.O_P_ERR_AFTER]))
    peak = float(out[pk.O_PEAK])
    return {
        "controller": plan.controller,
        "target_m": target, "start_m": plan.start_m,
        "final_error_m": target - float(out[pk.O_X]),
        "pulses": int(out[pk.O_PULSES]),
        "settle_time_s": float(out[pk.O_T]),
        "stop_reason": STOP_REASONS[int(out[pk.O_STOP])],
        "tolerance_m": plan.tolerance_m,
        "reading_uncertainty_m": plan.guard_m,
        "p_phase": p_phase,
        "amplitude_escalations": int(out[pk.O_ESC]),
        "rest_rule": plan.rest_rule,
        "rest_watch": {"observed_s": float(out[pk.O_OBS]), "decided": int(out[pk.O_DECIDED]),
                       "fallbacks": int(out[pk.O_FALLBACKS])},
        "overshoot_m": max(0.0, (peak - target) * (1 if target >= plan.start_m else -1)),
    }
