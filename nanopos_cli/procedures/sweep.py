"""The pulse-width sweep: displacement vs width, statistics, fits and the quadratic law's range.

On a real stage every pulse runs in sequence.  On the simulator each start position is an
independent simulated stage (seed + index), so start positions run in parallel over the cores.
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.base import Settle
from nanopos_cli.config.experiments import SweepSpec
from nanopos_cli.config.loading import force_value
from nanopos_cli.config.params import limits_of
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.errors import DataError, LimitError
from nanopos_cli.estimators.sweep_fit import (
    Eq3Fit,
    agreement_window,
    departure_width,
    fit_b,
    width_statistics,
)
from nanopos_cli.physics import pulse as closed
from nanopos_cli.procedures.experiment import Experiment, Plan, StageSource
from nanopos_cli.procedures.frames import approach, noop
from nanopos_cli.procedures.parallel import parallel_map

PULSE_COLUMNS = ("time_s", "start_index", "start_position_m", "repeat", "width_s", "direction",
                 "force_N", "displacement_m", "displacement_true_m", "rested")


def plan_sweep(spec: SweepSpec, profile: StageProfile) -> Plan:
    lim = limits_of(profile)
    amp = force_value(spec.amplitude, profile)
    lim.check_force(amp, "sweep amplitude")
    widths = spec.widths.resolve(profile)
    for w in widths:
        lim.check_width(w)
    if amp <= profile.friction.static:
        raise LimitError(f"amplitude {amp:g} N does not exceed static friction "
                         f"{profile.friction.static:g} N: no pulse would move the stage")
    centre = 0.5 * (lim.travel_min_m + lim.travel_max_m)
    half = 0.5 * (lim.travel_max_m - lim.travel_min_m) * spec.start_span
    n = spec.start_positions
    starts = [centre] if n == 1 else [float(v) for v in np.linspace(centre - half, centre + half, n)]
    # the longest pulse must not leave the travel from any start
    reach = closed.eq3_displacement(amp, max(widths), profile.mass, profile.friction.coulomb *
                                    (1 - profile.scatter.macro), profile.friction.viscous)
    for s0 in starts:
        for sign in (1, -1):
            lim.check_position(s0 + sign * 1.5 * reach, "a pulse from start position")
    dirs = {"both": (1.0, -1.0), "positive": (1.0,), "negative": (-1.0,)}[spec.directions]
    return Plan(spec, profile, {
        "amplitude_N": amp, "widths_s": widths, "starts_m": starts, "directions": dirs,
        "pulses": len(widths) * spec.repeats * len(dirs),
        "settle_window_s": resolved(spec.settle_window, "time", profile, "settle_window"),
        "settle_tol_m": resolved(spec.settle_tol, "length", profile, "settle_tol")})


def _repeats_for(spec: SweepSpec, index: int) -> list[int]:
    return [r for r in range(spec.repeats) if r % spec.start_positions == index]


def _sweep_worker(args, tick=None) -> list[dict]:
    stages, plan, index, old = args
    spec, profile = plan.spec, plan.profile
    repeats = _repeats_for(spec, index)
    rows: list[dict] = []
    if not repeats or len(old) == len(repeats) * len(plan["widths_s"]) * len(plan["directions"]):
        return list(old)                       # nothing to do, or all journaled already
    start = plan["starts_m"][index]
    with stages.open(start_m=start, seed_offset=index) as stage:
        _pulses(stage, spec, profile, plan, index, start, repeats, rows, tick, old)
    return rows


def _pulses(stage, spec, profile, plan, index, start, repeats, rows, tick, old) -> None:
    """The pulses of one start position.  ``old``: its rows already journaled (resume); a real
    stage goes on after them, a simulated one replays them (checking it gets the same)."""
    if not stage.is_simulated:                 # a real stage: move there first
        approach(stage, profile, start)
    settle = Settle(plan["settle_window_s"], plan["settle_tol_m"], spec.settle_timeout)
    amp = plan["amplitude_N"]
    k = 0
    for r in repeats:
        dirs = plan["directions"] if r % 2 == 0 else plan["directions"][::-1]
        for w in plan["widths_s"]:
            for d in dirs:
                if k < len(old) and not stage.is_simulated:
                    rows.append(old[k])
                    k += 1
                    continue
                x0 = stage.read_position(spec.average_samples)
                t0 = stage.true_position()
                op = stage.pulse(d * amp, w, settle)
                x1 = stage.read_position(spec.average_samples)
                row = {"time_s": stage.now(), "start_index": index, "start_position_m": start,
                       "repeat": r, "width_s": w, "direction": d, "force_N": d * amp,
                       "displacement_m": x1 - x0,
                       "displacement_true_m": (stage.true_position() - t0)
                       if t0 is not None else float("nan"),
                       "rested": op.rested}
                if k < len(old):
                    if row["displacement_m"] != old[k]["displacement_m"]:
                        raise DataError(f"the resumed sweep departs from its journal at start "
                                        f"{index}, pulse {k}: the simulator or the spec is "
                                        f"not the run's")
                    rows.append(old[k])
                elif tick is not None:
                    tick(row)
                    rows.append(row)
                else:
                    rows.append(row)
                k += 1


def rows_of_journal(df, plan=None) -> list[dict]:
    """Pulse rows journaled by an earlier (interrupted) sweep, typed as the sweep makes them."""
    if df is None:
        return []
    rows = []
    for r in df.to_dict("records"):
        r = {c: float(r[c]) for c in PULSE_COLUMNS}
        r["start_index"], r["repeat"] = int(r["start_index"]), int(r["repeat"])
        r["rested"] = bool(r["rested"])
        rows.append(r)
    return rows


def run_sweep(plan: Plan, stages: StageSource, sink=noop, progress=noop,
              done: list[dict] | None = None) -> dict:
    """Every start position's pulses, each start position on its own stage of ``stages``
    (seed + index; in parallel processes on the simulator), each row journaled to ``sink`` as
    it is measured, then the analysis.  ``done`` (resume): rows already journaled; the sweep
    goes on after them."""
    spec, profile = plan.spec, plan.profile
    done = done or []
    total, count = plan["pulses"], len(done)
    jobs = [(stages, plan, i, [r for r in done if r["start_index"] == i])
            for i in range(spec.start_positions) if _repeats_for(spec, i)]

    def tick(row):
        nonlocal count
        count += 1
        sink(_frame([row]))
        progress({"done": count, "total": total})

    results = parallel_map(_sweep_worker, jobs, stages.workers if stages.backend == "sim" else 1,
                           on_tick=tick)
    return analyse([r for rows in results for r in rows], spec, profile, plan)


def _frame(rows: list[dict]) -> dict:
    return {c: np.asarray([r[c] for r in rows], dtype=float) for c in PULSE_COLUMNS}


def analyse(rows: list[dict], spec: SweepSpec, profile: StageProfile, plan: dict) -> dict:
    """The sweep's statistics per width, the fits of eqs. (2) and (3) and the departure widths.
    Long by design: one result built in the order of the report."""
    w = np.array([r["width_s"] for r in rows])
    d = np.array([r["displacement_m"] for r in rows])
    dirs = np.array([r["direction"] for r in rows])
    moved = d * dirs                       # along the pulse direction
    st = width_statistics(w, moved, spec.confidence)
    amp = plan["amplitude_N"]
    f = profile.friction
    b_stage = closed.b_coefficient(amp, profile.mass, f.coulomb)
    out: dict = {
        "amplitude_N": amp, "stage": profile.name, "pulses": len(rows),
        "widths_s": st["width_s"], "mean_displacement_m": st["mean_m"],
        "std_displacement_m": st["std_m"], "ci_half_m": st["ci_half_m"], "n": st["n"],
        "confidence": spec.confidence, "b_stage": b_stage,
        "eq2_m": [closed.eq2_displacement(amp, t, profile.mass, f.coulomb) for t in st["width_s"]],
        "eq3_m": [closed.eq3_displacement(amp, t, profile.mass, f.coulomb, f.viscous)
                  for t in st["width_s"]],
        "not_rested": int(sum(1 for r in rows if not r["rested"])),
    }
    for name, sel in (("positive", dirs > 0), ("negative", dirs < 0)):
        if sel.any():
            s2 = width_statistics(w[sel], moved[sel], spec.confidence)
            out[f"mean_displacement_{name}_m"] = s2["mean_m"]
    # fits use widths whose mean move the sensor resolves well (default 5 resolution steps)
    floor = spec.fit_min_displacement
    if floor is None:
        floor = 5 * profile.sensor.resolution
    use = st["mean_m"] >= floor
    out["fit_min_displacement_m"] = floor
    out["fit_widths_s"] = st["width_s"][use]
    wf, mf = st["width_s"][use], st["mean_m"][use]
    try:
        b, se, n = fit_b(wf, mf, spec.fit_max_width)
        # scatter of b: relative spread of the per-pulse b = X / t^2 at the fitted widths
        in_range = np.isin(w, wf[wf <= spec.fit_max_width * (1 + 1e-9)])
        per = moved[in_range] / w[in_range] ** 2
        scatter = float(np.std(per / b)) if per.size > 1 else 0.0
        out.update(b_fit=b, b_fit_se=se, b_fit_widths=n, b_fit_max_width_s=spec.fit_max_width,
                   b_scatter=scatter)
    except DataError as exc:            # too few resolved widths: reported, not hidden
        out.update(b_fit=None, b_fit_error=str(exc))
    try:
        e3 = Eq3Fit(amp).fit(wf, mf)
        out["eq3_fit"] = {"mass_kg": e3.mass_kg_, "coulomb_friction_N": e3.coulomb_N_,
                          "viscous_Ns_per_m": e3.viscous_Ns_per_m_, "intervals": e3.intervals_,
                          "rms_relative": e3.rms_rel_, "b": e3.b_}
    except DataError as exc:
        out["eq3_fit"] = {"error": str(exc)}
    for frac, key in ((0.03, "3pct"), (0.10, "10pct")):
        out[f"departure_{key}_width_s"] = departure_width(wf, mf, b_stage, frac)
        out[f"agreement_{key}_window_s"] = agreement_window(wf, mf, b_stage, frac)
        if out.get("b_fit"):
            out[f"departure_{key}_width_fit_s"] = departure_width(wf, mf, out["b_fit"], frac)
            out[f"agreement_{key}_window_fit_s"] = agreement_window(wf, mf, out["b_fit"], frac)
        out[f"departure_{key}_width_eq3_s"] = closed.quadratic_departure_width(
            amp, profile.mass, f.coulomb, f.viscous, frac)
    ws, ms_ = st["width_s"], st["mean_m"]
    if ws.min() <= 0.2 <= ws.max() and np.all(ms_ > 0):
        # log-log interpolation when 200 ms is not one of the widths
        out["mean_displacement_200ms_m"] = float(np.exp(np.interp(np.log(0.2), np.log(ws),
                                                                  np.log(ms_))))
        out["mean_displacement_200ms_interpolated"] = bool(np.min(np.abs(ws - 0.2)) > 1e-9)
    if out.get("b_fit"):
        out["profile_fragment"] = {"pulse_model": {
            "b": f"{out['b_fit']:.6g} m/s^2", "b_scatter": round(out["b_scatter"], 4),
            "amplitude": f"{amp:.6g} N", "fit_max_width": f"{spec.fit_max_width * 1e3:g} ms"}}
    out["rows"] = rows
    return out


SWEEP = Experiment("sweep", plan_sweep, run_sweep, opens="stages",
                   work=lambda plan: ("pulses", plan["pulses"]), resume=rows_of_journal)
