"""One pulse and the reading at rest after it, and whether the first pulse after the P phase
must wait for the rest: the step-by-step positioning run's (procedures/position.py)."""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends import readings
from nanopos_cli.backends.base import OpResult, Stage
from nanopos_cli.control.rest import K_SIGMA, RestEstimate, decide
from nanopos_cli.procedures.frames import Sink, record
from nanopos_cli.procedures.rest_watch import watch_rest


def rest_known_after_p(plan, stage: Stage) -> bool:
    """Predict rule after the P phase (which ended on its own rest window): the spring-back
    still to come is at most the model's largest (a fully slipped contact); if the error is
    known well enough with that bound, the first pulse need not wait for it."""
    if plan.rest_rule != "predict" or plan.rest_model is None or plan.adaptive is None:
        return False
    x = stage.read_position(plan.average_samples)
    bound = plan.rest_model.largest_amplitude_m(plan.adaptive.amplitude_N,
                                                plan.adaptive.max_width_s)
    est = RestEstimate(x, x, bound / K_SIGMA, plan.average_samples, True)
    return decide(est, plan.target_m, plan.tolerance_m, plan.guard_m) == "pulse"


def contact_after_p(plan, op: OpResult) -> None:
    """Below the step: the planner's twin starts from a contact strained the way the P phase
    last pushed (the sign of its last force; none: a virgin contact)."""
    planner = plan.adaptive.planner if plan.adaptive is not None else None
    if planner is not None:
        f = np.asarray(op.samples.get("force_N", ()), float)
        pushed = f[np.flatnonzero(f)]
        planner.restart(float(np.sign(pushed[-1])) if pushed.size else 0.0)


def pulse_to_rest(plan, stage: Stage, cmd, b_used: float, sink: Sink, index: int,
                  watched: dict) -> tuple[float, list[OpResult], str | None,
                                          RestEstimate | None]:
    """One pulse, then the reading at rest: the window rule waits for a settle window on the
    device; the predict rule watches the readings (procedures/rest_watch.py) and falls back
    to the window rule when they do not decide within REST_OBSERVE_WINDOWS windows.  The
    decision: the watch's "stop" (its fit's margin is its own standard error: below the
    sensor's step the plan's guard there is the quantiser's bias alone) or "pulse" (its
    estimate may lie inside the tolerance without the margin a stop needs), None for a mean
    of readings at rest; last, the watch's fit that gave the estimate (None: that mean)."""
    predict = plan.rest_rule == "predict" and plan.rest_model is not None
    op = stage.pulse(cmd.force_N + plan.bias_N, cmd.width_s, None if predict else plan.settle)
    record(sink, op, phase="pulse", pulse_index=index, width_s=cmd.width_s, b_estimate=b_used)
    if not predict:
        return stage.read_position(plan.average_samples), [op], None, None
    sb = plan.rest_model.after_pulse(cmd.force_N, cmd.width_s)
    w = watch_rest(stage, plan.rest_model, sb, stage.now(), plan.target_m, plan.tolerance_m,
                   plan.watch_guard_m, plan.rest_model.observe_s, plan.record_dt_s, sink, index,
                   patience_s=plan.settle.window_s)
    watched["observed_s"] += w.observed_s
    if w.decision is not None:
        watched["decided"] += 1
        return w.estimate.position_m, [op] + w.ops, w.decision, w.estimate
    watched["fallbacks"] += 1
    rest = stage.settle(plan.settle)
    record(sink, rest, phase="settle", pulse_index=index, width_s=float("nan"),
           b_estimate=float("nan"))
    return stage.read_position(plan.average_samples), [op] + w.ops + [rest], None, None


def final_estimate(plan, stage: Stage, x: float, fit, last) -> dict:
    """The final estimate, its standard deviation and the creep the model predicts still to
    come at the stop (m, signed, positive towards +x): the rest watch's fit (its rest minus
    where it puts the stage now, and its standard error); after a rest window, the mean of
    the readings and the model's spring-back left after the last pulse (None without a
    pulse or a model)."""
    if fit is not None:
        return {"estimate_m": x, "estimate_sd_m": fit.se_m,
                "predicted_creep_m": fit.position_m - fit.now_m}
    creep = None
    if last is not None and plan.rest_model is not None:
        cmd, t_end = last
        sb = plan.rest_model.after_pulse(cmd.force_N, cmd.width_s)
        tau = np.array([stage.now() - t_end - sb.stop_after_s])
        creep = float(sb.amplitude_m * sb.y(tau)[0])
    return {"estimate_m": x, "estimate_sd_m": (plan.derived or {}).get("estimate_sd_m"),
            "predicted_creep_m": creep}


def pulse_end(op: OpResult, width_s: float, stage: Stage) -> float:
    """When a pulse's force ended, on the stage clock (from its capture; without one, now)."""
    t = op.samples.get("time_s", ())
    return readings.pulse_end_s(float(t[0]), width_s) if len(t) else stage.now()
