"""Commands on files and on nanopos itself: diagnose, validate, plot, paper, bench."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from nanopos_cli.cli import options as o
from nanopos_cli.cli import render
from nanopos_cli.cli.output import show

app = typer.Typer()


def record_file_analysis(command: str, out_dir: str, summary: dict, resolved: dict,
                         formats=("csv", "parquet"), journal=None, plan=None):
    """The run directory of an analysis of a file: its identity is the file and its hash."""
    identity = {"backend": "file", "file": summary["data"], "sha256": summary["data_sha256"]}
    from nanopos_cli.io.records import RunWriter
    with RunWriter(out_dir, command, spec_text=None, resolved=resolved, identity=identity,
                   seed=None, formats=formats) as rw:
        for frame in journal or ():
            rw.append(frame)
        summary["run_dir"] = str(rw.dir)
        if summary.get("profile_fragment"):
            name = {"identify": "friction.yaml", "diagnose": "augmented_fragment.yaml"}[command]
            rw.fragment(name, f"Found by nanopos {command}; a stage-profile fragment.",
                        summary["profile_fragment"])
        if summary.get("augmented_profile") is not None:
            path = rw.dir / "augmented_model.yaml"
            rw.fragment(path.name, f"{plan.profile.name} (declared) plus the effects nanopos "
                        f"diagnose found in {summary['data']}.\nUse: nanopos position --stage "
                        f"STAGE --model {path}", summary.pop("augmented_profile"))
            summary["augmented_model"] = str(path)
        rw.finish(summary)
    return rw


@app.command(help="Residuals of the declared model on a measured motion log, the effects it "
                  "lacks (each must lower the held-out error), the error before and after.\n\n"
                  "Example: `nanopos diagnose --data emps --split 0.5 --plot`")
def diagnose(data: Path = typer.Option(..., help="CSV or Parquet: a motion log (time_s, "
                                                 "position_m, force_N), friction points "
                                                 "(identify's steps) or a pulse record "
                                                 "(sweep's samples)."),
             validate: Optional[Path] = typer.Option(None, "--validate",
                                                     help="A second record: error before and "
                                                          "after with the parameters fixed."),
             split: Optional[float] = typer.Option(None, "--split",
                                                   help="Fit the record up to this fraction "
                                                        "of its duration (at the nearest "
                                                        "change of motion) and validate on "
                                                        "the rest, e.g. 0.5."),
             stage: Optional[str] = typer.Option(None, help="Stage profile: its screw lead and "
                                                            "motor revolution are tried as "
                                                            "periods; the declared model of a "
                                                            "pulse record (default paper); "
                                                            "with it, augmented_model.yaml."),
             cutoff: Optional[str] = typer.Option(None, help='Filter cut-off, e.g. "20Hz".'),
             out: Optional[str] = typer.Option("data/runs", "--out", help=o.OUT_HELP),
             plot: bool = typer.Option(False, "--plot/--no-plot", help="Write diagnose.png."),
             json_out: o.Json = False):
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.procedures.diagnose_file import plan_diagnosis, run_diagnosis
    cutoff_Hz = o.quantity(cutoff, "frequency", "--cutoff")
    profile = load_profile(stage).model if stage is not None else None
    plan = plan_diagnosis(data, validate, profile, split)   # refused before anything is written
    journal = []
    with render.err.status("diagnosing"):
        summary = run_diagnosis(plan, cutoff_Hz, journal.append)
    record_file_analysis("diagnose", out, summary, plan.resolved(), journal=journal, plan=plan)
    from nanopos_cli.cli import render_diagnose as rd
    report = rd.diagnose_report if plan.kind == "motion" else rd.diagnose_table_report
    plot_fn = None
    if plot and plan.kind == "motion":
        from nanopos_cli.io.plots import plot_diagnose as plot_fn
    show("diagnose", summary, json_out, report, plot_fn)


@app.command(help="Check a spec or stage profile; print it resolved in SI units, or the error.\n\n"
                  "Example: `nanopos validate experiments/position.yaml`")
def validate(path: Path = typer.Argument(..., help="Spec or stage-profile YAML file."),
             json_out: o.Json = False):
    from nanopos_cli.config.loading import stage_of, validate_file
    from nanopos_cli.config.profile import StageProfile
    loaded = validate_file(path)
    model = loaded.model
    out = {"file": str(path), "valid": True, "sha256": loaded.sha256,
           "resolved": model.model_dump(mode="json", by_alias=True)}
    if not isinstance(model, StageProfile):
        profile, prov = stage_of(model)
        out["stage_profile"] = profile.model_dump(mode="json", by_alias=True)
        out["stage_provenance"] = prov
    if json_out:
        return render.emit_json(out, "validate")
    import yaml
    render.err.print(f"[green]valid[/]: {path} (sha256 {loaded.sha256[:12]})")
    sys.stdout.write(yaml.safe_dump(out["resolved"], sort_keys=False))


@app.command(help="Write the PNG plots of a run directory.\n\n"
                  "Example: `nanopos plot data/runs/<run>`")
def plot(run_dir: Path = typer.Argument(..., help="A run directory."), json_out: o.Json = False):
    from nanopos_cli.io.plots import plot_run
    paths = [str(p) for p in plot_run(run_dir)]
    if json_out:
        return render.emit_json({"plots": paths}, "plot")
    for p in paths:
        render.err.print(f"wrote {p}")


@app.command(short_help="Reproduce the paper's figures and claims on the simulator.",
             help="Reproduce the paper: Fig. 3, 7, 10 and 11 on the simulated stages, and a table "
                  "of each claim beside nanopos's number (claims.md, claims.json).\n\n"
                  "Example: `nanopos paper --out data/paper`")
def paper(out: str = typer.Option("data/paper", "--out", help="Directory for the runs, "
                                                               "figures and claims table."),
          runs: int = typer.Option(200, help="Monte Carlo runs per target and controller."),
          json_out: o.Json = False):
    from nanopos_cli.procedures.paper import reproduce
    o.at_least(runs, 1, "--runs")
    with render.err.status("reproducing the paper") as status:
        summary = reproduce(out, runs, lambda i: status.update(
            f"{i['step']} ({i['elapsed_s']:.0f} s)"))
    if json_out:
        return render.emit_json(summary, "paper")
    render.table("the paper, reproduced", [(c["claim"], c["nanopos"], "yes" if c["agrees"]
                                            else "NO") for c in summary["claims"]],
                 ("the paper", "nanopos", "agrees"))
    for k, v in summary["figures"].items():
        render.err.print(f"{k}: {', '.join(v)}")


@app.command(help="Measure the simulator's speed (simulated s per wall s, pulses per s).\n\n"
                  "Example: `nanopos bench --repeats 5`")
def bench(repeats: int = typer.Option(5, help="Pulse trains per model."),
          sweep: bool = typer.Option(False, "--sweep", help="Also time a 50 x 15 sweep in both "
                                                            "directions on the paper stage."),
          campaign: bool = typer.Option(False, "--campaign", help="Also time a 100-run "
                                        "positioning campaign: 1 process, 2 processes, a Dask "
                                        "LocalCluster of 2 workers."),
          serial: bool = typer.Option(True, "--serial/--no-serial",
                                      help="Also time the serial path over a pseudo-terminal "
                                           "(round trips per second, positioning overhead)."),
          json_out: o.Json = False):
    from nanopos_cli.procedures.bench import run_bench, serial_timing, sweep_timing
    r = run_bench(o.at_least(repeats, 1, "--repeats"))
    if sweep:
        r.update(sweep_timing())
    if serial:
        r.update(serial_timing())
    if campaign:
        from nanopos_cli.procedures.bench import campaign_timing
        r.update(campaign_timing())
    if json_out:
        return render.emit_json(r, "bench")
    render.bench_report(r)


@app.command(help="Turn what a killed run left (its journal) into the usual files: "
                  "samples.parquet and a summary.json of what it holds; the run is marked "
                  "aborted.  To go on with it instead: the command's --resume.\n\n"
                  "Example: `nanopos recover data/runs/<run>`")
def recover(run_dir: Path = typer.Argument(..., help="A run directory."),
            json_out: o.Json = False):
    from nanopos_cli.io.records import recover as recover_run
    summary = recover_run(run_dir)
    if json_out:
        return render.emit_json(summary, "recover")
    render.err.print(f"recovered {summary['rows']} journal rows of a {summary['command']} run "
                     f"({summary['was']}); marked aborted: {summary['run_dir']}")


@app.command(help="One self-contained HTML page for a run directory (a campaign's too): what "
                  "was run (plan, profile, versions), the result with units, the figures "
                  "embedded, the journal summarised, warnings, links to the data files.  "
                  "Written as report.html in the run directory; reads offline.\n\n"
                  "Example: `nanopos report data/runs/<run> --open`")
def report(run_dir: Path = typer.Argument(..., help="A run directory."),
           open_page: bool = typer.Option(False, "--open", help="Open the page in the "
                                                                "browser."),
           json_out: o.Json = False):
    from nanopos_cli.io.report import write_report
    path = write_report(run_dir)
    summary = {"report": str(path), "run_dir": str(run_dir), "bytes": path.stat().st_size}
    if open_page:
        import webbrowser
        webbrowser.open(path.resolve().as_uri())
    if json_out:
        return render.emit_json(summary, "report")
    render.err.print(f"report: {path}")


@app.command(help="The JSON Schema of each command's --json output (generated from its typed "
                  "result): every command, or one.\n\n"
                  "Example: `nanopos schema position`")
def schema(command: Optional[str] = typer.Argument(None, help="A command (default: all)."),
           json_out: o.Json = False):
    from nanopos_cli.results import RESULTS
    from nanopos_cli.results import schema as schema_of
    if command is not None and command not in RESULTS:
        from nanopos_cli.errors import SpecError
        raise SpecError(f"no command {command!r}; one of {', '.join(RESULTS)}",
                        field="COMMAND")
    names = [command] if command else list(RESULTS)
    out = {"commands": {n: schema_of(n) for n in names}}
    if json_out or command:
        import json
        sys.stdout.write(json.dumps(out if json_out else out["commands"][command], indent=1)
                         + "\n")
        return
    render.table("nanopos commands and their --json results", [
        (n, ", ".join(t.__name__ for t in RESULTS[n])) for n in names], ("command", "result"))
