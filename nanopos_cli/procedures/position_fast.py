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
from nanopos_cli.backends.p_loop_kernel import T_SIZE
from nanopos_cli.control import adaptive_kernel as law
from nanopos_cli.control.rest import K_SIGMA, PLAN_PRECISION
from nanopos_cli.control.rest_fit import ACC_SIZE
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
    virgin = plan.rest_model.virgin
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


def _p_move_allowed(plan, stage, brake) -> bool:
    """The P move's checks (Stage.check_p_move) pass: where they would not, the Python run
    raises them (if it gets there)."""
    p = plan.p
    try:
        stage.check_p_move(plan.target_m, p.gain_N_per_m, p.max_force_N, p.damping_Ns_per_m,
                           brake)
    except LimitError:
        return False
    return True


def _work(hist_n: int, prec_n: int, ticks_n: int, watch_n: int, chunk_n: int, tau_n: int,
          plant_n: tuple, pulses_n: int) -> tuple:
    """The kernel's work arrays, kept per thread and sizes (runs of different plans alternate
    without allocating; the kernel sets what it reads): the P loop's (history, records,
    ints), the tick loop's (records, means, ints, last mean, motor arrays), the watch's
    (times, readings, fit rows, sums, hold records and reads), the rest model's (times,
    positions, shape, the clone's state), the law's (state, records) and the results."""
    kept = getattr(_SCRATCH, "work", None)
    if kept is None:
        kept = _SCRATCH.work = {}
    key = (hist_n, prec_n, ticks_n, watch_n, chunk_n, tau_n, plant_n, pulses_n)
    have = kept.get(key)
    if have is None:
        if len(kept) > 16:
            kept.clear()
        e = np.empty
        have = kept[key] = (
            e(hist_n), e((6, prec_n)), np.zeros(3, dtype=np.int64),
            e((6, ticks_n)), e((2, ticks_n)), np.zeros(4, dtype=np.int64), e(1), np.zeros(7),
            np.zeros(3),
            e(watch_n), e(watch_n), e((2, watch_n)), np.zeros(ACC_SIZE),
            e((REC_HOLDS, 6, chunk_n)), e((REC_HOLDS, 2)),
            e(tau_n), e(tau_n), e(tau_n), e(plant_n[0]), e(plant_n[1]),
            e(law.STATE_SIZE), e((pulses_n, law.RECORD_SIZE)), e(pk.O_SIZE))
    return have


def _arguments(plan, stage, virgin, brake, escalate_factor: float) -> tuple:
    """pk.run's arguments after the stage's plant and noise (SimStage.run_loop's), and of
    them the law's state, its records and the results."""
    k = stage.loop_constants()
    model, p, ps, settle = plan.rest_model, plan.p, plan.p_settle, plan.settle
    C = np.array([                       # in the order of position_kernel's X_*
        plan.target_m, plan.start_m, plan.tolerance_m, plan.p_threshold_m, plan.max_pulses,
        plan.max_time_s, plan.average_samples, plan.guard_m, settle.timeout_s,
        plan.bias_N, p.timeout_s, plan.coulomb_N, plan.max_amplitude_N, plan.record_dt_s,
        k["lo_m"], k["hi_m"], k["max_force_N"], k["min_width_s"], k["max_width_s"],
        k["resolution_m"], k["noisy"], k["force_per_amp"], k["resistance_ohm"], k["ke_g"],
        model.bias_N, model.horizon_s, model.observe_s, model.reading_sd_m,
        settle.window_s, CHUNK_S, escalate_factor, k["reads"], K_SIGMA, PLAN_PRECISION],
        dtype=float)
    # the P move's loop as SimStage._p_move_impl configures it (its end set in the run)
    loop = PLoop(plan.target_m, p.gain_N_per_m, p.max_force_N, 0.0, math.inf, p.rate_Hz,
                 p.damping_Ns_per_m, brake, ps.window_s, ps.tol_m,
                 ps.tol_m + 8 * k["noise_rms_m"] + 2 * k["resolution_m"], k["lo_m"],
                 k["hi_m"])
    pcfg = loop.kernel_cfg(k["resolution_m"], k["noisy"], k["force_per_amp"],
                           k["resistance_ohm"], k["ke_g"])
    # the tick loop as SimStage._advance configures it (force, end, tick, settle per call)
    tcfg = np.array([                    # in the order of p_loop_kernel's T_*
        0.0, 0.0, 0.0, math.inf, k["lo_m"], k["hi_m"], k["reads"], k["resolution_m"],
        k["noisy"], 0.0, settle.window_s, settle.tol_m, k["force_per_amp"],
        k["resistance_ohm"], k["ke_g"], 0.0, 0.0], dtype=float)
    assert C.size == pk.X_SIZE and tcfg.size == T_SIZE
    hist_n = max(16, int(p.timeout_s * p.rate_Hz) + 2)
    vs = virgin.kernel_state()
    work = _work(hist_n, hist_n // loop.record_every + 2,
                 int(max(settle.timeout_s / 0.2, k["max_width_s"] / 5e-3)) + 8,
                 int(min(model.observe_s, 60.0) / plan.record_dt_s) + 256,
                 max(1, int(round(CHUNK_S / plan.record_dt_s))), model.tau_s.size,
                 (vs[0].size, vs[1].size), plan.max_pulses)
    (hist, prec, pints, trec, tmeans, tints, tlast, mp, ms, wt, wx, wwork, wacc, wrec, wends,
     rtimes, rxs, shape, cS, cz, A, H, out) = work
    return (*vs, cS, cz, A, H, C, pcfg, hist, prec, pints, tcfg, trec, tmeans, tints, tlast,
            mp, ms, wt, wx, wwork, wacc, wrec, wends, model.tau_s, rtimes, rxs, shape,
            out), A, H, out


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
