"""Slide-hold-slide breakaway tests: the breakaway force against the dwell at rest and the
previous slide's direction (docs/diagnosis.md 1.1), and the fit of estimators/breakaway_fit.py.

Each trial: a pulse slides the stage (the same way as the coming ramp, or the opposite way);
the stage coasts with no drive and its stop is found in the readings (the last 10 ms in which
the reading moved by more than the motion tolerance); it rests with no drive until the dwell,
counted from that stop, has passed; then the force ramps at a fixed rate until the stage has
slid ``ramp_stop`` (the device's ramp), and the breakaway force is the force where the reading
first moved by more than the motion tolerance within 10 ms: sliding, not the slow spring-back of
the contact that a short dwell after a slide the other way still shows (a displacement from the
ramp's start would take that creep for a breakaway).  The contact goes on ageing during the
ramp, so the law is fitted against the age at breakaway: from the stop to the slip.  A zero-force dwell, not a servo hold: a held
shear load changes ageing (docs/diagnosis.md).  The trials come in pairs of one dwell and ramp
direction, after a slide each way (in a random order within the pair), the pairs in a random
order (seeded): a drift of the friction during the experiment is no dwell law, and it cancels
from the contrast of the previous directions within a pair.
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.base import Stage
from nanopos_cli.config.experiments import BreakawaySpec
from nanopos_cli.config.loading import force_value
from nanopos_cli.config.params import limits_of
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.errors import BackendError, LimitError, SpecError
from nanopos_cli.estimators.breakaway_fit import BreakawayFit
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.experiment import Experiment, Plan
from nanopos_cli.procedures.frames import Progress, Sink, approach, frame_of, noop

TRIAL_COLUMNS = ("trial", "time_s", "dwell_s", "age_s", "dwell_requested_s", "previous",
                 "direction", "slide_m", "slide_force_N", "slide_attempts", "breakaway_force_N",
                 "position_m")
STOP_WINDOW_S = 0.01       # the reading's change over this window tells sliding from rest
MAX_COASTS = 20            # a slide that has not stopped after this many coast windows: error
SLIDE_ATTEMPTS, SLIDE_RAISE = 4, 1.25    # a slide the aged contact holds: again, 25 % stronger


def plan_breakaway(spec: BreakawaySpec, profile: StageProfile) -> Plan:
    """The trials and their forces, refused before anything moves."""
    lim = limits_of(profile)
    amp = force_value(spec.slide_amplitude, profile)
    width = resolved(spec.slide_width, "time", profile, "slide_width")
    fmax = force_value(spec.ramp_max_force, profile)
    lim.check_force(amp, "slide amplitude")
    lim.check_width(width)
    lim.check_force(fmax, "ramp force limit")
    if amp <= profile.friction.static:
        raise LimitError(f"slide amplitude {amp:g} N does not exceed static friction "
                         f"{profile.friction.static:g} N: the slide would not move the stage")
    if fmax <= profile.friction.static:
        raise LimitError(f"ramp force limit {fmax:g} N does not exceed static friction "
                         f"{profile.friction.static:g} N: no ramp would break away")
    centre = 0.5 * (lim.travel_min_m + lim.travel_max_m)
    reach = closed.eq3_displacement(amp, width, profile.mass, profile.friction.coulomb *
                                    (1 - profile.scatter.macro), profile.friction.viscous)
    dirs = {"both": (1.0, -1.0), "positive": (1.0,), "negative": (-1.0,)}[spec.directions]
    # pairs of one dwell and direction after a slide each way, next to each other in time (a
    # slow friction drift cancels from the memory contrast), pairs in a random order (the
    # dwells spread over the experiment)
    blocks = [[{"dwell_requested_s": float(d), "previous": p, "direction": s}
               for p in spec.previous]
              for _r in range(spec.repeats) for d in spec.dwells for s in dirs]
    if spec.order == "random":
        rng = np.random.default_rng([spec.seed, 0xB4EA])
        blocks = [[b[i] for i in rng.permutation(len(b))] for b in
                  (blocks[j] for j in rng.permutation(len(blocks)))]
    trials = [t for b in blocks for t in b]
    need = 2 * BreakawayFit.folds + 4            # what the dwell fit needs, all breaking away
    if len(trials) < need:
        raise SpecError(f"{len(trials)} trials (dwells x repeats x 4); the dwell fit needs at "
                        f"least {need}: more dwells or repeats", field="repeats")
    # each trial slides by about ``reach`` and breaks away by the motion tolerance; the
    # directions balance, but a run of same-way trials must not leave the travel either
    run = max(len(list(g)) for g in _runs([t["direction"] * (1 if t["previous"] == "same" else -1)
                                           for t in trials]))
    lim.check_position(centre + (run + 2) * reach, "the slides from the centre")
    lim.check_position(centre - (run + 2) * reach, "the slides from the centre")
    return Plan(spec, profile, {
        "slide_amplitude_N": amp, "slide_width_s": width, "slide_reach_m": reach,
        "ramp_rate_N_per_s": spec.ramp_rate, "ramp_max_force_N": fmax,
        "motion_tol_m": resolved(spec.motion_tol, "length", profile, "motion_tol"),
        "ramp_stop_m": resolved(spec.ramp_stop, "length", profile, "ramp_stop"),
        "centre_m": centre, "trials": trials,
        "stage_time_s": float(sum(t["dwell_requested_s"] for t in trials)
                              + len(trials) * (width + spec.coast + fmax / spec.ramp_rate))})


def _runs(signs):
    out, cur = [], []
    for s in signs:
        if cur and s != cur[-1]:
            out.append(cur)
            cur = []
        cur.append(s)
    return out + ([cur] if cur else [])


def stop_time(time_s: np.ndarray, position_m: np.ndarray, tol_m: float) -> float | None:
    """End of the last STOP_WINDOW_S in which the reading moved by more than ``tol_m`` (None:
    it never did); the stage is at rest from then on."""
    t, x = np.asarray(time_s, float), np.asarray(position_m, float)
    if len(t) < 2:
        return None
    j = np.searchsorted(t, t + STOP_WINDOW_S)
    j = np.minimum(j, len(t) - 1)
    moving = np.abs(x[j] - x) > tol_m
    if not moving.any():
        return None
    return float(t[j[np.flatnonzero(moving)[-1]]])


def slip_onset(samples: dict, tol_m: float) -> tuple[float, float] | None:
    """Time and force of the first reading that has moved by more than ``tol_m`` from the one
    STOP_WINDOW_S before (None: none has)."""
    t, x = np.asarray(samples["time_s"], float), np.asarray(samples["position_m"], float)
    if len(t) < 2:
        return None
    j = np.maximum(np.searchsorted(t, t - STOP_WINDOW_S), 0)
    moving = np.flatnonzero(np.abs(x - x[j]) > tol_m)
    if not len(moving):
        return None
    k = int(moving[0])
    return float(t[k]), float(np.asarray(samples["force_N"], float)[k])


def _slide(stage: Stage, force_N: float, width_s: float, coast_s: float, tol_m: float,
           i: int, sink: Sink) -> tuple[list, float | None]:
    """A slide pulse and the coast after it, until the readings show the stop (None: the stage
    did not move); each operation journaled as it ends."""
    ops = [stage.pulse(force_N, width_s, None)]
    sink(frame_of(ops[0], phase="slide", trial=i))
    for _ in range(MAX_COASTS):
        ops.append(stage.hold_force(0.0, coast_s, record_dt_s=1e-3))
        sink(frame_of(ops[-1], phase="coast", trial=i))
        t = np.concatenate([o.samples["time_s"] for o in ops])
        x = np.concatenate([o.samples["position_m"] for o in ops])
        t_stop = stop_time(t, x, tol_m)
        if t_stop is None or t_stop < t[-1] - STOP_WINDOW_S:
            return ops, t_stop
    raise BackendError(f"trial {i}: the slide had not stopped after {MAX_COASTS} coasts "
                       f"of {coast_s:g} s")


def run_breakaway(plan: Plan, stage: Stage, sink: Sink = noop, progress: Progress = noop,
                  done=None) -> dict:
    spec, profile = plan.spec, plan.profile
    if not stage.is_simulated:
        sink(frame_of(approach(stage, profile, plan["centre_m"]), phase="approach"))
    rows = []
    for i, tr in enumerate(plan["trials"]):
        rows.append(_trial(stage, spec, plan, i, tr, sink))
        progress({"done": i + 1})
    # the contact ages until it slips: the law is fitted against the time from the stop to the
    # breakaway (the dwell plus the ramp up to it)
    fit = BreakawayFit().fit([r["age_s"] for r in rows], [r["breakaway_force_N"] for r in rows],
                             [r["direction"] for r in rows],
                             [r["previous"] == "opposite" for r in rows],
                             [r["time_s"] for r in rows])
    res = fit.result_
    from nanopos_cli.diagnose.augmented import augmented_profile
    frag = fit.fragment()
    return {"augmented_profile": augmented_profile(profile, frag) if "effects" in frag else None,
            "stage": profile.name, "trials": len(rows), "law": res["law"],
            "broke_away": int(sum(np.isfinite(r["breakaway_force_N"]) for r in rows)),
            "slides_raised": int(sum(r["slide_attempts"] > 1 for r in rows)),
            "ramp_rate_N_per_s": spec.ramp_rate, "fit": res,
            "profile_fragment": frag,
            "profile_static_friction_N": profile.friction.static,
            "trial_rows": [{c: r[c] for c in TRIAL_COLUMNS} for r in rows]}


def _trial(stage: Stage, spec, plan, i: int, tr: dict, sink: Sink) -> dict:
    s = tr["direction"]
    slide_dir = s if tr["previous"] == "same" else -s
    tol = plan["motion_tol_m"]
    x_before = stage.read_position()
    force = plan["slide_amplitude_N"]
    for attempt in range(SLIDE_ATTEMPTS):
        ops, t_stop = _slide(stage, slide_dir * force, plan["slide_width_s"], spec.coast, tol, i,
                             sink)
        if t_stop is not None:
            break
        # the aged contact held against the slide: a stronger one (within the ramp's limit)
        force = min(force * SLIDE_RAISE, plan["ramp_max_force_N"])
    else:
        raise BackendError(f"trial {i}: {SLIDE_ATTEMPTS} slides up to {force:.4g} N did not "
                           "move the stage; raise slide_amplitude")
    wait = tr["dwell_requested_s"] - (stage.now() - t_stop)
    if wait > 1e-9:
        sink(frame_of(stage.hold_force(0.0, wait, record_dt_s=0.05), phase="dwell", trial=i))
    t0 = stage.now()
    x_slid = stage.read_position()
    ramp = stage.ramp_force(s * plan["ramp_rate_N_per_s"], plan["ramp_max_force_N"],
                            plan["ramp_stop_m"], record_dt_s=1e-3)
    sink(frame_of(ramp, phase="ramp", trial=i))
    onset = slip_onset(ramp.samples, tol) if ramp.info.get("breakaway_force_N") is not None \
        else None
    t_b, f = onset if onset else (float("nan"), None)
    return {"trial": i, "time_s": t0, "dwell_s": t0 - t_stop, "age_s": t_b - t_stop,
            "slide_force_N": force, "slide_attempts": attempt + 1,
            "dwell_requested_s": tr["dwell_requested_s"], "previous": tr["previous"],
            "direction": s, "slide_m": x_slid - x_before,
            "breakaway_force_N": abs(float(f)) if f is not None else float("nan"),
            "position_m": x_slid}


BREAKAWAY = Experiment("breakaway", plan_breakaway, run_breakaway,
                       start_m=lambda plan: plan["centre_m"],
                       work=lambda plan: ("trials", len(plan["trials"])))
