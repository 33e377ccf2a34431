"""nanopos command line.  Each command: parse options, call the library, render, map errors."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Optional

import typer

from nanopos_cli import __version__
from nanopos_cli.errors import DataError, NanoposError, SpecError, UnitError
from nanopos_cli.units import parse

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode="markdown",
                  help="nanopos: nanometre positioning of friction-limited stages.\n\n"
                       "Example: `nanopos position --target 10um`")

SPEC_HELP = "Experiment spec (YAML). Default: the shipped example for this command."
STAGE_HELP = "Stage profile: a name under experiments/stages/ (paper, paper-macro) or a path."
JSON_HELP = "Print the summary as JSON on stdout (human output goes to stderr)."
OUT_HELP = "Directory under which the run directory is written (default: the spec's, data/runs)."


def _version(value: bool):
    if value:
        typer.echo(f"nanopos {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    pass


def _quantity(value: str | None, dimension: str, option: str) -> float | None:
    if value is None:
        return None
    try:
        return parse(value, dimension)
    except UnitError as exc:
        raise SpecError(str(exc), field=option) from None


def _common(spec, stage, seed, backend, out, plot=None):
    upd = {}
    if seed is not None:
        upd["seed"] = seed
    if backend is not None:
        upd["backend"] = backend
    if out is not None or plot is not None:
        o = spec.output
        upd["output"] = o.model_copy(update={k: v for k, v in
                                             (("dir", out), ("plot", plot)) if v is not None})
    return spec.model_copy(update=upd)


def _show(summary: dict, run_dir, json_out: bool, report, plot_fn=None, prov=None) -> None:
    """The common end of a command: plots (when asked), then JSON on stdout or the report;
    the report names the stage profile file that was used."""
    from nanopos_cli.cli import render
    if plot_fn is not None:
        summary["plots"] = [str(p) for p in plot_fn(run_dir)]
    if json_out:
        render.emit_json(summary)
    else:
        if prov and prov.get("stage_file"):
            render.err.print(f"stage: {prov['stage']} ({prov['stage_source']} profile "
                             f"{prov['stage_file']})")
        report(summary)
        extra = f"  plot: {summary['plots'][0]}" if summary.get("plots") else ""
        render.err.print(f"run: {run_dir}{extra}")


def _resolved(spec, profile) -> dict:
    return {"spec": spec.model_dump(mode="json", by_alias=True),
            "stage_profile": profile.model_dump(mode="json", by_alias=True)}


# ---- validate ---------------------------------------------------------------------------
@app.command(help="Check a spec or stage profile; print it resolved in SI units, or the error.\n\n"
                  "Example: `nanopos validate experiments/position.yaml`")
def validate(path: Path = typer.Argument(..., help="Spec or stage-profile YAML file."),
             json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.specs import StageProfile, stage_of, validate_file
    loaded = validate_file(path)
    model = loaded.model
    out = {"file": str(path), "valid": True, "sha256": loaded.sha256,
           "resolved": model.model_dump(mode="json", by_alias=True)}
    if not isinstance(model, StageProfile):
        profile, prov = stage_of(model)
        out["stage_profile"] = profile.model_dump(mode="json", by_alias=True)
        out["stage_provenance"] = prov
    if json_out:
        render.emit_json(out)
    else:
        import yaml
        render.err.print(f"[green]valid[/]: {path} (sha256 {loaded.sha256[:12]})")
        sys.stdout.write(yaml.safe_dump(out["resolved"], sort_keys=False))


# ---- pulse ------------------------------------------------------------------------------
@app.command(help="One force pulse from rest; the displacement beside eqs. (2) and (3).\n\n"
                  "Example: `nanopos pulse --width 200ms --stage paper-macro`")
def pulse(width: Optional[str] = typer.Option(None, help='Pulse width, e.g. "200ms".'),
          amplitude: Optional[str] = typer.Option(
              None, help='Amplitude: a force ("342.5N") or a multiple of F_s ("1.25Fs").'),
          spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
          stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
          seed: Optional[int] = typer.Option(None, help="Random seed of the simulator."),
          backend: Optional[str] = typer.Option(None, help="sim (default)."),
          out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
          plot: Optional[bool] = typer.Option(None, "--plot/--no-plot", help="Write pulse.png."),
          json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.results import RunWriter
    from nanopos_cli.runner import run_pulse
    from nanopos_cli.specs import force_value, load_spec, stage_of
    loaded = load_spec(spec_path, "pulse")
    spec = _common(loaded.model, stage, seed, backend, out, plot)
    upd = {}
    w = _quantity(width, "time", "--width")
    if w is not None:
        upd["width"] = w
    if amplitude is not None:
        upd["amplitude"] = amplitude
    spec = spec.model_copy(update=upd)
    profile, prov = stage_of(spec, stage)
    amp = force_value(spec.amplitude, profile, "--amplitude")
    st = open_stage(profile, spec.backend, spec.seed)
    st.limits.check_force(amp, "pulse amplitude")
    st.limits.check_width(spec.width)
    with RunWriter(spec.output.dir, "pulse", spec_text=loaded.text if spec_path else None,
                   resolved=_resolved(spec, profile) | {"provenance": prov},
                   identity=st.identity, seed=spec.seed, formats=tuple(spec.output.formats)) as rw:
        summary = run_pulse(spec, profile, rw.append, st)
        summary["run_dir"] = str(rw.dir)
        rw.finish(summary)
    from nanopos_cli.plots import plot_pulse
    _show(summary, rw.dir, json_out, render.pulse_report,
          plot_pulse if spec.output.plot else None, prov=prov)


# ---- position ---------------------------------------------------------------------------
@app.command(help="Closed-loop positioning: P control, then adaptive pulse width.\n\n"
                  "Example: `nanopos position --target 10um` or, for statistics over seeds, "
                  "`nanopos position --target 1mm --runs 200 --controller all`")
def position(target: Optional[str] = typer.Option(None, help='Target, e.g. "10um", "1mm".'),
             from_: Optional[str] = typer.Option(None, "--from", help='Start position (sim).'),
             controller: Optional[str] = typer.Option(
                 None, help="adaptive (default), p, fixed-pulse, or all (with --runs)."),
             runs: Optional[int] = typer.Option(None, help="Monte Carlo over N seeds."),
             tolerance: Optional[str] = typer.Option(None, help='Stop tolerance, e.g. "10nm".'),
             spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
             stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
             model: Optional[str] = typer.Option(
                 None, help="Profile the controller plans with (default: the stage's); e.g. "
                            "the stage plus the effects `diagnose` found."),
             seed: Optional[int] = typer.Option(None, help="Seed (first seed with --runs)."),
             backend: Optional[str] = typer.Option(None, help="sim (default)."),
             workers: Optional[int] = typer.Option(None, help="Processes for --runs "
                                                              "(default: all cores)."),
             out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
             plot: Optional[bool] = typer.Option(None, "--plot/--no-plot",
                                                 help="Write PNG plots of the run."),
             json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.results import RunWriter
    from nanopos_cli.runner import (mc_statistics, model_of, monte_carlo, plan_position,
                                    run_position)
    from nanopos_cli.specs import load_profile, load_spec, stage_of
    loaded = load_spec(spec_path, "position")
    spec = _common(loaded.model, stage, seed, backend, out, plot)
    upd = {}
    for key, val, dim, opt in (("target", target, "length", "--target"),
                               ("start", from_, "length", "--from"),
                               ("tolerance", tolerance, "length", "--tolerance")):
        q = _quantity(val, dim, opt)
        if q is not None:
            upd[key] = q
    if runs is not None:
        if runs < 1:
            raise SpecError("must be at least 1", field="--runs")
        upd["runs"] = runs
    if model is not None:
        load_profile(model)                       # a bad model file stops here
        upd["model"] = model
    controllers = None
    if controller is not None:
        allowed = ("adaptive", "p", "fixed-pulse")
        if controller == "all":
            controllers = list(allowed)
        elif controller in allowed:
            upd["controller"] = controller
        else:
            raise SpecError(f"unknown controller {controller!r} (adaptive, p, fixed-pulse, all)",
                            field="--controller")
    spec = spec.model_copy(update=upd)
    controllers = controllers or [spec.controller]
    profile, prov = stage_of(spec, stage)
    for c in controllers:
        plan_position(spec, model_of(spec, profile), c)   # refused here, before anything moves
    text = loaded.text if spec_path else None
    resolved = _resolved(spec, profile) | {"provenance": prov, "controllers": controllers}
    if spec.model is not None:
        resolved["model_profile"] = model_of(spec, profile).model_dump(mode="json", by_alias=True)
    if spec.runs > 1 or len(controllers) > 1:
        identity = {"backend": spec.backend, "stage": profile.name,
                    "seeds": [spec.seed, spec.seed + spec.runs - 1]}
        with RunWriter(spec.output.dir, "position", spec_text=text, resolved=resolved,
                       identity=identity, seed=spec.seed,
                       formats=tuple(spec.output.formats)) as rw:
            t0 = time.perf_counter()
            with render.progress_bar("positioning runs", spec.runs * len(controllers),
                                     enabled=True) as prog:
                results = monte_carlo(spec, profile, controllers, spec.runs, spec.seed,
                                      workers, prog)
            stats = mc_statistics(results)
            rw.table("runs", results)
            summary = {"target_m": spec.target, "runs": spec.runs, "seed0": spec.seed,
                       "controllers": stats, "wall_s": time.perf_counter() - t0,
                       "run_dir": str(rw.dir)}
            summary.update(stats)
            rw.finish(summary)
        from nanopos_cli.plots import plot_mc
        _show(summary, rw.dir, json_out, lambda _s: render.mc_report(stats, spec.target),
              plot_mc if spec.output.plot else None, prov=prov)
        return
    plan = plan_position(spec, model_of(spec, profile), controllers[0])
    st = open_stage(profile, spec.backend, spec.seed, start_m=plan.start_m)
    with RunWriter(spec.output.dir, "position", spec_text=text, resolved=resolved,
                   identity=st.identity, seed=spec.seed, formats=tuple(spec.output.formats)) as rw:
        t0 = time.perf_counter()
        with render.live_status(enabled=not json_out) as status:
            summary = run_position(plan, st, rw.append, status)
        summary["wall_s"] = time.perf_counter() - t0
        summary["run_dir"] = str(rw.dir)
        rw.finish(summary)
    from nanopos_cli.plots import plot_position
    _show(summary, rw.dir, json_out, render.position_report,
          plot_position if spec.output.plot else None, prov=prov)


# ---- sweep ------------------------------------------------------------------------------
def _widths_option(text: str) -> dict:
    """'5ms,10ms,20ms' (a list) or '1ms:1000ms:50' / '1ms:1000ms:50:linear' (a range)."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise SpecError("give FROM:TO:COUNT[:log|linear], e.g. 1ms:1000ms:50",
                            field="--widths")
        try:
            count = int(parts[2])
        except ValueError:
            raise SpecError(f"count {parts[2]!r} is not a whole number", field="--widths") \
                from None
        out = {"from": _quantity(parts[0], "time", "--widths"),
               "to": _quantity(parts[1], "time", "--widths"), "count": count}
        if len(parts) == 4:
            if parts[3] not in ("log", "linear"):
                raise SpecError("spacing must be log or linear", field="--widths")
            out["spacing"] = parts[3]
        return out
    return {"values": [_quantity(v.strip(), "time", "--widths") for v in text.split(",")
                       if v.strip()]}


