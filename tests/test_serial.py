"""The serial path: the protocol's exact frames, a parser that never crashes nor acts on a
corrupted frame, and every experiment end to end over a pseudo-terminal against the emulator,
giving the in-process simulator's numbers for the same seed."""
import json
import math
import os
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clirun import nanopos
from emulated import emulator, strip
from nanopos_cli.backends.emulator import Device, Faults
from nanopos_cli.backends.protocol import Reply, Request, lrc, parse_reply, parse_request, reply
from nanopos_cli.config.loading import load_profile, packaged_experiments
from nanopos_cli.errors import ProtocolError


def _run(*args):
    r = nanopos(*args, "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


# ---- frames ---------------------------------------------------------------------------
def test_checksum_matches_zabers_published_vectors():
    assert lrc("1 0 foo 2") == "C9"
    assert lrc("01 0 OK IDLE -- 0") == "8D"
    assert lrc("1 3 9 OK IDLE -- 0") == "61"
    assert lrc("1 1 move abs 1000") == "70"


GOLDEN = [  # (request frame, reply frame), exactly as on the wire
    (b"/00 open 5e55:AA\n", b"@00 OK IDLE -- protocol=1 caps=track_ref,rest_means session=5e55:B7\r\n"),
    (b"/01 ping:D1\n", b"@01 OK IDLE --:2D\r\n"),
    (b"/02 limits -0.005 0.005 1000.0 24.0 0.001 2.0:B7\n", b"@02 OK IDLE --:2C\r\n"),
    (b"/03 frobnicate:60\n", b"@03 RJ IDLE -- BADCOMMAND:43\r\n"),
    (b"/04 ping:00\n", b"@-- RJ IDLE -- BADCRC:73\r\n"),
    (b"/05 pulse 2000.0 0.2 1.0 2e-09 60.0:82\n",
     b"@05 RJ IDLE -- LIMIT msg=pulse_amplitude_2000_N_is_beyond_the_force_limit_+-1000_N:FD"
     b"\r\n"),
    (b"/06 status:D6\n", b"@06 OK IDLE -- reason=none:93\r\n"),
    (b"/07 result:DA\n", b"@07 RJ IDLE -- NORESULT:89\r\n"),
    (b"/01 ping:D1\n", b"@01 OK IDLE --:2D\r\n"),        # a repeated id: the stored reply
]


def test_golden_frames_against_the_emulator():
    """Every request of the table gets exactly its reply, and the table is used up."""
    device = Device(load_profile("paper").model)
    for request, expected in GOLDEN:
        assert device.handle(request.rstrip(b"\n"), 0.0) == expected, request
    assert device.executed["pulse"] == 0          # the refused pulse did not run


def test_host_encoder_writes_the_golden_requests():
    assert Request(0, "open", ("5e55",)).encode() == GOLDEN[0][0]
    assert Request(1, "ping").encode() == GOLDEN[1][0]
    assert Request(5, "pulse", ("2000.0", "0.2", "1.0", "2e-09", "60.0")).encode() == \
        GOLDEN[5][0]
    r = parse_reply(GOLDEN[6][1].rstrip())
    assert (r.id, r.ok, r.busy, r.flags, r.get("reason")) == (6, True, False, (), "none")
    r = parse_reply(b"@12 OK BUSY WLFW x=1.5e-06:" + lrc("12 OK BUSY WLFW x=1.5e-06").encode())
    assert r.busy and r.flags == ("WL", "FW") and r.number("x") == 1.5e-06


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_parsers_never_crash(data):
    for parse in (parse_request, parse_reply):
        try:
            parse(data)
        except ProtocolError:
            pass


@settings(max_examples=200, deadline=None)
@given(rid=st.integers(0, 99), cmd=st.from_regex(r"[a-z]{1,8}", fullmatch=True),
       args=st.lists(st.floats(allow_nan=False, width=64).map(repr), max_size=6))
def test_request_round_trip(rid, cmd, args):
    req = Request(rid, cmd, tuple(args))
    assert parse_request(req.encode().rstrip(b"\n")) == req


@settings(max_examples=300, deadline=None)
@given(frame=st.sampled_from([g[0] for g in GOLDEN if b":00" not in g[0]]),
       pos=st.integers(1, 60), byte=st.integers(32, 126))
def test_a_corrupted_frame_is_never_acted_upon(frame, pos, byte):
    """One byte changed anywhere: the parser refuses it (the checksum sees any single change),
    and the device answers BADCRC/BADFRAME without executing anything."""
    line = frame.rstrip(b"\n")
    pos = pos % len(line)
    if line[pos] == byte:
        return
    bad = line[:pos] + bytes([byte]) + line[pos + 1:]
    with pytest.raises(ProtocolError):
        parse_request(bad)
    device = Device(load_profile("paper").model)
    out = device.handle(bad, 0.0)
    assert out.startswith(b"@-- RJ") and device.requests == 0


def test_reply_helper_writes_numbers_exactly():
    x = 1 / 3
    r = reply(7, True, False, (), x=x)
    assert parse_reply(r.encode().rstrip()).number("x") == x
    assert isinstance(r, Reply)


# ---- end to end over a pseudo-terminal ------------------------------------------------
E2E = [
    ("pulse", ["pulse"]),
    ("position", ["position", "--target", "10um"]),
    ("position runs", ["position", "--target", "10um", "--runs", "3", "--controller", "all",
                       "--workers", "1"]),
    ("sweep", ["sweep", "--widths", "10ms,50ms,200ms", "--repeats", "4", "--workers", "1"]),
    ("identify", ["identify", "--positions", "2"]),
    ("presliding", ["presliding"]),
    ("breakaway", ["breakaway", "--dwells", "0.5s,2s,5s", "--repeats", "2"]),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,args", E2E, ids=[e[0] for e in E2E])
def test_over_the_wire_equals_in_process(name, args, tmp_path):
    with emulator() as (address, device):
        wire = _run(*args, "--backend", address, "--out", tmp_path / "wire")
        assert device.force_N == 0.0                  # every run ends with the stage stopped
    local = _run(*args, "--out", tmp_path / "local")
    if name == "identify":
        # the simulated world's true friction is the stage's to tell: in process the stage is
        # the simulator; over the wire the host does not know the device's world
        assert "simulated" in local and "simulated" not in wire
        local.pop("simulated")
    assert strip(wire) == strip(local)


@pytest.mark.slow
def test_track_diagnose_and_position_closed_over_the_wire(tmp_path):
    """The diagnose loop over the pty: a motion record of the rippled stage, its diagnosis,
    and positioning with the augmented model beats the declared one."""
    spec = packaged_experiments() / "track-paper-ripple.yaml"
    with emulator("paper-ripple") as (address, device):
        rec = _run("track", "--spec", spec, "--backend", address, "--out", tmp_path)
    local = _run("track", "--spec", spec, "--out", tmp_path / "local")
    assert strip(rec) == strip(local)
    diag = _run("diagnose", "--data", rec["samples_file"], "--stage", "paper",
                "--out", tmp_path)
    assert [e["name"] for e in diag["effects"]][:1] == ["position_periodic"]
    rates = {}
    with emulator("paper-ripple") as (address, device):
        for label, extra in (("declared", []), ("augmented", ["--model",
                                                              diag["augmented_model"]])):
            s = _run("position", "--target", "10um", "--runs", "16", "--seed", "1000",
                     "--backend", address, *extra, "--out", tmp_path)
            a = s["controllers"]["adaptive"]
            rates[label] = (a["success_rate_10nm"], a["pulses_p95"])
    # the declared model gets there too (its pulses are escalated where they do not break
    # away), with more pulses
    assert rates["augmented"][0] == 1.0 and rates["augmented"][0] >= rates["declared"][0]
    assert rates["augmented"][1] <= rates["declared"][1]


@pytest.mark.parametrize("fault", ["drop", "corrupt", "delay"])
def test_lost_garbled_and_late_replies_change_nothing(fault, tmp_path):
    """Retries with the same id recover every lost or garbled reply, and the device executes
    each pulse exactly once: the result is the in-process one."""
    faults = {"drop": Faults(drop=0.2, seed=1), "corrupt": Faults(corrupt=0.2, seed=2),
              "delay": Faults(delay_s=0.02)}[fault]
    with emulator(faults=faults) as (address, device):
        # a lost reply costs the reply timeout: 200 ms here instead of 0.5 s (the tries of a
        # request still cover 2 s, so a busy machine's stalls are ridden out)
        wire = _run("position", "--target", "10um", "--backend",
                    address + "?reply_timeout=200ms", "--out", tmp_path / "wire")
        pulses_run = device.executed["pulse"]
    local = _run("position", "--target", "10um", "--out", tmp_path / "local")
    assert strip(wire) == strip(local)
    assert pulses_run == local["pulses"]


@pytest.mark.parametrize("fault", ["device_fault", "disconnect", "stuck"])
def test_unrecoverable_faults_end_in_a_clean_stop(fault, tmp_path):
    faults = {"device_fault": Faults(fault_after=3), "disconnect": Faults(disconnect_after=40),
              "stuck": Faults(stuck=True)}[fault]
    with emulator(faults=faults) as (address, device):
        r = nanopos("position", "--target", "10um", "--backend", address, "--json",
                    "--out", tmp_path)
        assert device.force_N == 0.0
        assert not device.busy(math.inf)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    if fault == "stuck":                  # the controller gives up in its own time: a result
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["stop_reason"] != "within_tolerance"
        return
    assert r.returncode == 1, r.stderr
    assert len(lines) == 1 and lines[0].startswith("nanopos: error:"), lines
    meta = json.loads(next(tmp_path.glob("*/metadata.json")).read_text())
    assert meta["status"] == "error"


def test_missing_port_is_one_line_and_nothing_written(tmp_path):
    r = nanopos("pulse", "--backend", "/dev/nonexistent-nanopos", "--out", tmp_path / "runs")
    assert r.returncode == 1
    assert "cannot open the serial port" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists()


def test_dry_run_prints_the_plan_and_touches_nothing(tmp_path):
    with emulator() as (address, device):
        r = nanopos("sweep", "--dry-run", "--json", "--backend", address, "--out",
                    tmp_path / "runs")
        assert device.requests == 0
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)["plan"]
    assert plan["pulses"] == 50 * 15 * 2 and len(plan["starts_m"]) == 5
    assert not (tmp_path / "runs").exists()


def test_ctrl_c_stops_the_stage_and_keeps_the_data(tmp_path):
    """SIGINT while a positioning run waits on the emulator (5 stage-s per wall-s): the stage
    is stopped (the emulator applies no force, its operation was cut: NI), exit 130, the run
    directory keeps the journal so far and says interrupted."""
    import signal
    import subprocess
    import time

    from clirun import NANOPOS
    with emulator(speed=5.0) as (address, device):
        # the window rule: each pulse is one long operation (pulse and rest), so the signal
        # lands inside an operation (the predict rule's are 0.1 s holds)
        p = subprocess.Popen([NANOPOS, "position", "--target", "1mm", "--rest", "window",
                              "--backend", address, "--out", str(tmp_path)],
                             stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        deadline = time.monotonic() + 30
        while device.executed["pmove"] + device.executed["pulse"] < 2 and \
                time.monotonic() < deadline:
            time.sleep(0.05)                      # the P move is done, a pulse is running
        time.sleep(0.3)
        p.send_signal(signal.SIGINT)
        _out, err = p.communicate(timeout=30)
        assert device.force_N == 0.0 and not device.busy(time.monotonic())
        assert "NI" in device.flags
    assert p.returncode == 130, err
    assert "interrupted" in err
    run = next(tmp_path.glob("*-position-*"))
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["status"] == "interrupted" and meta["rows"] > 0
    assert (run / "samples.csv").stat().st_size > 0


def test_device_watchdog_stops_a_silent_host():
    """A host that starts an operation and goes silent: after the watchdog time the device
    stops the drive by itself and latches FW."""
    import time

    import serial

    from nanopos_cli.backends.protocol import Request
    with emulator(speed=1.0) as (address, device):
        port = serial.serial_for_url(address, timeout=0.5)
        for i, (cmd, args) in enumerate((("open", ("w4tch",)), ("watchdog", ("0.3",)),
                                         ("pulse", ("342.5", "0.2", "20.0", "2e-09", "60.0")))):
            port.write(Request(i, cmd, args).encode())
            assert parse_reply(port.read_until(b"\r\n").rstrip()).ok
        # silence: no polls, no heartbeat. The pulse asks for 20 s at rest, so it runs for
        # 20 s at least; only the watchdog can end it within the wait (on a loaded machine the
        # 0.3 s may pass before this thread looks, so its being busy is not asserted here)
        deadline = time.monotonic() + 10.0
        while device.busy(time.monotonic()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not device.busy(time.monotonic())
        assert device.op.result.reason == "aborted" and "FW" in device.flags
        assert device.op.duration_s < 20.0
        assert device.force_N == 0.0
        port.write(Request(3, "status").encode())
        r = parse_reply(port.read_until(b"\r\n").rstrip())
        assert "FW" in r.flags and r.get("reason") == "aborted"
        port.close()


@pytest.mark.parametrize("mode", ["pty", "tcp"])
def test_emulate_console_script(mode, tmp_path):
    """`nanopos emulate` from an empty folder: the address on the first line, a run against
    it, and a clean exit on SIGTERM."""
    import signal
    import subprocess

    from clirun import NANOPOS
    args = [NANOPOS, "emulate", "--stage", "paper-macro"] + (["--tcp", "0"] if mode == "tcp"
                                                              else [])
    emu = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           cwd=tmp_path)
    try:
        address = emu.stdout.readline().strip()
        assert address.startswith("socket://127.0.0.1:" if mode == "tcp" else "/dev/")
        wire = _run("pulse", "--stage", "paper-macro", "--backend", address,
                    "--out", tmp_path / "runs")
        assert wire["displacement_m"] == pytest.approx(wire["eq3_m"], rel=5e-3)
    finally:
        emu.send_signal(signal.SIGTERM)
        emu.wait(10)
    assert emu.returncode == 0, emu.stderr.read()


def test_an_operation_that_overruns_its_deadline_is_stopped():
    """A device slower than the operation's bound allows: the host stops it and says so."""
    from nanopos_cli.backends.base import Settle
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.errors import BackendError
    with emulator(speed=0.01) as (address, device):   # 100 wall seconds per stage second
        stage = open_stage(load_profile("paper").model, address, 0)
        with pytest.raises(BackendError, match=r"pulse did not end within 5 s; stage stopped"):
            stage.pulse(342.5, 0.01, Settle(0.1, 1e-9, 0.1))
        assert device.force_N == 0.0 and "NI" in device.flags
        stage.link.close()


@pytest.mark.slow
def test_commission_over_the_wire(tmp_path):
    """nanopos commission over the pty: the same friction as in process (the emulated world is
    the simulated one), a profile written, the stage stopped at the end."""
    with emulator("emps-like") as (address, device):
        wire = _run("commission", "--draft", "emps-like", "--backend", address,
                    "--check-runs", "2", "--out", tmp_path / "wire")
        assert device.force_N == 0.0
    local = _run("commission", "--draft", "emps-like", "--stage", "emps-like",
                 "--check-runs", "2", "--out", tmp_path / "local")
    for k in ("friction.static", "friction.coulomb", "friction.viscous"):
        assert wire["params"][k] == pytest.approx(local["params"][k], rel=1e-5), k
    assert load_profile(wire["profile_file"]).model.pulse_model is not None
    assert wire["check"]["commissioned"]["success_rate_2step"] == 1.0


def test_damped_and_braked_p_moves_over_the_wire_equal_in_process():
    """pmove's optional damping and braking-curve arguments (issue 15) reach the device: the
    same approach, the same samples, over the pty and in process."""
    import numpy as np

    from nanopos_cli.backends.base import Brake, Settle
    from nanopos_cli.backends.factory import open_stage
    from nanopos_cli.config.derived import p_damping
    prof = load_profile("paper").model
    args = (1e-3, 1.03e8, 600.0, Settle(0.5, 10e-9, 30.0), 60.0, 200.0)
    kinds = {"damped": {"damping_Ns_per_m": p_damping(prof, 1.03e8)},
             "braked": {"brake": Brake(8e-4, 3.6e7, 1e-6)}}
    wire = {}
    with emulator() as (address, device):
        stage = open_stage(prof, address, 0)
        for kind, kw in kinds.items():
            stage.settle(Settle(0.5, 10e-9, 30.0))
            wire[kind] = stage.p_move(*args, **kw)
            stage.p_move(0.0, *args[1:])       # back to the start for the next one
        stage.link.close()
    local = open_stage(prof, "sim", 0)
    plain = open_stage(prof, "sim", 0).p_move(*args)
    for kind, kw in kinds.items():
        local.settle(Settle(0.5, 10e-9, 30.0))
        here = local.p_move(*args, **kw)
        local.p_move(0.0, *args[1:])
        assert np.allclose(wire[kind].samples["position_m"], here.samples["position_m"],
                           rtol=0, atol=1e-12), kind
        assert wire[kind].end_position_m == pytest.approx(here.end_position_m, abs=1e-12)
        assert np.max(here.samples["position_m"]) < np.max(plain.samples["position_m"]) - 20e-6
    # the braked move stops short of the target, by about its standoff
    assert 0.5e-6 < 1e-3 - wire["braked"].end_position_m < 1.2e-6


def test_the_reply_timeout_is_read_from_the_address():
    from nanopos_cli.backends.link import QUERY_TIMEOUT_S, split_address
    from nanopos_cli.errors import SpecError
    assert split_address("/dev/ttyUSB0") == ("/dev/ttyUSB0", QUERY_TIMEOUT_S)
    assert split_address("/dev/pts/3?reply_timeout=200ms") == ("/dev/pts/3", 0.2)
    # pyserial's own options stay in the address
    assert split_address("spy:///dev/pts/3?file=t.txt&reply_timeout=1 s") == (
        "spy:///dev/pts/3?file=t.txt", 1.0)
    for bad in ("/dev/x?reply_timeout=5mm", "/dev/x?reply_timeout=0s",
                "/dev/x?reply_timeout=1min"):
        with pytest.raises(SpecError, match="reply_timeout"):
            split_address(bad)


def test_a_second_run_on_the_same_network_device_is_refused():
    """Two runs would drive one device at a socket:// address: the second is refused in one
    line while the first holds it, and goes once it is let go."""
    from nanopos_cli.backends.emulator_server import serve_tcp
    from nanopos_cli.backends.link import open_link
    from nanopos_cli.errors import BackendError
    ports, stop = [], threading.Event()
    device = Device(load_profile("paper").model)
    thread = threading.Thread(target=serve_tcp, args=(device, 0, stop, ports.append),
                              daemon=True)
    thread.start()
    try:
        while not ports:
            time.sleep(0.01)
        url = f"socket://127.0.0.1:{ports[0]}"
        first = open_link(url)
        with pytest.raises(BackendError, match=r"another nanopos run drives this device "
                                               rf"\(pid {os.getpid()}\)"):
            open_link(url + "?reply_timeout=200ms")
        first.close()
        open_link(url).close()
    finally:
        stop.set()
        thread.join(5)
