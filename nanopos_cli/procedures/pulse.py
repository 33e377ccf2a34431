"""One force pulse from rest, beside the closed forms of eqs. (2) and (3)."""

from __future__ import annotations

from nanopos_cli.backends.base import Settle, Stage
from nanopos_cli.config import derived
from nanopos_cli.config.experiments import PulseSpec
from nanopos_cli.config.loading import force_value
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.experiment import Experiment, Plan
from nanopos_cli.procedures.frames import Progress, Sink, frame_of, noop


def plan_pulse(spec: PulseSpec, profile: StageProfile) -> Plan:
    """The pulse, refused before anything moves: amplitude and width against the limits."""
    from nanopos_cli.config.params import limits_of
    amp = force_value(spec.amplitude, profile)
    width = resolved(spec.width, "time", profile, "width",
                     auto=lambda: derived.max_pulse_width(profile))
    lim = limits_of(profile)
    lim.check_force(amp, "pulse amplitude")
    lim.check_width(width)
    return Plan(spec, profile, {
        "amplitude_N": amp, "width_s": width,
        "settle_window_s": resolved(spec.settle_window, "time", profile, "settle_window"),
        "settle_tol_m": resolved(spec.settle_tol, "length", profile, "settle_tol")})


def run_pulse(plan: Plan, stage: Stage, sink: Sink = noop, progress: Progress = noop,
              done=None) -> dict:
    spec, profile = plan.spec, plan.profile
    amp, width = plan["amplitude_N"], plan["width_s"]
    stage.limits.check_force(amp, "pulse amplitude")
    stage.limits.check_width(width)
    true0 = stage.true_position()
    op = stage.pulse(amp, width, Settle(plan["settle_window_s"], plan["settle_tol_m"],
                                        spec.settle_timeout))
    sink(frame_of(op, phase="pulse"))
    M, f = profile.mass, profile.friction
    eq2 = closed.eq2_displacement(amp, width, M, f.coulomb)
    eq3 = closed.eq3_displacement(amp, width, M, f.coulomb, f.viscous)
    out = {
        "width_s": width, "amplitude_N": amp,
        "displacement_m": op.displacement_m,
        "eq2_m": eq2, "eq3_m": eq3,
        "diff_from_eq3": op.displacement_m / eq3 - 1.0 if eq3 else None,
        "rested": op.rested,
        "settle_time_s": float(op.samples["time_s"][-1]) if len(op.samples["time_s"]) else 0.0,
        "stage": profile.name,
    }
    tp = stage.true_position()
    if tp is not None:
        out["displacement_true_m"] = tp - true0
    return out


PULSE = Experiment("pulse", plan_pulse, run_pulse)
