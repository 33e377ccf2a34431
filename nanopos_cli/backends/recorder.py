"""An operation's samples as the simulator records them (backends/sim.py)."""

from __future__ import annotations

import numpy as np

COLUMNS = ("time_s", "position_m", "position_true_m", "force_N", "current_A", "voltage_V")


class Recorder:
    """An operation's samples: single rows (``add``) and blocks of rows (``extend``), in order."""

    def __init__(self):
        self.cols: dict[str, list] = {k: [] for k in COLUMNS}
        self.blocks: list[np.ndarray] = []

    def add(self, t, xm, xt, f, i, v):
        c = self.cols
        c["time_s"].append(t)
        c["position_m"].append(xm)
        c["position_true_m"].append(xt)
        c["force_N"].append(f)
        c["current_A"].append(i)
        c["voltage_V"].append(v)

    def _flush(self) -> None:
        if self.cols["time_s"]:
            self.blocks.append(np.array([self.cols[k] for k in COLUMNS], dtype=float))
            self.cols = {k: [] for k in COLUMNS}

    def extend(self, rows: np.ndarray) -> None:
        """Rows in the order of COLUMNS, one sample per column."""
        self._flush()
        self.blocks.append(np.asarray(rows, dtype=float))

    def arrays(self) -> dict[str, np.ndarray]:
        self._flush()
        if not self.blocks:
            return {k: np.empty(0) for k in COLUMNS}
        rows = self.blocks[0] if len(self.blocks) == 1 else np.concatenate(self.blocks, axis=1)
        return dict(zip(COLUMNS, rows))
