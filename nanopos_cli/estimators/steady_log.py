"""Steady-state points from a raw log of constant-voltage steps (time_s, voltage_V, current_A,
optional position_m): segments of constant voltage, the last part of each averaged, unsettled
segments rejected.  Speed from the position when logged, else w = (V - R i) / K_e."""

from __future__ import annotations

import numpy as np

from nanopos_cli.errors import DataError
from nanopos_cli.physics.motor import DriveParams


def points_from_log(t, voltage, current, position=None, drive: DriveParams | None = None,
                    average_fraction: float = 0.4, steady_tol: float = 0.05):
    t = np.asarray(t, float)
    V = np.asarray(voltage, float)
    i = np.asarray(current, float)
    edges = np.flatnonzero(np.abs(np.diff(V)) > 1e-9 * max(1.0, np.abs(V).max())) + 1
    bounds = np.concatenate([[0], edges, [len(V)]])
    rows, rejected = [], 0
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < 10 or V[a] == 0:
            continue
        k0 = a + int((b - a) * (1 - average_fraction))
        tt, ii = t[k0:b], i[k0:b]
        if position is not None:
            x = np.asarray(position, float)[k0:b]
            h = len(tt) // 2
            v = np.polyfit(tt, x, 1)[0]
            v1, v2 = np.polyfit(tt[:h], x[:h], 1)[0], np.polyfit(tt[h:], x[h:], 1)[0]
            steady = abs(v) > 0 and abs(v2 - v1) <= steady_tol * abs(v)
        else:
            if drive is None:
                raise DataError("a log without position_m needs the drive constants: "
                                "give --stage with the stage's profile")
            w = (V[k0:b] - drive.resistance_ohm * ii) / drive.emf_constant_Vs_per_rad
            v = float(np.mean(w)) / drive.G_rad_per_m
            h = len(ii) // 2
            steady = abs(np.mean(ii[h:]) - np.mean(ii[:h])) <= steady_tol * abs(np.mean(ii))
        if not steady or np.sign(v) != np.sign(V[a]):
            rejected += 1
            continue
        if drive is None:
            raise DataError("converting current to force needs the drive constants: give --stage")
        rows.append({"speed_m_per_s": float(v), "force_N": drive.force_per_amp_N_per_A *
                     float(np.mean(ii)), "position_index": 0})
    if not rows:
        raise DataError(f"no step reached steady state ({rejected} rejected)")
    return rows, rejected
