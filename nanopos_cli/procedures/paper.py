"""The paper reproduced: Fig. 3, 7, 10 and 11 on the simulated stages, and each claim of the
paper beside nanopos's number.  ``reproduce(out_dir)`` runs everything from experiments/paper/."""

from __future__ import annotations

import math
import time
from pathlib import Path

from nanopos_cli.config.loading import load_spec, packaged_experiments, stage_of
from nanopos_cli.io.records import RunWriter, dumps, write_atomic


def _spec(name: str, kind: str):
    return load_spec(packaged_experiments() / "paper" / name, kind)


def _writer(out, command, loaded, profile, identity, seed):
    return RunWriter(out, command, spec_text=loaded.text,
                     resolved={"spec": loaded.model.model_dump(mode="json", by_alias=True),
                               "stage_profile": profile.model_dump(mode="json", by_alias=True)},
                     identity=identity, seed=seed)


def reproduce(out_dir: str | Path, runs: int = 200, progress=None) -> dict:
    """Every figure of the paper on the simulated stages, then the claims table.  Long by
    design: one block per figure, in the paper's order."""
    from datetime import datetime, timezone

    from nanopos_cli.io import plots
    from nanopos_cli.io.records import unique_dir
    from nanopos_cli.procedures.experiment import run_on
    from nanopos_cli.procedures.identify import IDENTIFY
    from nanopos_cli.procedures.montecarlo import mc_statistics, monte_carlo, position_once
    from nanopos_cli.procedures.presliding import PRESLIDING
    from nanopos_cli.procedures.sweep import SWEEP
    # a folder of its own: two reproductions into one --out never share a file
    out = unique_dir(out_dir, f"{datetime.now(timezone.utc):%Y%m%dT%H%M%S}Z-paper")
    figs: dict[str, list[str]] = {}
    res: dict = {}
    t0 = time.perf_counter()

    def step(name):
        if progress:
            progress({"step": name, "elapsed_s": time.perf_counter() - t0})

    # Fig. 3
    step("Fig. 3: friction identification")
    ld = _spec("fig3-friction.yaml", "identify")
    prof, _ = stage_of(ld.model)
    with _writer(out, "identify", ld, prof, {"backend": "sim", "stage": prof.name},
                 ld.model.seed) as rw:
        r = run_on(IDENTIFY, IDENTIFY.plan(ld.model, prof), backend=ld.model.backend,
                   seed=ld.model.seed, sink=rw.append)
        rw.table("breakaways", r.pop("breakaways"))
        r.pop("steps")
        rw.finish(r)
    figs["fig3"] = [str(p) for p in plots.plot_friction(rw.dir)]
    res["fig3"] = r
    # Fig. 7
    step("Fig. 7: pre-sliding load tests")
    ld = _spec("fig7-presliding.yaml", "presliding")
    prof, _ = stage_of(ld.model)
    with _writer(out, "presliding", ld, prof, {"backend": "sim", "stage": prof.name},
                 ld.model.seed) as rw:
        r = run_on(PRESLIDING, PRESLIDING.plan(ld.model, prof), backend=ld.model.backend,
                   seed=ld.model.seed, sink=rw.append)
        rw.finish(r)
    figs["fig7"] = [str(p) for p in plots.plot_presliding(rw.dir)]
    res["fig7"] = r
    # Fig. 10, paper stage and pure macro model
    for stage_name in ("paper", "paper-macro"):
        step(f"Fig. 10: pulse-width sweep on {stage_name}")
        ld = _spec("fig10-sweep.yaml", "sweep")
        spec = ld.model.model_copy(update={"stage": stage_name})
        prof, _ = stage_of(spec)
        with _writer(out, "sweep", ld, prof, {"backend": "sim", "stage": prof.name},
                     spec.seed) as rw:
            r = run_on(SWEEP, SWEEP.plan(spec, prof), backend=spec.backend, seed=spec.seed,
                       sink=rw.append)
            r.pop("rows")
            rw.finish(r)
        figs[f"fig10_{stage_name}"] = [str(p) for p in plots.plot_sweep(rw.dir)]
        res[f"fig10_{stage_name}"] = r
    # Fig. 11: one seeded run of P control and of the adaptive scheme per target, and the
    # Monte Carlo statistics
    fig11 = []
    for name in ("fig11-10um.yaml", "fig11-1mm.yaml"):
        ld = _spec(name, "position")
        prof, _ = stage_of(ld.model)
        for ctrl in ("p", "adaptive"):
            step(f"Fig. 11: {name} {ctrl}")
            frames = []
            s = position_once(ld.model, prof, ld.model.seed, ctrl, frames.append)
            fig11.append({"target_m": ld.model.target, "controller": ctrl, "summary": s,
                          "frames": frames})
        step(f"Fig. 11: {name} Monte Carlo, {runs} runs x 3 controllers")
        results = monte_carlo(ld.model, prof, ["adaptive", "p", "fixed-pulse"], runs,
                              ld.model.seed)
        res[name.replace(".yaml", "")] = mc_statistics(results)
    figs["fig11"] = [str(p) for p in plots.plot_fig11(fig11, out)]
    claims = claims_table(res)
    summary = {"figures": figs, "claims": claims, "runs": runs,
               "wall_s": time.perf_counter() - t0, "run_dir": str(out)}
    write_atomic(out / "claims.json", dumps(summary))
    write_atomic(out / "claims.md", claims_markdown(claims))
    return summary


