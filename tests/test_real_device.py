"""Commands on a device without the simulator channel, as on real hardware: the stage is where
the last run left it, no world is re-seeded, no truth is told."""
import json

from clirun import nanopos
from emulated import emulator
from nanopos_cli.io.records import read_journal


def test_each_run_of_position_runs_starts_from_the_start(tmp_path):
    """Run 2 begins where run 1 ended (at the target) unless the host moves it back: it must,
    and then it positions again (pulses, not 0)."""
    with emulator(sim_channel=False) as (address, device):
        r = nanopos("position", "--target", "10um", "--runs", "2", "--workers", "1",
                    "--backend", address, "--json", "--out", tmp_path)
        assert device.force_N == 0.0
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    runs = read_journal(s["run_dir"])
    assert len(runs) == 2 and (runs["pulses"] > 0).all(), runs
    assert s["controllers"]["adaptive"].get("success_rate_10nm_held") is None   # no truth
    assert s["controllers"]["adaptive"]["success_rate_20nm"] == 1.0


def test_one_position_run_and_its_report(tmp_path):
    with emulator(sim_channel=False) as (address, device):
        r = nanopos("position", "--target", "10um", "--backend", address, "--json",
                    "--out", tmp_path)
        human = nanopos("position", "--target", "20um", "--backend", address,
                        "--out", tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    assert s.get("final_error_true_m") is None and abs(s["final_error_m"]) <= 20e-9
    assert human.returncode == 0 and "Traceback" not in human.stderr, human.stderr[-2000:]


def test_presliding_without_a_rig_is_one_line_and_a_confirmed_stop(tmp_path):
    with emulator(sim_channel=False) as (address, device):
        stops = []
        handle = device._stop
        device._stop = lambda wall: stops.append(wall) or handle(wall)
        r = nanopos("presliding", "--backend", address, "--out", tmp_path)
        assert device.force_N == 0.0
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("nanopos:")]
    assert r.returncode == 1 and len(lines) == 1 and "no load rig" in lines[0], r.stderr
    assert stops, "no stop was sent"


def test_a_move_to_the_start_that_does_not_rest_is_refused(tmp_path):
    """A jammed axis: the P move to the sweep's start times out; the host refuses to sweep
    from wherever the stage is."""
    from nanopos_cli.backends.emulator import Faults
    with emulator(sim_channel=False, faults=Faults(stuck=True)) as (address, device):
        r = nanopos("sweep", "--widths", "10ms", "--repeats", "1", "--workers", "1",
                    "--backend", address, "--out", tmp_path)
        assert device.force_N == 0.0 and device.executed["pulse"] == 0
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("nanopos:")]
    assert r.returncode == 1 and "did not come to rest" in lines[0], r.stderr[-2000:]
