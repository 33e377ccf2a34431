"""The identification experiment: breakaway ramps and constant-voltage steps at N positions.

Per position and direction: a force ramp at ``ramp_rate`` until the stage moves (static
friction), then constant-voltage steps from fast to slow (speeds log-spaced, denser at low
speed where a Stribeck dip lives).  Each step's voltage is set from the previous step's current
and the target speed; the last ``average_fraction`` of each step is averaged; a step whose speed
still changes by more than ``steady_tol`` between the halves of that window is rejected."""

from __future__ import annotations

import numpy as np

from nanopos_cli.backends.base import Settle, Stage
from nanopos_cli.config import derived
from nanopos_cli.config.experiments import IdentifySpec
from nanopos_cli.config.params import drive_params, limits_of
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.relative import resolved
from nanopos_cli.errors import DataError, LimitError, SpecError
from nanopos_cli.estimators.steps import analyse_steps, poorly_determined
from nanopos_cli.procedures.experiment import Experiment, Plan
from nanopos_cli.procedures.frames import Progress, Sink, noop

STEP_COLUMNS = ("time_s", "position_index", "position_m", "direction", "voltage_V",
                "current_A", "speed_m_per_s", "omega_rad_per_s", "force_N", "steady",
                "friction_factor_true")
JOURNAL_COLUMNS = ("row_kind",) + STEP_COLUMNS     # row_kind: "breakaway" or "step"
PROBE_FRACTION = 0.2        # the probe after a breakaway, in step times


