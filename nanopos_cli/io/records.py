"""Run records: the only module that knows file formats.

A run directory (default data/runs/<UTC>-<command>-<hash>/) holds
  spec.yaml            the spec verbatim (as read; absent when the command ran its defaults)
  spec.resolved.json   the resolved spec and stage profile in SI units
  metadata.json        package version, UTC times, backend identity, seed, spec hash, status
  samples.csv          the journal: rows appended and flushed while the run goes
  samples.parquet      written from the journal when the run ends
  <table>.csv/.parquet further tables (e.g. runs of a Monte Carlo), written at the end
  summary.json         the summary a command prints with --json
An interrupted run keeps metadata (status "interrupted" or "error") and the journal.
``recover(dir)`` turns what a killed run left into Parquet and a summary, marked aborted.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import platform
import time
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from nanopos_cli import __version__
from nanopos_cli.errors import DataError, StorageError, Terminated
from nanopos_cli.io.files import check_output_dir, unique_dir, write_atomic  # noqa: F401
from nanopos_cli.io.reading import read_csv_exact, read_samples  # noqa: F401


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def dumps(obj) -> str:
    return json.dumps(_jsonable(obj), indent=2, sort_keys=False)


_write_atomic = write_atomic

FSYNC_INTERVAL_S = 1.0      # the journal reaches the disk at least this often (and at the end)


class RunWriter:
    def __init__(self, out_dir: str | Path, command: str, *, spec_text: str | None,
                 resolved: dict, identity: dict, seed: int | None,
                 formats: tuple[str, ...] = ("csv", "parquet")):
        now = datetime.now(timezone.utc)
        digest = hashlib.sha256((spec_text or dumps(resolved)).encode()).hexdigest()
        base = Path(out_dir)
        self.dir = unique_dir(base, f"{now:%Y%m%dT%H%M%S.%f}Z-{command}-{digest[:8]}")
        self.formats = formats
        self.meta = {
            "command": command, "nanopos_version": __version__, "python": platform.python_version(),
            # what a seed's numbers depend on besides nanopos: the noise (numpy's Generator)
            # and the compiled simulator (numba, LLVM)
            "numpy": _version_of("numpy"), "numba": _version_of("numba"),
            "llvmlite": _version_of("llvmlite"), "machine": platform.machine(),
            "started_utc": now.isoformat(), "finished_utc": None, "status": "running",
            "backend": identity, "seed": seed, "spec_sha256": digest,
        }
        if spec_text is not None:
            (self.dir / "spec.yaml").write_text(spec_text, encoding="utf-8")
        _write_atomic(self.dir / "spec.resolved.json", dumps(resolved))
        self._write_meta()
        self._journal = open(self.dir / "samples.csv", "w", newline="", encoding="utf-8")
        self._csv = None
        self._cols: list[str] | None = None
        self.rows = 0
        self._synced = time.monotonic()

    @classmethod
    def reopen(cls, run_dir: str | Path, formats: tuple[str, ...] = ("csv", "parquet")
               ) -> "RunWriter":
        """The writer of an interrupted run, to go on with it (--resume): the journal is
        appended to (a last line cut by a kill is dropped first); metadata records the
        resumption."""
        self = cls.__new__(cls)
        self.dir, self.formats = Path(run_dir), formats
        self.meta = json.loads((self.dir / "metadata.json").read_text(encoding="utf-8"))
        self.meta["status"] = "running"
        self.meta.setdefault("resumed_utc", []).append(datetime.now(timezone.utc).isoformat())
        journal = self.dir / "samples.csv"
        data = journal.read_bytes() if journal.exists() else b""
        if data and not data.endswith(b"\n"):
            data = data[:data.rfind(b"\n") + 1]
            journal.write_bytes(data)
        lines = data.splitlines()
        self._cols = next(csv.reader([lines[0].decode("utf-8")])) if lines else None
        self._journal = open(journal, "a", newline="", encoding="utf-8")
        self._csv = csv.writer(self._journal) if self._cols else None
        self.rows = max(len(lines) - 1, 0)
        self._synced = time.monotonic()
        self._write_meta()
        return self

    def _write_meta(self) -> None:
        _write_atomic(self.dir / "metadata.json", dumps(self.meta))

    def restart_journal(self) -> None:
        """Empty the journal (a resumed run whose only operation must run again)."""
        if self.rows:
            self._journal.close()
            self._journal = open(self.dir / "samples.csv", "w", newline="", encoding="utf-8")
            self._csv, self._cols, self.rows = None, None, 0

    def keep_rows(self, rows: int) -> None:
        """Keep the journal's first ``rows`` rows (a resumed run drops the rows of the
        operation its interruption cut, to measure it again)."""
        if rows >= self.rows:
            return
        self._journal.close()
        path = self.dir / "samples.csv"
        lines = path.read_bytes().splitlines(keepends=True)
        path.write_bytes(b"".join(lines[:rows + 1] if rows else []))
        self._journal = open(path, "a", newline="", encoding="utf-8")
        self._csv = csv.writer(self._journal) if rows else None
        if not rows:
            self._cols = None
        self.rows = rows

    def append(self, frame: dict) -> None:
        """Append the rows of a frame (dict of equal-length arrays) and flush them to disk."""
        if not frame:
            return
        cols = list(frame)
        n = len(next(iter(frame.values())))
        for c in cols:
            if self._cols is not None and c not in self._cols:
                raise DataError(f"journal column {c!r} appeared mid-run")
        try:
            if self._cols is None:
                self._cols = cols
                self._csv = csv.writer(self._journal)
                self._csv.writerow(cols)
            arrays = [frame.get(c, np.full(n, np.nan)) for c in self._cols]
            for i in range(n):
                self._csv.writerow([_cell(a[i]) for a in arrays])
            self._journal.flush()
            if time.monotonic() - self._synced >= FSYNC_INTERVAL_S:
                os.fsync(self._journal.fileno())
                self._synced = time.monotonic()
        except OSError as exc:
            self._cut_journal()
            raise StorageError(f"{self.dir / 'samples.csv'}: cannot write the journal: "
                               f"{exc.strerror or exc}; it keeps the {self.rows} rows "
                               f"measured before") from exc
        self.rows += n

    def _cut_journal(self) -> None:
        """After a failed write: the journal closed, back to its last whole row."""
        try:
            self._journal.close()
        except OSError:
            pass                 # the buffer that could not be written is dropped with it
        self._whole_rows()

    def table(self, name: str, rows: list[dict]) -> None:
        """A further table written whole (CSV and Parquet per the formats): a column per key,
        in the order the keys first appear, empty where a row lacks it.  Written by the csv
        module, and the Parquet copy read from that CSV by pyarrow (pandas' import, which
        pyarrow's table from Python lists brings in, would cost a command 0.4 s)."""
        flat = [_flat(r) for r in rows]
        cols = list(dict.fromkeys(k for r in flat for k in r))
        path = self.dir / f"{name}.csv"
        with self._writing(f"the table {name}"):
            with open(path, "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(cols)
                w.writerows([_cell(r.get(c)) for c in cols] for r in flat)
            if "parquet" in self.formats:
                _csv_to_parquet(path, self.dir / f"{name}.parquet")
            if "csv" not in self.formats:
                path.unlink()

    def fragment(self, name: str, comment: str, data: dict) -> Path:
        """A YAML file in the run directory (a stage-profile fragment or a whole profile),
        headed by ``comment`` lines."""
        import yaml
        path = self.dir / name
        head = "".join(f"# {line}\n" for line in comment.splitlines())
        with self._writing(name):
            _write_atomic(path, head + yaml.safe_dump(data, sort_keys=False))
        return path

    def finish(self, summary: dict, status: str = "ok") -> None:
        with self._writing("the run's record"):
            self._journal.flush()
            os.fsync(self._journal.fileno())
            self._journal.close()
            _to_parquet(self.dir, self.formats)
            _write_atomic(self.dir / "summary.json", dumps(summary))
            self.meta.update(status=status, rows=self.rows,
                             finished_utc=datetime.now(timezone.utc).isoformat())
            self._write_meta()

    def abort(self, status: str, message: str) -> None:
        """Record how the run ended, as far as the disk lets it (after a failed write the
        journal is kept as it was cut back to its last whole row)."""
        if not self._journal.closed:
            try:
                self._journal.flush()
                os.fsync(self._journal.fileno())
                self._journal.close()
            except OSError:
                self._cut_journal()
        self._whole_rows()
        self.meta.update(status=status, error=message, rows=self.rows,
                         finished_utc=datetime.now(timezone.utc).isoformat())
        try:
            self._write_meta()
        except OSError:
            pass                          # the disk refuses even that: the journal is all

    def _whole_rows(self) -> None:
        """The journal as a failed write or an interruption left it: a row cut short dropped,
        and its rows counted from the file (a signal between a write and the count, or the
        whole rows a failed write got out, are not lost)."""
        path = self.dir / "samples.csv"
        try:
            data = path.read_bytes()
            whole = data[:data.rfind(b"\n") + 1]
            if len(whole) != len(data):
                os.truncate(path, len(whole))
            self.rows = max(whole.count(b"\n") - 1, 0)
        except OSError:
            pass

    @contextmanager
    def _writing(self, what: str):
        try:
            yield
        except OSError as exc:
            name = exc.filename or self.dir
            raise StorageError(f"{name}: cannot write {what}: {exc.strerror or exc}; the "
                               f"journal keeps the {self.rows} rows measured") from exc

    def __enter__(self):
        return self

    def __exit__(self, etype, exc, tb):
        if etype is None:
            return False
        if issubclass(etype, KeyboardInterrupt):
            self.abort("interrupted", "terminated (SIGTERM)" if issubclass(etype, Terminated)
                       else "interrupted by the user")
        elif self.meta["status"] == "running":
            self.abort("error", str(exc))
        return False


def read_journal(run_dir: str | Path):
    """The journal of a run directory as a DataFrame (floats exactly as written); None when
    it holds no row yet."""
    journal = Path(run_dir) / "samples.csv"
    if not journal.exists() or journal.stat().st_size == 0:
        return None
    data = journal.read_bytes()
    if not data.endswith(b"\n"):                    # a last line cut by a kill
        data = data[:data.rfind(b"\n") + 1]
    if data.count(b"\n") < 2:
        return None
    import io
    return read_csv_exact(io.BytesIO(data))


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of a data file, for the provenance of an analysis."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _csv_to_parquet(source: Path, dest: Path) -> None:
    """A CSV file's Parquet copy, by pyarrow alone: the types as its CSV reader infers them,
    a column left empty as NaN floats (as pandas reads it)."""
    import pyarrow as pa
    from pyarrow import csv as pa_csv
    from pyarrow import parquet as pq
    table = pa_csv.read_csv(source)
    for i, f in enumerate(table.schema):
        if pa.types.is_null(f.type):
            table = table.set_column(i, f.name, table.column(i).cast(pa.float64()))
    pq.write_table(table, dest)


def _version_of(dist: str) -> str | None:
    """An installed distribution's version (None where it is not installed)."""
    from importlib import metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _cell(v):
    if isinstance(v, (float, np.floating)):
        return "" if not math.isfinite(v) else repr(float(v))
    return v


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def _to_parquet(run_dir: Path, formats) -> None:
    journal = run_dir / "samples.csv"
    if "parquet" not in formats or not journal.exists() or journal.stat().st_size == 0:
        return
    # pyarrow alone (pandas' import costs a command's start 0.4 s): the journal's columns as
    # CSV has them, every value a float64 but the labels
    _csv_to_parquet(journal, run_dir / "samples.parquet")
    if "csv" not in formats:
        journal.unlink()


def recover(run_dir: str | Path) -> dict:
    """A run left by a kill (its journal, no summary): the journal's complete rows written to
    Parquet, a summary.json of what it holds, and the run marked aborted.  A run that finished
    is left alone."""
    d = Path(run_dir)
    meta_path = d / "metadata.json"
    if not meta_path.is_file():
        raise DataError(f"{d}: not a run directory (no metadata.json)")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    if meta.get("status") == "ok":
        raise DataError(f"{d}: the run finished; nothing to recover")
    df = read_journal(d)
    rows = 0 if df is None else len(df)
    if df is not None:
        df.to_parquet(d / "samples.parquet", index=False)
    summary = {"status": "aborted", "command": meta.get("command"), "rows": rows,
               "columns": [] if df is None else list(map(str, df.columns)),
               "was": meta.get("status"), "run_dir": str(d),
               "samples_file": str(d / "samples.parquet") if rows else None}
    _write_atomic(d / "summary.json", dumps(summary))
    meta.update(status="aborted", rows=rows, recovered_utc=datetime.now(timezone.utc).isoformat())
    _write_atomic(meta_path, dumps(meta))
    return summary
