"""Speed of the simulator: simulated seconds per wall second, and pulses per second.

Workload per model (integrated = the paper stage with pre-sliding, scatter and noise; macro =
paper-macro): a pulse train (widths 5 to 200 ms, alternating direction, each followed by rest
detection; its wall time the best of three passes on the same seed), twenty 10 um positioning
runs (P phase, pulses, the rest rule's watch; each with the result check's 60 s hold), and a
10-minute hold below F_s.  The positioning is reported
three ways: with the check hold (``realtime_factor_position``), without it (``_active``: the P
loop, pulses and watch, where the controller's own computing between operations counts too),
and inside the stage's operations (``_simulator``: the stage time over the wall time spent in
them).
"""

from __future__ import annotations

import math
import time

from nanopos_cli.backends.base import Settle
from nanopos_cli.backends.factory import open_stage
from nanopos_cli.config.experiments import PositionSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.procedures.position import plan_position, run_position

WIDTHS_S = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
POSITION_RUNS = 20      # fewer are too short to time (a run takes about a millisecond)
CHECK_HOLD_S = 60.0     # position's result check (PositionSpec.hold's default)
PULSE_PASSES = 3        # the pulse train's wall time: the best of this many passes


def _pulse_train(profile, repeats: int, seed: int):
    """The pulse train on a new stage: (the stage, pulses, simulated s, wall s)."""
    amp = 1.25 * profile.friction.static
    stage = open_stage(profile, "sim", seed)
    t0_sim, t0 = stage.now(), time.perf_counter()
    n = 0
    for r in range(repeats):
        for i, w in enumerate(WIDTHS_S):
            sign = 1.0 if (i + r) % 2 == 0 else -1.0
            stage.pulse(sign * amp, w, Settle(window_s=1.0, tol_m=4e-9, timeout_s=30.0))
            n += 1
    return stage, n, stage.now() - t0_sim, time.perf_counter() - t0


def _workload(profile_name: str, repeats: int, seed: int) -> dict:
    profile = load_profile(profile_name).model
    # the pulse train takes some 10 ms: its wall time is the best of PULSE_PASSES passes (the
    # same seed, so the same simulated time: a shared machine's pauses are not the simulator's)
    passes = [_pulse_train(profile, repeats, seed) for _ in range(PULSE_PASSES)]
    stage, n, pulse_sim, _ = passes[-1]
    pulse_wall = min(p[3] for p in passes)
    pos = _positioning(profile, stage)
    t2, s2 = time.perf_counter(), stage.now()
    stage.hold_force(0.5 * profile.friction.static, 600.0, record_dt_s=0.1)
    hold_wall, hold_sim = time.perf_counter() - t2, stage.now() - s2
    wall = pulse_wall + pos["wall_s"] + hold_wall
    sim = pulse_sim + pos["stage_s"] + hold_sim
    return {"simulated_s": sim, "wall_s": wall, "realtime_factor": sim / wall,
            "pulses": n, "pulses_per_second": n / pulse_wall,
            "realtime_factor_pulses": pulse_sim / pulse_wall,
            "realtime_factor_position": pos["stage_s"] / pos["wall_s"],
            "realtime_factor_position_active": pos["active_stage_s"] / pos["active_wall_s"],
            "realtime_factor_position_simulator": pos["active_stage_s"] / pos["in_stage_s"],
            "position_runs": POSITION_RUNS,
            "realtime_factor_hold": hold_sim / hold_wall}


class _Timed:
    """A stage whose operations (its methods) add their wall time to ``in_stage_s``: what
    the simulator costs, apart from the controller's own computing between them."""

    def __init__(self, stage):
        self._stage, self.in_stage_s = stage, 0.0

    def __getattr__(self, name):
        attr = getattr(self._stage, name)
        if not callable(attr):
            return attr

        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return attr(*a, **k)
            finally:
                self.in_stage_s += time.perf_counter() - t0
        return timed


