"""The static load tests of the slide (the paper's Fig. 6 and 7) and the release test.

The load comes from weights on the slide: on the simulator, a simulated slide on its own (the
paper mounted it on an optical bench); on a real stage, the operator places each load at a
prompt (``load_source: weights``), or the motor applies it (``load_source: motor``, for stages
whose drive passes a sub-breakaway force to the slide; the paper-model simulator's drive
stiction holds such a force, so the simulator supports weights only)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nanopos_cli.backends.base import LoadRig
from nanopos_cli.config.experiments import PreslidingTestSpec
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import DataError, LimitError, SpecError
from nanopos_cli.estimators import presliding_fit as pf
from nanopos_cli.physics.presliding import PreslidingParams, SlideRig
from nanopos_cli.procedures.experiment import Experiment, Plan
from nanopos_cli.procedures.frames import noop

MIN_LOAD_STEPS = 10        # load steps to breakaway: fewer cannot resolve the virgin curve


def plan_presliding(spec: PreslidingTestSpec, profile: StageProfile) -> Plan:
    """The test's plan, refused before anything is loaded: the load step against the slide
    friction the profile declares (at least 10 steps to breakaway), the load source."""
    if spec.load_source != "weights" and spec.backend == "sim":
        raise SpecError("the simulator's drive stiction holds a sub-breakaway motor force, so "
                        "it supports load_source: weights only", field="load_source")
    expected = (profile.presliding.slide_friction if profile.presliding is not None
                else profile.friction.static)
    if expected / spec.load_step < MIN_LOAD_STEPS:
        raise SpecError(f"load_step {spec.load_step:g} N is too coarse for a slide that breaks "
                        f"away near {expected:.3g} N (fewer than {MIN_LOAD_STEPS} steps)",
                        field="load_step")
    return Plan(spec, profile, {"expected_breakaway_N": expected,
                                "load_step_N": spec.load_step,
                                "max_steps": int(spec.max_load / spec.load_step)})


@dataclass(frozen=True)
class Resumed:
    """What an interrupted presliding run left: its journal rows, and whether a real rig may
    restart the test the interruption cut."""
    rows: list
    restart_segment: bool = False
    journal_rows: int = 0          # the journal's rows to keep
    cut: bool = False              # a test was cut: its rows follow journal_rows


def resumed(journal, restart_segment: bool = False, plan=None) -> Resumed:
    """The journal's rows up to the end of its last complete test (the rows of a test the
    interruption cut are dropped: it is measured again)."""
    rows = [] if journal is None else journal.to_dict("records")
    ends = [i for i, r in enumerate(rows) if r["test"] == "segment_end"]
    keep = ends[-1] + 1 if ends else 0
    return Resumed(rows[:keep], restart_segment, keep, cut=len(rows) > keep)


JOURNAL_COLUMNS = ("test", "level", "load_N", "position_m", "time_s")
SEGMENTS = (("loading", "breakaway"), ("unload_loading", "unloading"), ("creep",), ("release",))


def run_presliding(plan: Plan, rig: LoadRig, sink=noop, progress=noop,
                   done: Resumed | None = None) -> dict:
    """The four load tests on ``rig``, then the fit.  Each load step (each record of a held
    load) is journaled as it ends, between a marker row when its test starts and one when it
    ends.  ``done`` (resume): the journal's rows; a simulated rig
    replays the tests done (its contact has a history), a real one skips them; a test cut in
    the middle is restarted on a real rig only with ``done.restart_segment`` (its slide must
    be re-seated first: the contact remembers)."""
    spec, profile = plan.spec, plan.profile
    slide = rig
    done, restart_segment, was_cut = ((done.rows, done.restart_segment, done.cut) if done
                                      else ([], False, False))
    dF = spec.load_step
    truth = slide.truth()
    if truth is not None and truth["slide_friction_N"] / dF < MIN_LOAD_STEPS:
        raise SpecError(f"load_step {dF:g} N is too coarse for a slide that breaks away near "
                        f"{truth['slide_friction_N']:.3g} N (fewer than {MIN_LOAD_STEPS} "
                        f"steps)", field="load_step")
    old = _segments_of(done or [])
    simulated = truth is not None
    cut = len(old) if was_cut else None
    if cut is not None and not simulated and not restart_segment:
        raise SpecError(f"the run was interrupted inside load test {cut + 1} ("
                        f"{SEGMENTS[cut][0]}), whose contact has a history: re-seat the "
                        f"slide and resume with --restart-segment", field="--resume")
    rows: list[dict] = []
    tests = (_loading, _unloading, _creep, _release)
    state: dict = {}
    for k, test in enumerate(tests):
        if k in old and not simulated:            # a real rig: the journal has this test
            seg = old[k]
            state.update(_state_of(k, seg, spec))
        else:
            new = k not in old
            if new:
                sink(_frame([_marker("segment", k)]))
            seg = test(slide, spec, state, _Rows(sink if new else noop))
            if new:
                sink(_frame([_marker("segment_end", k)]))
        rows += seg
        progress({"done": k + 1, "total": len(tests)})
    return analyse([r for r in rows if r["test"] != "breakaway"], state["creep"],
                   state["breakaway"], state["release"], spec, profile, slide)


class _Rows(list):
    """A test's rows, each journaled as it is added."""

    def __init__(self, sink):
        super().__init__()
        self._sink = sink

    def append(self, row: dict) -> None:
        super().append(row)
        self._sink(_frame([row]))

    def extend(self, rows) -> None:
        rows = list(rows)
        super().extend(rows)
        if rows:
            self._sink(_frame(rows))


