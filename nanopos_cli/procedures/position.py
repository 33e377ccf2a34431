"""Closed-loop positioning: the plan (checked against the limits before anything moves), then P
control until the stage rests and adaptive pulse width until the reading is within tolerance."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.backends.base import OpResult, Settle, Stage
from nanopos_cli.config import derived
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import force_value
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.control.adaptive import AdaptivePulseWidth
from nanopos_cli.control.net_move import NetMovePlanner
from nanopos_cli.control.pcontrol import PControl
from nanopos_cli.control.rest import HISTORY_SPREAD_MAX, RestModel, history_spread
from nanopos_cli.errors import BackendError, LimitError
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.experiment import Experiment
from nanopos_cli.procedures.frames import Progress, Sink, brake_of, noop, record
from nanopos_cli.procedures.position_floor import (
    check_tolerance,
    dither_bias,
    floor_terms,
    reading_uncertainty,
)
from nanopos_cli.procedures.pulse_rest import (
    contact_after_p,
    final_estimate,
    pulse_end,
    pulse_to_rest,
    rest_known_after_p,
)


@dataclass(frozen=True)
class PositionPlan:
    target_m: float
    start_m: float
    controller: str
    tolerance_m: float
    p_threshold_m: float
    max_pulses: int
    max_time_s: float
    average_samples: int
    guard_m: float
    settle: Settle
    bias_N: float
    p: PControl
    adaptive: AdaptivePulseWidth | None
    p_settle: Settle = Settle(0.5, 10e-9, 30.0)
    derived: dict | None = None       # the profile-relative quantities, resolved (SI)
    hold_s: float = 0.0               # simulator: the no-drive hold after the stop
    coulomb_N: float = 0.0            # the model's (local) Coulomb friction at the target
    max_amplitude_N: float = 0.0      # escalated pulse amplitudes stay below this
    confirm_windows: int = 0          # rest windows waited again before a stop is final
    sensor_step_m: float = 10e-9
    rest_rule: str = "predict"        # predict (control/rest.py) or window (settle windows)
    rest_model: RestModel | None = field(default=None, metadata={"internal": True})  # not printed
    record_dt_s: float = 1e-3         # the predict rule's captures: the sensor's rate, 1 ms at most
    # the rest watch's guard (its fit's standard error is its own margin): the quantiser's
    # bias below the sensor's step, else guard_m
    watch_guard_m: float = 0.0

    def fresh(self) -> "PositionPlan":
        """This plan for one more run: the adaptive law as planned (a run adapts it); the
        rest model is shared (its caches are the model's answers, the same for every run)."""
        return self if self.adaptive is None else dataclasses.replace(
            self, adaptive=self.adaptive.fresh())


ESCALATE_FACTOR = 1.1   # the amplitude after a longest pulse that did not break away
AGED_MARGIN = 1.1       # a pulse's amplitude over a declared dwell stiction's aged friction
REST_OBSERVE_WINDOWS = 4   # predict rule: at most this many settle windows, then the window rule


def _preset_b(profile: StageProfile, amplitude_N: float, coulomb_N: float | None = None) -> float:
    """The first pulse's b: a measured pulse model (sweep) when the profile has one for this
    amplitude, else eq. (2) from the profile's mass and the (local) Coulomb friction."""
    pm = profile.pulse_model
    if pm is not None and abs(pm.amplitude - amplitude_N) <= 1e-6 * amplitude_N:
        return pm.b
    return closed.b_coefficient(amplitude_N, profile.mass,
                                profile.friction.coulomb if coulomb_N is None else coulomb_N)


def plan_position(spec: PositionSpec, profile: StageProfile,
                  controller: str | None = None) -> PositionPlan:
    """Everything a positioning run will do, checked against the stage's limits first.

    ``profile`` is the controller's model.  Its declared effects (``effects:``) set the
    local friction at the target (amplitudes given as "k Fs" scale with it, and so does the
    first b) and a feed-forward force that cancels the declared cogging and spring there,
    added to each pulse (not to the P phase, nor while the stage slows down).

    Long by design: every field of the plan resolved in one place, in the plan's order."""
    from nanopos_cli.config.params import limits_of
    from nanopos_cli.control.local_model import local_model
    lim = limits_of(profile)
    lim.check_position(spec.start, "start")
    lim.check_position(spec.target, "target")
    tolerance = resolved(spec.tolerance, "length", profile, "tolerance")
    ctrl = controller or spec.controller
    a = spec.adaptive
    here = local_model(profile, spec.target)
    # a pulse follows a rest of up to about the settle window: where a declared dwell
    # stiction has raised the static friction above the pulse by then, the pulse is raised to
    # AGED_MARGIN times it (a larger pulse than needed costs resolution, so only then)
    static = here.static_after(resolved(spec.settle_window, "time", profile, "settle_window"))
    amp = force_value(a.amplitude, profile, "adaptive.amplitude", here.static_N)
    if static > here.static_N:
        amp = max(amp, AGED_MARGIN * static)
    lim.check_force(amp, "pulse amplitude")
    lim.check_force(amp + abs(here.bias_N), "pulse amplitude with feed-forward")
    if amp <= static:
        raise LimitError(f"pulse amplitude {amp:g} N does not exceed static friction "
                         f"{static:g} N: the stage would never break away")
    b0 = a.b0 or _preset_b(profile, amp, here.coulomb_N)
    q = _quantities(spec, profile, here.static_N, b0, tolerance)
    q.update(tolerance_m=tolerance, amplitude_N=amp, b0_m_per_s2=b0)
    lim.check_width(q["min_width_s"])
    lim.check_width(q["max_width_s"])
    rest_model = RestModel(profile, observe_s=REST_OBSERVE_WINDOWS * q["settle_window_s"],
                           at_m=spec.target, bias_N=here.bias_N)
    q["rest_rule"], q["rest_history_spread"] = _rest_rule(spec.rest, rest_model, amp, q)
    settle = Settle(q["settle_window_s"], q["settle_tol_m"], 30.0)
    p_settle = Settle(q["p_settle_window_s"], q["p_settle_tol_m"], 30.0)
    q["after_reversal"] = _after_reversal(a.after_reversal, q["rest_rule"])
    q.update(_approach(spec, profile, q, here.coulomb_N))
    p_force = q["p_max_force_N"]
    lim.check_force(p_force, "p_control.max_force")
    adaptive = AdaptivePulseWidth(
        b0=b0, amplitude_N=amp, min_width_s=q["min_width_s"], max_width_s=q["max_width_s"],
        b_floor=a.b_floor_fraction * b0, forgetting=a.forgetting,
        dead_zone_m=q["dead_zone_m"], per_direction=a.per_direction,
        after_reversal=q["after_reversal"],
        adapt=(ctrl == "adaptive")) if ctrl in ("adaptive", "fixed-pulse") else None
    step = derived.sensor_step_m(profile)
    if ctrl == "adaptive" and tolerance < step and profile.presliding is not None:
        adaptive.planner = NetMovePlanner.for_law(adaptive, rest_model, spec.target >= spec.start)
    q["pulse_widths"] = "net_move" if adaptive is not None and adaptive.planner else "power_law"
    pc = spec.p_control
    guard = reading_uncertainty(profile.sensor.noise_rms, profile.sensor.resolution,
                                spec.average_samples)
    q["floor_m"] = floor_terms(guard, adaptive, rest_model, q["rest_rule"],
                               q["rest_history_spread"], settle.window_s,
                               profile.scatter.micro if profile.scatter else 0.0)
    check_tolerance(tolerance, q["floor_m"], spec.average_samples)
    q["estimate_sd_m"] = profile.sensor.noise_rms / math.sqrt(spec.average_samples)
    watch_guard = dither_bias(profile.sensor.noise_rms, profile.sensor.resolution) \
        if tolerance < step else guard
    return PositionPlan(spec.target, spec.start, ctrl, tolerance, q["p_threshold_m"],
                        spec.max_pulses, spec.max_time, spec.average_samples, guard,
                        settle, here.bias_N,
                        PControl(q["p_gain_N_per_m"], p_force, q["p_rate_Hz"], pc.timeout,
                                 q["p_damping_Ns_per_m"], q["p_brake_m_per_s2"],
                                 q["p_brake_gain_Ns_per_m"], q["p_brake_standoff_m"]),
                        adaptive, p_settle, q, hold_s=spec.hold,
                        sensor_step_m=step,
                        coulomb_N=here.coulomb_N, max_amplitude_N=p_force - abs(here.bias_N),
                        confirm_windows=spec.confirm_windows, rest_rule=q["rest_rule"],
                        rest_model=rest_model,
                        record_dt_s=max(1e-3, 1.0 / profile.sensor.sample_rate),
                        watch_guard_m=watch_guard)


def _quantities(spec: PositionSpec, profile: StageProfile, static_N: float, b0: float,
                tolerance: float) -> dict:
    """The profile-relative quantities of a positioning run, resolved (SI); "auto" ones from
    config/derived.py: pulse widths, the P threshold, gain and rate, the rest windows."""
    a, pc = spec.adaptive, spec.p_control

    def rel(value, dim, field, auto=None, positive=True):
        return resolved(value, dim, profile, field, auto=auto, positive=positive)
    min_w = rel(a.min_width, "time", "adaptive.min_width",
                auto=lambda: derived.min_pulse_width(profile, b0))
    max_w = rel(a.max_width, "time", "adaptive.max_width",
                auto=lambda: derived.max_pulse_width(profile))
    p_thr = rel(spec.p_threshold, "length", "p_threshold", positive=False,
                auto=lambda: derived.pulse_reach_m(b0, max_w))
    want = derived.p_gain(static_N, max(p_thr, tolerance))
    rate = rel(pc.rate, "frequency", "p_control.rate",
               auto=lambda: derived.p_rate(profile, want))
    gain = rel(pc.gain, "stiffness", "p_control.gain",
               auto=lambda: min(want, derived.max_p_gain(profile, rate)))
    damping = rel(pc.damping, "damping", "p_control.damping", positive=False,
                  auto=lambda: derived.p_damping(profile, gain))
    return {"min_width_s": min_w, "max_width_s": max_w, "p_threshold_m": p_thr,
            "p_gain_N_per_m": gain, "p_rate_Hz": rate, "p_damping_Ns_per_m": damping,
            "dead_zone_m": rel(a.dead_zone, "length", "adaptive.dead_zone", positive=False),
            "settle_window_s": rel(spec.settle_window, "time", "settle_window"),
            "settle_tol_m": rel(spec.settle_tol, "length", "settle_tol"),
            "p_settle_window_s": rel(spec.p_settle_window, "time", "p_settle_window"),
            "p_settle_tol_m": rel(spec.p_settle_tol, "length", "p_settle_tol")}


def run_position(plan: PositionPlan, stage: Stage, sink: Sink = noop,
                 progress: Progress = noop, done=None) -> dict:
    """The run (P control, then pulses until within tolerance); then, simulated, the truth
    and the hold.  The plan is not changed: the run adapts a fresh copy of its law."""
    plan = plan.fresh()
    target = plan.target_m
    if not stage.is_simulated:
        _to_start(plan, stage)
    out = _run_steps(plan, stage, sink, progress)
    if stage.is_simulated:
        out["final_error_true_m"] = target - stage.true_position()
        if plan.hold_s > 0:
            # the result must stay: the same world, no drive, plan.hold_s later (not in the
            # settle time, not journaled: a check of the simulated truth, not an operation)
            stage.hold_force(0.0, plan.hold_s, record_dt_s=min(1.0, plan.hold_s))
            out["held_error_true_m"] = target - stage.true_position()
            out["hold_s"] = plan.hold_s
    out["sensor_step_m"] = plan.sensor_step_m
    if plan.adaptive is not None:
        out["b_final"] = plan.adaptive.b_labelled
        out["b0"] = plan.adaptive.b0
    return out


def _to_start(plan: PositionPlan, stage: Stage) -> None:
    """A real stage is where the last run left it (a simulated world begins at the start):
    the plan's P move to its start first, outside the run's time; refused when it does not
    come to rest there."""
    x = stage.read_position(plan.average_samples)
    if abs(x - plan.start_m) <= plan.tolerance_m:
        return
    op = stage.p_move(plan.start_m, plan.p.gain_N_per_m, plan.p.max_force_N, plan.p_settle,
                      plan.p.timeout_s, plan.p.rate_Hz, plan.p.damping_Ns_per_m,
                      brake_of(plan.p))
    if not op.rested:
        raise BackendError(f"the move to the start position {plan.start_m:.6g} m did not come "
                           f"to rest ({op.reason}); the stage is stopped")


def _run_steps(plan: PositionPlan, stage: Stage, sink: Sink, progress: Progress) -> dict:
    """The run step by step: P control until the stage rests, then pulses until the reading
    is within tolerance (the results before the simulator's truth).

    Long by design: the method's control loop in one piece (P phase, then the pulse loop
    with its stop rules), so the phases read in the order they run."""
    t_start = stage.now()
    target = plan.target_m
    x = stage.read_position(plan.average_samples)
    peak = x
    stop_reason = None
    p_phase = {"used": False}
    pulses = escalations = 0
    confirmed = False
    decided = None          # the rest watch's decision on the last pulse ("stop", "pulse")
    watched = {"observed_s": 0.0, "decided": 0, "fallbacks": 0}
    fit = last = None       # the rest watch's last fit; the last pulse and its end

    def overshoot_track(op: OpResult):
        nonlocal peak
        pos = op.samples["position_true_m"] if stage.is_simulated else op.samples["position_m"]
        if len(pos):
            direction = 1.0 if target >= plan.start_m else -1.0
            peak = max(peak, float(np.max(pos))) if direction > 0 else min(peak, float(np.min(pos)))

    if abs(target - x) > plan.p_threshold_m or plan.controller == "p":
        progress({"phase": "p", "error_m": target - x, "pulses": 0})
        op = stage.p_move(target, plan.p.gain_N_per_m, plan.p.max_force_N,
                          plan.p_settle, plan.p.timeout_s, plan.p.rate_Hz,
                          plan.p.damping_Ns_per_m, brake_of(plan.p))
        record(sink, op, phase="p", pulse_index=-1, width_s=float("nan"),
               b_estimate=float("nan"))
        overshoot_track(op)
        contact_after_p(plan, op)
        p_phase = {"used": True, "rested": op.rested,
                   "time_s": float(stage.now() - t_start)}
        if plan.controller != "p" and not rest_known_after_p(plan, stage):
            op = stage.settle(plan.settle)
            record(sink, op, phase="settle", pulse_index=-1, width_s=float("nan"),
                   b_estimate=float("nan"))
        x = stage.read_position(plan.average_samples)
        p_phase["error_after_m"] = target - x
    if plan.controller == "p":
        stop_reason = "p_rest" if p_phase.get("rested") else "p_timeout"
    else:
        ctrl = plan.adaptive
        while True:
            e = target - x
            progress({"phase": "pulses", "error_m": e, "pulses": pulses})
            within = abs(e) + plan.guard_m <= plan.tolerance_m
            if (within and decided != "pulse") or decided == "stop":
                if plan.confirm_windows and not confirmed:
                    # the result must stay: rest again and read again before stopping
                    for _k in range(plan.confirm_windows):
                        stage.settle(plan.settle)
                    x = stage.read_position(plan.average_samples)
                    confirmed, decided = True, None
                    continue
                stop_reason = "within_tolerance"
                break
            confirmed = False
            if pulses >= plan.max_pulses:
                stop_reason = "max_pulses"
                break
            if stage.now() - t_start > plan.max_time_s:
                stop_reason = "max_time"
                break
            cmd = ctrl.command(e, None if last is None else stage.now() - last[1])
            b_used = ctrl.b_estimate(cmd.direction)
            pulses += 1
            x_new, ops, decided, fit = pulse_to_rest(plan, stage, cmd, b_used, sink,
                                                      pulses, watched)
            last = (cmd, pulse_end(ops[0], cmd.width_s, stage))
            ctrl.update(cmd, x_new - x)
            if ctrl.adapt and (x_new - x) * cmd.direction < ctrl.dead_zone_m and \
                    ctrl.at_floor(cmd.direction, cmd.width_s):
                # pulses no longer break away: the friction here is above the model's
                if ctrl.escalate(ESCALATE_FACTOR, plan.coulomb_N, plan.max_amplitude_N):
                    escalations += 1
            for op in ops:
                overshoot_track(op)
            x = x_new
    final_meas = target - x
    return {
        "controller": plan.controller,
        "target_m": target, "start_m": plan.start_m,
        "final_error_m": final_meas,
        "pulses": pulses,
        "settle_time_s": float(stage.now() - t_start),
        "stop_reason": stop_reason,
        "tolerance_m": plan.tolerance_m,
        "reading_uncertainty_m": plan.guard_m,
        "p_phase": p_phase,
        "amplitude_escalations": escalations,
        "rest_rule": plan.rest_rule,
        "rest_watch": watched,
        "overshoot_m": max(0.0, (peak - target) * (1 if target >= plan.start_m else -1)),
        **final_estimate(plan, stage, x, fit, last),
    }


def _approach(spec: PositionSpec, profile: StageProfile, q: dict, coulomb_N: float) -> dict:
    """The P phase's force limit and braking curve.  ``brake: auto``: the curve where the rest
    rule predicts; with the window rule (the contact's history matters) the approach ends as
    the paper's P ends, since a braked stop leaves the contact strained the other way
    (paper-slide, 100 seeds: 66 % within 10 nm after the hold, 92 % without the curve).
    ``max_force: auto``: the force limit with the curve, which brakes it; without, the paper's
    law at 0.6 of it (at the full limit it overshoots further: nano-slide 10 um, settle p95
    4.5 -> 5.5 s)."""
    pc = spec.p_control

    def rel(value, dim, field, auto=None, positive=True):
        return resolved(value, dim, profile, field, auto=auto, positive=positive)
    # an explicit deceleration is taken as given; auto depends on the force limit, below
    given = None if pc.brake == "auto" else rel(pc.brake, "acceleration", "p_control.brake",
                                                positive=False)
    braking = q["rest_rule"] == "predict" if given is None else given > 0
    force = rel(pc.max_force, "force", "p_control.max_force",
                auto=lambda: (1.0 if braking else 0.6) * profile.limits.max_force)
    if not braking:
        brake = 0.0
    else:
        brake = given if given is not None else derived.brake_decel(profile, force, coulomb_N)
    return {"p_max_force_N": force, "p_brake_m_per_s2": brake,
            "p_brake_gain_Ns_per_m": rel(pc.brake_gain, "damping", "p_control.brake_gain",
                                         auto=lambda: derived.brake_gain(profile)),
            "p_brake_standoff_m": rel(pc.brake_standoff, "length", "p_control.brake_standoff",
                                      positive=False,
                                      auto=lambda: derived.brake_standoff(q["p_threshold_m"]))}


def _after_reversal(asked, rest_rule: str) -> bool:
    """``after_reversal: auto`` -> on with the predict rule: its pulses start before the
    spring-back of the last one has ended, so what a width does depends on whether it goes
    the same way (measured in the README); a pulse after a rest window starts from rest."""
    return rest_rule == "predict" if asked == "auto" else bool(asked)


def _rest_rule(asked: str, model: RestModel, amplitude_N: float, q: dict) -> tuple[str, float]:
    """``rest: auto`` -> predict where the model's spring-back does not depend on the contact's
    history (control/rest.py, HISTORY_SPREAD_MAX), else window; the spread is reported."""
    widths = tuple(np.geomspace(q["min_width_s"], q["max_width_s"], 6))
    spread = history_spread(model, amplitude_N, widths)
    if asked != "auto":
        return asked, spread
    return ("predict" if spread <= HISTORY_SPREAD_MAX else "window"), spread


def model_of(spec: PositionSpec, profile: StageProfile) -> StageProfile:
    """The controller's model: ``spec.model`` when given, else the stage's own profile."""
    if spec.model is None:
        return profile
    if isinstance(spec.model, StageProfile):
        return spec.model
    from nanopos_cli.config.loading import load_profile
    return load_profile(spec.model).model


POSITION = Experiment("position", plan_position, run_position,
                      start_m=lambda plan: plan.start_m)
