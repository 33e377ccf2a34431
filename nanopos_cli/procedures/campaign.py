"""Campaigns: one base experiment over the points of a design, seeds per point.

A run is (design point, seed): the base experiment with the point's spec and stage profile and
that seed, on the simulator.  Runs go to workers in chunks; every run's figures come back as one
row, journaled as chunks finish, so a campaign resumes like every other run (the rows done are
not run again).  A run's result depends on its point and seed alone, so a campaign gives the
same table in one process, in local processes or on a Dask cluster
(``executor="tcp://host:8786"``: dask.distributed, which re-runs the chunk of a lost worker).
"""

from __future__ import annotations

import math
import time

import numpy as np

from nanopos_cli.config.campaign import CampaignSpec, design_points, point_models
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.procedures.frames import Progress, Sink, noop
from nanopos_cli.procedures.parallel import default_workers, parallel_map

FIGURES = {  # per base experiment: the figures of merit, summarised per point and plotted
    "position": ("success_10nm", "success_20nm", "success_10nm_held", "pulses", "settle_time_s",
                 "abs_error_m"),
    "pulse": ("displacement_m", "diff_from_eq3"),
    "sweep": ("b_fit", "b_scatter", "departure_10pct_width_s"),
    "identify": ("static_friction_N", "coulomb_friction_N", "viscous_Ns_per_m",
                 "coulomb_scatter_relative_sd"),
}


def plan_campaign(campaign: CampaignSpec, profile: StageProfile) -> dict:
    """Every design point validated and its base experiment planned (limits checked) before
    anything runs; the runs, point by point and seed by seed."""
    points = design_points(campaign.design)
    models = [point_models(campaign, profile, pt) for pt in points]
    for spec, prof in models:
        _plan(campaign.base, spec, prof)
    runs = [(i, campaign.seed + k) for i in range(len(points)) for k in range(campaign.seeds)]
    return {"points": points, "models": models, "runs": runs,
            "factors": list(campaign.design.factors)}


def _experiment(base: str):
    from nanopos_cli.procedures.identify import IDENTIFY
    from nanopos_cli.procedures.position import POSITION
    from nanopos_cli.procedures.pulse import PULSE
    from nanopos_cli.procedures.sweep import SWEEP
    return {"position": POSITION, "pulse": PULSE, "sweep": SWEEP, "identify": IDENTIFY}[base]


def _plan(base: str, spec, prof):
    """A point's plan, shared by its seeds (the controller plans with the spec's model)."""
    if base == "position":
        from nanopos_cli.procedures.position import model_of
        prof = model_of(spec, prof)
    return _experiment(base).plan(spec, prof)


def run_one(base: str, spec, prof: StageProfile, seed: int, plan=None) -> dict:
    """One run of the base experiment on a world of ``prof`` for ``seed``: its figures of
    merit (scalars).  ``plan``: the point's plan, shared by its seeds (planned here when
    not given)."""
    from nanopos_cli.procedures.experiment import run_on
    spec = spec.model_copy(update={"seed": seed})
    plan = plan if plan is not None else _plan(base, spec, prof)
    t0 = time.perf_counter()
    r = run_on(_experiment(base), plan, prof, spec.backend, seed, workers=1)
    if base == "position":
        err = abs(r.get("final_error_true_m", r["final_error_m"]))
        held = abs(r.get("held_error_true_m", float("nan")))
        out = {"abs_error_m": err, "success_10nm": float(err <= 10e-9),
               "success_20nm": float(err <= 20e-9),
               "success_10nm_held": float(held <= 10e-9) if held == held else float("nan"),
               "pulses": r["pulses"],
               "settle_time_s": r["settle_time_s"], "stop_reason": r["stop_reason"]}
    elif base == "pulse":
        out = {k: r[k] for k in ("displacement_m", "eq3_m", "diff_from_eq3")}
    elif base == "sweep":
        out = {k: r.get(k) for k in ("b_fit", "b_fit_se", "b_scatter", "departure_10pct_width_s",
                                     "mean_displacement_200ms_m")}
    else:
        out = dict(r["params"])
        out["coulomb_scatter_relative_sd"] = r["scatter"].get(
            "coulomb_friction_N", {}).get("relative_sd")
    out["wall_s"] = time.perf_counter() - t0
    return {k: (float("nan") if v is None else v) for k, v in out.items()}


def chunk_task(job, tick=None) -> list[dict]:
    """A task: the runs of one chunk, each as one row (point, seed, varied fields, figures),
    each handed to ``tick`` as it ends (where given: the parent journals it then).
    A chunk carries each of its points' models once, however many seeds it runs of them."""
    base, points, runs = job
    rows = []
    plans: dict = {}                # each point is planned once, for all its seeds
    for point, seed in runs:
        spec, prof, varied = points[point]
        if point not in plans:
            plans[point] = _plan(base, spec, prof)
        plan = plans[point]
        rows.append({"point": point, "seed": seed, **varied,
                     **run_one(base, spec, prof, seed, plan)})
        if tick is not None:
            tick(rows[-1])
    return rows


