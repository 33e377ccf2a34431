"""nanopos campaign: a base experiment over a grid or random design of conditions."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from nanopos_cli.cli import options as o
from nanopos_cli.cli import render
from nanopos_cli.cli.output import finish, recording, show, show_plan

app = typer.Typer()


@app.command(help="A base experiment (position, pulse, sweep, identify) over a grid or a "
                  "random design of spec and stage-profile fields, seeds per point, on local "
                  "processes or a Dask cluster: one tidy results table, a table per point, "
                  "plots of the figures of merit against each varied field.\n\n"
                  "Example: `nanopos campaign experiments/campaign-scatter-noise.yaml`")
def campaign(spec_path: Path = typer.Argument(..., help="Campaign spec (YAML, kind: campaign)."),
             scheduler: Optional[str] = typer.Option(
                 None, help="A Dask scheduler (tcp://HOST:8786); default: local processes."),
             workers: o.Workers = None, out: o.Out = None,
             plot: Optional[bool] = typer.Option(None, "--plot/--no-plot",
                                                 help="Write campaign.png."),
             dry_run: o.DryRun = False, resume: o.Resume = None, json_out: o.Json = False):
    from nanopos_cli.io.records import read_journal
    from nanopos_cli.procedures.campaign import plan_campaign, rows_of_journal, run_campaign
    prep = o.prepare_resume("campaign", resume) if resume else o.prepare(
        "campaign", spec_path, None, None, None, out, plot)
    spec = prep.spec
    plan = plan_campaign(spec, prep.profile)      # every point validated and planned here
    if dry_run:
        return show_plan("campaign", {"points": plan["points"], "runs": len(plan["runs"])},
                         json_out)
    done = rows_of_journal(read_journal(resume)) if resume else []
    identity = {"backend": "sim", "executor": scheduler or "local", "stage": prep.profile.name}
    with recording("campaign", prep, identity, resume) as rw:
        with render.progress_bar("campaign runs", len(plan["runs"])) as prog:
            rows, summary = run_campaign(spec, plan, rw.append, prog, workers, scheduler, done)
        rw.table("results", rows)
        rw.table("points", summary["points"])
        name = "results.parquet" if "parquet" in spec.output.formats else "results.csv"
        summary["results_file"] = str(rw.dir / name)
        finish(rw, summary)
    plot_fn = None
    if spec.output.plot:
        from nanopos_cli.io.campaign_plot import plot_campaign as plot_fn
    show("campaign", summary, json_out, render.campaign_report, plot_fn, prep.provenance)
