"""Friction from motor current and voltage at steady speed (docs/physics.md 5, the paper's 2.2).

At constant speed the motor torque balances friction: M_f(w) = K_t i, w = (V - R i) / K_e
(or w = G v from the position).  Referred to the slide: F_f = eta K_t G i, v = w / G.
Per direction the steady points are fitted with Coulomb plus viscous by least squares, or, when
the data show a rise at low speed, with the Stribeck form
    F_f(v) = F_c + (F_s - F_c) exp(-(|v| / v_s)^delta) + c |v|
by bounded non-linear least squares; the Stribeck term is kept only when it lowers the
corrected Akaike criterion (it must earn its parameters), otherwise its parameters are reported
as not determined.  Static friction comes from breakaway tests (force ramps), not from the
steady curve.  Scatter across positions: the relative standard deviation of the per-position
estimates.  Intervals: 95 % Student-t intervals of the mean over positions (or of the LS fit
when only one position was measured).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, special

from nanopos_cli.errors import DataError


def _linear_fit(v: np.ndarray, f: np.ndarray):
    """|F| = F_c + c |v| by least squares; returns (Fc, c, cov, residual sd)."""
    X = np.column_stack([np.ones_like(v), np.abs(v)])
    beta, *_ = np.linalg.lstsq(X, np.abs(f), rcond=None)
    e = np.abs(f) - X @ beta
    dof = max(len(v) - 2, 1)
    s2 = float(e @ e / dof)
    cov = s2 * np.linalg.pinv(X.T @ X)
    return float(beta[0]), float(beta[1]), cov, math.sqrt(s2), e


def _aicc(sse: float, n: int, k: int) -> float:
    if n - k - 1 <= 0 or sse <= 0:
        return -math.inf if sse <= 0 else math.inf
    return n * math.log(sse / n) + 2 * k + 2 * k * (k + 1) / (n - k - 1)


def _stribeck_fit(v, f, delta=2.0):
    a = np.abs(v)
    y = np.abs(f)
    fc0, c0, *_ = _linear_fit(v, f)
    vmin, vmax = float(a.min()), float(a.max())

    def model(p):
        fc, ds, vs, c = p
        return fc + ds * np.exp(-(a / vs) ** delta) + c * a

    p0 = [fc0, max(y.max() - fc0, 1e-3), math.sqrt(vmin * vmax) * 0.3, max(c0, 0.0)]
    lb = [0.0, 0.0, vmin * 0.1, 0.0]
    ub = [np.inf, np.inf, vmax, np.inf]
    p0 = [min(max(p, l), u * 0.999 if np.isfinite(u) else p) for p, l, u in zip(p0, lb, ub)]
    res = optimize.least_squares(lambda p: model(p) - y, p0, bounds=(lb, ub))
    e = res.fun
    dof = max(len(y) - 4, 1)
    try:
        cov = float(e @ e / dof) * np.linalg.inv(res.jac.T @ res.jac)
    except np.linalg.LinAlgError:
        cov = np.full((4, 4), np.inf)
    return res.x, cov, float(e @ e)


@dataclass
class DirectionFit:
    coulomb_N: float
    viscous_Ns_per_m: float
    stribeck: dict | None
    points: int
    residual_sd_N: float
    cov: np.ndarray = field(repr=False, default=None)


def fit_direction(v: np.ndarray, f: np.ndarray, stribeck: str = "auto") -> DirectionFit:
    if len(v) < 3:
        raise DataError(f"too few steady points in a direction ({len(v)}; need >= 3)")
    fc, c, cov, sd, e = _linear_fit(v, f)
    out = DirectionFit(fc, c, None, len(v), sd, cov)
    if stribeck == "off" or len(v) < 6:
        return out
    p, scov, sse = _stribeck_fit(v, f)
    sse_lin = float(e @ e)
    better = _aicc(sse, len(v), 4) < _aicc(sse_lin, len(v), 2) - 2.0
    if stribeck == "on" or better:
        sd_p = np.sqrt(np.clip(np.diag(scov), 0, np.inf))
        out = DirectionFit(float(p[0]), float(p[3]), {
            "static_level_N": float(p[0] + p[1]), "stribeck_velocity_m_per_s": float(p[2]),
            "exponent": 2.0, "sd": {"excess_N": float(sd_p[1]), "velocity": float(sd_p[2])},
            "selected_by": "forced" if stribeck == "on" else "AICc"},
            len(v), math.sqrt(sse / max(len(v) - 4, 1)), scov[np.ix_([0, 3], [0, 3])])
    return out


def mean_interval(values: list[float], conf: float = 0.95) -> tuple[float, list[float], float]:
    x = np.asarray(values, float)
    m = float(x.mean())
    if len(x) < 2:
        return m, [m, m], 0.0
    sd = float(x.std(ddof=1))
    h = float(special.stdtrit(len(x) - 1, 0.5 + conf / 2) * sd / math.sqrt(len(x)))
    return m, [m - h, m + h], sd


@dataclass
class SteadyStateFriction:
    """Fit per position and direction; pool to means, intervals and scatter.

    ``fit(points, breakaways)``: points rows need speed_m_per_s (signed), force_N (referred,
    signed), position_index; breakaways rows force_N (signed), position_index.
    """
    stribeck: str = "auto"
    confidence: float = 0.95
    params_: dict = field(init=False, default_factory=dict)
    intervals_: dict = field(init=False, default_factory=dict)
    per_position_: list = field(init=False, default_factory=list)
    scatter_: dict = field(init=False, default_factory=dict)
    directions_: dict = field(init=False, default_factory=dict)
    notes_: list = field(init=False, default_factory=list)

    def fit(self, points: dict, breakaways: dict | None = None):
        """Fit Coulomb and viscous friction (and, when chosen, a Stribeck rise) per direction.
        Long by design: the model choice (AICc) and the fits it compares are one
        decision."""
        v = np.asarray(points["speed_m_per_s"], float)
        f = np.asarray(points["force_N"], float)
        pos = np.asarray(points.get("position_index", np.zeros(len(v))), int)
        if len(v) == 0:
            raise DataError("no steady-state points")
        if np.any(~np.isfinite(v)) or np.any(~np.isfinite(f)):
            raise DataError("NaN in steady-state points")
        per = []
        for p in np.unique(pos):
            row = {"position_index": int(p)}
            for name, sel in (("pos", (pos == p) & (v > 0)), ("neg", (pos == p) & (v < 0))):
                if sel.sum() >= 3:
                    d = fit_direction(v[sel], f[sel], "off")
                    row[f"coulomb_{name}_N"] = d.coulomb_N
                    row[f"viscous_{name}_Ns_per_m"] = d.viscous_Ns_per_m
            per.append(row)
        if breakaways is not None and len(breakaways.get("force_N", [])):
            bf = np.asarray(breakaways["force_N"], float)
            bp = np.asarray(breakaways["position_index"], int)
            for row in per:
                for name, sgn in (("pos", 1), ("neg", -1)):
                    sel = (bp == row["position_index"]) & (np.sign(bf) == sgn)
                    if sel.any():
                        row[f"static_{name}_N"] = float(np.mean(np.abs(bf[sel])))
        self.per_position_ = per
        # pooled per direction (all positions): the curve and the optional Stribeck term
        for name, sel in (("positive", v > 0), ("negative", v < 0)):
            if sel.sum() >= 3:
                d = fit_direction(v[sel], f[sel], self.stribeck)
                self.directions_[name] = {"coulomb_friction_N": d.coulomb_N,
                                          "viscous_Ns_per_m": d.viscous_Ns_per_m,
                                          "stribeck": d.stribeck, "points": d.points,
                                          "residual_sd_N": d.residual_sd_N}
        if not self.directions_:
            raise DataError("no direction has 3 or more steady points")

        def pooled(key_pos, key_neg):
            vals = [r[k] for r in per for k in (key_pos, key_neg) if k in r]
            per_pos = [np.mean([r[k] for k in (key_pos, key_neg) if k in r]) for r in per
                       if key_pos in r or key_neg in r]
            return vals, per_pos

        for out_key, kp, kn in (("coulomb_friction_N", "coulomb_pos_N", "coulomb_neg_N"),
                                ("viscous_Ns_per_m", "viscous_pos_Ns_per_m",
                                 "viscous_neg_Ns_per_m"),
                                ("static_friction_N", "static_pos_N", "static_neg_N")):
            vals, per_pos = pooled(kp, kn)
            if not vals:
                if out_key == "static_friction_N":
                    self.notes_.append("no breakaway tests: static friction not measured")
                continue
            m, iv, _ = mean_interval(per_pos, self.confidence)
            self.params_[out_key] = m
            self.intervals_[out_key] = iv
            if len(per_pos) > 1:
                self.scatter_[out_key] = {
                    "relative_sd": float(np.std(per_pos, ddof=1) / m),
                    "max_relative_deviation": float(np.max(np.abs(np.asarray(per_pos) / m - 1)))}
        for name, d in self.directions_.items():
            if d["stribeck"] is None:
                self.notes_.append(f"{name}: no Stribeck rise detected (the Coulomb + viscous "
                                   "model is not beaten by AICc); Stribeck parameters not "
                                   "determined")
        return self


def element_contributions(rows: list[dict], G_rad_per_m: float) -> list[dict]:
    """The paper's element-by-element procedure: steady points labelled by ``configuration``
    (in the order the elements were added: motor alone, + gear, + screw, ...).  Each
    configuration is fitted with Coulomb plus viscous (both directions pooled by magnitude);
    its friction referred to the motor axis is M_c = F_c / G and b_v = c / G^2; the
    contribution of an element is the difference from the configuration before it."""
    order: list[str] = []
    for r in rows:
        if r["configuration"] not in order:
            order.append(r["configuration"])
    out, prev = [], None
    for name in order:
        pts = [r for r in rows if r["configuration"] == name]
        v = np.array([r["speed_m_per_s"] for r in pts])
        f = np.array([r["force_N"] for r in pts])
        fc, c, cov, sd, _ = _linear_fit(v, f)
        row = {"configuration": name, "points": len(pts),
               "coulomb_friction_N": fc, "viscous_Ns_per_m": c,
               "coulomb_torque_motor_Nm": fc / G_rad_per_m,
               "viscous_motor_Nms_per_rad": c / G_rad_per_m ** 2,
               "intervals": {"coulomb_friction_N": [fc - 1.96 * math.sqrt(cov[0, 0]),
                                                    fc + 1.96 * math.sqrt(cov[0, 0])],
                             "viscous_Ns_per_m": [c - 1.96 * math.sqrt(cov[1, 1]),
                                                  c + 1.96 * math.sqrt(cov[1, 1])]}}
        if prev is not None:
            row["added_coulomb_torque_motor_Nm"] = row["coulomb_torque_motor_Nm"] - \
                prev["coulomb_torque_motor_Nm"]
            row["added_viscous_motor_Nms_per_rad"] = row["viscous_motor_Nms_per_rad"] - \
                prev["viscous_motor_Nms_per_rad"]
        else:
            row["added_coulomb_torque_motor_Nm"] = row["coulomb_torque_motor_Nm"]
            row["added_viscous_motor_Nms_per_rad"] = row["viscous_motor_Nms_per_rad"]
        out.append(row)
        prev = row
    return out
