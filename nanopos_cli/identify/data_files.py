"""Reading measured files for identification: column checks, NaN, saturation, log kinds."""

from __future__ import annotations

import re

import numpy as np

from nanopos_cli.errors import DataError

MOTION = ("time_s", "position_m", "force_N")
STEADY = ("time_s", "voltage_V", "current_A")
STEPS = ("speed_m_per_s", "force_N", "position_index")
KNOWN = {"time_s", "position_m", "force_N", "reference_m", "command_V", "voltage_V",
         "current_A", "position_true_m", "phase", "pulse_index", "width_s", "b_estimate",
         "position_index", "direction", "speed_m_per_s", "omega_rad_per_s", "steady",
         "friction_factor_true", "configuration", "velocity_m_per_s", "residual_before_N",
         "residual_after_N", "start_index", "start_position_m", "repeat", "displacement_m",
         "displacement_true_m", "rested"}
PULSES = ("width_s", "displacement_m", "force_N")
_UNIT_HINT = re.compile(r"^(time|position|force|voltage|current|speed|velocity)(_([A-Za-z]+))?$")


def read_table(path: str):
    from nanopos_cli.results import read_samples
    df = read_samples(path)
    unknown = [c for c in df.columns if c not in KNOWN]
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
                        f"{', '.join(map(repr, unknown))} (known: {', '.join(sorted(KNOWN))})")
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


def check_numeric(df, cols, path: str) -> None:
    if len(df) < 10:
        raise DataError(f"{path}: too few rows ({len(df)})")
    for c in cols:
        x = df[c].to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise DataError(f"{path}: column {c!r} has {bad.size} NaN or infinite value(s), "
                            f"first at data row {bad[0] + 1}")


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
