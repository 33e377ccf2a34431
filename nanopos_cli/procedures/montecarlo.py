"""Positioning over many seeds (and controllers) in parallel, and its statistics."""

from __future__ import annotations

import time

import numpy as np

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.procedures.frames import Progress, Sink, noop
from nanopos_cli.procedures.parallel import parallel_map
from nanopos_cli.procedures.position import model_of, plan_position, run_position


def position_once(spec: PositionSpec, profile: StageProfile, seed: int,
                  controller: str | None = None, sink: Sink = noop,
                  progress: Progress = noop, plan=None) -> dict:
    """One positioning run on a stage of ``profile`` for ``seed``: planned here, or from
    ``plan`` (many runs share one plan; each run adapts its own copy of the law)."""
    if plan is None:
        plan = plan_position(spec, model_of(spec, profile), controller)
    wall = time.perf_counter()
    with open_stage(profile, spec.backend, seed, start_m=plan.start_m) as stage:
        out = run_position(plan, stage, sink, progress)
    out["seed"] = seed
    out["wall_s"] = time.perf_counter() - wall
    return out


def _mc_worker(args, _tick=None):
    spec, profile, seed, controller, plan = args
    return position_once(spec, profile, seed, controller, plan=plan)


# one journal row per run: what the statistics and the runs table need
RUN_COLUMNS = ("controller", "seed", "final_error_m", "final_error_true_m", "held_error_true_m",
               "pulses", "settle_time_s", "stop_reason", "overshoot_m", "sensor_step_m",
               "tolerance_m", "wall_s", "estimate_sd_m", "predicted_creep_m")


def run_row(result: dict) -> dict:
    return {c: float("nan") if result.get(c) is None else result[c] for c in RUN_COLUMNS}


def runs_of_journal(df) -> list[dict]:
    """Runs journaled by an earlier (interrupted) study."""
    if df is None:
        return []
    rows = []
    for r in df.to_dict("records"):
        row = {c: r.get(c, float("nan")) for c in RUN_COLUMNS}
        row["seed"], row["pulses"] = int(row["seed"]), int(row["pulses"])
        rows.append(row)
    return rows


def monte_carlo(spec: PositionSpec, profile: StageProfile, controllers: list[str],
                runs: int, seed0: int, workers: int | None = None,
                progress: Progress = noop, sink: Sink = noop,
                done: list[dict] | None = None, plans: dict | None = None) -> list[dict]:
    """Seeded runs of each controller on the same seeds, in parallel over the cores, from one
    plan per controller (``plans``, or planned here), each journaled (one row) as it ends;
    ``done`` (resume): runs journaled already, not run again (each run is a world of its
    own).  Rows ordered by controller, then seed."""
    model = model_of(spec, profile)
    if spec.model is not None:                        # read once, not in every run
        spec = spec.model_copy(update={"model": model})
    # planned once per controller (refused here before anything runs); the runs share it
    if plans is None:
        plans = {c: plan_position(spec, model, c) for c in controllers}
    have = {(r["controller"], r["seed"]): r for r in (done or [])}
    jobs = [(spec, profile, seed0 + i, c, plans[c]) for c in controllers for i in range(runs)
            if (c, seed0 + i) not in have]
    count = len(have)
    total = runs * len(controllers)

    def finished(_i, result):
        nonlocal count
        count += 1
        sink({k: np.asarray([v], dtype=object if isinstance(v, str) else float)
              for k, v in run_row(result).items()})
        progress({"done": count, "total": total})

    if spec.backend != "sim":                 # one stage on the line: runs in sequence
        workers = 1
    new = parallel_map(_mc_worker, jobs, workers, on_result=finished) if jobs else []
    rows = list(have.values()) + [run_row(r) for r in new]
    order = {c: i for i, c in enumerate(controllers)}
    return sorted(rows, key=lambda r: (order[r["controller"]], r["seed"]))


