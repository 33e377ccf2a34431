"""Everything the CLI shows a person (rich, on stderr) or a script (JSON, on stdout)."""

from __future__ import annotations

import sys
from contextlib import contextmanager

from nanopos_cli.cli.values import shown
from nanopos_cli.units import format_si


class _Stderr:
    """The rich console on stderr, created on first use: a command's ``--help`` never loads
    rich."""

    _console = None

    @property
    def console(self):
        if self._console is None:
            from rich.console import Console
            type(self)._console = Console(stderr=True, highlight=False,
                                          width=None if sys.stderr.isatty() else 120)
        return self._console

    def __getattr__(self, name):
        return getattr(self.console, name)


err = _Stderr()


def emit_json(obj, command: str) -> None:
    """``obj`` as JSON on stdout, after checking it is ``command``'s result type (the schema
    ``nanopos schema COMMAND`` prints): a field renamed or added is an error, not news."""
    from nanopos_cli.io.records import dumps
    from nanopos_cli.results import typed
    typed(command, obj)
    sys.stdout.write(dumps(obj) + "\n")
    sys.stdout.flush()


def error_line(message: str) -> None:
    err.print(f"[bold red]nanopos: error:[/] {message}", markup=True, soft_wrap=True)


def si(v, unit, digits=4) -> str:
    return "-" if v is None else format_si(v, unit, digits)


def table(title: str, rows: list[tuple], headers: tuple) -> None:
    from rich.table import Table
    t = Table(title=title, title_justify="left")
    for h in headers:
        t.add_column(h, justify="right" if h != headers[0] else "left")
    for r in rows:
        t.add_row(*[str(x) for x in r])
    err.print(t)


def pulse_report(s: dict) -> None:
    rows = [("measured", si(s["displacement_m"], "m"), ""),
            ("eq. (2)  X = b t^2", si(s["eq2_m"], "m"),
             f"{(s['displacement_m'] / s['eq2_m'] - 1) * 100:+.3f} %"),
            ("eq. (3)  exact macro", si(s["eq3_m"], "m"),
             f"{(s['displacement_m'] / s['eq3_m'] - 1) * 100:+.3f} %")]
    table(f"pulse {s['amplitude_N']:g} N x {si(s['width_s'], 's')} on {s['stage']}", rows,
          ("", "displacement", "measured vs"))


def breakaway_report(s: dict) -> None:
    f = s["fit"]
    rows = [("trials (broke away)", f"{s['trials']} ({s['broke_away']})"),
            ("static friction at zero dwell", f"{f['static_at_zero_dwell_N']:.2f} N "
                                              f"(profile {s['profile_static_friction_N']:.2f} N)")]
    for law, v in f["laws"].items():
        extra = (f", extra {v['extra_N']:.2f} +- {v['extra_sd_N']:.2f} N, tau "
                 f"{si(v['time_constant_s'], 's')}") if "extra_N" in v else ""
        rows.append((f"law {law}", f"held out {v['heldout_rms_N']:.3f} N{extra}"))
    rows.append(("chosen", f["law"]))
    if f["reversal_N"] is not None:
        rows.append(("against the previous slide", f"{f['reversal_N']:+.2f} +- "
                     f"{f['reversal_sd_N']:.2f} N" + (" (found)" if f["reversal_found"] else "")))
    table(f"breakaway against dwell on {s['stage']}, ramp {s['ramp_rate_N_per_s']:g} N/s", rows,
          ("", ""))
    if s.get("augmented_model"):
        err.print(f"augmented model: {s['augmented_model']}")


def position_report(s: dict) -> None:
    rows = [("controller", s["controller"]), ("target", si(s["target_m"], "m")),
            ("final error (measured)", si(s["final_error_m"], "m"))]
    if "final_error_true_m" in s:
        rows.append(("final error (true, sim)", si(s["final_error_true_m"], "m")))
    rows += [("pulses after P phase", s["pulses"]), ("time to settle", si(s["settle_time_s"], "s")),
             ("overshoot", si(s["overshoot_m"], "m")), ("stopped because", s["stop_reason"])]
    if s.get("p_phase", {}).get("used"):
        rows.append(("error after P phase", si(s["p_phase"].get("error_after_m"), "m")))
    table("position", rows, ("", "value"))


