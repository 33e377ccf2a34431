"""How a fitted value is shown: the value when its 95 % interval determines it, else "not
determined"."""

from __future__ import annotations

SPREAD_UNDETERMINED = 10.0    # a 95 % interval wider than 10x its value: not determined


def determined(value, interval) -> bool:
    """Whether a fitted value is determined: a finite value whose 95 % interval is finite and
    no wider than SPREAD_UNDETERMINED times the value (a positive quantity whose interval
    spans decades, [1e-140, 1e146] say, is not a measurement)."""
    import math
    if value is None or not math.isfinite(value):
        return False
    if interval is None:
        return True
    lo, hi = interval
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return False
    return hi - lo <= SPREAD_UNDETERMINED * abs(value)


def shown(value, interval, text: str) -> str:
    """``text`` for a determined value, else "not determined" (the interval says why)."""
    return text if determined(value, interval) else "not determined"
