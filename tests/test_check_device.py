"""`nanopos check-device` against the emulator: every check passes; against an emulator that
misreads docs/protocol.md one way, exactly the check of that part of the page fails, with its
section.  And the host itself refuses, in one line at exit 1, a device whose misreading would
give wrong results, instead of computing them."""
import json
from pathlib import Path

import pytest

from clirun import nanopos
from emulated import emulator, strip
from nanopos_cli.backends.emulator import MISREADINGS

MISREAD_CHECK = {"time-base": "time-base", "hold-off": "drive-state",
                 "track-reference": "track", "session-cache": "sessions", "limits": "limits",
                 "rest-window": "rest", "rest-tolerance": "rest", "idle-motion": "between"}


def _check(address, *extra):
    r = nanopos("check-device", "--backend", address, "--json", *extra)
    return r, json.loads(r.stdout)


def test_the_emulator_passes_every_check():
    with emulator() as (address, device):
        r, s = _check(address)
        assert device.force_N == 0.0
    assert r.returncode == 0 and s["passed"], s["failed"]
    assert [c["name"] for c in s["checks"] if c["skipped"]] == ["busy", "watchdog"]
    assert all(c["section"].startswith("docs/protocol.md#") for c in s["checks"])


def test_the_emulator_conforms_over_tcp():
    """Over TCP a segment can end between a reply's CR and its LF: the framing check reads the
    reply, not the LF left of the one before (it failed every time before)."""
    import signal
    import subprocess
    p = subprocess.Popen(["nanopos", "emulate", "--stage", "paper", "--tcp", "0"],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        address = p.stdout.readline().strip()
        assert address.startswith("socket://127.0.0.1:")
        r, s = _check(address)
    finally:
        p.send_signal(signal.SIGTERM)
        p.wait(10)
    assert r.returncode == 0 and s["passed"], s["failed"]


@pytest.mark.slow
def test_a_real_time_device_passes_the_checks_of_operations_that_take_time():
    with emulator(speed=1.0) as (address, device):
        r, s = _check(address)
    assert r.returncode == 0 and s["passed"] and s["skipped"] == [], s


def test_every_misreading_of_the_page_is_a_check_of_its_own():
    assert set(MISREAD_CHECK) == set(MISREADINGS)


@pytest.mark.parametrize("misread", sorted(MISREAD_CHECK))
def test_a_misreading_fails_exactly_its_check(misread):
    with emulator(misread=(misread,)) as (address, device):
        r, s = _check(address)
        assert device.force_N == 0.0               # the suite ends with the stage stopped
    assert r.returncode == 1 and not s["passed"]
    assert s["failed"] == [MISREAD_CHECK[misread]], s["checks"]
    failed = next(c for c in s["checks"] if not c["passed"])
    anchor = failed["section"].split("#")[1]
    page = open_page()
    assert anchor in {_anchor(h) for h in page.splitlines() if h.startswith("#")}, anchor


def open_page() -> str:
    return (Path(__file__).resolve().parent.parent / "docs" / "protocol.md").read_text(
        encoding="utf-8")


def _anchor(heading: str) -> str:
    return "-".join(heading.lstrip("#").strip().lower().split())


@pytest.mark.parametrize("misread,args,says", [
    ("time-base", ["position", "--target", "10um"], "not on its `now` clock"),
    ("session-cache", ["position", "--target", "10um"], "another session's reply"),
    ("hold-off", ["identify", "--positions", "2"], "keep a hold's drive on"),
    ("track-reference", ["track", "--stage", "paper"], "track reference differs"),
])
def test_the_host_refuses_a_device_that_would_give_wrong_results(misread, args, says,
                                                                  tmp_path):
    with emulator(misread=(misread,)) as (address, device):
        if misread == "session-cache":               # a session before this one
            nanopos("pulse", "--backend", address, "--out", tmp_path / "before")
        r = nanopos(*args, "--backend", address, "--json", "--out", tmp_path)
        assert device.force_N == 0.0
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("nanopos:")]
    assert r.returncode == 1 and r.stdout == "", r.stderr[-2000:]
    assert len(lines) == 1 and says in lines[0], lines


