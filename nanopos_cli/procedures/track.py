"""Reference trajectories and recorded motion logs (for identification and diagnosis).

``emps_reference``: the shape of the EMPS excitation (0 to 0.24 m and back, velocity plateaus
of 0.042, 0.083 and 0.125 m/s, smooth accelerations).  ``record_motion`` runs a reference on a
stage with the device's cascaded P-P loop and returns the log: time_s, position_m, force_N.
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config import derived
from nanopos_cli.config.params import limits_of
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.physics.excitation import emps_reference, sampled  # noqa: F401
from nanopos_cli.procedures.experiment import Experiment, Plan
from nanopos_cli.procedures.frames import Sink, approach, frame_of, noop

AUTO_SPAN_TRAVEL = 0.775   # "span: auto": this much of the travel (0.24 m on emps-like) ...
AUTO_PASS_S = 6.0          # ... but a pass at the slowest speed lasts at most this (EMPS: 5.7 s)


def excitation_of(spec, profile: StageProfile):
    """A TrackSpec's excitation with its profile-relative quantities resolved (SI)."""
    e = spec.excitation

    def rel(value, dim, field, auto=None, positive=True):
        return resolved(value, dim, profile, f"excitation.{field}", auto=auto,
                        positive=positive)
    lim = profile.limits
    speeds = [rel(v, "velocity", f"speeds.{i}") for i, v in enumerate(e.speeds)]
    span = rel(e.span, "length", "span", auto=lambda: min(
        AUTO_SPAN_TRAVEL * (lim.travel_max - lim.travel_min), AUTO_PASS_S * min(speeds)))
    start = rel(e.start, "length", "start", positive=False,
                auto=lambda: 0.5 * (lim.travel_min + lim.travel_max - span))
    return e.model_copy(update={"start": start, "span": span, "speeds": speeds,
                                "acceleration": rel(e.acceleration, "acceleration",
                                                    "acceleration")})


def reference_of(excitation, rate_Hz: float) -> np.ndarray:
    """The sampled reference of a resolved excitation."""
    return sampled(excitation, rate_Hz)


def plan_track(spec, profile: StageProfile) -> Plan:
    """The excitation of a TrackSpec, resolved and refused before anything moves: travel and
    force."""
    exc = excitation_of(spec, profile)
    ref = reference_of(exc, spec.rate)
    lim = limits_of(profile)
    max_force = spec.max_force if spec.max_force is not None else profile.limits.max_force
    lim.check_position(float(ref.min()), "excitation minimum")
    lim.check_position(float(ref.max()), "excitation maximum")
    lim.check_force(max_force, "max_force")
    kp_auto, kv_auto = derived.track_gains(profile, spec.rate)
    return Plan(spec, profile, {
        "reference_m": ref, "max_force_N": max_force, "start_m": float(ref[0]),
        "duration_s": len(ref) / spec.rate, "excitation": exc,
        "kp_per_s": resolved(spec.kp, "rate", profile, "kp", auto=lambda: kp_auto),
        "kv_N_s_per_m": resolved(spec.kv, "damping", profile, "kv", auto=lambda: kv_auto)})


def track(stage, reference: np.ndarray, rate_Hz: float, kp_per_s: float,
          kv_N_per_m_per_s: float, max_force_N: float, sink: Sink = noop) -> dict:
    """Follow ``reference`` on ``stage`` with the device's P-P loop; the motion log goes to
    ``sink`` (with the reference beside it) and is returned with the summary figures."""
    op = stage.track(reference, rate_Hz, kp_per_s, kv_N_per_m_per_s, max_force_N)
    return _summary(op, reference, max_force_N, sink)


def _summary(op, reference: np.ndarray, max_force_N: float, sink: Sink) -> dict:
    smp = op.samples
    n = len(smp["time_s"])
    frame = frame_of(op, phase="track")
    frame["reference_m"] = reference[:n]
    sink(frame)
    f = np.asarray(smp["force_N"])
    summary = {"samples": n, "duration_s": float(smp["time_s"][-1] - smp["time_s"][0]),
               "tracking_error_rms_m": float(np.sqrt(np.mean((reference[:n] - smp["position_m"])
                                                             ** 2))),
               "peak_force_N": float(np.max(np.abs(f))),
               "saturated_fraction": float(np.mean(np.abs(f) >= max_force_N * (1 - 1e-9)))}
    return {"summary": summary, "log": {"time_s": smp["time_s"] - smp["time_s"][0],
                                        "position_m": smp["position_m"], "force_N": f,
                                        "reference_m": reference[:n]}}


def run_track(plan: Plan, stage, sink: Sink = noop, progress=noop, done=None) -> dict:
    """The track experiment of a TrackSpec: its excitation on ``stage`` (a real stage is
    first moved to its start), described to the device by its parameters."""
    spec, profile = plan.spec, plan.profile
    kp, kv = plan["kp_per_s"], plan["kv_N_s_per_m"]
    if not stage.is_simulated:
        approach(stage, profile, plan["start_m"])      # the approach's own gain, not track's
    op = stage.track_excitation(plan["excitation"], spec.rate, kp, kv, plan["max_force_N"])
    return _summary(op, plan["reference_m"], plan["max_force_N"], sink)["summary"]


def record_motion(profile: StageProfile, reference: np.ndarray, seed: int = 0,
                  rate_Hz: float = 1000.0, kp_per_s: float = 160.18,
                  kv_N_per_m_per_s: float = 243.45 * 35.15065, max_force_N: float | None = None,
                  backend: str = "sim") -> dict:
    """Track the reference (EMPS's loop gains by default) and return the motion log."""
    stage = open_stage(profile, backend, seed, start_m=float(reference[0]))
    return track(stage, reference, rate_Hz, kp_per_s, kv_N_per_m_per_s,
                 max_force_N if max_force_N is not None else profile.limits.max_force)["log"]


TRACK = Experiment("track", plan_track, run_track, start_m=lambda plan: plan["start_m"])
