"""diagnose for the other records nanopos writes: friction-curve points (the steady steps of
``identify``: speed_m_per_s, force_N, position_m, direction) and pulse records (``sweep``:
width_s, displacement_m, direction, force_N, start_position_m).

The same selection as for motion logs (``selection.forward_select``: interleaved blocked
cross-validation, at least 5 % held-out gain, BIC must fall), with libraries for each record.

Friction points, quantity N: declared F = F_c sign(v) + F_v v + offset.  Candidates:
``stribeck`` (+ dF exp(-(v/v_s)^2) sign v), ``direction_asymmetry`` (viscous by direction),
``position_periodic`` (F_c [1 + a cos(2 pi x / P + phi)]), ``position_linear`` (a spring),
``velocity_nonlinear``, ``time_drift``.

Pulse records, modelled in log(displacement) (a relative error; RMS are also given in m):
declared: eq. (3) with the profile's M, F_c, c, times one fitted scale.  Candidates:
``width_law`` (displacement grows as another power of the width: pre-sliding spring-back makes
short pulses fall short), ``direction_asymmetry`` (a scale by direction), ``preload_spring``
(a force F_e = -k (x - x0) along the motion offsets the friction during the pulse and while
the stage slows down: eq. (3) with F_c - dir F_e, fitted by Gauss-Newton from the first-order
form -S_Fc dir F_e, S_Fc = d log eq3 / dF_c), ``position_periodic`` (friction F_c [1 + a cos(2 pi x / P + phi)] at the pulse's
start: log d moves by S_Fc F_c a cos(...)), ``time_drift``.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.diagnose.effects import Candidate, periodogram_peaks
from nanopos_cli.diagnose.selection import cv_rms, forward_select, lstsq
from nanopos_cli.errors import DataError


class Table:
    """The rows a table candidate reads (SI arrays) and the declared model's constants."""

    def __init__(self, **cols):
        self.__dict__.update(cols)


def _period_shapes(x, y, hints, min_points=6):
    """Periods to try against position: none unless the record visits enough distinct places
    (clusters 1 % of the span apart); a period must span a few of them."""
    span = float(np.ptp(x))
    if span <= 0:
        return []
    xs = np.unique(np.round((x - x.min()) / (0.01 * span))) * 0.01 * span
    if len(xs) < min_points:
        return []
    lo = 2.5 * float(np.median(np.diff(xs)))
    if lo >= span / 1.5:
        return []
    peaks, _, _ = periodogram_peaks(x, y, lo, span / 1.5, n=1500)
    known = [p for p in hints.get("periods_m", []) if lo <= p <= span / 1.5]
    return [p * f for p0 in peaks + known for p in [p0] for f in np.linspace(0.97, 1.03, 13)]


# ---- friction points ------------------------------------------------------------------------
FP_BASE = ("coulomb_friction_N", "viscous_Ns_per_m", "offset_N")


class _Keyed(Candidate):
    """A candidate whose coefficients are its parameters, named by ``keys``."""
    keys: tuple = ()

    def params(self, coef, cov, shape, base):
        return ({k: float(c) for k, c in zip(self.keys, coef)},
                {k: math.sqrt(max(cov[i, i], 0)) for i, k in enumerate(self.keys)})


class _Time(_Keyed):
    n_params = 1
    name = "time_drift"

    def shapes(self, d, r, hints):
        return [] if d.t is None else [None]

    def columns(self, d, _):
        return (d.t - d.t.mean())[:, None]


class _FP(_Keyed):
    pass


class FPStribeck(_FP):
    name, n_params, keys, refine_span = "stribeck", 1, ("extra_N",), 1.12

    def shapes(self, d, r, hints):
        sp = np.abs(d.v)
        return list(np.geomspace(sp.min() / 1.5, sp.max() * 0.5, 30))

    def columns(self, d, vs):
        return (np.sign(d.v) * np.exp(-(np.abs(d.v) / vs) ** 2))[:, None]

    def params(self, coef, cov, vs, base):
        p, sd = super().params(coef, cov, vs, base)
        return p | {"velocity_m_per_s": float(vs)}, sd


class FPAsymmetry(_FP):
    name, n_params, keys = "direction_asymmetry", 1, ("viscous_difference_Ns_per_m",)

    def columns(self, d, _):
        return (d.v * (d.v > 0))[:, None]