def _varied(plan: dict, i: int) -> dict:
    """The point's varied fields as SI values read back from the validated models."""
    spec, prof = plan["models"][i]
    out = {}
    for path in plan["factors"]:
        head, *rest = path.split(".")
        node = spec if head == "spec" else prof
        for key in rest:
            node = getattr(node, key if hasattr(node, key) else f"{key}_", None)
        out[path] = node if isinstance(node, (int, float, str)) else str(node)
    return out


def chunks_of(campaign: CampaignSpec, plan: dict, done: set, workers: int) -> list:
    todo = [(i, seed) for i, seed in plan["runs"] if (i, seed) not in done]
    size = campaign.chunk or max(1, math.ceil(len(todo) / (4 * max(workers, 1))))
    chunks = []
    for k in range(0, len(todo), size):
        runs = todo[k:k + size]
        points = {i: (*plan["models"][i], _varied(plan, i)) for i in {i for i, _ in runs}}
        chunks.append((campaign.base, points, runs))
    return chunks


def run_campaign(campaign: CampaignSpec, plan: dict, sink: Sink = noop,
                 progress: Progress = noop, workers: int | None = None,
                 scheduler: str | None = None, done: list[dict] | None = None,
                 task=chunk_task) -> tuple[list[dict], dict]:
    """All runs of the plan (``done``: rows journaled already); every row, ordered by point
    and seed, and the summary."""
    done = done or []
    have = {(int(r["point"]), int(r["seed"])) for r in done}
    n_workers = workers or default_workers(len(plan["runs"]))
    chunks = chunks_of(campaign, plan, have, n_workers)
    rows = list(done)
    count = len(rows)

    def journal(chunk_rows):
        nonlocal count
        chunk_rows = [_typed(r) for r in chunk_rows]
        count += len(chunk_rows)
        rows.extend(chunk_rows)
        if chunk_rows:
            sink(_frame(chunk_rows))
        progress({"done": count, "total": len(plan["runs"])})

    t0 = time.perf_counter()
    if scheduler:                       # a Dask task's rows come back when it ends
        _on_dask(scheduler, chunks, lambda _i, chunk_rows: journal(chunk_rows), task)
    else:                               # each run journaled as it ends, wherever it runs
        parallel_map(task, chunks, n_workers, on_tick=lambda row: journal([row]))
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: (int(r["point"]), int(r["seed"])))
    new = len(rows) - len(done)
    summary = {"points": point_summaries(campaign, plan, rows), "runs": len(rows),
               "new_runs": new, "wall_s": wall, "runs_per_second": new / wall if wall else 0.0,
               "executor": scheduler or "local", "workers": None if scheduler else n_workers,
               "factors": plan["factors"], "base": campaign.base,
               "figures": list(FIGURES[campaign.base])}
    return rows, summary


def _on_dask(address: str, chunks: list, finished, task) -> None:
    """Chunks as tasks on an existing Dask cluster; rows as each finishes.  A chunk whose
    worker is lost is run again by the scheduler; an error in a chunk is retried twice."""
    from nanopos_cli.errors import BackendError, SpecError
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise SpecError("a Dask cluster needs dask.distributed: python -m pip install "
                        "'nanopos[cluster]'", field="--scheduler") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise BackendError(f"{address}: cannot reach the Dask scheduler: {exc}") from exc
    with client:
        futures = {client.submit(task, chunk, None, pure=False, retries=2): i
                   for i, chunk in enumerate(chunks)}
        for fut in as_completed(futures):
            finished(futures[fut], fut.result())


def _frame(rows: list[dict]) -> dict:
    cols = list(rows[0])
    return {c: np.asarray([r[c] for r in rows],
                          dtype=object if any(isinstance(r[c], str) for r in rows) else float)
            for c in cols}


def rows_of_journal(df) -> list[dict]:
    if df is None:
        return []
    return [_typed(r) for r in df.to_dict("records")]


def _typed(row: dict) -> dict:
    """One row's types, whatever path it came by (a worker, or the journal): point and seed
    whole numbers, every other number a float, text as text."""
    out = {}
    for k, v in row.items():
        if k in ("point", "seed"):
            out[k] = int(v)
        elif isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
            out[k] = float(v)
        else:
            out[k] = v
    return out


def point_summaries(campaign: CampaignSpec, plan: dict, rows: list[dict]) -> list[dict]:
    """Per design point: its varied fields, the runs, and each figure's mean, median, p95."""
    out = []
    for i, _pt in enumerate(plan["points"]):
        rs = [r for r in rows if int(r["point"]) == i]
        summary = {"point": i, **_varied(plan, i), "runs": len(rs)}
        for f in FIGURES[campaign.base]:
            vals = np.array([r[f] for r in rs if f in r], dtype=float)
            vals = vals[np.isfinite(vals)]
            if vals.size:
                summary[f"{f}_mean"] = float(np.mean(vals))
                summary[f"{f}_median"] = float(np.median(vals))
                summary[f"{f}_p95"] = float(np.percentile(vals, 95))
        out.append(summary)
    return out