def _marker(kind: str, k: int) -> dict:
    return {"test": kind, "level": k, "load_N": float("nan"), "position_m": float("nan"),
            "time_s": float("nan")}


def _frame(rows: list[dict]) -> dict:
    return {k: np.asarray([r[k] for r in rows], dtype=object if k == "test" else float)
            for k in JOURNAL_COLUMNS}


def _row(test, level, F, x, t) -> dict:
    return {"test": test, "level": level, "load_N": F, "position_m": x, "time_s": t}


def _loading(slide, spec, state, rows) -> list[dict]:
    """1. Loading until breakaway, then the breakaway refined with steps ten times finer."""
    dF = spec.load_step
    slide.reset()
    F, t_clock, breakaway = 0.0, 0.0, None
    while F < spec.max_load:
        F += dF
        try:
            t, xm = slide.load(F, spec.step_wait)
        except LimitError:
            breakaway = F - 0.5 * dF      # between the last load held and the first that slid
            break
        t_clock += spec.step_wait
        rows.append(_row("loading", 0, F, float(xm[-1]), t_clock))
    if breakaway is None:
        raise LimitError(f"no breakaway up to max_load {spec.max_load:g} N: raise max_load")
    # refine: a fresh slide loaded to the last load held, then steps ten times finer
    last_ok = breakaway - 0.5 * dF
    slide.reset()
    slide.load(last_ok, spec.step_wait)
    Ff = last_ok
    while Ff < last_ok + dF:
        Ff += dF / 10
        try:
            slide.load(Ff, spec.step_wait / 3)
        except LimitError:
            break
    state["breakaway"] = Ff - dF / 20
    rows.append(_row("breakaway", 0, state["breakaway"], float("nan"), t_clock))
    return rows


def _unloading(slide, spec, state, rows) -> list[dict]:
    """2. Loading to several levels and unloading from each."""
    dF, breakaway = spec.load_step, state["breakaway"]
    for li, frac in enumerate(spec.unload_levels):
        slide.reset()
        top = frac * breakaway
        k = max(2, int(round(top / dF)))
        t_clock = 0.0
        for F in np.linspace(top / k, top, k):
            t, xm = slide.load(F, spec.step_wait)
            t_clock += spec.step_wait
            rows.append(_row("unload_loading", li, float(F), float(xm[-1]), t_clock))
        for F in np.linspace(top, 0.0, k + 1)[1:]:
            t, xm = slide.load(F, spec.step_wait)
            t_clock += spec.step_wait
            rows.append(_row("unloading", li, float(F), float(xm[-1]), t_clock))
    return rows


def _creep(slide, spec, state, rows) -> list[dict]:
    """3. Creep under constant loads."""
    for ci, frac in enumerate(spec.creep_levels):
        slide.reset()
        F = frac * state["breakaway"]
        t, xm = slide.load(F, spec.creep_time, dt_s=0.05)
        rows.extend(_row("creep", ci, F, float(xi), float(ti)) for ti, xi in zip(t, xm))
    state["creep"] = _creep_fits(rows)
    return rows