PARAM_TOL = 0.03     # identified friction against the paper's values (its Fig. 3 fit)
FIT_TOL = 0.10       # pre-sliding parameters: the paper gives two or three digits


def near(value, reference: float, rel: float) -> bool:
    """Whether ``value`` is within ``rel`` of ``reference`` (False for a missing value)."""
    return value is not None and math.isfinite(value) and abs(value / reference - 1) <= rel


def claims_table(res: dict) -> list[dict]:
    """Each claim of the paper beside nanopos's number; ``agrees`` is computed from the
    number (the tolerances above), never written in.

    Long by design: a table, one entry per claim."""
    f3, f7 = res["fig3"], res["fig7"]
    sw, swm = res["fig10_paper"], res["fig10_paper-macro"]
    m10, m1 = res["fig11-10um"], res["fig11-1mm"]

    def ms(v):
        return "none in range" if v is None else ("below 1 ms" if v == 0 else f"{v * 1e3:.3g} ms")

    def win(w):
        return "no width of the sweep" if not w else f"{w[0] * 1e3:.3g} to {w[1] * 1e3:.3g} ms"
    i200 = list(sw["widths_s"]).index(0.2)
    rows = [
        {"claim": "static friction F_s = 274 N (Fig. 3)",
         "nanopos": f"{f3['params']['static_friction_N']:.1f} N identified (breakaway ramps, "
                    "10 positions)", "agrees": near(f3["params"]["static_friction_N"], 274.0, PARAM_TOL)},
        {"claim": "Coulomb friction F_c = 152 N",
         "nanopos": f"{f3['params']['coulomb_friction_N']:.1f} N",
         "agrees": near(f3["params"]["coulomb_friction_N"], 152.0, PARAM_TOL)},
        {"claim": "viscous c = 967 167 N s/m",
         "nanopos": f"{f3['params']['viscous_Ns_per_m']:.0f} N s/m",
         "agrees": near(f3["params"]["viscous_Ns_per_m"], 967167.0, PARAM_TOL)},
        {"claim": "friction scatter up to +-15 % with position and time",
         "nanopos": f"Coulomb scatter across 10 positions: sd "
                    f"{f3['scatter']['coulomb_friction_N']['relative_sd'] * 100:.1f} %, max "
                    f"{f3['scatter']['coulomb_friction_N']['max_relative_deviation'] * 100:.1f} "
                    "% (the simulated scatter is bounded by +-15 %)",
         "agrees": f3["scatter"]["coulomb_friction_N"]["max_relative_deviation"] <= 0.15},
        {"claim": "a Stribeck curve is clearly seen (Fig. 3)",
         "nanopos": "no Stribeck rise: the paper's own eq. (1) model (used by nanopos) has "
                    "none, and adding one would break eq. (3) agreement for pulses",
         "agrees": any(d.get("stribeck") for d in f3.get("directions", {}).values())},
        {"claim": "pre-sliding n = 2.81, lambda = 0.09 (Fig. 7)",
         "nanopos": f"n = {f7['params']['n']:.3g}, lambda = "
                    f"{f7['params']['lambda_m'] * 1e6:.3g} um/N^n fitted on the bench slide "
                    "(1 N); not measurable on the coupled 0.1 N slide",
         "agrees": near(f7["params"]["n"], 2.81, FIT_TOL)
         and near(f7["params"]["lambda_m"] * 1e6, 0.09, FIT_TOL)},
        {"claim": "k1 = 0.13, k2 = 2.13 (N/um, printed N/m)",
         "nanopos": f"k1 = {f7['params']['k1_N_per_m'] / 1e6:.3g}, k2 = "
                    f"{f7['params']['k2_N_per_m'] / 1e6:.3g} N/um",
         "agrees": near(f7["params"]["k1_N_per_m"] / 1e6, 0.13, FIT_TOL)
         and near(f7["params"]["k2_N_per_m"] / 1e6, 2.13, FIT_TOL)},
        {"claim": "alpha = 1, c_s = 0.9 (N s/mm, printed kg/s)",
         "nanopos": f"alpha = {f7['params']['alpha_per_s']:.3g} /s, c_s = "
                    f"{(f7['params']['damping_Ns_per_m'] or float('nan')) / 1e3:.3g} N s/mm "
                    "(the release test also sees the hysteresis of slipping elements)",
         "agrees": near(f7["params"]["alpha_per_s"], 1.0, FIT_TOL)
         and near((f7["params"]["damping_Ns_per_m"] or float("nan")) / 1e3, 0.9, FIT_TOL)},
        {"claim": "displacement about 10 um at 200 ms (Fig. 10)",
         "nanopos": f"{sw['mean_displacement_m'][i200] * 1e6:.2f} um (paper stage, sd "
                    f"{sw['std_displacement_m'][i200] * 1e6:.2f} um); eq. (3) 9.095 um, "
                    "eq. (2) 11.87 um",
         "agrees": near(sw["mean_displacement_m"][i200], 10e-6, 0.10)},
        {"claim": "simulation in perfect agreement with eq. (3)",
         "nanopos": f"pure macro model: 200 ms within "
                    f"{abs(swm['mean_displacement_m'][list(swm['widths_s']).index(0.2)] / 9.0951e-6 - 1) * 100:.2g} % "
                    "of eq. (3); with pre-sliding, pulses under ~20 ms spring back",
         "agrees": near(swm["mean_displacement_m"][list(swm["widths_s"]).index(0.2)],
                        9.0951e-6, 1e-3)},
        {"claim": "the quadratic law (eq. 2) fits very well up to 200 ms",
         "nanopos": f"it departs from the data by 3 % at {ms(swm['departure_3pct_width_s'])} "
                    f"and 10 % at {ms(swm['departure_10pct_width_s'])} on the macro model "
                    "(23 % at 200 ms, from the paper's own eqs. 2 and 3); on the paper stage "
                    f"it agrees within 10 % over {win(sw.get('agreement_10pct_window_s'))} "
                    "(pre-sliding spring-back below, viscous loss above)",
         "agrees": (swm["departure_10pct_width_s"] or 0.0) >= 0.2},
        {"claim": "experimental dispersion of a few percent (Fig. 10)",
         "nanopos": f"relative sd at 200 ms: "
                    f"{sw['std_displacement_m'][i200] / sw['mean_displacement_m'][i200] * 100:.1f} %",
         "agrees": sw["std_displacement_m"][i200] / sw["mean_displacement_m"][i200] <= 0.05},
        {"claim": "10 um: final error within +-20 nm (Fig. 11)",
         "nanopos": f"adaptive: {m10['adaptive']['success_rate_20nm'] * 100:.1f} % of runs "
                    f"within 20 nm, {m10['adaptive']['success_rate_10nm'] * 100:.1f} % within "
                    f"10 nm, median {m10['adaptive']['pulses_median']:g} pulses",
         "agrees": m10["adaptive"]["success_rate_20nm"] >= 0.99},
        {"claim": "1 mm: final error within +-20 nm (Fig. 11)",
         "nanopos": f"adaptive: {m1['adaptive']['success_rate_20nm'] * 100:.1f} % within 20 nm, "
                    f"{m1['adaptive']['success_rate_10nm'] * 100:.1f} % within 10 nm",
         "agrees": m1["adaptive"]["success_rate_20nm"] >= 0.99},
        {"claim": "P control alone overshoots and stalls with a steady error",
         "nanopos": f"P alone: median error {m10['p']['error_p50_m'] * 1e9:.0f} nm (10 um), "
                    f"{m1['p']['error_p50_m'] * 1e9:.0f} nm (1 mm); none within 20 nm",
         "agrees": m10["p"]["success_rate_20nm"] == 0},
    ]
    return rows


def claims_markdown(rows: list[dict]) -> str:
    lines = ["| the paper | nanopos | agrees |", "|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['claim']} | {r['nanopos']} | {'yes' if r['agrees'] else 'no'} |")
    return "\n".join(lines) + "\n"
