"""Bad input never moves the stage and never loses data: each case of the catalogue is one
error line naming the problem and its place, its exit code (2 input, 1 the stage or its
line), nothing written, and nothing asked of the stage (an emulator that counts requests)."""
import os
import threading

import numpy as np
import pandas as pd
import pytest

from clirun import nanopos
from nanopos_cli.backends.emulator import Device
from nanopos_cli.backends.emulator_server import PtyEndpoint, serve
from nanopos_cli.config.loading import load_profile, packaged_experiments


@pytest.fixture(scope="module")
def device():
    dev = Device(load_profile("paper").model)
    endpoint, stop = PtyEndpoint(), threading.Event()
    thread = threading.Thread(target=serve, args=(dev, endpoint, stop), daemon=True)
    thread.start()
    dev.address = endpoint.address
    yield dev
    stop.set()
    thread.join(5)
    endpoint.close()


def _spec(tmp, text, name="spec.yaml"):
    p = tmp / name
    p.write_text(text)
    return p


def _log(tmp, name="log.csv", n=50, edit=None, suffix=None):
    t = np.arange(n) * 1e-3
    df = pd.DataFrame({"time_s": t, "position_m": 1e-3 * np.sin(t * 20),
                       "force_N": 5 * np.cos(t * 20)})
    if edit:
        df = edit(df)
    p = tmp / name
    df.to_csv(p, index=False)
    return p


def _profile(tmp, edit):
    text = (packaged_experiments() / "stages" / "paper.yaml").read_text()
    p = tmp / "stage.yaml"
    p.write_text(edit(text))
    return p


def _set(df, col, row, value):
    df = df.astype({col: object})
    df.loc[row, col] = value
    return df


STAGE = "STAGE"   # stands for --backend <the emulator>
CASES = {
    "malformed YAML": (lambda t: ["position", "--spec", _spec(t, "kind: position\ntarget: [1, 2\n"),
                                  STAGE], "malformed YAML", 2),
    "unknown key": (lambda t: ["position", "--spec", _spec(t, "kind: position\ntargte: 10 um\n"),
                               STAGE], "targte: unknown key", 2),
    "unknown nested key": (lambda t: ["position", "--spec", _spec(
        t, "kind: position\nadaptive:\n  forgeting: 0.8\n"), STAGE],
        "adaptive.forgeting: unknown key", 2),
    "wrong unit": (lambda t: ["position", "--spec", _spec(t, "kind: position\ntarget: 10 ms\n"),
                              STAGE], "spec.yaml:2: target", 2),
    "unknown unit": (lambda t: ["pulse", "--width", "3 fortnights", STAGE], "--width", 2),
    "unit missing (SI metres)": (lambda t: ["position", "--target", "10", STAGE],
                                 "outside the travel", 2),
    "wrong unit on the command line": (lambda t: ["position", "--target", "10 ms", STAGE],
                                       "--target", 2),
    "out of range": (lambda t: ["position", "--spec", _spec(t, "kind: position\ntolerance: -5 nm\n"),
                                STAGE], "tolerance", 2),
    "not a number (nan)": (lambda t: ["position", "--spec", _spec(t, "kind: position\ntarget: .nan\n"),
                                      STAGE], "target", 2),
    "infinite": (lambda t: ["pulse", "--spec", _spec(t, "kind: pulse\nwidth: .inf\n"), STAGE],
                 "width", 2),
    "tolerance below what the readings resolve": (
        lambda t: ["position", "--tolerance", "1nm", STAGE],
        "below what the mean of 50 readings resolves", 2),
    "tolerance below the model's floor": (
        lambda t: ["position", "--tolerance", "2nm", STAGE],
        "below the floor the model predicts for this stage, 2.2 nm", 2),
    "amplitude below static friction": (lambda t: ["sweep", "--amplitude", "200N", STAGE],
                                        "does not exceed static friction", 2),
    "sweep with no widths": (lambda t: ["sweep", "--spec", _spec(
        t, "kind: sweep\nwidths:\n  values: []\n"), STAGE], "empty list of widths", 2),
    "sweep range holding no widths": (lambda t: ["sweep", "--widths", "10ms:5ms:5", STAGE],
                                      "holds no widths", 2),
    "force beyond the limit": (lambda t: ["pulse", "--amplitude", "2kN", STAGE], "force limit", 2),
    "width beyond the limit": (lambda t: ["sweep", "--widths", "1ms:5s:10", STAGE], "outside", 2),
    "unknown stage profile": (lambda t: ["pulse", "--stage", "nosuch", STAGE],
                              "no shipped stage profile named 'nosuch'", 2),
    "broken stage profile": (lambda t: ["pulse", "--stage", _profile(
        t, lambda s: s.replace("coulomb: 152 N", "coulomb: 300 N")), STAGE],
        "coulomb friction exceeds static", 2),
    "stage profile with bad YAML": (lambda t: ["pulse", "--stage", _profile(
        t, lambda s: s + "\n  : : [\n"), STAGE], "stage.yaml", 2),
    "spec of another kind": (lambda t: ["position", "--spec", _spec(t, "kind: sweep\n"), STAGE],
                             "this is a 'sweep' spec", 2),
    "runs below one": (lambda t: ["position", "--runs", "0", STAGE], "--runs", 2),
    "unknown controller": (lambda t: ["position", "--controller", "best", STAGE],
                           "--controller", 2),
    "missing data file": (lambda t: ["identify", "--data", t / "missing.csv"], "no such file", 2),
    "empty data file": (lambda t: ["identify", "--data", _spec(t, "", "empty.csv")],
                        "empty file", 2),
    "empty spec file": (lambda t: ["position", "--spec", _spec(t, "", "empty.yaml")],
                        "empty file", 2),
    "spec of comments only": (lambda t: ["sweep", "--spec", _spec(t, "# nothing\n",
                                                                  "empty.yaml")],
                              "empty file", 2),
    "directory instead of a file": (lambda t: ["identify", "--data", t], "a directory", 2),
    "unreadable bytes": (lambda t: ["diagnose", "--data", _bytes(t, "junk.csv", bytes(range(256)) * 4)],
                         "junk.csv", 2),
    "wrong columns": (lambda t: ["identify", "--data", _log(t, edit=lambda d: d.rename(
        columns={"force_N": "thrust"}))], "unknown column 'thrust'", 2),
    "duplicated column": (lambda t: ["identify", "--data", _dup(t)],
                          "'force_N' appears more than once", 2),
    "NaN in a numeric column": (lambda t: ["identify", "--data", _log(
        t, edit=lambda d: _set(d, "force_N", 7, np.nan))], "NaN or infinite", 2),
    "text in a numeric column": (lambda t: ["identify", "--data", _log(
        t, edit=lambda d: _set(d, "position_m", 4, "abc"))], "row 5: 'abc' is not a number", 2),
    "infinite value": (lambda t: ["diagnose", "--data", _log(
        t, edit=lambda d: _set(d, "force_N", 3, np.inf))], "NaN or infinite", 2),
    "time runs backwards": (lambda t: ["identify", "--data", _log(
        t, edit=lambda d: _set(d, "time_s", 10, 0.0))], "'time_s' runs backwards", 2),
    "time repeats": (lambda t: ["identify", "--data", _log(
        t, edit=lambda d: _set(d, "time_s", 10, d["time_s"][9]))], "'time_s' repeats", 2),
    "record too short": (lambda t: ["identify", "--data", _log(t, n=5)], "too few rows", 2),
    "Parquet file that is CSV": (lambda t: ["identify", "--data", _log(t, "log.parquet")],
                                 "cannot read as Parquet", 2),
    "diagnose of a steady-state log": (lambda t: ["diagnose", "--data", _log(
        t, edit=lambda d: d.rename(columns={"position_m": "voltage_V", "force_N": "current_A"}))],
        "diagnose reads motion logs", 2),
    "output directory not writable": (lambda t: ["pulse", "--out", _spec(t, "x", "afile") / "runs",
                                                 STAGE], "cannot create the run directory", 2),
    "resume of no run": (lambda t: ["sweep", "--resume", t / "nothing"], "not a run directory", 2),
    "serial port that does not exist": (lambda t: ["pulse", "--backend", "/dev/nonexistent-np"],
                                        "cannot open the serial port", 1),
    "unknown backend": (lambda t: ["pulse", "--backend", "usb"], "backend 'usb'", 2),
}