def _creep_fits(rows) -> list[dict]:
    creep = []
    for ci in sorted({int(r["level"]) for r in rows if r["test"] == "creep"}):
        seg = [r for r in rows if r["test"] == "creep" and int(r["level"]) == ci]
        t = np.array([r["time_s"] for r in seg])
        xm = np.array([r["position_m"] for r in seg])
        try:
            a, alpha, _x0 = pf.fit_creep(t, xm)
        except (DataError, ValueError, RuntimeError):   # no creep resolved, or no convergence
            a, alpha = 0.0, float("nan")
        creep.append({"load_N": seg[0]["load_N"], "amplitude_m": a, "alpha_per_s": alpha})
    return creep


def _release(slide, spec, state, rows) -> list[dict]:
    """4. The release test: a held load dropped to zero, the free oscillation recorded."""
    slide.reset()
    tr, xr = slide.release(spec.release_level * state["breakaway"])
    state["release"] = (tr, xr)
    rows.extend(_row("release", 0, 0.0, float(xi), float(ti))
                for ti, xi in zip(tr[::10], xr[::10]))
    return rows


def _segments_of(rows: list[dict]) -> dict[int, list[dict]]:
    """The journal's complete tests (their end marker journaled), by index."""
    ended = {int(r["level"]) for r in rows if r["test"] == "segment_end"}
    out: dict[int, list[dict]] = {}
    for k, names in enumerate(SEGMENTS):
        seg = [r for r in rows if r["test"] in names]
        if seg and k in ended:
            out[k] = seg
    return out


def _state_of(k: int, seg: list[dict], spec) -> dict:
    """What the later tests need from a journaled one (a real rig resuming)."""
    if k == 0:
        return {"breakaway": next(r["load_N"] for r in seg if r["test"] == "breakaway")}
    if k == 2:
        return {"creep": _creep_fits(seg)}
    if k == 3:                   # the journal keeps every 10th sample of the release record
        return {"release": (np.array([r["time_s"] for r in seg]),
                            np.array([r["position_m"] for r in seg]))}
    return {}


def analyse(rows, creep, breakaway, release, spec, profile, slide) -> dict:
    # creep is measurable when its amplitude is well above the averaged reading's noise
    """The fit of the four load tests and what it could not determine.  Long by design: the
    tests' fits in their order, into one result."""
    resolvable = 3 * max(profile.sensor.noise_rms / np.sqrt(50), 0.1e-9)
    notes = []
    if all(c["amplitude_m"] > resolvable for c in creep) and len(creep) >= 2:
        lam, n = pf.fit_power([c["load_N"] for c in creep], [c["amplitude_m"] for c in creep])
        alpha = float(np.median([c["alpha_per_s"] for c in creep]))
        creep_ok = True
    else:
        lam, n, alpha = 0.0, float("nan"), float("nan")
        creep_ok = False
        notes.append(f"creep below what the averaged reading resolves ({resolvable * 1e9:.2g} "
                     "nm) at the tested loads: lambda, n and alpha not determined (the fit "
                     "uses no plastic element)")
    declared = profile.presliding          # None: a stage being commissioned
    elements = declared.elements if declared else 24
    load = [r for r in rows if r["test"] == "loading"]
    FL = np.array([r["load_N"] for r in load])
    xL = np.array([r["position_m"] for r in load])
    xp = pf.plastic_history(FL, np.full(len(FL), spec.step_wait), lam, n, alpha) if creep_ok \
        else np.zeros(len(FL))
    k1, k2, beta, ivv = pf.fit_virgin(FL, xL - xp, slide_friction=float(breakaway),
                                      elements=elements)
    # unloading slopes at their start
    slopes = []
    for li in range(len(spec.unload_levels)):
        up = [r for r in rows if r["test"] == "unload_loading" and r["level"] == li]
        dn = [r for r in rows if r["test"] == "unloading" and r["level"] == li]
        if up and dn:
            dx = up[-1]["position_m"] - dn[0]["position_m"]
            # within one reading step the slope is not measured (a quantised sensor can read
            # the two ends the same)
            slopes.append((up[-1]["load_N"] - dn[0]["load_N"]) / dx if dx != 0 else math.nan)
    # damping from the release test
    tr, xr = release
    m = declared.slide_mass if declared else 1.0
    if declared is None:
        notes.append("no slide mass declared: 1 kg assumed for c_s = 2 zeta w_n m")
    try:
        zeta, w, amp = pf.fit_damped(tr, xr)
        if amp < 1.5 * max(profile.sensor.noise_rms, profile.sensor.resolution / 2) or \
                not 0.005 < zeta < 0.95:
            raise ValueError("not resolved")
        cs = 2 * zeta * w * m        # c_s = 2 zeta w_n m
    except (DataError, ValueError, RuntimeError):       # not resolved, or no convergence
        zeta, cs = float("nan"), float("nan")
        notes.append("release test: the oscillation is not resolved above the sensor noise; "
                     "damping not determined (the fit keeps the profile's c_s)")
    cs_fit = cs if np.isfinite(cs) else (declared.damping if declared else 0.0)
    fitted = PreslidingParams(k1, k2, beta, n if creep_ok else 1.0, lam,
                              alpha if creep_ok else 0.0, float(cs_fit), float(breakaway), m,
                              elements)
    quality, fitted_branches = _reproduce(rows, fitted, spec)
    noise = profile.sensor.noise_rms
    out = {
        "params": {"k1_N_per_m": k1, "k2_N_per_m": k2, "beta_per_m": beta,
                   "n": n if creep_ok else None, "lambda_m": lam if creep_ok else None,
                   "alpha_per_s": alpha if creep_ok else None,
                   "damping_Ns_per_m": float(cs) if np.isfinite(cs) else None,
                   "damping_ratio": float(zeta) if np.isfinite(zeta) else None,
                   "slide_friction_N": float(breakaway)},
        "intervals": ivv,
        "unloading_slopes_N_per_m": slopes,
        "creep": creep,
        "fit_quality": quality,
        "fitted_branches": fitted_branches,
        "sensor_noise_m": noise,
        "within_twice_noise": bool(quality["loading_rms_m"] <= 2 * noise and
                                   quality["unloading_rms_m"] <= 2 * noise),
        "breakaway_N": float(breakaway),
        "notes": notes,
        "not_determined": ([] if creep_ok else ["n", "lambda_m", "alpha_per_s"]) +
                          ([] if np.isfinite(cs) else ["damping_Ns_per_m"]),
        "profile_fragment": {"presliding": {
            "k1": f"{k1 / 1e6:.6g} N/um", "k2": f"{k2 / 1e6:.6g} N/um",
            "beta": f"{beta / 1e6:.6g} /um", "n": round(n, 4) if creep_ok else 1.0,
            "lambda": f"{lam * 1e6:.6g} um", "alpha": f"{alpha:.6g} /s" if creep_ok else "0 /s",
            "damping": f"{cs_fit / 1e3:.6g} N s/mm", "slide_friction": f"{breakaway:.6g} N",
            "slide_mass": f"{m:g} kg"}},
        "simulated": slide.truth(),
    }
    return out


