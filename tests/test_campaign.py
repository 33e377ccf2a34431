"""Campaigns: the same table in one process, in local processes and on a dask.distributed
LocalCluster (a lost worker's chunk run again), resumed like every run, from the console."""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml

from clirun import NANOPOS, nanopos
from nanopos_cli.config.campaign import CampaignSpec
from nanopos_cli.config.loading import load_profile
from nanopos_cli.procedures.campaign import chunk_task, plan_campaign, run_campaign

pytestmark = pytest.mark.slow
SPEC = {"kind": "campaign", "base": "position", "stage": "paper",
        "spec": {"target": "10 um"}, "seeds": 3, "seed": 1000, "chunk": 2,
        "design": {"factors": {"stage.sensor.noise_rms": ["1 nm", "6 nm"],
                               "spec.controller": ["adaptive", "fixed-pulse"]}}}


def _plan(spec=SPEC):
    camp = CampaignSpec.model_validate(spec)
    return camp, plan_campaign(camp, load_profile("paper").model)


def _table(rows):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def crash_once(marker, job, tick=None):
    """A chunk task that kills its own worker process the first time any chunk runs."""
    marker = Path(marker)
    if not marker.exists():
        marker.write_text("crashed")
        os._exit(1)
    return chunk_task(job, tick)


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c:
        yield c


def test_same_results_in_process_local_processes_and_dask(cluster):
    camp, plan = _plan()
    one, s1 = run_campaign(camp, plan, workers=1)
    two, s2 = run_campaign(camp, plan, workers=2)
    dask, s3 = run_campaign(camp, plan, scheduler=cluster.scheduler_address)
    assert len(one) == 12 and s1["runs"] == 12
    assert _table(one) == _table(two) == _table(dask)
    assert s1["points"] == s2["points"] == s3["points"]
    assert s3["executor"] == cluster.scheduler_address and s1["executor"] == "local"
    # the question the design asks has its answer in the table: adaptive beats fixed b (whose
    # 30 pulses, fired as soon as the predict rule allows, can end within 10 nm while the
    # contact still springs back: the result that stays is the one to compare)
    by = {(p["stage.sensor.noise_rms"], p["spec.controller"]): p for p in s1["points"]}
    assert by[(6e-9, "adaptive")]["success_10nm_held_mean"] > by[(6e-9, "fixed-pulse")][
        "success_10nm_held_mean"]


def test_a_lost_workers_chunk_is_run_again(cluster, tmp_path):
    from functools import partial
    camp, plan = _plan()
    ref, _ = run_campaign(camp, plan, workers=1)
    rows, _ = run_campaign(camp, plan, scheduler=cluster.scheduler_address,
                           task=partial(crash_once, str(tmp_path / "marker")))
    assert (tmp_path / "marker").read_text() == "crashed"      # a worker did die
    assert _table(rows) == _table(ref)


def test_campaign_cli_json_resume_and_plot(tmp_path):
    spec = tmp_path / "camp.yaml"
    spec.write_text(yaml.safe_dump({**SPEC, "seeds": 6, "chunk": 1}))
    full = nanopos("campaign", spec, "--json", "--out", tmp_path / "full", "--workers", "1",
                   "--plot")
    assert full.returncode == 0, full.stderr[-2000:]
    s = json.loads(full.stdout)
    for key in ("points", "runs", "results_file", "wall_s", "runs_per_second", "executor",
                "run_dir"):
        assert key in s
    assert s["runs"] == 24 and len(s["points"]) == 4 and Path(s["plots"][0]).is_file()
    import pandas as pd
    table = pd.read_parquet(s["results_file"])
    assert len(table) == 24
    assert {"point", "seed", "stage.sensor.noise_rms", "spec.controller", "success_10nm",
            "pulses", "settle_time_s"} <= set(table.columns)
    # killed after some runs, then resumed: the same table
    (tmp_path / "k").mkdir()
    p = subprocess.Popen([NANOPOS, "campaign", str(spec), "--out", str(tmp_path / "k"),
                          "--workers", "1"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    run = None
    while time.monotonic() < deadline and p.poll() is None:
        found = list((tmp_path / "k").glob("*-campaign-*"))
        run = found[0] if found else None
        if run and (run / "samples.csv").exists() and \
                (run / "samples.csv").read_bytes().count(b"\n") > 8:
            p.send_signal(signal.SIGKILL)
            break
        time.sleep(0.01)
    p.wait(30)
    r = nanopos("campaign", spec, "--resume", run, "--json", "--workers", "1")
    assert r.returncode == 0, r.stderr[-2000:]
    resumed = json.loads(r.stdout)
    assert resumed["runs"] == 24 and resumed["new_runs"] < 24
    assert resumed["points"] == s["points"]
    a = pd.read_parquet(resumed["results_file"]).drop(columns="wall_s")
    b = table.drop(columns="wall_s")
    assert a.equals(b)


def test_a_bad_factor_is_refused_before_anything_runs(tmp_path):
    spec = tmp_path / "bad.yaml"
    bad = {**SPEC, "design": {"factors": {"stage.sensor.noise_rms": ["1 parsec"]}}}
    spec.write_text(yaml.safe_dump(bad))
    r = nanopos("campaign", spec, "--out", tmp_path / "runs")
    assert r.returncode == 2 and "noise_rms" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "runs").exists()
