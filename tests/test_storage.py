"""A disk that fills up, or a run folder that goes away, in the middle of a run: one line on
stderr, exit 1, the stage stopped, and the journal intact up to the failure (its rows the same
as the same run's on a disk with room)."""
import csv
import json
import math
import resource
import shutil

import pytest

from clirun import console, nanopos
from emulated import emulator
from nanopos_cli.errors import StorageError
from nanopos_cli.io.records import RunWriter, read_journal

SWEEP = ("sweep", "--widths", "5ms:50ms:10", "--repeats", "5")
LIMIT_BYTES = 4000          # a file may not grow past this: the journal fills it at ~34 rows


def _small_disk():
    # writes past the limit fail with EFBIG (Python ignores SIGXFSZ), as on a full disk
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT_BYTES, LIMIT_BYTES))


def test_disk_full_mid_run_stops_the_stage_and_keeps_the_journal(tmp_path):
    with emulator() as (address, device):
        r = console(*SWEEP, "--backend", address, "--out", tmp_path / "full",
                    preexec_fn=_small_disk)
        assert device.force_N == 0.0 and not device.busy(math.inf)
        pulses_run = device.executed["pulse"]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and "━" not in ln]
    assert r.returncode == 1, r.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("nanopos: error:"), lines
    assert "samples.csv: cannot write the journal" in lines[0]
    run = next((tmp_path / "full").iterdir())
    meta = json.loads((run / "metadata.json").read_text())
    journal = read_journal(run)
    assert meta["status"] == "error" and meta["rows"] == len(journal) > 10
    assert (run / "samples.csv").read_bytes().endswith(b"\n")      # cut at a whole row
    # every pulse the device made is in the journal but the one whose row found no room
    assert pulses_run == len(journal) + 1

    room = nanopos(*SWEEP, "--workers", "1", "--out", tmp_path / "room", "--json")
    assert room.returncode == 0, room.stderr[-2000:]
    full_run = read_journal(json.loads(room.stdout)["run_dir"])
    assert journal.equals(full_run.iloc[:len(journal)])


def test_a_run_folder_removed_mid_run_is_one_error_naming_the_file(tmp_path):
    rw = RunWriter(tmp_path / "runs", "sweep", spec_text=None, resolved={}, identity={},
                   seed=0)
    rw.append({"width_s": [0.01, 0.02], "displacement_m": [1e-9, 4e-9]})
    shutil.rmtree(rw.dir)
    with pytest.raises(StorageError, match=r"cannot write the run's record: .*the journal "
                                           r"keeps the 2 rows measured"):
        rw.finish({"rows": 2})


def test_the_record_of_a_failed_write_is_kept_as_far_as_the_disk_lets_it(tmp_path):
    rw = RunWriter(tmp_path / "runs", "sweep", spec_text=None, resolved={}, identity={},
                   seed=0)
    rw.append({"width_s": [0.01], "displacement_m": [1e-9]})

    class Full:                              # the journal's file, on a disk now full
        closed = False

        def __init__(self, f):
            self.f = f

        def write(self, text):
            raise OSError(28, "No space left on device")

        def flush(self):
            pass

        def fileno(self):
            return self.f.fileno()

        def tell(self):
            return self.f.tell()

        def close(self):
            self.f.close()
            self.closed = True

    rw._journal = Full(rw._journal)
    rw._csv = csv.writer(rw._journal)
    with pytest.raises(StorageError, match="No space left on device; it keeps the 1 rows"):
        with rw:
            rw.append({"width_s": [0.02], "displacement_m": [4e-9]})
    meta = json.loads((rw.dir / "metadata.json").read_text())
    assert meta["status"] == "error" and meta["rows"] == 1
    assert len(read_journal(rw.dir)) == 1
