"""The experiment commands: pulse, position, sweep, identify, presliding, track, breakaway.
Each declares its options and its experiment; cli/runner.py plans (refused before anything
moves or is written), runs, records and shows."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import typer

from nanopos_cli.cli import options as o
from nanopos_cli.cli import render
from nanopos_cli.cli.output import finish, recording, show, show_plan
from nanopos_cli.cli.runner import Command, execute
from nanopos_cli.errors import SpecError

app = typer.Typer()
PLOT_PULSE = o.plot_option("pulse.png")
PLOT_POSITION = o.plot_option("PNG plots of the run")
PLOT_SWEEP = o.plot_option("sweep.png (the paper's Fig. 10)")
PLOT_FRICTION = o.plot_option("friction.png (the paper's Fig. 3)")
PLOT_PRESLIDING = o.plot_option("presliding.png (Fig. 7)")
PLOT_BREAKAWAY = o.plot_option("breakaway.png (breakaway force against the dwell)")


def read_journal(run_dir):
    from nanopos_cli.io.records import read_journal as read
    return read(run_dir)


def _plot(enabled: bool, fn_name: str):
    if not enabled:
        return None
    from nanopos_cli.io import plots
    return getattr(plots, fn_name)


def _prepare(kind, resume, spec_path, stage, *common, **options):
    """The spec of a new run (its options applied), or the recorded one of ``--resume``."""
    if resume:
        return o.prepare_resume(kind, resume, spec_path, stage)
    return o.prepare(kind, spec_path, stage, *common, **options)


@app.command(short_help="One force pulse from rest, beside the closed forms of the paper.",
             help="One force pulse from rest; the displacement beside eqs. (2) and (3).\n\n"
                  "Example: `nanopos pulse --width 200ms --stage paper-macro`")
def pulse(width: Optional[str] = typer.Option(None, help='Pulse width, e.g. "200ms".'),
          amplitude: Optional[str] = typer.Option(
              None, help='Amplitude: a force ("342.5N") or a multiple of F_s ("1.25Fs").'),
          spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
          backend: o.Backend = None, out: o.Out = None,
          plot: PLOT_PULSE = None, dry_run: o.DryRun = False, json_out: o.Json = False):
    from nanopos_cli.procedures.pulse import PULSE
    prep = o.prepare("pulse", spec_path, stage, seed, backend, out, plot,
                     width=(o.quantity(width, "time", "--width"), "--width"),
                     amplitude=(amplitude, "--amplitude"))
    execute(Command(PULSE, render.pulse_report, "plot_pulse"), prep, dry_run, json_out)


@app.command(help="Closed-loop positioning: P control, then adaptive pulse width.\n\n"
                  "Example: `nanopos position --target 10um` or, for statistics over seeds, "
                  "`nanopos position --target 1mm --runs 200 --controller all`")
def position(target: Optional[str] = typer.Option(None, help='Target, e.g. "10um", "1mm".'),
             from_: Optional[str] = typer.Option(None, "--from", help='Start position (sim).'),
             controller: Optional[str] = typer.Option(
                 None, help="adaptive (default), p, fixed-pulse, or all (with --runs)."),
             runs: Optional[int] = typer.Option(None, help="Monte Carlo over N seeds."),
             tolerance: Optional[str] = typer.Option(None, help='Stop tolerance, e.g. "10nm".'),
             rest: Optional[str] = typer.Option(
                 None, help="Rest rule: auto (default), predict, window (the paper's wait)."),
             model: Optional[str] = typer.Option(
                 None, help="Profile the controller plans with (default: the stage's); e.g. "
                            "the stage plus the effects `diagnose` found."),
             spec_path: o.Spec = None, stage: o.Stage = None,
             seed: Optional[int] = typer.Option(None, help="Seed (first seed with --runs)."),
             backend: o.Backend = None, workers: o.Workers = None, out: o.Out = None,
             plot: PLOT_POSITION = None, dry_run: o.DryRun = False,
             resume: o.Resume = None, json_out: o.Json = False):
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.procedures.position import POSITION, model_of, plan_position
    controllers = ["adaptive", "p", "fixed-pulse"] if controller == "all" else None
    prep = o.prepare_resume("position", resume, spec_path, stage) if resume else o.prepare(
                     "position", spec_path, stage, seed, backend, out, plot,
                     target=(o.quantity(target, "length", "--target"), "--target"),
                     start=(o.quantity(from_, "length", "--from"), "--from"),
                     tolerance=(o.quantity(tolerance, "length", "--tolerance"), "--tolerance"),
                     runs=(o.at_least(runs, 1, "--runs"), "--runs"),
                     controller=(None if controllers else controller, "--controller"),
                     rest=(rest, "--rest"),
                     model=(load_profile(model).model if model else None, "--model"))
    spec, profile = prep.spec, prep.profile
    controllers = controllers or [spec.controller]
    t_plan = time.perf_counter()
    model_profile = model_of(spec, profile)
    plans = [plan_position(spec, model_profile, c) for c in controllers]   # refused here
    planning_s = time.perf_counter() - t_plan
    if dry_run:
        return show_plan("position", {c: p for c, p in zip(controllers, plans)}, json_out)
    resolved = {"controllers": controllers}
    if spec.model is not None:
        resolved["model_profile"] = model_profile.model_dump(mode="json", by_alias=True)
    if resume or spec.runs > 1 or len(controllers) > 1:
        return _position_study(prep, dict(zip(controllers, plans)), planning_s, resolved,
                               workers, json_out, resume)
    execute(Command(POSITION, render.position_report, "plot_position", after=_seed_of),
            prep, False, json_out, plan=plans[0], **resolved)


def _seed_of(_rw, result: dict, prep) -> None:
    """A single run's result says its seed, as each run of a study does."""
    result["seed"] = prep.spec.seed


