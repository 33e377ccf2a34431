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
``recover(dir)`` converts a leftover journal to Parquet.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import platform
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from nanopos_cli import __version__
from nanopos_cli.errors import DataError, NanoposError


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


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


class RunWriter:
    def __init__(self, out_dir: str | Path, command: str, *, spec_text: str | None,
                 resolved: dict, identity: dict, seed: int | None,
                 formats: tuple[str, ...] = ("csv", "parquet")):
        now = datetime.now(timezone.utc)
        digest = hashlib.sha256((spec_text or dumps(resolved)).encode()).hexdigest()
        base = Path(out_dir)
        name = f"{now:%Y%m%dT%H%M%S.%f}Z-{command}-{digest[:8]}"
        try:
            base.mkdir(parents=True, exist_ok=True)
            self.dir = base / name
            self.dir.mkdir()
        except OSError as exc:
            raise NanoposError(f"{base}: cannot create the run directory: {exc}") from exc
        self.formats = formats
        self.meta = {
            "command": command, "nanopos_version": __version__, "python": platform.python_version(),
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

    def _write_meta(self) -> None:
        _write_atomic(self.dir / "metadata.json", dumps(self.meta))

    def append(self, frame: dict) -> None:
        """Append the rows of a frame (dict of equal-length arrays) and flush them to disk."""
        if not frame:
            return
        cols = list(frame)
        n = len(next(iter(frame.values())))
        if self._cols is None:
            self._cols = cols
            self._csv = csv.writer(self._journal)
            self._csv.writerow(cols)
        for c in cols:
            if c not in self._cols:
                raise DataError(f"journal column {c!r} appeared mid-run")
        arrays = [frame.get(c, np.full(n, np.nan)) for c in self._cols]
        for i in range(n):
            self._csv.writerow([_cell(a[i]) for a in arrays])
        self._journal.flush()
        self.rows += n

    def table(self, name: str, rows: list[dict]) -> None:
        """A further table written whole (CSV and Parquet per the formats)."""
        import pandas as pd
        df = pd.DataFrame([_flat(r) for r in rows])
        if "csv" in self.formats:
            df.to_csv(self.dir / f"{name}.csv", index=False)
        if "parquet" in self.formats:
            df.to_parquet(self.dir / f"{name}.parquet", index=False)

    def fragment(self, name: str, comment: str, data: dict) -> Path:
        """A YAML file in the run directory (a stage-profile fragment or a whole profile),
        headed by ``comment`` lines."""
        import yaml
        path = self.dir / name
        head = "".join(f"# {line}\n" for line in comment.splitlines())
        _write_atomic(path, head + yaml.safe_dump(data, sort_keys=False))
        return path

    def finish(self, summary: dict, status: str = "ok") -> None:
        self._journal.close()
        _to_parquet(self.dir, self.formats)
        _write_atomic(self.dir / "summary.json", dumps(summary))
        self.meta.update(status=status, finished_utc=datetime.now(timezone.utc).isoformat(),
                         rows=self.rows)
        self._write_meta()

    def abort(self, status: str, message: str) -> None:
        if not self._journal.closed:
            self._journal.close()
        self.meta.update(status=status, error=message, rows=self.rows,
                         finished_utc=datetime.now(timezone.utc).isoformat())
        self._write_meta()

    def __enter__(self):
        return self

    def __exit__(self, etype, exc, tb):
        if etype is None:
            return False
        if issubclass(etype, KeyboardInterrupt):
            self.abort("interrupted", "interrupted by the user")
        elif self.meta["status"] == "running":
            self.abort("error", str(exc))
        return False


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of a data file, for the provenance of an analysis."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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
    import pandas as pd
    df = pd.read_csv(journal)
    df.to_parquet(run_dir / "samples.parquet", index=False)
    if "csv" not in formats:
        journal.unlink()


def recover(run_dir: str | Path) -> Path:
    """Turn the journal of an interrupted run into Parquet; returns the Parquet path."""
    d = Path(run_dir)
    if not (d / "samples.csv").exists():
        raise DataError(f"{d}: no journal (samples.csv) to recover")
    _to_parquet(d, ("csv", "parquet"))
    return d / "samples.parquet"


def read_samples(path: str | Path):
    """Read a samples table (CSV or Parquet) as a DataFrame; a run directory reads its journal."""
    import pandas as pd
    p = Path(path)
    if p.is_dir():
        p = p / ("samples.parquet" if (p / "samples.parquet").exists() else "samples.csv")
    if not p.exists():
        raise DataError(f"{p}: no such file")
    try:
        if p.suffix == ".parquet":
            return pd.read_parquet(p)
        return pd.read_csv(p)
    except (OSError, ValueError) as exc:  # parser, Arrow (ArrowInvalid is a ValueError), I/O
        raise DataError(f"{p}: cannot read: {exc}") from exc
