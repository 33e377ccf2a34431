"""A stage's limits (travel, force, voltage, pulse width) and the checks every plan passes
before anything moves."""

from __future__ import annotations

import math
from dataclasses import dataclass

from nanopos_cli.errors import LimitError


@dataclass(frozen=True)
class Limits:
    travel_min_m: float
    travel_max_m: float
    max_force_N: float
    max_voltage_V: float
    min_width_s: float = 1e-3
    max_width_s: float = 2.0

    def check_position(self, x_m: float, what: str = "target") -> None:
        if not (self.travel_min_m <= x_m <= self.travel_max_m) or not math.isfinite(x_m):
            raise LimitError(f"{what} {x_m * 1e3:.6g} mm is outside the travel "
                             f"[{self.travel_min_m * 1e3:g}, {self.travel_max_m * 1e3:g}] mm")

    def check_force(self, f_N: float, what: str = "force") -> None:
        if not math.isfinite(f_N) or abs(f_N) > self.max_force_N:
            raise LimitError(f"{what} {f_N:.6g} N is beyond the force limit "
                             f"+-{self.max_force_N:g} N")

    def check_voltage(self, v: float) -> None:
        if not math.isfinite(v) or abs(v) > self.max_voltage_V:
            raise LimitError(f"voltage {v:.6g} V is beyond the limit +-{self.max_voltage_V:g} V")

    def check_width(self, w: float) -> None:
        if not math.isfinite(w) or not (self.min_width_s <= w <= self.max_width_s):
            raise LimitError(f"pulse width {w * 1e3:.6g} ms is outside "
                             f"[{self.min_width_s * 1e3:g}, {self.max_width_s * 1e3:g}] ms")