def _segment(stage, spec, plan, d, pi, x_p, direction, journal: Sink = noop):
    """One position and direction: rest, the breakaway ramp, the voltage steps, rest.  The
    breakaway and each step go to ``journal`` as they are measured."""
    G, kf = d.G_rad_per_m, d.force_per_amp_N_per_A
    stage.settle(Settle(plan["settle_window_s"], plan["settle_tol_m"], spec.settle_timeout))
    tr = stage.truth()
    ramp = stage.ramp_force(direction * spec.ramp_rate, plan["ramp_max_force_N"],
                            plan["motion_tol_m"])
    fb = ramp.info.get("breakaway_force_N")
    if fb is None:
        raise LimitError(f"no breakaway up to {plan['ramp_max_force_N']:g} N at position "
                         f"{x_p * 1e3:g} mm: raise ramp_max_force")
    brk = {"position_index": pi, "position_m": x_p, "force_N": fb,
           "friction_factor_true": tr.get("friction_factor", float("nan"))}
    journal(segment_frame(brk, []))
    rows = []
    # a short probe at the breakaway current: on a stage with little damping the breakaway
    # force is far above the sliding friction, and a full step at it would race along the
    # travel; the probe's current (the friction while sliding) sets the first step's voltage
    current = abs(fb) / kf
    rec_dt = min(0.01, plan["step_time_s"] / 100)
    probe = stage.hold_voltage(direction * (d.resistance_ohm * current + d.emf_constant_Vs_per_rad
                                            * G * plan["speeds_m_per_s"][-1]),
                               PROBE_FRACTION * plan["step_time_s"], record_dt_s=rec_dt)
    i_probe = probe.samples["current_A"]
    if len(i_probe):
        current = min(current, abs(float(np.mean(i_probe[len(i_probe) // 2:]))))
    for k, v_t in enumerate(sorted(plan["speeds_m_per_s"], reverse=True)):
        volts = direction * (d.resistance_ohm * current + d.emf_constant_Vs_per_rad * G * v_t)
        # the first step starts from rest (the breakaway): three step times, so its
        # acceleration has died out like the later steps' (which start near speed)
        op = stage.hold_voltage(volts, plan["step_time_s"] * (3 if k == 0 else 1),
                                record_dt_s=rec_dt)
        s = op.samples
        n = len(s["time_s"])
        k0 = int(n * (1 - spec.average_fraction))
        t, x, i = s["time_s"][k0:], s["position_m"][k0:], s["current_A"][k0:]
        h = len(t) // 2
        v1 = np.polyfit(t[:h], x[:h], 1)[0]
        v2 = np.polyfit(t[h:], x[h:], 1)[0]
        vm = np.polyfit(t, x, 1)[0]
        steady = bool(abs(vm) > 0 and abs(v2 - v1) <= spec.steady_tol * abs(vm)
                      and np.sign(vm) == direction)
        im = float(np.mean(i))
        current = abs(im)
        tr = stage.truth()
        rows.append({"time_s": float(t[-1]), "position_index": pi, "position_m": float(x[-1]),
                     "direction": direction, "voltage_V": float(volts), "current_A": im,
                     "speed_m_per_s": float(vm), "omega_rad_per_s": float(vm * G),
                     "force_N": kf * im, "steady": steady,
                     "friction_factor_true": tr.get("friction_factor", float("nan"))})
        journal(segment_frame(None, rows[-1:]))
    # settle: no drive, until rest (the device removes the step's voltage)
    stage.settle(Settle(plan["approach_settle_window_s"], plan["approach_settle_tol_m"], 20.0))
    return brk, rows


def segment_frame(brk: dict | None, rows: list[dict]) -> dict:
    """Journal rows: the breakaway first (where given), then the steps."""
    head = [] if brk is None else [brk]
    out = {"row_kind": np.asarray(["breakaway"] * len(head) + ["step"] * len(rows),
                                  dtype=object)}
    for c in STEP_COLUMNS:
        vals = [b.get(c, float("nan")) for b in head] + [r[c] for r in rows]
        out[c] = np.asarray(vals, dtype=float)
    return out


class Journaled(dict):
    """The complete segments of a journal, by (position index, direction): (breakaway row,
    step rows); ``journal_rows``: the journal's rows up to the last of them (the rows of a
    segment the interruption cut come after, and are dropped: it is measured again)."""
    journal_rows: int = 0


def segments_of_journal(df, plan: Plan | None = None) -> Journaled:
    """Journaled segments (each complete: all its steps, when ``plan`` says how many)."""
    out = Journaled()
    if df is None or not len(df):
        return out
    n_steps = None if plan is None else len(plan["speeds_m_per_s"])
    rows = df.to_dict("records")
    for i, r in enumerate(rows):
        if r["row_kind"] != "breakaway":
            continue
        pi = int(r["position_index"])
        brk = {"position_index": pi, "position_m": float(r["position_m"]),
               "force_N": float(r["force_N"]),
               "friction_factor_true": float(r["friction_factor_true"])}
        steps = []
        for s in rows[i + 1:]:
            if s["row_kind"] != "step":
                break
            steps.append({c: s[c] for c in STEP_COLUMNS} | {"position_index": pi,
                                                             "steady": bool(s["steady"])})
        if steps and (n_steps is None or len(steps) == n_steps):
            out[(pi, float(steps[0]["direction"]))] = (brk, steps)
            out.journal_rows = i + 1 + len(steps)
        else:
            break                       # the segment the interruption cut: the rest is later
    return out


def _same_as_journal(brk: dict, old: dict, pi: int, direction: float) -> None:
    if brk["force_N"] != old["force_N"]:
        raise DataError(f"the resumed run departs from its journal at position {pi}, direction "
                        f"{direction:+g} (breakaway {brk['force_N']!r} N, journal "
                        f"{old['force_N']!r} N): the simulator or the spec is not the run's")


def plan_identify(spec: IdentifySpec, profile: StageProfile) -> Plan:
    lim = limits_of(profile)
    centre = 0.5 * (lim.travel_min_m + lim.travel_max_m)
    half = 0.5 * (lim.travel_max_m - lim.travel_min_m) * spec.position_span
    n = spec.positions
    positions = [centre] if n == 1 else [float(x) for x in np.linspace(centre - half,
                                                                       centre + half, n)]
    step_time = resolved(spec.step_time, "time", profile, "step_time",
                         auto=lambda: derived.identify_step_time(profile))
    v_max = resolved(spec.speed_max, "velocity", profile, "speed_max",
                     auto=lambda: derived.identify_speed_max(profile, step_time, spec.speeds))
    v_min = resolved(spec.speed_min, "velocity", profile, "speed_min",
                     auto=lambda: v_max / derived.IDENTIFY_SPEED_RANGE)
    if v_min >= v_max:
        raise SpecError(f"speed_min {v_min:g} m/s must be below speed_max {v_max:g} m/s",
                        field="speed_min")
    speeds = np.geomspace(v_min, v_max, spec.speeds)
    excursion = float(np.sum(speeds) * step_time)
    for x in positions:
        lim.check_position(x, "identification position")
        for s in (1, -1):
            lim.check_position(x + s * excursion, "a speed sweep from an identification position")
    ramp_force = resolved(spec.ramp_max_force, "force", profile, "ramp_max_force")
    approach_force = resolved(spec.approach.max_force, "force", profile, "approach.max_force")
    lim.check_force(ramp_force, "ramp_max_force")
    lim.check_force(approach_force, "approach.max_force")
    d = drive_params(profile)
    v_needed = d.resistance_ohm * ramp_force / d.force_per_amp_N_per_A + \
        d.emf_constant_Vs_per_rad * d.G_rad_per_m * v_max
    if v_needed > lim.max_voltage_V:
        raise LimitError(f"the fastest step needs about {v_needed:.3g} V, beyond the limit "
                         f"{lim.max_voltage_V:g} V: lower speed_max")
    def rel(field, dim):
        return resolved(getattr(spec, field), dim, profile, field)
    return Plan(spec, profile, {
            "positions_m": positions, "speeds_m_per_s": [float(s) for s in speeds],
            "excursion_m": excursion, "ramp_max_force_N": ramp_force, "step_time_s": step_time,
            "approach_max_force_N": approach_force,
            "approach_gain_N_per_m": resolved(spec.approach.gain, "stiffness", profile,
                                              "approach.gain",
                                              auto=lambda: derived.approach_gain(profile)),
            "approach_rate_Hz": resolved(spec.approach.rate, "frequency", profile,
                                         "approach.rate", auto=lambda: derived.P_RATE_HZ),
            "approach_settle_window_s": rel("approach_settle_window", "time"),
            "approach_settle_tol_m": rel("approach_settle_tol", "length"),
            "settle_window_s": rel("settle_window", "time"),
            "settle_tol_m": rel("settle_tol", "length"),
            "motion_tol_m": rel("motion_tol", "length")})


def run_identify(plan: Plan, stage: Stage, sink: Sink = noop, progress: Progress = noop,
                 done: dict | None = None) -> dict:
    """The experiment: at each position and direction a breakaway ramp and the voltage steps
    (each journaled as it is measured).  ``done`` (resume): segments already journaled, by
    (position index, direction), as (breakaway row, step rows); a real stage skips them, a
    simulated one replays them (its world has a history) without journaling them again."""
    spec, profile = plan.spec, plan.profile
    d = drive_params(profile)
    steps, breaks = [], []
    total = len(plan["positions_m"]) * 2
    count = 0
    done = done or {}
    lim = stage.limits
    centre = 0.5 * (lim.travel_min_m + lim.travel_max_m)
    for pi, x_p in enumerate(plan["positions_m"]):
        # towards the travel's centre first, so the sweep stays inside the travel
        dirs = (-1.0, 1.0) if x_p > centre else (1.0, -1.0)
        journaled = [done.get((pi, dr)) for dr in dirs]
        if stage.is_simulated or not all(journaled):
            a = spec.approach
            stage.p_move(x_p, plan["approach_gain_N_per_m"], plan["approach_max_force_N"],
                         Settle(window_s=plan["approach_settle_window_s"],
                                tol_m=plan["approach_settle_tol_m"]), a.timeout,
                         plan["approach_rate_Hz"])
        for direction, old in zip(dirs, journaled):
            if old is not None and not stage.is_simulated:
                brk, rows = old                   # a real stage: the journal has it, go on
            else:
                brk, rows = _segment(stage, spec, plan, d, pi, x_p, direction,
                                     sink if old is None else noop)
                if old is not None:               # a simulated world replays its history
                    _same_as_journal(brk, old[0], pi, direction)
            breaks.append(brk)
            steps += rows
            count += 1
            progress({"done": count, "total": total})
    result = analyse_steps(steps, breaks, spec.stribeck)
    result["breakaways"] = breaks
    result["steps"] = steps
    if stage.world is not None:
        result["simulated"] = _simulated_truth(stage.world, steps, breaks,
                                               len(plan["positions_m"]))
    result["poorly_determined"] = poorly_determined(result["params"], result["intervals"])
    return result


def _simulated_truth(world, steps: list[dict], breaks: list[dict], n_positions: int) -> dict:
    """What a perfect estimator would report on a simulated stage: the same per-position fit
    applied to the world's true friction at the same points (F_c(x, t) + c v); the truth
    comes from the stage's world, never from the profile the experiment planned with."""
    from nanopos_cli.estimators.friction import fit_direction
    fc0, c0 = world.friction.coulomb, world.friction.viscous
    per_pos = []
    for p in range(n_positions):
        vals = []
        for sgn in (1, -1):
            rows = [r for r in steps if r["position_index"] == p and r["steady"]
                    and np.sign(r["speed_m_per_s"]) == sgn]
            if len(rows) >= 3:
                v = np.array([r["speed_m_per_s"] for r in rows])
                ftrue = sgn * (fc0 * np.array([r["friction_factor_true"] for r in rows])
                               + c0 * np.abs(v))
                vals.append(fit_direction(v, ftrue, "off").coulomb_N)
        if vals:
            per_pos.append(float(np.mean(vals)))
    return {
        "coulomb_friction_N": float(np.mean(per_pos)),
        "coulomb_per_position_N": per_pos,
        "static_friction_N": world.friction.static * float(
            np.mean([b["friction_factor_true"] for b in breaks])),
        "viscous_Ns_per_m": world.friction.viscous,
        "coulomb_scatter_relative_sd": float(np.std(per_pos, ddof=1) / np.mean(per_pos))
        if len(per_pos) > 1 else 0.0,
        "profile": {"static_friction_N": world.friction.static,
                    "coulomb_friction_N": world.friction.coulomb,
                    "viscous_Ns_per_m": world.friction.viscous}}


IDENTIFY = Experiment("identify", plan_identify, run_identify,
                      start_m=lambda plan: plan["positions_m"][0],
                      work=lambda plan: ("positions x directions", 2 * len(plan["positions_m"])),
                      resume=segments_of_journal)