def _position_study(prep, plans, planning_s, resolved, workers, json_out, resume=None):
    """``--runs N`` (or several controllers): the runs share one plan per controller."""
    from nanopos_cli.procedures.montecarlo import run_study, runs_of_journal
    spec = prep.spec
    identity = {"backend": spec.backend, "stage": prep.profile.name,
                "seeds": [spec.seed, spec.seed + spec.runs - 1]}
    if resume:
        recorded = json.loads((resume / "spec.resolved.json").read_text())["controllers"]
        plans = {c: plans.get(c) or plan_position_of(spec, prep.profile, c) for c in recorded}
    done = runs_of_journal(read_journal(resume)) if resume else []
    with recording("position", prep, identity, resume, **resolved) as rw:
        with render.progress_bar("positioning runs", spec.runs * len(plans)) as prog:
            results, summary = run_study(spec, prep.profile, list(plans), workers, prog,
                                         rw.append, done, plans)
        summary["planning_s"] = planning_s
        rw.table("runs", results)
        finish(rw, summary)
    show("position", summary, json_out,
         lambda s: render.mc_report(s["controllers"], spec.target),
         _plot(spec.output.plot, "plot_mc"), prep.provenance)


def plan_position_of(spec, profile, controller):
    from nanopos_cli.procedures.position import model_of, plan_position
    return plan_position(spec, model_of(spec, profile), controller)


def widths_option(text: str | None) -> dict | None:
    """'5ms,10ms,20ms' (a list) or '1ms:1000ms:50' / '1ms:1000ms:50:linear' (a range)."""
    if text is None:
        return None
    if ":" not in text:
        return {"values": o.quantities(text, "time", "--widths")}
    parts = text.split(":")
    if len(parts) not in (3, 4):
        raise SpecError("give FROM:TO:COUNT[:log|linear], e.g. 1ms:1000ms:50", field="--widths")
    try:
        count = int(parts[2])
    except ValueError:
        raise SpecError(f"count {parts[2]!r} is not a whole number", field="--widths") from None
    out = {"from": o.quantity(parts[0], "time", "--widths"),
           "to": o.quantity(parts[1], "time", "--widths"), "count": count}
    if len(parts) == 4:
        if parts[3] not in ("log", "linear"):
            raise SpecError("spacing must be log or linear", field="--widths")
        out["spacing"] = parts[3]
    return out


