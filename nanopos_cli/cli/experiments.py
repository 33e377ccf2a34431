"""The experiment commands: pulse, position, sweep, identify, presliding, track, breakaway.
Each parses its options, plans (refused before anything moves or is written), runs one
procedure, shows."""

from __future__ import annotations

import json
from contextlib import closing
from pathlib import Path
from typing import Optional

import typer

from nanopos_cli.cli import options as o
from nanopos_cli.cli import render
from nanopos_cli.cli.output import finish, recording, show, show_plan
from nanopos_cli.errors import SpecError
from nanopos_cli.io.records import read_journal

app = typer.Typer()
PLOT_PULSE = o.plot_option("pulse.png")
PLOT_POSITION = o.plot_option("PNG plots of the run")
PLOT_SWEEP = o.plot_option("sweep.png (the paper's Fig. 10)")
PLOT_FRICTION = o.plot_option("friction.png (the paper's Fig. 3)")
PLOT_PRESLIDING = o.plot_option("presliding.png (Fig. 7)")
PLOT_BREAKAWAY = o.plot_option("breakaway.png (breakaway force against the dwell)")


def _plot(enabled: bool, fn_name: str):
    if not enabled:
        return None
    from nanopos_cli.io import plots
    return getattr(plots, fn_name)


@app.command(help="One force pulse from rest; the displacement beside eqs. (2) and (3).\n\n"
                  "Example: `nanopos pulse --width 200ms --stage paper-macro`")
def pulse(width: Optional[str] = typer.Option(None, help='Pulse width, e.g. "200ms".'),
          amplitude: Optional[str] = typer.Option(
              None, help='Amplitude: a force ("342.5N") or a multiple of F_s ("1.25Fs").'),
          spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
          backend: o.Backend = None, out: o.Out = None,
          plot: PLOT_PULSE = None, dry_run: o.DryRun = False, json_out: o.Json = False):
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.pulse import plan_pulse, run_pulse
    prep = o.prepare("pulse", spec_path, stage, seed, backend, out, plot,
                     width=(o.quantity(width, "time", "--width"), "--width"),
                     amplitude=(amplitude, "--amplitude"))
    spec, profile = prep.spec, prep.profile
    plan = plan_pulse(spec, profile)             # refused here, before anything moves
    if dry_run:
        return show_plan(plan, json_out)
    with open_stage(profile, spec.backend, spec.seed) as st, \
            recording("pulse", prep, st.identity) as rw:
        summary = finish(rw, run_pulse(spec, profile, rw.append, st))
    show(summary, json_out, render.pulse_report, _plot(spec.output.plot, "plot_pulse"),
         prep.provenance)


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
    from nanopos_cli.procedures.position import model_of, plan_position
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
    model_profile = model_of(spec, profile)
    plans = [plan_position(spec, model_profile, c) for c in controllers]   # refused here
    if dry_run:
        return show_plan({c: p for c, p in zip(controllers, plans)}, json_out)
    resolved = {"controllers": controllers}
    if spec.model is not None:
        resolved["model_profile"] = model_profile.model_dump(mode="json", by_alias=True)
    if resume or spec.runs > 1 or len(controllers) > 1:
        return _position_study(prep, controllers, resolved, workers, json_out, resume)
    _position_once(prep, plans[0], resolved, json_out)


def _position_once(prep, plan, resolved, json_out):
    import time

    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.position import run_position
    spec = prep.spec
    with open_stage(prep.profile, spec.backend, spec.seed, start_m=plan.start_m) as st, \
            recording("position", prep, st.identity, **resolved) as rw:
        t0 = time.perf_counter()
        with render.live_status(enabled=not json_out) as status:
            summary = run_position(plan, st, rw.append, status)
        summary["wall_s"] = time.perf_counter() - t0
        finish(rw, summary)
    show(summary, json_out, render.position_report, _plot(spec.output.plot, "plot_position"),
         prep.provenance)


def _position_study(prep, controllers, resolved, workers, json_out, resume=None):
    from nanopos_cli.procedures.montecarlo import run_study, runs_of_journal
    spec = prep.spec
    identity = {"backend": spec.backend, "stage": prep.profile.name,
                "seeds": [spec.seed, spec.seed + spec.runs - 1]}
    if resume:
        controllers = json.loads((resume / "spec.resolved.json").read_text())["controllers"]
    done = runs_of_journal(read_journal(resume)) if resume else []
    with recording("position", prep, identity, resume, **resolved) as rw:
        with render.progress_bar("positioning runs", spec.runs * len(controllers)) as prog:
            results, summary = run_study(spec, prep.profile, controllers, workers, prog,
                                         rw.append, done)
        rw.table("runs", results)
        finish(rw, summary)
    show(summary, json_out, lambda s: render.mc_report(s["controllers"], spec.target),
         _plot(spec.output.plot, "plot_mc"), prep.provenance)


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


