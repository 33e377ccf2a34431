"""Commissioning a new stage: the paper's procedure in one run, from a draft profile.

1. bootstrap: the identification experiment at the stage's present position only (no move
   yet: the P gain of a move needs the friction), for a first friction model;
2. identification over the travel (the paper's section 2.2), planned with the bootstrap model;
3. the pre-sliding test (section 2.3), when the stage has a load rig: a geometric loading finds
   the breakaway first, so the load step is 1/25 of it (the paper's 4 mN on 0.1 N);
4. a pulse-width sweep at 1.25 measured F_s (section 3): the pulse model b;
5. the complete profile, every value with its provenance (measured, with its 95 % interval,
   or given in the draft), and a positioning check with it.

On the simulator ``world`` is the simulated stage and the draft is all the procedures are told;
over serial the stage is the device and ``world`` is the draft itself.  Each step writes its
own run directory inside the commissioning run's (``steps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from nanopos_cli.config.loading import load_spec
from nanopos_cli.config.profile import DraftProfile, StageProfile
from nanopos_cli.errors import BackendError, DataError, LimitError, SpecError
from nanopos_cli.procedures.experiment import StageSource

BOOTSTRAP_FORCE_FRACTION = 0.5     # placeholder static friction for planning the bootstrap
LOAD_STEPS_TO_BREAKAWAY = 25       # the paper: 4 mN steps on a 0.1 N slide


@dataclass
class Step:
    """One step's record: a name, its run directory, and what it measured."""
    name: str
    run_dir: str | None = None
    result: dict = field(default_factory=dict)
    skipped: str | None = None


def planning_profile(draft: DraftProfile, friction: dict | None = None, **sections
                     ) -> StageProfile:
    """The draft completed with ``friction`` (SI: static, coulomb, viscous, stribeck_velocity)
    and other measured sections, as the StageProfile the procedures plan with.  Without a
    friction model yet (the bootstrap) a placeholder that only the bootstrap's checks see."""
    data = draft.model_dump(by_alias=True)
    if friction is None:
        f0 = BOOTSTRAP_FORCE_FRACTION * draft.limits.max_force
        friction = draft.friction.model_dump() if draft.friction else {
            "static": f0, "coulomb": 0.8 * f0, "viscous": 0.0}
    data["friction"] = friction
    data.update({k: v for k, v in sections.items() if v is not None})
    return StageProfile.model_validate(data)


def friction_of(result: dict) -> dict:
    """The friction model an identification measured, SI, as a profile's friction section."""
    p = result["params"]
    fc = p["coulomb_friction_N"]
    out = {"static": max(p.get("static_friction_N", fc), fc), "coulomb": fc,
           "viscous": max(p["viscous_Ns_per_m"], 0.0)}
    if p.get("stribeck_velocity_m_per_s"):
        out["stribeck_velocity"] = p["stribeck_velocity_m_per_s"]
    return out


def find_breakaway(rig, max_load_N: float, hold_s: float = 0.5, factor: float = 1.12) -> float:
    """The load at which the slide slides, within ``factor``: geometric loading from
    max_load / 10^4 (a fresh contact)."""
    rig.reset()
    F = max_load_N * 1e-4
    while F <= max_load_N:
        try:
            rig.load(F, hold_s)
        except LimitError:
            rig.reset()
            return F
        F *= factor
    rig.reset()
    raise LimitError(f"the slide did not slide up to {max_load_N:g} N")