@app.command(short_help="Pulse-width sweep: displacement against width, and its fits.",
             help="Pulse-width sweep: displacement vs width, fits of eqs. (2) and (3), and the "
                  "width up to which the quadratic law holds.\n\n"
                  "Example: `nanopos sweep --stage paper-macro --widths 1ms:1000ms:50 "
                  "--repeats 15 --plot`")
def sweep(widths: Optional[str] = typer.Option(
              None, help='"1ms:1000ms:50[:log|linear]" or a list "5ms,10ms,20ms".'),
          amplitude: Optional[str] = typer.Option(None, help='A force or a multiple of F_s.'),
          repeats: Optional[int] = typer.Option(None, help="Pulses per width and direction "
                                                           "(n_s, default 15)."),
          spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
          backend: o.Backend = None, workers: o.Workers = None, out: o.Out = None,
          plot: PLOT_SWEEP = None, dry_run: o.DryRun = False, resume: o.Resume = None,
          json_out: o.Json = False):
    from nanopos_cli.procedures.sweep import SWEEP
    prep = _prepare("sweep", resume, spec_path, stage, seed, backend, out, plot,
                    widths=(widths_option(widths), "--widths"),
                    amplitude=(amplitude, "--amplitude"),
                    repeats=(o.at_least(repeats, 1, "--repeats"), "--repeats"))
    execute(Command(SWEEP, render.sweep_report, "plot_sweep", drop=("rows",), fragment=(
        "pulse_model.yaml", "Measured by nanopos sweep; add to a stage profile to seed the "
        "positioning controller.")), prep, dry_run, json_out, resume, workers)


@app.command(help="Identify friction: an experiment on the stage (breakaway ramps and "
                  "constant-voltage steps at N positions), or the analysis of a measured file.\n\n"
                  "Example: `nanopos identify --positions 10` or "
                  "`nanopos identify --data emps --processing published`")
def identify(data: Optional[Path] = typer.Option(None, help="Measured CSV or Parquet to analyse "
                                                            "instead of running an experiment."),
             model: str = typer.Option("symmetric", help="Inverse dynamics: symmetric, "
                                                         "asymmetric, stribeck."),
             processing: str = typer.Option("default", help="Inverse dynamics: default or "
                                                            "published (the EMPS reference)."),
             cutoff: Optional[str] = typer.Option(None, help='Butterworth cut-off, e.g. "20Hz".'),
             decimate: Optional[int] = typer.Option(None, help="Decimation factor."),
             positions: Optional[int] = typer.Option(None, help="Experiment: positions along "
                                                                "the travel (default 10)."),
             stribeck: Optional[str] = typer.Option(None, help="auto (AICc), on, off."),
             spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
             backend: o.Backend = None, out: o.Out = None,
             plot: PLOT_FRICTION = None, dry_run: o.DryRun = False, resume: o.Resume = None,
             json_out: o.Json = False):
    prep = _prepare("identify", resume, spec_path, stage, seed, backend, out, plot,
                    positions=(o.at_least(positions, 1, "--positions"), "--positions"),
                    stribeck=(stribeck, "--stribeck"))
    if data is None:
        from nanopos_cli.procedures.identify import IDENTIFY
        return execute(Command(IDENTIFY, render.identify_report, "plot_friction",
                               tables=("breakaways", "per_position"), drop=("steps",),
                               fragment=("friction.yaml", "Identified by nanopos identify; a "
                                         "stage-profile fragment.")),
                       prep, dry_run, json_out, resume)
    from nanopos_cli.cli.analysis import record_file_analysis
    from nanopos_cli.procedures.identify_file import identify_file, processing_of
    proc = processing_of(processing, o.quantity(cutoff, "frequency", "--cutoff"), decimate)
    summary = identify_file(data, prep.profile, model, proc, prep.spec.stribeck)
    resolved = {"data": str(data), "model": model, "processing": proc.__dict__}
    record_file_analysis("identify", prep.spec.output.dir, summary, resolved,
                         tuple(prep.spec.output.formats))
    show("identify", summary, json_out, render.identify_report)


@app.command(help="Static load tests of the slide (loading to breakaway, unloading from several "
                  "levels, creep, release) and the fit of the pre-sliding model.\n\n"
                  "Example: `nanopos presliding --stage paper-slide --plot`")
