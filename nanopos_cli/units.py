"""Quantities with units, read once at the boundary into plain SI floats.

``parse("10um", "length") -> 1e-05``; ``parse("200 ms", "time") -> 0.2``.
A bare number is taken as SI.  Inside nanopos every value is an SI float and every name or
column carries its unit as a suffix (position_m, width_s, current_A).
"""

from __future__ import annotations

import math
import re

from nanopos_cli.errors import UnitError

_PREFIX = {"G": 1e9, "M": 1e6, "k": 1e3, "": 1.0, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "μ": 1e-6,
           "n": 1e-9, "p": 1e-12}

# dimension -> {unit symbol: factor to SI}.  Prefixed forms are generated for base symbols.
_BASE = {
    "length": {"m": 1.0},
    "time": {"s": 1.0},
    "force": {"N": 1.0},
    "mass": {"g": 1e-3},
    "voltage": {"V": 1.0},
    "current": {"A": 1.0},
    "resistance": {"Ohm": 1.0, "ohm": 1.0, "Ω": 1.0},
    "inductance": {"H": 1.0},
    "frequency": {"Hz": 1.0},
}
_EXTRA = {
    "time": {"min": 60.0, "h": 3600.0},
    "velocity": {"m/s": 1.0, "mm/s": 1e-3, "um/s": 1e-6, "µm/s": 1e-6, "nm/s": 1e-9},
    "acceleration": {"m/s^2": 1.0, "m/s2": 1.0, "um/s^2": 1e-6, "mm/s^2": 1e-3,
                     "um/ms^2": 1.0},
    "stiffness": {"N/m": 1.0, "N/mm": 1e3, "N/um": 1e6, "N/µm": 1e6, "N/nm": 1e9},
    "damping": {"N s/m": 1.0, "Ns/m": 1.0, "N*s/m": 1.0, "kg/s": 1.0, "N s/mm": 1e3,
                "Ns/mm": 1e3, "N s/um": 1e6, "Ns/um": 1e6},
    "torque": {"N m": 1.0, "Nm": 1.0, "N*m": 1.0, "mN m": 1e-3, "mNm": 1e-3},
    "torque_constant": {"N m/A": 1.0, "Nm/A": 1.0, "mNm/A": 1e-3},
    "emf_constant": {"V s/rad": 1.0, "Vs/rad": 1.0, "mV s/rad": 1e-3},
    "inertia": {"kg m^2": 1.0, "kg m2": 1.0, "g cm^2": 1e-7},
    "rate": {"1/s": 1.0, "/s": 1.0},
    "force_rate": {"N/s": 1.0, "kN/s": 1e3, "mN/s": 1e-3},
    "per_length": {"1/m": 1.0, "/m": 1.0, "1/mm": 1e3, "/mm": 1e3, "1/um": 1e6, "/um": 1e6},
    "velocity_drift": {"m/s": 1.0, "nm/s": 1e-9, "um/s": 1e-6, "nm/min": 1e-9 / 60},
    "dimensionless": {"": 1.0, "%": 0.01},
}

_TABLE: dict[str, dict[str, float]] = {}
for _dim, _units in _BASE.items():
    _TABLE[_dim] = {p + u: f * pf for u, f in _units.items() for p, pf in _PREFIX.items()
                    if not (u == "Ohm" or u == "ohm" or u == "Ω") or p in ("", "k", "M", "m")}
for _dim, _units in _EXTRA.items():
    _TABLE.setdefault(_dim, {}).update(_units)
_TABLE["mass"]["kg"] = 1.0  # explicit, for readability of the table

_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")

DIMENSIONS = tuple(sorted(_TABLE))


def units_of(dimension: str) -> list[str]:
    """The unit symbols accepted for a dimension (for error messages and docs)."""
    return sorted(_TABLE[dimension])


def parse(value: object, dimension: str) -> float:
    """Read ``value`` (a number, or a string such as "10um" or "200 ms") as SI float.

    Raises UnitError on an unknown unit, a unit of the wrong dimension, or a non-finite number.
    """
    if dimension not in _TABLE:
        raise UnitError(f"unknown dimension {dimension!r}")
    if isinstance(value, bool):
        raise UnitError(f"expected a {dimension}, got {value!r}")
    if isinstance(value, (int, float)):
        out = float(value)
    elif isinstance(value, str):
        m = _NUM.match(value)
        if not m:
            raise UnitError(f"cannot read {value!r} as a {dimension} (e.g. "
                            f"{_example(dimension)})")
        number, unit = float(m.group(1)), m.group(2)
        table = _TABLE[dimension]
        if unit == "":
            # a bare number is SI (YAML reads 1e-3 without a dot as a string)
            table = {"": 1.0}
        if unit not in table:
            other = [d for d, t in _TABLE.items() if unit in t and d != dimension]
            hint = f" ({unit!r} is a {other[0]})" if other else ""
            raise UnitError(f"{value!r}: unit {unit!r} is not a {dimension}{hint}; "
                            f"use e.g. {_example(dimension)}")
        out = _scale(number, table[unit])
    else:
        raise UnitError(f"expected a {dimension}, got {type(value).__name__} {value!r}")
    if not math.isfinite(out):
        raise UnitError(f"{value!r} is not a finite {dimension}")
    return out


def _scale(number: float, factor: float) -> float:
    # 10 * 1e-6 is 9.999999999999999e-06 in binary; dividing by the exact integer 1e6 is not.
    if factor < 1.0:
        inverse = round(1.0 / factor)
        if abs(inverse * factor - 1.0) < 1e-12:
            return number / inverse
    return number * factor


def _example(dimension: str) -> str:
    examples = {"length": '"10um"', "time": '"200 ms"', "force": '"342.5 N"',
                "mass": '"0.723 Gg"', "stiffness": '"2.13 N/um"', "damping": '"967167 N s/m"',
                "velocity": '"150 um/s"', "frequency": '"1 kHz"', "voltage": '"12 V"',
                "current": '"0.5 A"', "resistance": '"2.5 Ohm"', "inductance": '"0.5 mH"'}
    return examples.get(dimension, ", ".join(repr(u) for u in units_of(dimension)[:4]))


def format_si(value: float, unit: str, digits: int = 4) -> str:
    """Human form of an SI value with an engineering prefix: format_si(1e-05, "m") -> '10 um'."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g} {unit}"
    exp = int(math.floor(math.log10(abs(value)) / 3) * 3)
    exp = max(-12, min(9, exp))
    prefix = {9: "G", 6: "M", 3: "k", 0: "", -3: "m", -6: "u", -9: "n", -12: "p"}[exp]
    return f"{value / 10 ** exp:.{digits}g} {prefix}{unit}"