def mc_report(stats: dict, target_m: float) -> None:
    rows = []
    for name, st in stats.items():
        rows.append((name, st["runs"], f"{st['success_rate_10nm'] * 100:.1f} %",
                     f"{st['success_rate_20nm'] * 100:.1f} %",
                     f"{st['error_p50_m'] * 1e9:.1f}", f"{st['error_p95_m'] * 1e9:.1f}",
                     f"{st['error_max_m'] * 1e9:.1f}", f"{st['pulses_median']:g}",
                     f"{st['pulses_p95']:g}", f"{st['settle_time_median_s']:.1f}"))
    table(f"Monte Carlo, target {si(target_m, 'm')} (true final error)", rows,
          ("controller", "runs", "<=10 nm", "<=20 nm", "p50 nm", "p95 nm", "max nm",
           "pulses p50", "pulses p95", "settle p50 s"))


@contextmanager
def progress_bar(description: str, total: int, enabled: bool = True):
    if not enabled:
        yield lambda info: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeElapsedColumn(), console=err.console, transient=False) as prog:
        task = prog.add_task(description, total=total)
        yield lambda info: prog.update(task, completed=info["done"])


@contextmanager
def live_status(enabled: bool = True):
    """A one-line live status for a single run: phase, error, pulses."""
    if not enabled:
        yield lambda info: None
        return
    with err.status("starting") as status:
        def update(info):
            status.update(f"phase {info['phase']}: error {si(info['error_m'], 'm')}, "
                          f"pulses {info['pulses']}")
        yield update


def _win(w):
    return "none" if not w else f"{w[0] * 1e3:.3g}-{w[1] * 1e3:.3g} ms"


def _pair(a: str, b: str) -> str:
    return f"{a}, both" if a == b and a.startswith("below") else f"{a} / {b}"


def sweep_report(r: dict) -> None:
    rows = []
    for i, w in enumerate(r["widths_s"]):
        rows.append((f"{w * 1e3:.4g}", f"{r['mean_displacement_m'][i] * 1e9:.1f}",
                     f"{r['std_displacement_m'][i] * 1e9:.1f}", f"{r['ci_half_m'][i] * 1e9:.1f}",
                     f"{r['eq2_m'][i] * 1e9:.1f}", f"{r['eq3_m'][i] * 1e9:.1f}",
                     f"{r['mean_displacement_m'][i] / r['eq3_m'][i]:.3f}"))
    table(f"sweep on {r['stage']}: {r['amplitude_N']:g} N, {r['pulses']} pulses", rows,
          ("width ms", "mean nm", "sd nm", "ci nm", "eq2 nm", "eq3 nm", "mean/eq3"))

    def ms(v):
        return "-" if v is None else ("below the shortest width" if v == 0 else f"{v * 1e3:.3g} ms")
    fit = r.get("eq3_fit", {})
    lines = [("b from the stage (eq. 2)", f"{r['b_stage']:.4g} m/s^2"),
             ("b fitted", "-" if not r.get("b_fit") else
              f"{r['b_fit']:.4g} +- {r['b_fit_se']:.2g} m/s^2 (widths <= "
              f"{r['b_fit_max_width_s'] * 1e3:g} ms), scatter {r['b_scatter'] * 100:.1f} %"),
             ("quadratic law departs 3 % (b stage)", ms(r["departure_3pct_width_s"])),
             ("quadratic law departs 10 % (b stage)", ms(r["departure_10pct_width_s"])),
             ("  same from eqs. (2) and (3)", f"{r['departure_3pct_width_eq3_s'] * 1e3:.3g} ms, "
              f"{r['departure_10pct_width_eq3_s'] * 1e3:.3g} ms"),
             ("quadratic law departs 3 % / 10 % (b fitted)", _pair(
                 ms(r.get('departure_3pct_width_fit_s')), ms(r.get('departure_10pct_width_fit_s')))),
             ("agrees within 3 % / 10 % (b stage) over",
              f"{_win(r.get('agreement_3pct_window_s'))} / {_win(r.get('agreement_10pct_window_s'))}"),
             ("fits use widths moving at least",
              f"{r['fit_min_displacement_m'] * 1e9:g} nm" if r["fit_min_displacement_m"] > 0
              else "every width (no displacement floor)")]
    if "mass_kg" in fit:
        iv = fit.get("intervals", {})
        parts = [shown(fit[k], iv.get(k), f"{fit[k]:.4g} {u}") for k, u in
                 (("mass_kg", "kg"), ("coulomb_friction_N", "N"), ("viscous_Ns_per_m", "N s/m"))]
        lines.append(("eq. (3) fitted: M, F_c, c",
                      f"{', '.join(parts)} (rms {fit['rms_relative'] * 100:.2g} %)"))
    table("fits", lines, ("", "value"))