def run_commission(draft: DraftProfile, world: StageProfile, backend: str, seed: int,
                   out_dir: Path, record: Callable, check_runs: int, check_target_m: float,
                   progress: Callable = lambda info: None, workers: int | None = None) -> dict:
    """The whole procedure (module docstring).  ``record(kind, spec, profile, run)`` runs one
    experiment step under a run directory of its own inside ``out_dir`` and returns (result,
    run_dir); ``run(sink, progress)`` is the step's procedure.

    Long by design: the five steps of the procedure in their order, each a few lines."""
    from nanopos_cli.backends.factory import open_load_rig, open_stage
    from nanopos_cli.config.params import limits_of
    from nanopos_cli.procedures import identify as ident
    from nanopos_cli.procedures import presliding as pre
    from nanopos_cli.procedures import sweep as sw
    steps: list[Step] = []
    simulated = backend == "sim"
    lim = limits_of(draft)
    centre = 0.5 * (lim.travel_min_m + lim.travel_max_m)

    # 1. bootstrap at the present position (the simulated world starts at the centre)
    progress({"step": "bootstrap identification", "done": 0, "total": 5})
    spec_id = load_spec(None, "identify").model.model_copy(update={
        "backend": backend, "seed": seed, "output": _output(out_dir)})
    with open_stage(world, backend, seed, start_m=centre) as st:
        here = st.read_position(20)
        p0 = planning_profile(draft)
        boot_spec = spec_id.model_copy(update={"positions": 1})
        plan0 = ident.plan_identify(boot_spec, p0).replaced(positions_m=[here])
        res0, dir0 = record("identify", boot_spec, p0, lambda sink, prog: ident.run_identify(
            plan0, st, sink, prog))
    steps.append(Step("bootstrap", dir0, {"friction": friction_of(res0)}))
    p1 = planning_profile(draft, friction_of(res0))

    # 2. identification over the travel
    progress({"step": "identification", "done": 1, "total": 5})
    plan1 = ident.plan_identify(spec_id, p1)
    with open_stage(world, backend, seed + 1, start_m=plan1["positions_m"][0]) as st:
        res1, dir1 = record("identify", spec_id, p1, lambda sink, prog: ident.run_identify(
            plan1, st, sink, prog))
    friction = friction_of(res1)
    steps.append(Step("identify", dir1, {"friction": friction}))
    p2 = planning_profile(draft, friction)

    # 3. pre-sliding, where there is a load rig
    progress({"step": "pre-sliding test", "done": 2, "total": 5})
    presliding, res2 = None, None
    try:
        rig = open_load_rig(world, backend, seed + 2)
    except (BackendError, DataError, LimitError, SpecError) as exc:
        rig = None
        steps.append(Step("presliding", skipped=f"no load rig: {exc}"))
    if rig is not None:
        try:
            brk = find_breakaway(rig, 0.5 * p2.friction.static)
            spec_pre = load_spec(None, "presliding").model.model_copy(update={
                "backend": backend, "seed": seed + 2, "output": _output(out_dir),
                "load_step": brk / LOAD_STEPS_TO_BREAKAWAY, "max_load": 3 * brk})
            p_pre = planning_profile(draft, friction)
            res2, dir2 = record("presliding", spec_pre, p_pre, lambda sink, prog:
                                pre.run_presliding(pre.plan_presliding(spec_pre, p_pre),
                                                   rig, sink, prog))
            presliding = _presliding_section(res2, p_pre)
            steps.append(Step("presliding", dir2, {"breakaway_N": res2["breakaway_N"]}))
        except (LimitError, DataError) as exc:
            steps.append(Step("presliding", skipped=str(exc)))
        finally:
            rig.close()

    # 4. the pulse sweep at 1.25 measured F_s
    progress({"step": "pulse sweep", "done": 3, "total": 5})
    spec_sw = load_spec(None, "sweep").model.model_copy(update={
        "backend": backend, "seed": seed + 3, "output": _output(out_dir)})
    p3 = planning_profile(draft, friction, presliding=presliding)
    plan3 = sw.plan_sweep(spec_sw, p3)
    res3, dir3 = record("sweep", spec_sw, p3, lambda sink, prog: sw.run_sweep(
        plan3, StageSource(world, backend, spec_sw.seed, workers), sink, prog))
    pulse_model = None
    if res3.get("b_fit"):
        pulse_model = {"b": res3["b_fit"], "b_scatter": res3["b_scatter"],
                       "amplitude": plan3["amplitude_N"], "fit_max_width": spec_sw.fit_max_width}
    steps.append(Step("sweep", dir3, {"b_fit": res3.get("b_fit")}))
    final = planning_profile(draft, friction, presliding=presliding, pulse_model=pulse_model)

    # 5. the positioning check with the commissioned profile (and, simulated, the true one)
    progress({"step": "positioning check", "done": 4, "total": 5})
    params, intervals = _measured(res1, res2, res3)
    out = {"profile": final, "params": params, "intervals": intervals,
           "steps": [s.__dict__ for s in steps], "simulated": simulated}
    if check_runs > 0:
        out["check"] = _check(final, world, backend, seed, check_runs, check_target_m,
                              workers, simulated)
    progress({"step": "done", "done": 5, "total": 5})
    return out