def presliding(load_step: Optional[str] = typer.Option(None, help='Load increment, e.g. "4mN".'),
               spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
               backend: o.Backend = None, out: o.Out = None,
               plot: PLOT_PRESLIDING = None, dry_run: o.DryRun = False,
               resume: o.Resume = None, restart_segment: bool = typer.Option(
                   False, "--restart-segment", help="With --resume on a real rig: restart the "
                                                    "load test the interruption cut (re-seat "
                                                    "the slide first)."),
               json_out: o.Json = False):
    from nanopos_cli.procedures.presliding import PRESLIDING
    prep = _prepare("presliding", resume, spec_path, stage, seed, backend, out, plot,
                    load_step=(o.quantity(load_step, "force", "--load-step"), "--load-step"))
    execute(Command(PRESLIDING, render.presliding_report, "plot_presliding", fragment=(
        "presliding.yaml", "Identified by nanopos presliding; a stage-profile fragment.")),
        prep, dry_run, json_out, resume, resume_options={"restart_segment": restart_segment})


@app.command(help="Follow an excitation (back-and-forth moves at plateau speeds) with the "
                  "stage's P-P loop and record time_s, position_m, force_N: the motion log that "
                  "`diagnose` and `identify --data` read.\n\n"
                  "Example: `nanopos track --spec experiments/track-paper-ripple.yaml`")
def track(spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
          backend: o.Backend = None, out: o.Out = None, dry_run: o.DryRun = False,
          resume: o.Resume = None, json_out: o.Json = False):
    from nanopos_cli.procedures.track import TRACK
    prep = _prepare("track", resume, spec_path, stage, seed, backend, out)
    execute(Command(TRACK, render.track_report, one_operation=True, after=_track_files,
                    status=lambda plan: f"tracking {plan['duration_s']:.0f} s of excitation"),
            prep, dry_run, json_out, resume)


def _track_files(rw, result: dict, prep) -> None:
    result["stage"] = prep.provenance.get("stage", "inline")
    name = "samples.parquet" if "parquet" in prep.spec.output.formats else "samples.csv"
    result["samples_file"] = str(rw.dir / name)


@app.command(help="Breakaway force against the dwell at rest and the previous slide's direction "
                  "(slide-hold-slide trials), and the dwell law fitted.\n\n"
                  "Example: `nanopos breakaway --dwells 0.5s,2s,10s,50s --repeats 3`")
def breakaway(dwells: Optional[str] = typer.Option(None, help='Dwells, e.g. "0.5s,2s,10s".'),
              repeats: Optional[int] = typer.Option(
                  None, help="Trials per dwell, previous direction and direction (default 2)."),
              ramp_rate: Optional[str] = typer.Option(None, help='Force ramp, e.g. "100N/s".'),
              spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
              backend: o.Backend = None, out: o.Out = None, plot: PLOT_BREAKAWAY = None,
              dry_run: o.DryRun = False, json_out: o.Json = False):
    from nanopos_cli.procedures.breakaway import BREAKAWAY
    prep = o.prepare("breakaway", spec_path, stage, seed, backend, out, plot,
                     dwells=(o.quantities(dwells, "time", "--dwells"), "--dwells"),
                     repeats=(o.at_least(repeats, 1, "--repeats"), "--repeats"),
                     ramp_rate=(o.quantity(ramp_rate, "force_rate", "--ramp-rate"), "--ramp-rate"))
    execute(Command(BREAKAWAY, render.breakaway_report, "plot_breakaway", after=_augmented,
                    tables=("trial_rows",), fragment=(
                        "dwell_stiction.yaml", "Measured by nanopos breakaway; add to a stage "
                        "profile (friction.static, effects.dwell_stiction).")),
            prep, dry_run, json_out)


def _augmented(rw, result: dict, prep) -> None:
    """The declared profile plus the dwell law measured, as a profile the controller can
    plan with."""
    augmented = result.pop("augmented_profile")
    if augmented is not None:
        result["augmented_model"] = str(rw.fragment(
            "augmented_model.yaml", f"{prep.profile.name} (declared) plus the dwell stiction "
            "nanopos breakaway measured.\nUse: nanopos position --stage STAGE --model "
            "augmented_model.yaml", augmented))