def _bytes(tmp, name, data):
    p = tmp / name
    p.write_bytes(data)
    return p


def _dup(tmp):
    p = tmp / "dup.csv"
    p.write_text("time_s,position_m,force_N,force_N\n" +
                 "".join(f"{i * 1e-3},0.0,1.0,2.0\n" for i in range(30)))
    return p


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input(case, device, tmp_path):
    build, message, code = CASES[case]
    args = [a for a in build(tmp_path)]
    out = tmp_path / "runs"
    if STAGE in args:
        args[args.index(STAGE):args.index(STAGE) + 1] = ["--backend", device.address]
    if "--out" not in args:
        args += ["--out", out]
    before = device.requests
    r = nanopos(*args)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == code, r.stderr
    assert len(lines) == 1 and lines[0].startswith("nanopos: error:"), lines
    assert message in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()                                  # nothing written
    assert device.requests == before                         # nothing asked of the stage
    assert sum(device.executed.values()) == 0                # nothing moved


def test_the_catalogue_covers_enough():
    assert len(CASES) >= 30


def test_busy_port_and_garbage_device(tmp_path):
    """A port another program holds (exclusive lock), and a device that answers garbage:
    one line each, exit 1, nothing written."""
    import serial
    endpoint = PtyEndpoint()
    holder = serial.serial_for_url(endpoint.address, exclusive=True)
    try:
        r = nanopos("pulse", "--backend", endpoint.address, "--out", tmp_path / "runs")
        assert r.returncode == 1 and "cannot open the serial port" in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    finally:
        holder.close()
    stop = threading.Event()

    def garbage():
        while not stop.is_set():
            try:
                if os.read(endpoint.master, 4096):
                    os.write(endpoint.master, b"@@ garbage\xff\r\nOK\r\n")
            except OSError:
                return
    thread = threading.Thread(target=garbage, daemon=True)
    thread.start()
    try:
        r = nanopos("pulse", "--backend", endpoint.address, "--out", tmp_path / "runs")
        assert r.returncode == 1 and "no valid reply" in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "runs").exists()
    finally:
        stop.set()
        endpoint.close()


def test_too_few_breakaway_trials_for_the_fit_are_refused_before_anything_moves(tmp_path):
    r = nanopos("breakaway", "--dwells", "0.5s,2s", "--repeats", "1", "--out", tmp_path)
    assert r.returncode == 2 and "the dwell fit needs at least 14" in r.stderr, r.stderr
    assert not any(tmp_path.iterdir())