def _output(out_dir: Path):
    from nanopos_cli.config.experiments import OutputSpec
    return OutputSpec(dir=str(out_dir))


def _presliding_section(res: dict, profile: StageProfile) -> dict:
    p = res["params"]
    return {"k1": p["k1_N_per_m"], "k2": p["k2_N_per_m"], "beta": p["beta_per_m"],
            "n": p["n"] or 1.0, "lambda": p["lambda_m"] or 0.0, "alpha": p["alpha_per_s"] or 0.0,
            "damping": p["damping_Ns_per_m"] if p["damping_Ns_per_m"] is not None else 0.0,
            "slide_friction": p["slide_friction_N"],
            "slide_mass": (profile.presliding.slide_mass if profile.presliding else 1.0)}


def _measured(res1: dict, res2: dict | None, res3: dict) -> tuple[dict, dict]:
    """The measured values (SI) with their 95 % intervals, named as in the profile."""
    names = {"static_friction_N": "friction.static", "coulomb_friction_N": "friction.coulomb",
             "viscous_Ns_per_m": "friction.viscous",
             "stribeck_velocity_m_per_s": "friction.stribeck_velocity"}
    params, intervals = {}, {}
    for k, name in names.items():
        v = res1["params"].get(k)
        if v is not None and math.isfinite(v):
            params[name] = float(v)
            iv = res1["intervals"].get(k)
            if iv is not None:
                intervals[name] = [float(iv[0]), float(iv[1])]
    if res2 is not None:
        for k, v in res2["params"].items():
            if v is not None and k != "damping_ratio":
                params[f"presliding.{k}"] = float(v)
                iv = res2["intervals"].get(k)
                if iv is not None:
                    intervals[f"presliding.{k}"] = [float(iv[0]), float(iv[1])]
    if res3.get("b_fit"):
        params["pulse_model.b"] = float(res3["b_fit"])
        se = float(res3.get("b_fit_se") or 0.0)
        intervals["pulse_model.b"] = [res3["b_fit"] - 1.96 * se, res3["b_fit"] + 1.96 * se]
    return params, intervals


def _check(final: StageProfile, world: StageProfile, backend: str, seed: int, runs: int,
           target_m: float, workers, simulated: bool) -> dict:
    from nanopos_cli.procedures.montecarlo import mc_statistics, monte_carlo
    spec = load_spec(None, "position").model.model_copy(update={
        "backend": backend, "target": target_m, "runs": runs, "seed": seed + 1000,
        "model": final})
    out = {"target_m": target_m, "runs": runs, "seed0": seed + 1000,
           "commissioned": mc_statistics(monte_carlo(spec, world, ["adaptive"], runs,
                                                     seed + 1000, workers))["adaptive"]}
    if simulated:                   # the same seeds with the world's own profile, side by side
        spec_true = spec.model_copy(update={"model": None})
        out["true_profile"] = mc_statistics(monte_carlo(spec_true, world, ["adaptive"], runs,
                                                        seed + 1000, workers))["adaptive"]
    return out


def provenance_notes(draft: DraftProfile, result: dict) -> dict[str, str]:
    """A comment per profile field: measured (by which step, with its 95 % interval), given
    in the draft, or assumed."""
    notes: dict[str, str] = {}
    given = draft.model_dump(by_alias=True, exclude_unset=True)

    def walk(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                notes[f"{prefix}{k}"] = "given (draft)"
    walk(given)
    step_of = {"friction": "identify", "presliding": "presliding", "pulse_model": "sweep"}
    for name, value in result["params"].items():
        section, key = name.split(".", 1)
        field_name = {"k1_N_per_m": "k1", "k2_N_per_m": "k2", "beta_per_m": "beta",
                      "lambda_m": "lambda", "alpha_per_s": "alpha",
                      "damping_Ns_per_m": "damping",
                      "slide_friction_N": "slide_friction"}.get(key, key)
        iv = result["intervals"].get(name)
        text = f"measured ({step_of.get(section, section)})"
        if iv is not None:
            text += f", 95 % interval [{iv[0]:.6g}, {iv[1]:.6g}]"
        notes[f"{section}.{field_name}"] = text
    if result["profile"].presliding is not None:
        notes.setdefault("presliding.slide_mass", "assumed (not measured)")
        notes.setdefault("presliding.elements", "model choice")
    return notes