@app.command(help="Pulse-width sweep: displacement vs width, fits of eqs. (2) and (3), and the "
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
    import time

    from nanopos_cli.procedures.sweep import plan_sweep, rows_of_journal, run_sweep
    prep = o.prepare_resume("sweep", resume, spec_path, stage) if resume else o.prepare(
        "sweep", spec_path, stage, seed, backend, out, plot,
        widths=(widths_option(widths), "--widths"), amplitude=(amplitude, "--amplitude"),
        repeats=(o.at_least(repeats, 1, "--repeats"), "--repeats"))
    spec, profile = prep.spec, prep.profile
    plan = plan_sweep(spec, profile)             # refused here, before anything moves
    if dry_run:
        return show_plan(plan, json_out)
    identity = {"backend": spec.backend, "stage": profile.name, "seed": spec.seed}
    done = rows_of_journal(read_journal(resume)) if resume else []
    with recording("sweep", prep, identity, resume, widths_s=plan["widths_s"]) as rw:
        t0 = time.perf_counter()
        with render.progress_bar("pulses", plan["pulses"]) as prog:
            result = run_sweep(spec, profile, plan, rw.append, prog, workers, done)
        result["wall_s"] = time.perf_counter() - t0
        finish(rw, result, ("pulse_model.yaml", "Measured by nanopos sweep; add to a stage "
                            "profile to seed the positioning controller."), drop=("rows",))
    show(result, json_out, render.sweep_report, _plot(spec.output.plot, "plot_sweep"),
         prep.provenance)


@app.command(help="Identify friction: an experiment on the stage (breakaway ramps and "
                  "constant-voltage steps at N positions), or the analysis of a measured file.\n\n"
                  "Example: `nanopos identify --positions 10` or "
                  "`nanopos identify --data data/emps/emps_estimation.csv --processing published`")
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
    prep = o.prepare_resume("identify", resume, spec_path, stage) if resume else o.prepare(
        "identify", spec_path, stage, seed, backend, out, plot,
        positions=(o.at_least(positions, 1, "--positions"), "--positions"),
        stribeck=(stribeck, "--stribeck"))
    if data is not None:
        from nanopos_cli.procedures.identify_file import processing_of
        proc = processing_of(processing, o.quantity(cutoff, "frequency", "--cutoff"), decimate)
        return _identify_file(prep, data, model, proc, json_out)
    _identify_experiment(prep, dry_run, json_out, resume)


def _identify_file(prep, data, model, proc, json_out):
    from nanopos_cli.cli.analysis import record_file_analysis
    from nanopos_cli.procedures.identify_file import identify_file
    summary = identify_file(data, prep.profile, model, proc, prep.spec.stribeck)
    resolved = {"data": str(data), "model": model, "processing": proc.__dict__}
    record_file_analysis("identify", prep.spec.output.dir, summary, resolved,
                         tuple(prep.spec.output.formats))
    show(summary, json_out, render.identify_report)


def _identify_experiment(prep, dry_run, json_out, resume=None):
    import time

    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.identify import plan_identify, run_identify, segments_of_journal
    spec, profile = prep.spec, prep.profile
    plan = plan_identify(spec, profile)          # refused here, before anything moves
    if dry_run:
        return show_plan(plan, json_out)
    done = segments_of_journal(read_journal(resume)) if resume else {}
    with open_stage(profile, spec.backend, spec.seed, start_m=plan["positions_m"][0]) as st, \
            recording("identify", prep, st.identity, resume, plan=plan) as rw:
        t0 = time.perf_counter()
        with render.progress_bar("positions x directions", 2 * len(plan["positions_m"])) as p:
            result = run_identify(spec, profile, plan, rw.append, p, stage=st, done=done)
        result["wall_s"] = time.perf_counter() - t0
        finish(rw, result, ("friction.yaml", "Identified by nanopos identify; a stage-profile "
                            "fragment."), tables=("breakaways", "per_position"), drop=("steps",))
    show(result, json_out, render.identify_report, _plot(spec.output.plot, "plot_friction"),
         prep.provenance)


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
    from nanopos_cli.backends.factory import open_load_rig
    from nanopos_cli.procedures.presliding import plan_presliding, run_presliding
    prep = o.prepare_resume("presliding", resume, spec_path, stage) if resume else o.prepare(
        "presliding", spec_path, stage, seed, backend, out, plot,
        load_step=(o.quantity(load_step, "force", "--load-step"), "--load-step"))
    spec, profile = prep.spec, prep.profile
    plan = plan_presliding(spec, profile)        # refused here, before anything is loaded
    if dry_run:
        return show_plan(plan, json_out)
    done = read_journal(resume).to_dict("records") if resume and read_journal(resume) \
        is not None else []
    rig = open_load_rig(profile, spec.backend, spec.seed)
    with closing(rig), recording("presliding", prep, rig.identity, resume) as rw:
        with render.progress_bar("load tests", 4) as prog:
            result = run_presliding(spec, profile, rw.append, prog, rig, done, restart_segment)
        finish(rw, result, ("presliding.yaml", "Identified by nanopos presliding; a "
                            "stage-profile fragment."))
    show(result, json_out, render.presliding_report, _plot(spec.output.plot, "plot_presliding"),
         prep.provenance)


@app.command(help="Follow an excitation (back-and-forth moves at plateau speeds) with the "
                  "stage's P-P loop and record time_s, position_m, force_N: the motion log that "
                  "`diagnose` and `identify --data` read.\n\n"
                  "Example: `nanopos track --spec experiments/track-paper-ripple.yaml`")
def track(spec_path: o.Spec = None, stage: o.Stage = None, seed: o.Seed = None,
          backend: o.Backend = None, out: o.Out = None, dry_run: o.DryRun = False,
          resume: o.Resume = None, json_out: o.Json = False):
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.track import plan_track, run_track
    prep = o.prepare_resume("track", resume, spec_path, stage) if resume else o.prepare(
        "track", spec_path, stage, seed, backend, out)
    spec, profile = prep.spec, prep.profile
    plan = plan_track(spec, profile)             # refused here, before anything moves
    shown = {k: v for k, v in plan.items() if k not in ("reference_m", "excitation")}
    shown["excitation"] = plan["excitation"].model_dump(mode="json")
    if dry_run:
        return show_plan(shown, json_out)
    with open_stage(profile, spec.backend, spec.seed, start_m=plan["start_m"]) as st, \
            recording("track", prep, st.identity, resume, plan=shown) as rw:
        rw.restart_journal()          # one device operation: an interrupted one is run again
        with render.err.status(f"tracking {plan['duration_s']:.0f} s of excitation"):
            summary = run_track(spec, profile, plan, st, rw.append)
        summary["stage"] = prep.provenance.get("stage", "inline")
        name = "samples.parquet" if "parquet" in spec.output.formats else "samples.csv"
        summary["samples_file"] = str(rw.dir / name)
        finish(rw, summary)
    show(summary, json_out, render.track_report, provenance=prep.provenance)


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
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.procedures.breakaway import plan_breakaway, run_breakaway
    prep = o.prepare("breakaway", spec_path, stage, seed, backend, out, plot,
                     dwells=(o.quantities(dwells, "time", "--dwells"), "--dwells"),
                     repeats=(o.at_least(repeats, 1, "--repeats"), "--repeats"),
                     ramp_rate=(o.quantity(ramp_rate, "force_rate", "--ramp-rate"), "--ramp-rate"))
    spec, profile = prep.spec, prep.profile
    plan = plan_breakaway(spec, profile)         # refused here, before anything moves
    if dry_run:
        return show_plan(plan, json_out)
    with open_stage(profile, spec.backend, spec.seed, start_m=plan["centre_m"]) as st, \
            recording("breakaway", prep, st.identity) as rw:
        with render.progress_bar("trials", len(plan["trials"])) as prog:
            result = run_breakaway(spec, profile, plan, rw.append, prog, st)
        augmented = result.pop("augmented_profile")
        if augmented is not None:
            result["augmented_model"] = str(rw.fragment(
                "augmented_model.yaml", f"{profile.name} (declared) plus the dwell stiction "
                "nanopos breakaway measured.\nUse: nanopos position --stage STAGE --model "
                "augmented_model.yaml", augmented))
        finish(rw, result, ("dwell_stiction.yaml", "Measured by nanopos breakaway; add to a "
                            "stage profile (friction.static, effects.dwell_stiction)."),
               tables=("trial_rows",))
    show(result, json_out, render.breakaway_report, _plot(spec.output.plot, "plot_breakaway"),
         prep.provenance)