def mc_statistics(results: list[dict]) -> dict:
    out = {}
    for c in dict.fromkeys(r["controller"] for r in results):
        rs = [r for r in results if r["controller"] == c]
        err = np.array([abs(_finite(r.get("final_error_true_m"), r["final_error_m"]))
                        for r in rs])
        held = np.array([abs(_finite(r.get("held_error_true_m"), np.nan)) for r in rs])
        step = np.array([_finite(r.get("sensor_step_m"), np.nan) for r in rs])
        pulses = np.array([r["pulses"] for r in rs], dtype=float)
        settle = np.array([r["settle_time_s"] for r in rs])
        out[c] = {
            "runs": len(rs),
            "success_rate_10nm": float(np.mean(err <= 10e-9)),
            "success_rate_20nm": float(np.mean(err <= 20e-9)),
            "success_rate_5nm": float(np.mean(err <= 5e-9)),
            **_held_and_steps(err, held, step),
            **_within_tolerance(err, held, np.array([_finite(r.get("tolerance_m"), np.nan)
                                                     for r in rs])),
            "error_p50_m": float(np.percentile(err, 50)),
            "error_p95_m": float(np.percentile(err, 95)),
            "error_max_m": float(err.max()),
            "pulses_median": float(np.median(pulses)),
            "pulses_p95": float(np.percentile(pulses, 95)),
            "settle_time_median_s": float(np.median(settle)),
            "settle_time_p95_s": float(np.percentile(settle, 95)),
            "stop_reasons": {k: int(sum(1 for r in rs if r["stop_reason"] == k))
                             for k in sorted({r["stop_reason"] for r in rs})},
        }
    return out


def _finite(value, default):
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if np.isfinite(v) else default


def _within_tolerance(err, held, tol) -> dict:
    """Success within each run's own tolerance and within 5 nm after the hold; the 99th
    percentiles (sub-step positioning is judged on its tail)."""
    out = {"error_p99_m": float(np.percentile(err, 99))}
    if np.all(np.isfinite(tol)):
        out["success_rate_tolerance"] = float(np.mean(err <= tol * (1 + 1e-9)))
    if np.all(np.isfinite(held)):
        out.update(success_rate_5nm_held=float(np.mean(held <= 5e-9)),
                   held_error_p99_m=float(np.percentile(held, 99)))
        if np.all(np.isfinite(tol)):
            out["success_rate_tolerance_held"] = float(np.mean(held <= tol * (1 + 1e-9)))
    return out


def _held_and_steps(err, held, step) -> dict:
    """Success after the hold (simulator runs), and within one and two sensor steps."""
    out = {}
    if np.all(np.isfinite(held)):
        out.update(success_rate_10nm_held=float(np.mean(held <= 10e-9)),
                   held_error_p95_m=float(np.percentile(held, 95)),
                   held_error_max_m=float(held.max()))
    if np.all(np.isfinite(step)):
        tol = 1 + 1e-9
        out.update(success_rate_1step=float(np.mean(err <= tol * step)),
                   success_rate_2step=float(np.mean(err <= 2 * tol * step)))
        if np.all(np.isfinite(held)):
            out["success_rate_1step_held"] = float(np.mean(held <= tol * step))
    return out


def run_study(spec: PositionSpec, profile: StageProfile, controllers: list[str],
              workers: int | None = None, progress: Progress = noop, sink: Sink = noop,
              done: list[dict] | None = None, plans: dict | None = None
              ) -> tuple[list[dict], dict]:
    """``spec.runs`` seeded runs of each controller, from one plan per controller (``plans``,
    or planned here): every run's figures, and the summary (statistics per controller)."""
    t0 = time.perf_counter()
    results = monte_carlo(spec, profile, controllers, spec.runs, spec.seed, workers, progress,
                          sink, done, plans)
    summary = {"target_m": spec.target, "runs": spec.runs, "seed0": spec.seed,
               "controllers": mc_statistics(results), "wall_s": time.perf_counter() - t0}
    return results, summary