class FPPeriodic(_FP):
    name, n_params, refine_span = "position_periodic", 2, 1.005

    def shapes(self, d, r, hints):
        return [] if d.x is None else _period_shapes(d.x, r * np.sign(d.v), hints)

    def columns(self, d, period):
        th = 2 * np.pi * d.x / period
        return np.column_stack([np.sign(d.v) * np.cos(th), np.sign(d.v) * np.sin(th)])

    def params(self, coef, cov, period, base):
        c, s = coef
        fc = base.get("coulomb_friction_N") or 1.0
        return ({"amplitude": math.hypot(c, s) / fc, "amplitude_N": math.hypot(c, s),
                 "period_m": float(period), "phase_rad": math.atan2(-s, c)}, {})


class FPLinear(_FP):
    name, n_params, keys = "position_linear", 1, ("stiffness_N_per_m",)

    def shapes(self, d, r, hints):
        return [] if d.x is None or np.ptp(d.x) == 0 else [None]

    def columns(self, d, _):
        return (d.x - d.x.mean())[:, None]


class FPQuadratic(_FP):
    name, n_params, keys = "velocity_nonlinear", 1, ("quadratic_Ns2_per_m2",)

    def columns(self, d, _):
        return (d.v * np.abs(d.v))[:, None]


class FPTime(_Time):
    keys = ("drift_N_per_s",)


FP_LIBRARY = (FPStribeck(), FPAsymmetry(), FPPeriodic(), FPLinear(), FPQuadratic(), FPTime())