@app.command(help="Pulse-width sweep: displacement vs width, fits of eqs. (2) and (3), and the "
                  "width up to which the quadratic law holds.\n\n"
                  "Example: `nanopos sweep --stage paper-macro --widths 1ms:1000ms:50 "
                  "--repeats 15 --plot`")
def sweep(widths: Optional[str] = typer.Option(
              None, help='"1ms:1000ms:50[:log|linear]" or a list "5ms,10ms,20ms".'),
          amplitude: Optional[str] = typer.Option(None, help='A force or a multiple of F_s.'),
          repeats: Optional[int] = typer.Option(None, help="Pulses per width and direction "
                                                           "(n_s, default 15)."),
          spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
          stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
          seed: Optional[int] = typer.Option(None, help="Random seed of the simulator."),
          backend: Optional[str] = typer.Option(None, help="sim (default)."),
          workers: Optional[int] = typer.Option(None, help="Processes (simulator only)."),
          out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
          plot: Optional[bool] = typer.Option(None, "--plot/--no-plot",
                                              help="Write sweep.png (the paper's Fig. 10)."),
          json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.results import RunWriter
    from nanopos_cli.specs import WidthsSpec, load_spec, stage_of
    from nanopos_cli.sweep import plan_sweep, run_sweep
    loaded = load_spec(spec_path, "sweep")
    spec = _common(loaded.model, stage, seed, backend, out, plot)
    upd = {}
    if widths is not None:
        try:
            upd["widths"] = WidthsSpec.model_validate(_widths_option(widths))
        except Exception as exc:
            if isinstance(exc, NanoposError):
                raise
            raise SpecError(str(exc).splitlines()[-1].strip(), field="--widths") from None
    if amplitude is not None:
        upd["amplitude"] = amplitude
    if repeats is not None:
        if repeats < 1:
            raise SpecError("must be at least 1", field="--repeats")
        upd["repeats"] = repeats
    spec = spec.model_copy(update=upd)
    profile, prov = stage_of(spec, stage)
    plan = plan_sweep(spec, profile)             # refused here, before anything moves
    identity = {"backend": spec.backend, "stage": profile.name, "seed": spec.seed}
    with RunWriter(spec.output.dir, "sweep", spec_text=loaded.text if spec_path else None,
                   resolved=_resolved(spec, profile) | {"provenance": prov,
                                                       "widths_s": plan["widths_s"]},
                   identity=identity, seed=spec.seed, formats=tuple(spec.output.formats)) as rw:
        t0 = time.perf_counter()
        with render.progress_bar("pulses", plan["pulses"], enabled=True) as prog:
            result = run_sweep(spec, profile, plan, rw.append, prog, workers)
        result.pop("rows")
        result["wall_s"] = time.perf_counter() - t0
        result["run_dir"] = str(rw.dir)
        if result.get("profile_fragment"):
            import yaml
            frag = rw.dir / "pulse_model.yaml"
            frag.write_text("# Measured by nanopos sweep; add to a stage profile to seed the "
                            "positioning controller.\n" +
                            yaml.safe_dump(result["profile_fragment"], sort_keys=False))
            result["profile_fragment_file"] = str(frag)
        rw.finish(result)
    from nanopos_cli.plots import plot_sweep
    _show(result, rw.dir, json_out, render.sweep_report,
          plot_sweep if spec.output.plot else None, prov=prov)


# ---- identify ---------------------------------------------------------------------------
def _poorly_determined(params: dict, intervals: dict) -> list[str]:
    out = []
    for k, v in params.items():
        iv = intervals.get(k)
        if iv is None or v == 0:
            continue
        if (iv[1] - iv[0]) / 2 > 0.5 * abs(v):
            out.append(k)
    return out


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
             spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
             stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
             seed: Optional[int] = typer.Option(None, help="Random seed of the simulator."),
             backend: Optional[str] = typer.Option(None, help="sim (default)."),
             out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
             plot: Optional[bool] = typer.Option(None, "--plot/--no-plot",
                                                 help="Write friction.png (the paper's Fig. 3)."),
             json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.results import RunWriter
    from nanopos_cli.specs import load_spec, stage_of
    loaded = load_spec(spec_path, "identify")
    spec = _common(loaded.model, stage, seed, backend, out, plot)
    upd = {}
    if positions is not None:
        if positions < 1:
            raise SpecError("must be at least 1", field="--positions")
        upd["positions"] = positions
    if stribeck is not None:
        if stribeck not in ("auto", "on", "off"):
            raise SpecError("auto, on or off", field="--stribeck")
        upd["stribeck"] = stribeck
    spec = spec.model_copy(update=upd)
    if data is not None:
        summary = _identify_data(data, model, processing, cutoff, decimate, spec, stage)
        with RunWriter(spec.output.dir, "identify", spec_text=None,
                       resolved={"data": str(data), "model": model, "processing": processing,
                                 "summary_processing": summary.get("processing")},
                       identity={"backend": "file", "file": str(data),
                                 "sha256": summary["data_sha256"]},
                       seed=None, formats=tuple(spec.output.formats)) as rw:
            summary["run_dir"] = str(rw.dir)
            rw.finish(summary)
        _show(summary, rw.dir, json_out, render.identify_report)
        return
    from nanopos_cli.identify_run import plan_identify, run_identify
    profile, prov = stage_of(spec, stage)
    plan = plan_identify(spec, profile)          # refused here, before anything moves
    from nanopos_cli.backends.factory import open_stage
    st = open_stage(profile, spec.backend, spec.seed, start_m=plan["positions_m"][0])
    with RunWriter(spec.output.dir, "identify", spec_text=loaded.text if spec_path else None,
                   resolved=_resolved(spec, profile) | {"provenance": prov, "plan": plan},
                   identity=st.identity, seed=spec.seed, formats=tuple(spec.output.formats)) as rw:
        t0 = time.perf_counter()
        with render.progress_bar("positions x directions", 2 * len(plan["positions_m"])) as prog:
            result = run_identify(spec, profile, plan, rw.append, prog, stage=st)
        rw.table("breakaways", result.pop("breakaways"))
        rw.table("per_position", result["per_position"])
        result.pop("steps")
        result["wall_s"] = time.perf_counter() - t0
        result["run_dir"] = str(rw.dir)
        result["poorly_determined"] = _poorly_determined(result["params"], result["intervals"])
        import yaml
        (rw.dir / "friction.yaml").write_text(
            "# Identified by nanopos identify; a stage-profile fragment.\n" +
            yaml.safe_dump(result["profile_fragment"], sort_keys=False))
        result["profile_fragment_file"] = str(rw.dir / "friction.yaml")
        rw.finish(result)
    from nanopos_cli.plots import plot_friction
    _show(result, rw.dir, json_out, render.identify_report,
          plot_friction if spec.output.plot else None, prov=prov)


def _identify_data(path, model, processing, cutoff, decimate, spec, stage) -> dict:
    import hashlib
    import dataclasses
    from nanopos_cli.identify import data_files as dfmod
    from nanopos_cli.identify.inverse_dynamics import InverseDynamics, Processing
    df = dfmod.read_table(str(path))
    kind = dfmod.kind_of(df, str(path))
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    if kind == "motion":
        dfmod.check_numeric(df, dfmod.MOTION, str(path))
        if "command_V" in df:
            dfmod.check_saturation(df["command_V"].to_numpy(), "command_V", str(path),
                                   limit=10.0)
        if processing not in ("default", "published"):
            raise SpecError("default or published", field="--processing")
        proc = Processing.published() if processing == "published" else Processing()
        if cutoff is not None:
            proc = dataclasses.replace(proc, cutoff_Hz=_quantity(cutoff, "frequency", "--cutoff"))
        if decimate is not None:
            if decimate < 1:
                raise SpecError("must be at least 1", field="--decimate")
            proc = dataclasses.replace(proc, decimate=decimate)
        est = InverseDynamics(model, proc).fit(df["time_s"].to_numpy(), df["position_m"].to_numpy(),
                                               df["force_N"].to_numpy())
        out = est.summary()
        out["poorly_determined"] = _poorly_determined(est.params_, est.intervals_)
    else:
        from nanopos_cli.identify_run import analyse_steps
        if kind == "steps":
            dfmod.check_numeric(df, dfmod.STEPS, str(path))
            rows = df.to_dict("records")
            for r in rows:
                r.setdefault("steady", True)
                r["steady"] = bool(r["steady"])
            if "configuration" in df:
                # the element-by-element procedure: friction of each configuration and the
                # contribution of each added element, referred to the motor axis
                from nanopos_cli.backends.factory import drive_params
                from nanopos_cli.identify.friction import element_contributions
                from nanopos_cli.specs import stage_of
                profile, _ = stage_of(spec, stage)
                G = drive_params(profile).G_rad_per_m
                out = {"method": "element-by-element", "gear_lead_G_rad_per_m": G,
                       "configurations": element_contributions(
                           [r for r in rows if r["steady"]], G)}
                last = out["configurations"][-1]
                out["params"] = {"coulomb_friction_N": last["coulomb_friction_N"],
                                 "viscous_Ns_per_m": last["viscous_Ns_per_m"]}
                out["intervals"] = last["intervals"]
                out["poorly_determined"] = _poorly_determined(out["params"], out["intervals"])
                out["data"], out["data_sha256"], out["log_kind"] = str(path), digest, kind
                return out
        else:
            from nanopos_cli.backends.factory import drive_params
            from nanopos_cli.identify.steady_log import points_from_log
            from nanopos_cli.specs import stage_of
            dfmod.check_numeric(df, dfmod.STEADY, str(path))
            dfmod.check_saturation(df["current_A"].to_numpy(), "current_A", str(path))
            profile, _ = stage_of(spec, stage)
            rows, _rej = points_from_log(df["time_s"], df["voltage_V"], df["current_A"],
                                         df["position_m"] if "position_m" in df else None,
                                         drive_params(profile))
            for r in rows:
                r["steady"] = True
        out = analyse_steps(rows, [], spec.stribeck)
        out["poorly_determined"] = _poorly_determined(out["params"], out["intervals"])
    out["data"] = str(path)
    out["data_sha256"] = digest
    out["log_kind"] = kind
    return out


# ---- presliding -------------------------------------------------------------------------
@app.command(help="Static load tests of the slide (loading to breakaway, unloading from several "
                  "levels, creep, release) and the fit of the pre-sliding model.\n\n"
                  "Example: `nanopos presliding --stage paper-slide --plot`")
def presliding(load_step: Optional[str] = typer.Option(None, help='Load increment, e.g. "4mN".'),
               spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
               stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
               seed: Optional[int] = typer.Option(None, help="Random seed of the simulator."),
               backend: Optional[str] = typer.Option(None, help="sim (default)."),
               out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
               plot: Optional[bool] = typer.Option(None, "--plot/--no-plot",
                                                   help="Write presliding.png (Fig. 7)."),
               json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.presliding_run import run_presliding
    from nanopos_cli.results import RunWriter
    from nanopos_cli.specs import load_spec, stage_of
    loaded = load_spec(spec_path, "presliding")
    spec = _common(loaded.model, stage, seed, backend, out, plot)
    q = _quantity(load_step, "force", "--load-step")
    if q is not None:
        if q <= 0:
            raise SpecError("must be positive", field="--load-step")
        spec = spec.model_copy(update={"load_step": q})
    profile, prov = stage_of(spec, stage)
    if profile.presliding is None:
        raise SpecError(f"stage profile {profile.name!r} has no presliding section",
                        field="--stage")
    from nanopos_cli.presliding_run import SimSlide
    if spec.backend == "sim" and SimSlide(profile, spec.seed).friction_N / spec.load_step < 10:
        raise SpecError(f"load_step {spec.load_step:g} N is too coarse for this slide",
                        field="load_step")
    with RunWriter(spec.output.dir, "presliding", spec_text=loaded.text if spec_path else None,
                   resolved=_resolved(spec, profile) | {"provenance": prov},
                   identity={"backend": spec.backend, "stage": profile.name, "seed": spec.seed,
                             "rig": "slide under weights"},
                   seed=spec.seed, formats=tuple(spec.output.formats)) as rw:
        with render.progress_bar("load tests", 4) as prog:
            result = run_presliding(spec, profile, rw.append, prog)
        result["run_dir"] = str(rw.dir)
        import yaml
        (rw.dir / "presliding.yaml").write_text(
            "# Identified by nanopos presliding; a stage-profile fragment.\n" +
            yaml.safe_dump(result["profile_fragment"], sort_keys=False))
        rw.finish(result)
    from nanopos_cli.plots import plot_presliding
    _show(result, rw.dir, json_out, render.presliding_report,
          plot_presliding if spec.output.plot else None, prov=prov)


# ---- track ------------------------------------------------------------------------------
@app.command(help="Follow an excitation (back-and-forth moves at plateau speeds) with the "
                  "stage's P-P loop and record time_s, position_m, force_N: the motion log that "
                  "`diagnose` and `identify --data` read.\n\n"
                  "Example: `nanopos track --spec experiments/track-paper-ripple.yaml`")
def track(spec_path: Optional[Path] = typer.Option(None, "--spec", help=SPEC_HELP),
          stage: Optional[str] = typer.Option(None, help=STAGE_HELP),
          seed: Optional[int] = typer.Option(None, help="Random seed of the simulator."),
          backend: Optional[str] = typer.Option(None, help="sim (default)."),
          out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
          json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    import numpy as np
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.cli import render
    from nanopos_cli.results import RunWriter
    from nanopos_cli.runner import frame_of
    from nanopos_cli.specs import load_spec, stage_of
    from nanopos_cli.trajectory import reference_of
    loaded = load_spec(spec_path, "track")
    spec = _common(loaded.model, stage, seed, backend, out)
    profile, prov = stage_of(spec, stage)
    ref = reference_of(spec)
    max_force = spec.max_force if spec.max_force is not None else profile.limits.max_force
    st = open_stage(profile, spec.backend, spec.seed, start_m=float(ref[0]))
    # refused here, before anything moves: travel and force
    st.limits.check_position(float(ref.min()), "excitation minimum")
    st.limits.check_position(float(ref.max()), "excitation maximum")
    st.limits.check_force(max_force, "max_force")
    with RunWriter(spec.output.dir, "track", spec_text=loaded.text if spec_path else None,
                   resolved=_resolved(spec, profile) | {"provenance": prov},
                   identity=st.identity, seed=spec.seed,
                   formats=tuple(spec.output.formats)) as rw:
        with render.err.status(f"tracking {len(ref) / spec.rate:.0f} s of excitation"):
            op = st.track(ref, spec.rate, spec.kp, spec.kv, max_force)
        smp = op.samples
        n = len(smp["time_s"])
        frame = frame_of(op, phase="track")
        frame["reference_m"] = ref[:n]
        rw.append(frame)
        f = np.asarray(smp["force_N"])
        summary = {"samples": n, "duration_s": float(smp["time_s"][-1] - smp["time_s"][0]),
                   "tracking_error_rms_m": float(np.sqrt(np.mean((ref[:n] - smp["position_m"])
                                                                 ** 2))),
                   "peak_force_N": float(np.max(np.abs(f))),
                   "saturated_fraction": float(np.mean(np.abs(f) >= max_force * (1 - 1e-9))),
                   "stage": str(spec.stage if stage is None else stage),
                   "run_dir": str(rw.dir)}
        rw.finish(summary)
    summary["samples_file"] = str(rw.dir / ("samples.parquet" if "parquet" in spec.output.formats
                                            else "samples.csv"))
    _show(summary, rw.dir, json_out, render.track_report, prov=prov)


# ---- paper ------------------------------------------------------------------------------
@app.command(help="Reproduce the paper: Fig. 3, 7, 10 and 11 on the simulated stages, and a table "
                  "of each claim beside nanopos's number (claims.md, claims.json).\n\n"
                  "Example: `nanopos paper --out data/paper`")
def paper(out: str = typer.Option("data/paper", "--out", help="Directory for the runs, "
                                                               "figures and claims table."),
          runs: int = typer.Option(200, help="Monte Carlo runs per target and controller."),
          json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.paper import reproduce
    if runs < 1:
        raise SpecError("must be at least 1", field="--runs")
    with render.err.status("reproducing the paper") as status:
        summary = reproduce(out, runs, lambda i: status.update(
            f"{i['step']} ({i['elapsed_s']:.0f} s)"))
    if json_out:
        render.emit_json(summary)
    else:
        render.table("the paper, reproduced", [(c["claim"], c["nanopos"],
                                                "yes" if c["agrees"] else "NO")
                                               for c in summary["claims"]],
                     ("the paper", "nanopos", "agrees"))
        for k, v in summary["figures"].items():
            render.err.print(f"{k}: {', '.join(v)}")


# ---- diagnose ---------------------------------------------------------------------------
@app.command(help="Residuals of the declared model on a measured motion log, the effects it "
                  "lacks (each must lower the held-out error), the error before and after.\n\n"
                  "Example: `nanopos diagnose --data data/emps/emps_estimation.csv --plot`")
def diagnose(data: Path = typer.Option(..., help="CSV or Parquet: a motion log (time_s, "
                                                 "position_m, force_N), friction points "
                                                 "(identify's steps) or a pulse record "
                                                 "(sweep's samples)."),
             validate: Optional[Path] = typer.Option(None, "--validate",
                                                     help="A second record: error before and "
                                                          "after with the parameters fixed."),
             stage: Optional[str] = typer.Option(None, help="Stage profile: its screw lead and "
                                                            "motor revolution are tried as "
                                                            "periods; the declared model of a "
                                                            "pulse record (default paper); "
                                                            "with it, augmented_model.yaml."),
             cutoff: Optional[str] = typer.Option(None, help='Filter cut-off, e.g. "20Hz".'),
             out: Optional[str] = typer.Option("data/runs", "--out", help=OUT_HELP),
             plot: bool = typer.Option(False, "--plot/--no-plot", help="Write diagnose.png."),
             json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    import dataclasses
    import hashlib
    from nanopos_cli.cli import render
    from nanopos_cli.diagnose.core import Diagnosis, diagnosis_processing
    from nanopos_cli.identify import data_files as dfmod
    from nanopos_cli.results import RunWriter

    def load(path, kinds=("motion", "steps", "pulses", "positioning")):
        df = dfmod.read_table(str(path))
        kind = dfmod.kind_of(df, str(path))
        if kind not in kinds:
            raise SpecError(f"diagnose reads motion logs (time_s, position_m, force_N), "
                            f"friction points (speed_m_per_s, force_N, position_index), pulse "
                            f"records (width_s, displacement_m, force_N) or positioning runs; "
                            f"{path} is {kind!r}",
                            field="--data")
        cols = {"motion": dfmod.MOTION, "steps": dfmod.STEPS, "pulses": dfmod.PULSES,
                "positioning": dfmod.MOTION}[kind]
        dfmod.check_numeric(df, cols, str(path))
        if "command_V" in df:
            dfmod.check_saturation(df["command_V"].to_numpy(), "command_V", str(path), 10.0)
        return df, kind

    df, kind = load(data)
    dfv = None
    if validate is not None:
        if kind != "motion":
            raise SpecError("--validate works with motion logs", field="--validate")
        dfv, _ = load(validate, ("motion",))
    proc = diagnosis_processing()
    if cutoff is not None:
        proc = dataclasses.replace(proc, cutoff_Hz=_quantity(cutoff, "frequency", "--cutoff"))
    hints = {}
    prof = None
    if stage is not None:
        from nanopos_cli.specs import load_profile
        prof = load_profile(stage).model
        hints["periods_m"] = [prof.drive.lead, prof.drive.lead / prof.drive.gear_ratio]
    if kind != "motion":
        _diagnose_table(df, kind, prof, hints, data, out, json_out)
        return
    with render.err.status("diagnosing"):
        d = Diagnosis(processing=proc, hints=hints).fit(df["time_s"].to_numpy(),
                                                        df["position_m"].to_numpy(),
                                                        df["force_N"].to_numpy())
        summary = d.report()
        if dfv is not None:
            summary["validation"] = d.validate(dfv["time_s"].to_numpy(),
                                               dfv["position_m"].to_numpy(),
                                               dfv["force_N"].to_numpy())
    summary["data"] = str(data)
    summary["data_sha256"] = hashlib.sha256(Path(data).read_bytes()).hexdigest()
    with RunWriter(out, "diagnose", spec_text=None,
                   resolved={"data": str(data), "validate": str(validate) if validate else None,
                             "processing": proc.__dict__, "hints": hints},
                   identity={"backend": "file", "file": str(data),
                             "sha256": summary["data_sha256"]}, seed=None) as rw:
        s = d.signals_
        rw.append({"time_s": s.t, "position_m": s.q, "velocity_m_per_s": s.v,
                   "force_N": s.f, "residual_before_N": d.residual_before_,
                   "residual_after_N": d.residual_after_})
        import yaml
        (rw.dir / "augmented_fragment.yaml").write_text(
            "# Found by nanopos diagnose; a stage-profile fragment.\n" +
            yaml.safe_dump(summary["profile_fragment"], sort_keys=False))
        if prof is not None:
            from nanopos_cli.diagnose.core import augmented_profile
            path = rw.dir / "augmented_model.yaml"
            path.write_text(f"# {prof.name} (declared) plus the effects nanopos diagnose found "
                            f"in {data}.\n# Use: nanopos position --stage STAGE --model {path}\n"
                            + yaml.safe_dump(augmented_profile(prof, summary["profile_fragment"]),
                                             sort_keys=False))
            summary["augmented_model"] = str(path)
        summary["run_dir"] = str(rw.dir)
        rw.finish(summary)
    from nanopos_cli.plots import plot_diagnose
    _show(summary, rw.dir, json_out, render.diagnose_report, plot_diagnose if plot else None)


def _diagnose_table(df, kind, prof, hints, data, out, json_out):
    """diagnose for friction points (identify's steps) and pulse records (sweep)."""
    import hashlib
    from nanopos_cli.cli import render
    from nanopos_cli.diagnose.tables import diagnose_friction_points, diagnose_pulses
    from nanopos_cli.results import RunWriter
    from nanopos_cli.specs import load_profile
    with render.err.status("diagnosing"):
        if kind == "steps":
            summary = diagnose_friction_points(df, hints)
        else:
            if kind == "positioning":
                from nanopos_cli.diagnose.tables import pulses_of_positioning
                df = pulses_of_positioning(df)
                if len(df) < 12:
                    raise DataError(f"{data}: a positioning run with {len(df)} pulses: too few "
                                    f"to diagnose (need >= 12); diagnose a sweep instead")
            summary = diagnose_pulses(df, prof or load_profile("paper").model, hints)
    r0, r1 = summary.pop("_residual_before"), summary.pop("_residual_after")
    summary["data"] = str(data)
    summary["data_sha256"] = hashlib.sha256(Path(data).read_bytes()).hexdigest()
    unit = "N" if summary["quantity"] == "force_N" else "log"
    with RunWriter(out, "diagnose", spec_text=None,
                   resolved={"data": str(data), "record": kind, "hints": hints,
                             "stage": prof.name if prof else None},
                   identity={"backend": "file", "file": str(data),
                             "sha256": summary["data_sha256"]}, seed=None) as rw:
        rw.append({f"residual_before_{unit}": r0, f"residual_after_{unit}": r1})
        summary["run_dir"] = str(rw.dir)
        rw.finish(summary)
    _show(summary, rw.dir, json_out, render.diagnose_table_report)


# ---- bench ------------------------------------------------------------------------------
@app.command(help="Measure the simulator's speed (simulated s per wall s, pulses per s).\n\n"
                  "Example: `nanopos bench --repeats 5`")
def bench(repeats: int = typer.Option(5, help="Pulse trains per model."),
          sweep: bool = typer.Option(False, "--sweep", help="Also time a 50 x 15 sweep in both "
                                                            "directions on the paper stage."),
          json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.bench import run_bench, sweep_timing
    r = run_bench(repeats)
    if sweep:
        r.update(sweep_timing())
    if json_out:
        render.emit_json(r)
        return
    rows = []
    for name in ("integrated", "macro"):
        w = r[name]
        rows.append((name, f"{w['realtime_factor']:.0f}", f"{w['realtime_factor_pulses']:.0f}",
                     f"{w['realtime_factor_position']:.0f}", f"{w['realtime_factor_hold']:.0f}",
                     f"{w['pulses_per_second']:.1f}", f"{w['simulated_s']:.0f}",
                     f"{w['wall_s']:.2f}"))
    render.table("simulator speed (simulated seconds per wall second)", rows,
                 ("model", "overall", "pulses", "positioning", "hold", "pulses/s", "sim s",
                  "wall s"))
    if sweep:
        render.err.print(f"sweep: {r['sweep_pulses']} pulses in {r['sweep_wall_s']:.1f} s wall")


# ---- plot -------------------------------------------------------------------------------
@app.command(help="Write the PNG plots of a run directory.\n\n"
                  "Example: `nanopos plot data/runs/<run>`")
def plot(run_dir: Path = typer.Argument(..., help="A run directory."),
         json_out: bool = typer.Option(False, "--json", help=JSON_HELP)):
    from nanopos_cli.cli import render
    from nanopos_cli.plots import plot_run
    paths = [str(p) for p in plot_run(run_dir)]
    if json_out:
        render.emit_json({"plots": paths})
    else:
        for p in paths:
            render.err.print(f"wrote {p}")


def main() -> None:
    try:
        app()
    except NanoposError as exc:
        from nanopos_cli.cli.render import error_line
        error_line(str(exc))
        sys.exit(2)
    except KeyboardInterrupt:
        sys.stderr.write("nanopos: interrupted; the run directory keeps what was measured\n")
        sys.exit(130)