def identify_report(r: dict) -> None:
    if r["method"] == "element-by-element":
        table("element by element (friction referred to the motor axis)",
              [(c["configuration"], c["points"], f"{c['coulomb_torque_motor_Nm'] * 1e3:.4g}",
                f"{c['added_coulomb_torque_motor_Nm'] * 1e3:.4g}",
                f"{c['viscous_motor_Nms_per_rad'] * 1e6:.4g}",
                f"{c['added_viscous_motor_Nms_per_rad'] * 1e6:.4g}")
               for c in r["configurations"]],
              ("configuration", "points", "Coulomb mN m", "added mN m", "viscous uN m s/rad",
               "added uN m s/rad"))
        return
    rows = []
    for k, v in r["params"].items():
        iv = r.get("intervals", {}).get(k)
        sd = r.get("std", {}).get(k)
        rows.append((k, shown(v, iv, f"{v:.6g}"),
                     "-" if iv is None else f"[{iv[0]:.6g}, {iv[1]:.6g}]",
                     "-" if sd is None else f"{sd:.4g}",
                     "POORLY DETERMINED" if k in r.get("poorly_determined", []) else ""))
    title = f"identify ({r['method']}" + (f", {r['model']}, {r['processing']['name']} processing"
                                          if r["method"] == "inverse-dynamics" else "") + ")"
    headers = ("parameter (SI, slide axis)", "value", "95 % interval", "sd", "note")
    # a column no row fills (no standard deviations, nothing poorly determined) is not shown
    keep = [i for i in range(len(headers)) if i < 3 or any(row[i] not in ("-", "")
                                                           for row in rows)]
    table(title, [tuple(row[i] for i in keep) for row in rows],
          tuple(headers[i] for i in keep))
    if r["method"] == "inverse-dynamics":
        err.print(f"relative error {r['relative_error_pct']:.4f} %, residual sd "
                  f"{r['residual_std_N']:.4f} N, condition number {r['condition_number']:.2f}, "
                  f"{r['samples_used']} samples")
    else:
        sc = r.get("scatter", {})
        if sc:
            table("scatter across positions", [(k, f"{v['relative_sd'] * 100:.2f} %",
                                                 f"{v['max_relative_deviation'] * 100:.2f} %")
                                                for k, v in sc.items()],
                  ("parameter", "relative sd", "max deviation"))
        if "simulated" in r:
            s = r["simulated"]
            err.print(f"simulator truth: static {s['static_friction_N']:.2f} N, Coulomb "
                      f"{s['coulomb_friction_N']:.2f} N, viscous {s['viscous_Ns_per_m']:.6g} N s/m, "
                      f"Coulomb scatter {s['coulomb_scatter_relative_sd'] * 100:.2f} %")
        for n in r.get("notes", []):
            err.print(f"note: {n}")


def presliding_report(r: dict) -> None:
    units = {"k1_N_per_m": (1e-6, "N/um"), "k2_N_per_m": (1e-6, "N/um"), "beta_per_m": (1e-6, "/um"),
             "lambda_m": (1e6, "um (F in N)"), "damping_Ns_per_m": (1e-3, "N s/mm")}
    rows = []
    for k, v in r["params"].items():
        f, u = units.get(k, (1.0, ""))
        iv = r.get("intervals", {}).get(k)
        rows.append((k, "not determined" if v is None else shown(v, iv, f"{v * f:.5g} {u}"),
                     "-" if iv is None else f"[{iv[0] * f:.4g}, {iv[1] * f:.4g}]"))
    table("pre-sliding model (fitted)", rows, ("parameter", "value", "95 % interval"))
    q = r["fit_quality"]
    err.print(f"fit reproduces loading to {q['loading_rms_m'] * 1e9:.2f} nm rms "
              f"({q['loading_rms_90pct_m'] * 1e9:.2f} nm up to 90 % of breakaway) and unloading "
              f"to {q['unloading_rms_m'] * 1e9:.2f} nm rms; sensor noise "
              f"{r['sensor_noise_m'] * 1e9:.2g} nm")
    for n in r.get("notes", []):
        err.print(f"note: {n}")


