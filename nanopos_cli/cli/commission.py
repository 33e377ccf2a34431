"""nanopos commission: a new stage from a draft profile to a complete, checked profile."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from nanopos_cli.cli import options as o
from nanopos_cli.cli import render
from nanopos_cli.cli.output import finish, show, show_plan

app = typer.Typer()

FRAGMENTS = {"identify": (("breakaways", "per_position"), ("steps",)),
             "sweep": ((), ("rows",)), "presliding": ((), ())}


@app.command(help="Commission a stage: from a draft profile (mass or drive train, sensor, "
                  "travel and force limits) run the bootstrap and full friction "
                  "identification, the pre-sliding test (where there is a load rig), a pulse "
                  "sweep, write the complete profile with every value's provenance, and check "
                  "positioning with it.  On the simulator --stage names the simulated world; "
                  "the draft is all the procedures are told.\n\n"
                  "Example: `nanopos commission --draft emps-like --stage emps-like` or, with "
                  "your own draft, `nanopos commission --draft ./my-stage.yaml --backend "
                  "/dev/ttyUSB0`")
def commission(draft: str = typer.Option(..., help="Draft profile: a shipped draft (paper, "
                                                   "emps-like, nano-slide) or a path."),
               stage: o.Stage = None, seed: o.Seed = None, backend: o.Backend = None,
               check_runs: int = typer.Option(20, help="Positioning runs of the check "
                                                       "(0: none)."),
               target: str = typer.Option("10um", help="Target of the positioning check."),
               workers: o.Workers = None, out: o.Out = None, dry_run: o.DryRun = False,
               json_out: o.Json = False):
    from nanopos_cli.config.loading import load_draft, load_profile
    from nanopos_cli.errors import SpecError
    from nanopos_cli.io.records import RunWriter, check_output_dir
    from nanopos_cli.procedures.commission import planning_profile
    loaded = load_draft(draft)
    backend = backend or "sim"
    if stage is None and backend == "sim":
        if "/" in draft or draft.endswith((".yaml", ".yml")):
            raise SpecError("on the simulator, say which simulated stage to commission "
                            "(--stage NAME or a profile file)", field="--stage")
        stage = draft
    world = load_profile(stage).model if backend == "sim" else planning_profile(loaded.model)
    if check_runs < 0:
        raise SpecError("must be at least 0", field="--check-runs")
    target_m = o.quantity(target, "length", "--target")
    out_dir = out or "data/runs"
    check_output_dir(out_dir)
    plan = {"draft": loaded.path, "world": stage if backend == "sim" else backend,
            "steps": ["bootstrap identify", "identify", "presliding", "sweep", "check"],
            "check_runs": check_runs, "check_target_m": target_m}
    if dry_run:
        return show_plan("commission", plan, json_out)
    seed = 0 if seed is None else seed
    resolved = {"draft": loaded.model.model_dump(mode="json", by_alias=True), "plan": plan}
    with RunWriter(out_dir, "commission", spec_text=loaded.text, resolved=resolved,
                   identity={"backend": backend, "world": plan["world"]}, seed=seed,
                   formats=("csv",)) as rw:
        t0 = time.perf_counter()
        with render.progress_bar("commissioning", 5) as prog:
            result = _run(loaded, world, backend, seed, rw.dir, check_runs, target_m, workers,
                          prog)
        summary = _write(rw, loaded, result, time.perf_counter() - t0)
    show("commission", summary, json_out, render.commission_report)


def _run(loaded, world, backend, seed, run_dir, check_runs, target_m, workers, prog):
    from nanopos_cli.procedures.commission import run_commission

    def record(kind, spec, profile, run):
        from nanopos_cli.io.records import RunWriter
        resolved = {"spec": spec.model_dump(mode="json", by_alias=True),
                    "stage_profile": profile.model_dump(mode="json", by_alias=True),
                    "provenance": {"stage": "commissioning", "world": world.name}}
        with RunWriter(run_dir, kind, spec_text=None, resolved=resolved,
                       identity={"backend": backend}, seed=spec.seed,
                       formats=tuple(spec.output.formats)) as sub:
            result = run(sub.append, lambda info: None)
            tables, drop = FRAGMENTS[kind]
            finish(sub, result, tables=tables, drop=drop)
        return result, str(sub.dir)

    def progress(info):
        prog({"done": info["done"], "total": info["total"]})
    return run_commission(loaded.model, world, backend, seed, Path(run_dir), record,
                          check_runs, target_m, progress, workers)


def _write(rw, loaded, result, wall_s) -> dict:
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.io.profile_file import write_profile
    from nanopos_cli.procedures.commission import provenance_notes
    notes = provenance_notes(loaded.model, result)
    path = write_profile(rw.dir / "profile.yaml", result["profile"], notes,
                         header=f"Commissioned by nanopos commission from {loaded.path}.\n"
                                f"Each value says where it comes from; the steps' run "
                                f"directories are beside this file.")
    load_profile(str(path))                       # what was written loads back
    summary = {"profile_file": str(path), "params": result["params"],
               "intervals": result["intervals"], "steps": result["steps"],
               "check": result.get("check"), "wall_s": wall_s}
    return finish(rw, summary)
