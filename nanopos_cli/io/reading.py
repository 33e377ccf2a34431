"""Tables read back: CSV and Parquet as DataFrames, floats exactly as written, every problem one
DataError naming the file."""

from __future__ import annotations

import csv
from pathlib import Path

from nanopos_cli.errors import DataError


def read_csv_exact(source):
    """pandas.read_csv with floats read back exactly as written (the default from pandas 3;
    before it, the round-trip parser)."""
    import pandas as pd
    if int(pd.__version__.split(".")[0]) >= 3:
        return pd.read_csv(source)
    return pd.read_csv(source, float_precision="round_trip")


def read_samples(path: str | Path):
    """Read a samples table (CSV or Parquet) as a DataFrame, floats exactly as written; a run
    directory reads its journal.  Every problem is one DataError naming the file."""
    import pandas as pd
    p = Path(path)
    if p.is_dir():
        runs = [p / "samples.parquet", p / "samples.csv"]
        found = [f for f in runs if f.is_file()]
        if not found:
            raise DataError(f"{p}: a directory, not a data file (nor a run directory with "
                            f"samples.csv)")
        p = found[0]
    if not p.exists():
        raise DataError(f"{p}: no such file")
    if not p.is_file():
        raise DataError(f"{p}: not a regular file")
    if p.stat().st_size == 0:
        raise DataError(f"{p}: empty file")
    try:
        if p.suffix == ".parquet":
            df = pd.read_parquet(p)
        else:
            _check_header(p)
            df = read_csv_exact(p)
    except DataError:
        raise
    except (OSError, ValueError) as exc:  # parser, Arrow (ArrowInvalid is a ValueError), I/O
        kind = "Parquet" if p.suffix == ".parquet" else "CSV"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{p}: cannot read as {kind}: {first}") from exc
    dup = sorted({c for c in df.columns if list(df.columns).count(c) > 1})
    if dup:
        raise DataError(f"{p}: column {dup[0]!r} appears more than once")
    return df


def _check_header(p: Path) -> None:
    """A CSV header with a name twice (pandas would silently rename the second one)."""
    with open(p, newline="", encoding="utf-8", errors="replace") as fh:
        header = next(csv.reader(fh), [])
    seen = set()
    for name in header:
        if name in seen:
            raise DataError(f"{p}: column {name!r} appears more than once")
        seen.add(name)