def _positioning(profile, stage) -> dict:
    """POSITION_RUNS positioning runs of 10 um, alternating in direction, each followed by
    the result check's 60 s no-drive hold (as ``position`` does it, timed apart): the whole
    (``stage_s``, ``wall_s``), the runs without the check (``active_*``) and the wall time
    inside the stage's operations during them (``in_stage_s``)."""
    out = {"stage_s": 0.0, "wall_s": 0.0, "active_stage_s": 0.0, "active_wall_s": 0.0}
    timed = _Timed(stage)
    for j in range(POSITION_RUNS):
        step = 10e-6 if j % 2 == 0 else -10e-6
        spec = PositionSpec(target=stage.read_position(20) + step, start=0.0, hold=0.0)
        plan = plan_position(spec, profile)
        t1, s1 = time.perf_counter(), stage.now()
        run_position(plan, timed)
        t2, s2 = time.perf_counter(), stage.now()
        stage.hold_force(0.0, CHECK_HOLD_S, record_dt_s=1.0)
        t3, s3 = time.perf_counter(), stage.now()
        out["active_wall_s"] += t2 - t1
        out["active_stage_s"] += s2 - s1
        out["wall_s"] += t3 - t1
        out["stage_s"] += s3 - s1
    out["in_stage_s"] = timed.in_stage_s
    return out


def sweep_timing(seed: int = 0, workers: int | None = None) -> dict:
    """Wall time of a 50-width x 15-repeat sweep in both directions on the paper stage."""
    from nanopos_cli.config.experiments import SweepSpec
    from nanopos_cli.procedures.experiment import run_on
    from nanopos_cli.procedures.sweep import SWEEP
    profile = load_profile("paper").model
    spec = SweepSpec(seed=seed)
    plan = SWEEP.plan(spec, profile)
    t0 = time.perf_counter()
    run_on(SWEEP, plan, seed=seed, workers=workers)
    return {"sweep_pulses": plan["pulses"], "sweep_wall_s": time.perf_counter() - t0}


def warm_up() -> float:
    """Compile the simulator's kernels, or load them from numba's cache (backends/sim_compile.py),
    and run one positioning (its modules and the rest model).  Returns the seconds it took.
    The bench times the workload after it: the kernels' speed, with their start-up reported
    apart."""
    from nanopos_cli.backends.sim_compile import compile_all
    t0 = time.perf_counter()
    compile_all()
    profile = load_profile("paper").model
    stage = open_stage(profile, "sim", 0)
    # a target the workload's runs do not use, so no planning cache is warmed for them
    spec = PositionSpec(target=stage.read_position(20) + 3e-6, start=0.0, hold=0.0)
    run_position(plan_position(spec, profile), stage)
    return time.perf_counter() - t0


def run_bench(repeats: int = 5, seed: int = 0) -> dict:
    start_s = warm_up()
    integ = _workload("paper", repeats, seed)
    macro = _workload("paper-macro", repeats, seed)
    return {
        "realtime_factor_integrated": integ["realtime_factor"],
        "realtime_factor_macro": macro["realtime_factor"],
        "pulses_per_second_integrated": integ["pulses_per_second"],
        "pulses_per_second_macro": macro["pulses_per_second"],
        "integrated": integ, "macro": macro, "repeats": repeats,
        "kernel_start_s": start_s,
    }


