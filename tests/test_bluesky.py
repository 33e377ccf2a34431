"""The Bluesky device with a real RunEngine: scans on the simulated stage and over the emulator,
and an abort during a move that stops the stage."""
import threading
import time

import pytest

bluesky = pytest.importorskip("bluesky", reason="the bluesky extra: pip install '.[bluesky]'")

import bluesky.plans as bp  # noqa: E402
from bluesky import RunEngine  # noqa: E402

from emulated import emulator  # noqa: E402
from nanopos_cli.bluesky import NanoposStage  # noqa: E402

STEP_M = 10e-9               # the paper stage's sensor step


def _scan(stage):
    docs = []
    RE = RunEngine({})
    RE(bp.scan([stage], stage, 0.0, 40e-6, 5), lambda name, doc: docs.append((name, doc)))
    return docs


def _events(docs):
    return [d for n, d in docs if n == "event"]


@pytest.mark.parametrize("where", ["sim", "emulator"])
def test_a_five_point_scan_reads_each_setpoint_within_a_sensor_step(where):
    if where == "sim":
        stage = NanoposStage("stage")
        docs = _scan(stage)
        stage.close()
    else:
        with emulator() as (address, device):
            stage = NanoposStage("stage", backend=address)
            docs = _scan(stage)
            stage.close()
            assert device.force_N == 0.0
    names = [n for n, _ in docs]
    assert names[0] == "start" and names[-1] == "stop" and "descriptor" in names
    events = _events(docs)
    assert len(events) == 5
    for k, ev in enumerate(events):
        setpoint = k * 10e-6
        assert abs(ev["data"]["stage"] - setpoint) <= STEP_M * (1 + 1e-9), ev["data"]
        assert abs(ev["data"]["stage_true"] - setpoint) <= 2 * STEP_M, ev["data"]
    descriptor = next(d for n, d in docs if n == "descriptor")
    assert descriptor["data_keys"]["stage"]["units"] == "m"
    assert dict(docs)["stop"]["exit_status"] == "success"


def test_a_move_that_misses_its_tolerance_fails_its_status():
    stage = NanoposStage("stage", tolerance=1e-8, controller="p")
    status = stage.set(1e-3)
    with pytest.raises(Exception, match="stopped"):
        status.wait(120)
    stage.close()


def test_abort_during_a_move_stops_the_stage():
    """RE.abort() from another thread while a 1 mm move runs over a real-time emulator: the
    move is cut, the RunEngine ends aborted, the emulator confirms zero force."""
    with emulator(speed=1.0) as (address, device):
        stage = NanoposStage("stage", backend=address)
        RE = RunEngine({})
        docs = []
        threading.Timer(0.6, RE.request_pause).start()
        from bluesky.utils import RunEngineInterrupted
        with pytest.raises(RunEngineInterrupted):     # paused mid-move, as Ctrl-C does
            RE(bp.list_scan([stage], stage, [1e-3]), lambda name, doc: docs.append((name, doc)))
        assert RE.state == "paused"
        t0 = time.monotonic()
        RE.abort("a test")
        took = time.monotonic() - t0
        assert device.force_N == 0.0 and not device.busy(time.monotonic() + 1e9)
        assert took < 10, took
        assert abs(stage.read()["stage"]["value"] - 1e-3) > 1e-6     # cut short of 1 mm
        stage.close()
    assert dict(docs)["stop"]["exit_status"] == "abort"