def track_report(r: dict) -> None:
    table("motion record", [
        ("samples", f"{r['samples']}"), ("duration", si(r["duration_s"], "s")),
        ("tracking error rms", si(r["tracking_error_rms_m"], "m")),
        ("peak force", si(r["peak_force_N"], "N")),
        ("at the force limit", f"{r['saturated_fraction'] * 100:.2f} %")],
        ("quantity", "value"))
    err.print(f"diagnose it: nanopos diagnose --data {r['samples_file']} --stage {r['stage']}")


def bench_report(r: dict) -> None:
    rows = []
    for name in ("integrated", "macro"):
        w = r[name]
        rows.append((name, f"{w['realtime_factor']:.0f}", f"{w['realtime_factor_pulses']:.0f}",
                     f"{w['realtime_factor_position']:.0f}",
                     f"{w['realtime_factor_position_active']:.0f}",
                     f"{w['realtime_factor_position_simulator']:.0f}",
                     f"{w['realtime_factor_hold']:.0f}",
                     f"{w['pulses_per_second']:.1f}", f"{w['simulated_s']:.0f}",
                     f"{w['wall_s']:.2f}"))
    table("simulator speed (simulated seconds per wall second)", rows,
          ("model", "overall", "pulses", "positioning", "without its check", "its simulator",
           "hold", "pulses/s", "sim s", "wall s"))
    err.print(f"kernels compiled or loaded first: {r['kernel_start_s']:.2f} s (not in the "
              f"figures); positioning: {r['integrated']['position_runs']} runs of 10 um, each "
              f"with the 60 s result check")
    if "sweep_wall_s" in r:
        err.print(f"sweep: {r['sweep_pulses']} pulses in {r['sweep_wall_s']:.1f} s wall")
    if "serial_round_trips_per_second" in r:
        err.print(f"serial (pseudo-terminal): {r['serial_round_trips_per_second']:.0f} round "
                  f"trips/s; a 10 um positioning run {r['position_wall_s_serial']:.2f} s over "
                  f"the wire ({r['serial_position_round_trips']} requests) vs "
                  f"{r['position_wall_s_sim']:.2f} s in process")
    if "campaign_runs" in r:
        rates = ", ".join(f"{k[len('campaign_runs_per_second_'):].replace('_', ' ')} "
                          f"{v:.0f}" for k, v in r.items()
                          if k.startswith("campaign_runs_per_second_"))
        err.print(f"campaign of {r['campaign_runs']} positioning runs "
                  f"({r['campaign_run_wall_s'] * 1e3:.1f} ms each), runs/s: {rates}; Dask "
                  f"scheduler overhead {r['campaign_scheduler_overhead_per_run'] * 100:.1f} % "
                  f"of a run; same results: {r['campaign_same_results']}")

def campaign_report(s: dict) -> None:
    pts = s["points"]
    factors = s["factors"]
    figs = [k for k in (pts[0] if pts else {}) if k.endswith("_mean")][:4]
    rows = [tuple(str(p[f]) for f in factors) + tuple(f"{p.get(k, float('nan')):.4g}"
                                                      for k in figs) + (p["runs"],)
            for p in pts]
    table(f"campaign: {s['base']} over {len(pts)} points", rows,
          tuple(f.split(".")[-1] for f in factors) + tuple(figs) + ("runs",))
    err.print(f"{s['runs']} runs ({s['new_runs']} now) in {s['wall_s']:.1f} s: "
              f"{s['runs_per_second']:.1f} runs/s on {s['executor']}")


def commission_report(s: dict) -> None:
    rows = []
    for name, v in s["params"].items():
        iv = s["intervals"].get(name)
        rows.append((name, f"{v:.6g}", f"[{iv[0]:.6g}, {iv[1]:.6g}]" if iv else ""))
    table("Commissioned (measured values, SI)", rows, ("field", "value", "95 % interval"))
    for st in s["steps"]:
        if st.get("skipped"):
            err.print(f"{st['name']}: skipped ({st['skipped']})")
    chk = s.get("check")
    if chk:
        rows = []
        for who in ("commissioned", "true_profile"):
            c = chk.get(who)
            if c:
                rows.append((who, c["runs"], f"{c.get('success_rate_1step', float('nan')) * 100:.1f} %",
                             f"{c['error_p95_m'] * 1e9:.2f}", f"{c['pulses_median']:g}",
                             f"{c['settle_time_median_s']:.2f}"))
        table(f"Positioning check, target {si(chk['target_m'], 'm')}", rows,
              ("model", "runs", "<= 1 step", "p95 nm", "pulses p50", "settle p50 s"))
    err.print(f"profile: {s['profile_file']}")