def _report(kind, quantity, X0, y, base_names, X, chosen, rejected, cv_after, data, folds,
            to_quantity=None, y_declared=None):
    """``y_declared``: the record as the declared model sees it, when ``y`` is a working form
    (the pulse record's spring, linearised about its fit)."""
    y_declared = y if y_declared is None else y_declared
    beta = lstsq(X, y)
    r = y - X @ beta
    cov = float(r @ r) / max(len(y) - X.shape[1], 1) * np.linalg.pinv(X.T @ X)
    nb = X0.shape[1]
    base = dict(zip(base_names, map(float, beta[:nb])))
    effects, col, Xcum = [], nb, X0
    for cand, shape, cv_a, cv_b, bic_a, bic_b in chosen:
        k = cand.n_params
        params, sd = cand.params(beta[col:col + k], cov[col:col + k, col:col + k], shape, base)
        Xcum = np.column_stack([Xcum, cand.columns(data, shape)])
        rc = y - Xcum @ lstsq(Xcum, y)
        effects.append({"name": cand.name, "quantity": quantity, "params": params, "sd": sd,
                        "rms_after": float(np.sqrt(np.mean(rc ** 2))),
                        "heldout_rms_before": cv_a, "heldout_rms_after": cv_b,
                        "bic_change": bic_b - bic_a})
        col += k
    r0 = y_declared - X0 @ lstsq(X0, y_declared)
    out = {"_residual_before": r0, "_residual_after": r, "record": kind, "quantity": quantity, "samples": int(len(y)),
           "rms_before": float(np.sqrt(np.mean(r0 ** 2))),
           "rms_after": float(np.sqrt(np.mean(r ** 2))),
           "heldout_rms_before": cv_rms(X0, y_declared, folds), "heldout_rms_after": cv_after,
           "declared_model": {"params": dict(zip(base_names,
                                                  map(float, lstsq(X0, y_declared))))},
           "final_model": {"params": base}, "effects": effects, "best_rejected": rejected,
           "selection": {"method": "forward stepwise, blocked 5-fold cross-validation "
                                   "(25 contiguous segments, segment i in fold i mod 5)",
                         "min_heldout_gain": 0.05, "also": "BIC must decrease"}}
    if to_quantity is not None:
        out.update(to_quantity(X0, X, y))
    # remaining structure: the residual still depends on the record's order (Ljung-Box)
    from scipy import stats
    n = len(r)
    rc = r - r.mean()
    lags = min(10, n // 5)
    ac = np.array([float(rc[:-k] @ rc[k:]) / float(rc @ rc) for k in range(1, lags + 1)]) \
        if float(rc @ rc) > 0 else np.zeros(lags)
    q = n * (n + 2) * float(np.sum(ac ** 2 / (n - np.arange(1, lags + 1))))
    out["ljung_box_p"] = float(stats.chi2.sf(q, lags))
    out["remaining_structure"] = bool(out["ljung_box_p"] < 1e-6)
    return out


def diagnose_friction_points(df, hints=None, min_gain=0.05, folds=5) -> dict:
    d = df
    if "steady" in d:
        d = d[d["steady"].astype(float) > 0.5]
    v = d["speed_m_per_s"].to_numpy(float)
    if "direction" in d and np.all(v >= 0):
        v = v * np.sign(d["direction"].to_numpy(float))
    keep = v != 0
    if keep.sum() < 12:
        raise DataError("too few friction points for a diagnosis (need >= 12 steady, moving)")
    data = Table(v=v[keep], f=d["force_N"].to_numpy(float)[keep],
                 x=d["position_m"].to_numpy(float)[keep] if "position_m" in d else None,
                 t=d["time_s"].to_numpy(float)[keep] if "time_s" in d else None)
    X0 = np.column_stack([np.sign(data.v), data.v, np.ones_like(data.v)])
    X, chosen, rejected, cv_after = forward_select(data, X0, data.f, FP_LIBRARY, hints or {},
                                                   min_gain, folds, FP_BASE,
                                                   1e-9 * float(np.mean(np.abs(data.f))))
    out = _report("friction_points", "force_N", X0, data.f, FP_BASE, X, chosen, rejected,
                  cv_after, data, folds)
    return out


# ---- pulse records --------------------------------------------------------------------------
class _PR(_Keyed):
    pass


class PRWidth(_PR):
    name, n_params, keys = "width_law", 1, ("exponent_change",)

    def columns(self, d, _):
        lw = np.log(d.w)
        return (lw - lw.mean())[:, None]

    def params(self, coef, cov, shape, base):
        p, sd = super().params(coef, cov, shape, base)
        return p | {"exponent": 2.0 + p["exponent_change"]}, sd


class PRDirection(_PR):
    name, n_params, keys = "direction_asymmetry", 1, ("log_ratio_pos_neg",)

    def columns(self, d, _):
        return d.dirn[:, None] * 0.5

    def params(self, coef, cov, shape, base):
        p, sd = super().params(coef, cov, shape, base)
        return p | {"ratio_pos_neg": math.exp(p["log_ratio_pos_neg"])}, sd


class PRSpring(_PR):
    """log d moves by S_F dir F_ext(x), F_ext = -k (x - x0) = k x0 - k x."""
    name, n_params = "preload_spring", 2

    def shapes(self, d, r, hints):
        return [None] if len(np.unique(np.round(d.x, 9))) >= 3 else []

    def columns(self, d, _):
        g = d.s_force * d.dirn
        return np.column_stack([g, g * d.x])

    def params(self, coef, cov, shape, base):
        a, b = coef                              # a = k x0, b = -k
        k = -float(b)
        return ({"stiffness_N_per_m": k, "rest_position_m": float(a) / k if k else 0.0},
                {"stiffness_N_per_m": math.sqrt(max(cov[1, 1], 0))})


class PRPeriodic(_PR):
    name, n_params, refine_span = "position_periodic", 2, 1.005

    def shapes(self, d, r, hints):
        return _period_shapes(d.x, r, hints)

    def columns(self, d, period):
        th = 2 * np.pi * d.x / period
        g = d.s_coulomb * d.coulomb_N
        return np.column_stack([g * np.cos(th), g * np.sin(th)])

    def params(self, coef, cov, period, base):
        c, s = coef
        return ({"amplitude": math.hypot(c, s), "period_m": float(period),
                 "phase_rad": math.atan2(-s, c)}, {})


class PRTime(_Time):
    keys = ("log_drift_per_s",)


PR_LIBRARY = (PRWidth(), PRDirection(), PRSpring(), PRPeriodic(), PRTime())


def pulses_of_positioning(df):
    """The pulse record inside a positioning run's samples: per pulse, its width, the signed
    amplitude, the reading at its start and at the end of its rest (single readings: the run's
    own averaged ones are not in the samples).  A pulse's rows are its own (phase "pulse") and
    those of its rest ("rest": the predict rule's watch; "settle": a rest window); under the
    predict rule the next pulse may start before the spring-back has quite ended."""
    import pandas as pd
    p = df[df["phase"].isin(("pulse", "rest", "settle")) & (df["pulse_index"] >= 1)]
    rows = []
    for k, g in p.groupby("pulse_index", sort=True):
        g = g.sort_values("time_s", kind="stable")
        f = g["force_N"].to_numpy(float)
        amp = f[np.argmax(np.abs(f))]
        x = g["position_m"].to_numpy(float)
        rows.append({"time_s": float(g["time_s"].iloc[0]), "width_s": float(g["width_s"].iloc[0]),
                     "direction": float(np.sign(amp)), "force_N": float(amp),
                     "start_position_m": float(x[0]), "displacement_m": float(x[-1] - x[0])})
    return pd.DataFrame(rows)


def diagnose_pulses(df, profile, hints=None, min_gain=0.05, folds=5) -> dict:
    """A pulse record against eq. (3): the declared fit, the candidate effects, the
    displacement error before and after.  Long by design: one result built in the order
    of the report."""
    from nanopos_cli.physics.pulse import eq3_displacement
    M, fc, c = profile.mass, profile.friction.coulomb, profile.friction.viscous
    w = df["width_s"].to_numpy(float)
    d = df["displacement_m"].to_numpy(float)
    dirn = np.sign(df["direction"].to_numpy(float)) if "direction" in df else np.sign(d)
    F = np.abs(df["force_N"].to_numpy(float))
    res = max(profile.sensor.resolution, profile.sensor.noise_rms, 1e-12)
    keep = (d * dirn > 5 * res) & (F > fc) & (w > 0)
    if keep.sum() < 12:
        raise DataError("too few pulses that moved (> 5 sensor steps in the commanded "
                        "direction) for a diagnosis (need >= 12)")
    w, d, dirn, F = w[keep], d[keep], dirn[keep], F[keep]
    eq3 = np.array([eq3_displacement(f, t, M, fc, c) for f, t in zip(F, w)])
    h = 1e-4
    s_coulomb = np.array([(math.log(eq3_displacement(f, t, M, fc * (1 + h), c)) -
                           math.log(eq3_displacement(f, t, M, fc * (1 - h), c))) / (2 * h * fc)
                          for f, t in zip(F, w)])
    # where the pulse acts: the middle of its travel (a spring changes along a pulse too)
    x = (df["start_position_m"].to_numpy(float)[keep] + 0.5 * d if "start_position_m" in df
         else np.zeros(len(w)))
    t = df["time_s"].to_numpy(float)[keep] if "time_s" in df else None
    # a constant force along the motion offsets the friction in both phases (during the pulse
    # and while the stage slows down): its sensitivity is -S_Fc
    data = Table(w=w, d=np.abs(d), dirn=dirn, x=x, t=t, s_force=-s_coulomb,
                 s_coulomb=s_coulomb, coulomb_N=fc)
    y = y_declared = np.log(np.abs(d) / eq3)
    X0 = np.ones((len(y), 1))

    def in_metres(X0, X, y):
        p0 = eq3 * np.exp(X0 @ lstsq(X0, y_declared))
        p1 = eq3 * np.exp(X @ lstsq(X, y) + (y_declared - y))
        return {"rms_before_m": float(np.sqrt(np.mean((np.abs(d) - p0) ** 2))),
                "rms_after_m": float(np.sqrt(np.mean((np.abs(d) - p1) ** 2)))}
    X, chosen, rejected, cv_after = forward_select(data, X0, y, PR_LIBRARY, hints or {},
                                                   min_gain, folds, ("log_scale",), 1e-9)
    names = [c[0].name for c in chosen]
    if "preload_spring" in names:
        # the spring's force is not small against F - F_c: Gauss-Newton on its two
        # parameters, re-linearising eq. (3) about the current force g = dir F_e(x)
        def L(g):
            return np.array([math.log(eq3_displacement(f, t, M, fc - gi, c)) -
                             math.log(e) for f, t, gi, e in zip(F, w, g, eq3)])
        col = 1 + sum(c[0].n_params for c in chosen[:names.index("preload_spring")])
        y_eff = y
        for _ in range(30):
            beta = lstsq(X, y_eff)
            g0 = dirn * (beta[col] + beta[col + 1] * x) / 1.0
            S = (L(g0 + 1e-3) - L(g0 - 1e-3)) / 2e-3
            data.s_force = S
            y_new = y - L(g0) + S * g0
            X = np.column_stack([X0] + [cand.columns(data, shape) for cand, shape, *_ in chosen])
            if np.max(np.abs(y_new - y_eff)) < 1e-10:
                break
            y_eff = y_new
        # the rest of the selection again, on the exact spring: candidates taken on its
        # first-order form must earn their place anew
        from nanopos_cli.diagnose.selection import bic
        y = y_eff
        spring = chosen[names.index("preload_spring")]
        Xs = np.column_stack([X0, spring[0].columns(data, None)])
        rss = [float(np.sum((y - A @ lstsq(A, y)) ** 2)) for A in (X0, Xs)]
        rss[0] = float(np.sum((y_declared - X0 @ lstsq(X0, y_declared)) ** 2))
        first = (spring[0], None, cv_rms(X0, y_declared, folds), cv_rms(Xs, y, folds),
                 bic(rss[0], len(y), 1), bic(rss[1], len(y), 3))
        rest_lib = [c for c in PR_LIBRARY if c.name != "preload_spring"]
        X, more, rejected, cv_after = forward_select(data, Xs, y, rest_lib, hints or {},
                                                     min_gain, folds, ("log_scale",), 1e-9)
        chosen = [first] + more
    out = _report("pulses", "log_displacement", X0, y, ("log_scale",), X, chosen, rejected,
                  cv_after, data, folds, in_metres, y_declared)
    out["declared"] = {"model": "eq. (3)", "mass_kg": M, "coulomb_friction_N": fc,
                       "viscous_Ns_per_m": c}
    return out