def _reproduce(rows, fitted: PreslidingParams, spec) -> tuple[dict, list[dict]]:
    """Run the fitted model through the measured load histories; RMS of the differences
    (also over loads up to 90 % of breakaway, where the breakaway load's own uncertainty does
    not dominate), and the fitted model's positions along each history (for the plot)."""
    out, curves = {}, []
    limit90 = 0.9 * fitted.slide_friction_N
    for name, tests in (("loading", ("loading",)), ("unloading", ("unload_loading", "unloading"))):
        diffs = []
        levels = sorted({r["level"] for r in rows if r["test"] in tests})
        for lv in levels:
            seq = [r for r in rows if r["test"] in tests and r["level"] == lv]
            rig = SlideRig(fitted)
            curve = {"branch": name, "level": int(lv), "load_N": [], "position_m": []}
            for r in seq:
                try:
                    rig.quasi_static(r["load_N"], hold_s=spec.step_wait, dt_s=0.05)
                except ValueError:
                    break
                curve["load_N"].append(float(r["load_N"]))
                curve["position_m"].append(float(rig.x))
                if name == "loading" or r["test"] == "unloading":
                    diffs.append((rig.x - r["position_m"], r["load_N"] <= limit90))
            curves.append(curve)
        d = np.asarray([a for a, _ in diffs])
        d90 = np.asarray([a for a, ok in diffs if ok])
        out[f"{name}_rms_90pct_m"] = float(np.sqrt(np.mean(d90 ** 2))) if d90.size else float("nan")
        out[f"{name}_rms_m"] = float(np.sqrt(np.mean(d ** 2))) if d.size else float("nan")
        out[f"{name}_max_m"] = float(np.max(np.abs(d))) if d.size else float("nan")
    return out, curves


PRESLIDING = Experiment("presliding", plan_presliding, run_presliding, opens="rig",
                        work=lambda plan: ("load tests", 4),
                        resume=resumed)