def test_dry_run_lists_the_checks_and_sends_nothing():
    r = nanopos("check-device", "--backend", "/dev/nonexistent-nanopos", "--dry-run",
                "--json")
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)["plan"]
    assert [c["name"] for c in plan["checks"]][:2] == ["identity", "framing"]
    assert plan["moves"]["span_m"] <= 20e-6


COMMANDS = [["pulse"], ["position", "--target", "10um"],
            ["position", "--target", "10um", "--runs", "2", "--workers", "1"],
            ["sweep", "--widths", "10ms,50ms", "--repeats", "2", "--workers", "1"],
            ["identify", "--positions", "2"], ["track", "--stage", "paper"]]


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    results = {}
    for args in COMMANDS:
        r = nanopos(*args, "--json", "--out", out)
        assert r.returncode == 0, r.stderr[-2000:]
        s = json.loads(r.stdout)
        s.pop("simulated", None)          # the world's truth: told in process only
        results[" ".join(args)] = strip(s)
    return results


@pytest.mark.slow
@pytest.mark.parametrize("misread", sorted(MISREAD_CHECK))
def test_a_misreading_device_never_gives_a_wrong_result_with_exit_0(misread, in_process,
                                                                    tmp_path):
    """Every host command on a device that reads the page one way wrong: the in-process
    result, or a refusal (exit 1, one line); and check-device fails it."""
    outcomes = {}
    with emulator(misread=(misread,)) as (address, device):
        for args in COMMANDS:
            r = nanopos(*args, "--backend", address, "--json", "--out", tmp_path)
            key = " ".join(args)
            if r.returncode == 0:
                assert strip(json.loads(r.stdout)) == in_process[key], f"{misread}: {key}"
                outcomes[key] = "same"
            else:
                said = [ln for ln in r.stderr.splitlines() if ln.startswith("nanopos:")]
                assert r.returncode == 1 and len(said) == 1, (key, r.stderr[-2000:])
                outcomes[key] = "refused"
            assert device.force_N == 0.0
        r, s = _check(address)
    assert r.returncode == 1 and not s["passed"]
    if misread != "session-cache":     # (after other sessions every reply can be stale)
        assert s["failed"] == [MISREAD_CHECK[misread]]
    if misread in ("time-base", "session-cache"):      # caught at open, every time after
        assert list(outcomes.values())[1:] == ["refused"] * (len(COMMANDS) - 1), outcomes


def test_the_emulator_accepts_an_operation_before_it_simulates_it():
    """The reply that accepts an operation goes out before any of it is simulated (a real
    device accepts at once); a refusal is decided on the arguments and limits alone."""
    from nanopos_cli.backends.emulator import Device
    from nanopos_cli.backends.protocol import Request, parse_reply
    from nanopos_cli.config.loading import load_profile
    device = Device(load_profile("paper").model, speed=1.0)

    def ask(rid, cmd, args, wall_s):
        frame = Request(rid, cmd, args).encode().rstrip(b"\n")
        return parse_reply(device.handle(frame, wall_s).rstrip(b"\r\n"))

    t0 = device.stage.now()
    rep = ask(1, "pulse", ("342.5", "0.05", "0.4", "4e-09", "5"), 0.0)
    assert rep.ok and rep.busy and rep.get("accepted") == "pulse"
    assert device.stage.now() == t0 and device.op.pending      # nothing simulated yet
    move = ("1.0", "1e6", "100", "0.2", "1e-8", "5", "200")      # to 1 m: beyond the travel
    beyond = ask(2, "pmove", move, 0.001)
    assert device.stage.now() > t0 + 0.05                      # the pulse has run now
    assert not beyond.ok and beyond.rejection == "BUSY"
    device.speed = float("inf")
    beyond = ask(3, "pmove", move, 1e6)
    assert beyond.rejection == "LIMIT" and device.executed["pmove"] == 0
    assert device.op.kind == "pulse"                           # a refusal leaves no trace