def serial_timing(round_trips: int = 1000, seed: int = 0) -> dict:
    """The serial path's cost: protocol round trips per second over a pseudo-terminal (to an
    emulator served from a thread of this process), and the wall time of the same 10 um
    positioning run in process and over the wire."""
    import threading

    from nanopos_cli.backends.emulator import Device
    from nanopos_cli.backends.emulator_server import PtyEndpoint, serve
    from nanopos_cli.backends.link import Link, open_port
    from nanopos_cli.procedures.montecarlo import position_once
    profile = load_profile("paper").model
    device, endpoint, stop = Device(profile, seed), PtyEndpoint(), threading.Event()
    thread = threading.Thread(target=serve, args=(device, endpoint, stop), daemon=True)
    thread.start()
    try:
        link = Link(open_port(endpoint.address), endpoint.address)
        t0 = time.perf_counter()
        for _ in range(round_trips):
            link.transact("ping")
        rt = round_trips / (time.perf_counter() - t0)
        link.close()
        spec = PositionSpec(target=10e-6, seed=seed)
        local = position_once(spec, profile, seed)["wall_s"]
        wire_spec = spec.model_copy(update={"backend": endpoint.address})
        wire = position_once(wire_spec, profile, seed)
    finally:
        stop.set()
        thread.join(5)
        endpoint.close()
    return {"serial_round_trips_per_second": rt, "position_wall_s_sim": local,
            "position_wall_s_serial": wire["wall_s"],
            "serial_overhead_fraction": wire["wall_s"] / local - 1,
            "serial_position_round_trips": device.requests}


def campaign_timing(runs_per_point: int = 50, seed: int = 1000) -> dict:
    """Campaign throughput (positioning runs on the paper stage, 4 design points): runs per
    second in one process, in 2 local processes (started for the campaign: spawn, each imports
    numpy, scipy, nanopos), and on dask.distributed LocalClusters started beforehand (existing
    clusters, as --scheduler uses them).  The scheduler's overhead per run is measured on one
    Dask worker against one process (no imbalance, no second core): (wall difference / runs),
    against the mean wall time of a run.  Each figure is the best of 3 (a shared machine)."""
    import numpy as np
    from distributed import LocalCluster

    from nanopos_cli.config.campaign import CampaignSpec
    from nanopos_cli.procedures.campaign import plan_campaign, run_campaign
    camp = CampaignSpec.model_validate({
        "base": "position", "stage": "paper", "spec": {"target": "10 um"},
        "seeds": runs_per_point, "seed": seed,
        "design": {"factors": {"stage.scatter.macro": [0.1, 0.2],
                               "spec.adaptive.forgetting": [0.8, 0.9]}}})
    plan = plan_campaign(camp, load_profile("paper").model)
    out = {"campaign_runs": len(plan["runs"])}

    def measure(label, workers, scheduler=None, repeats=3):
        """The best of ``repeats`` (the machine is shared: the minimum is the cost)."""
        best = None
        for _ in range(repeats):
            rows, s = run_campaign(camp, plan, workers=workers, scheduler=scheduler)
            best = s["wall_s"] if best is None else min(best, s["wall_s"])
        out[f"campaign_runs_per_second_{label}"] = len(rows) / best
        return rows, best

    ref, wall_1 = measure("1_process", 1)
    run_wall = float(np.mean([r["wall_s"] for r in ref]))
    out["campaign_run_wall_s"] = run_wall
    measure("2_processes", 2)
    tables = []
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            measure(f"dask_{n}_workers_first", n, cluster.scheduler_address, 1)   # imports
            rows, wall = measure(f"dask_{n}_workers", n, cluster.scheduler_address)
            tables.append(rows)
            if n == 1:
                out["campaign_scheduler_overhead_per_run"] = \
                    (wall - wall_1) / len(rows) / run_wall
                out["dask_task_round_trip_s"] = _task_round_trip(cluster.scheduler_address)
                chunk = math.ceil(len(rows) / 4)
                out["campaign_task_overhead_per_run"] = \
                    out["dask_task_round_trip_s"] / chunk / run_wall
    strip = [[{k: v for k, v in r.items() if k != "wall_s"} for r in t] for t in [ref] + tables]
    out["campaign_same_results"] = all(t == strip[0] for t in strip)
    return out


def _task_round_trip(address: str, n: int = 50) -> float:
    """The mean wall time of submitting one trivial task and getting its result."""
    from distributed import Client
    with Client(address) as client:
        client.submit(abs, -1, pure=False).result()
        t0 = time.perf_counter()
        for i in range(n):
            client.submit(abs, -i, pure=False).result()
        return (time.perf_counter() - t0) / n
