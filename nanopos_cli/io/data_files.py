"""Reading measured files for identification: column checks, NaN, saturation, log kinds."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from nanopos_cli.errors import DataError

MOTION = ("time_s", "position_m", "force_N")
STEADY = ("time_s", "voltage_V", "current_A")
STEPS = ("speed_m_per_s", "force_N", "position_index")
# A column is known by its name, not by a list of every column some command writes: an SI
# quantity ends in its unit (position_m, speed_m_per_s, current_A, ...); the few columns without
# a unit are labels, indices and ratios.
SI_SUFFIXES = ("_s", "_m", "_N", "_V", "_A", "_kg", "_Hz", "_m_per_s", "_rad_per_s", "_N_per_m",
               "_m_per_s2", "_Ns_per_m")
LABELS = {"phase", "direction", "steady", "configuration", "repeat", "rested", "test", "level",
          "b_estimate", "controller", "seed"}


def is_known_column(name) -> bool:
    name = str(name)
    return (name in LABELS or name.endswith(SI_SUFFIXES) or name.endswith("_index")
            or name.endswith(("_factor", "_factor_true", "_fraction")))


PULSES = ("width_s", "displacement_m", "force_N")
_UNIT_HINT = re.compile(r"^(time|position|force|voltage|current|speed|velocity)(_([A-Za-z]+))?$")


# records shipped with nanopos, by name (data/ of the checkout, nanopos_cli._data installed)
SHIPPED = {"emps": "emps/emps_estimation.csv"}


def shipped_data() -> Path:
    from nanopos_cli.config.loading import shipped_folder
    return shipped_folder("nanopos_cli._data", "data")


def resolve_data(path: str | Path) -> Path:
    """``path`` when it exists; else the shipped record it names, from any folder: a name
    (``emps``) or a path of the checkout's data/ folder (``data/emps/emps_estimation.csv``);
    else ``path``."""
    p = Path(path)
    if p.exists():
        return p
    if str(path) in SHIPPED:
        return shipped_data() / SHIPPED[str(path)]
    parts = p.parts[1:] if p.parts[:1] == ("data",) else ()
    if parts and shipped_data().joinpath(*parts).is_file():
        return shipped_data().joinpath(*parts)
    return p


def read_table(path: str):
    from nanopos_cli.io.reading import read_samples
    p = resolve_data(path)
    if not p.exists():
        raise DataError(f"{path}: no such file (records shipped with nanopos, by name from any "
                        f"folder: {', '.join(SHIPPED)}; they are in {shipped_data()})")
    df = read_samples(p)
    if "row_kind" in df.columns:       # identify's journal: the steps, not the breakaway rows
        df = df[df["row_kind"] == "step"].drop(columns="row_kind").reset_index(drop=True)
    unknown = [c for c in df.columns if not is_known_column(c)]
    for c in unknown:
        m = _UNIT_HINT.match(str(c))
        if m:
            want = {"time": "time_s", "position": "position_m", "force": "force_N",
                    "voltage": "voltage_V", "current": "current_A", "speed": "speed_m_per_s",
                    "velocity": "velocity_m_per_s"}[m.group(1)]
            raise DataError(f"{path}: column {c!r}: nanopos reads SI columns with unit "
                            f"suffixes; convert it to {want!r}")
    if unknown:
        raise DataError(f"{path}: unknown column{'s' if len(unknown) > 1 else ''} "
                        f"{', '.join(map(repr, unknown))} (nanopos reads SI columns named with "
                        f"their unit, e.g. position_m, force_N, current_A, and the labels "
                        f"{', '.join(sorted(LABELS))})")
    return df


def kind_of(df, path: str) -> str:
    cols = set(df.columns)
    if set(STEPS) <= cols:
        return "steps"
    if set(PULSES) <= cols:
        return "pulses"
    if {"pulse_index", "width_s", "phase"} | set(MOTION) <= cols:
        return "positioning"
    if set(MOTION) <= cols:
        return "motion"
    if set(STEADY) <= cols:
        return "steady"
    raise DataError(f"{path}: not a log nanopos can identify from: needs {', '.join(MOTION)} "
                    f"(motion trajectory) or {', '.join(STEADY)} (steady-state steps)")


def check_numeric(df, cols, path: str, min_rows: int = 10) -> None:
    """Enough rows; every value of ``cols`` a finite number; time_s strictly increasing.  The
    first problem is one DataError naming the column and the data row (1 = first data row)."""
    import pandas as pd
    if len(df) < min_rows:
        raise DataError(f"{path}: too few rows ({len(df)}; the analysis needs {min_rows})")
    for c in cols:
        raw = df[c]
        x = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
        text = np.flatnonzero(np.isnan(x) & raw.notna().to_numpy())
        if text.size:
            raise DataError(f"{path}: column {c!r} row {text[0] + 1}: {raw.iloc[text[0]]!r} is "
                            f"not a number")
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise DataError(f"{path}: column {c!r} has {bad.size} NaN or infinite value(s), "
                            f"first at data row {bad[0] + 1}")
    if "time_s" in cols:
        t = df["time_s"].to_numpy(dtype=float)
        step = np.diff(t)
        back = np.flatnonzero(step <= 0)
        if back.size:
            i = back[0] + 1
            how = "repeats" if step[back[0]] == 0 else "runs backwards"
            raise DataError(f"{path}: column 'time_s' {how} at data row {i + 1} "
                            f"({t[i - 1]!r} then {t[i]!r})")


def check_saturation(x: np.ndarray, name: str, path: str, limit: float | None = None,
                     max_fraction: float = 0.01) -> None:
    """Refuse a log whose drive sits at its limit (the force is then not what was commanded)."""
    a = np.abs(np.asarray(x, float))
    top = limit if limit is not None else a.max()
    if top <= 0:
        return
    at = np.mean(a >= 0.999 * top)
    if at > max_fraction and (limit is not None or at > 0.05):
        raise DataError(f"{path}: {name} is saturated at {top:g} in {at * 100:.1f} % of the "
                        f"samples; identification needs an unsaturated drive")
