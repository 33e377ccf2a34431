"""Candidate effects: each a parametrised extension of the force model, linear in its
parameters once its shape parameter (a period, a velocity scale) is fixed.

Each candidate gives regressor columns for the processed signals and turns the fitted
coefficients back into physical parameters.  The base model is
force = M a + Fv v + Fc sign(v) + offset.
"""

from __future__ import annotations

import math

import numpy as np


class Signals:
    """Processed signals at full rate (``*_full``) and the decimated samples used for fits.

    Parallel filtering: the force went through the zero-phase filter, so every regressor that
    is a non-linear function of the motion (sign(v), sign(v) cos(2 pi x / P), ...) is computed
    at full rate and passed through the same filter before decimation (``project``); the
    linear ones (a, v, x, t) come from the filtered position already.
    """

    def __init__(self, t, q, v, a, f, idx, ba, v_stuck=0.0):
        self.t_full, self.q_full, self.v_full, self.a_full = t, q, v, a
        self.idx, self.ba = idx, ba
        # friction state: +-1 while sliding, 0 while stuck (|v| below the threshold), so
        # the filtered friction columns do not carry the noise of sign(v) at rest
        self.v_stuck = v_stuck
        self.sgn_full = np.where(np.abs(v) >= v_stuck, np.sign(v), 0.0)
        self.q_raw_full = q
        self.lo, self.hi = 0, len(t)     # the stretch filtered (rows): all of it until crop()
        self.t, self.q, self.v, self.a, self.f = t[idx], q[idx], v[idx], a[idx], f[idx]

    def crop(self, pad: int) -> None:
        """Filter only the stretch that holds the fitted samples (and ``pad`` samples either
        side, many filter time constants): a long rest before or after costs nothing."""
        self.lo = max(0, int(self.idx.min()) - pad)
        self.hi = min(len(self.t_full), int(self.idx.max()) + pad + 1)

    def win(self, x_full: np.ndarray) -> np.ndarray:
        """A full-rate signal over the stretch ``project`` filters (a view): columns built
        from it cost nothing for a long rest outside (a 600 s hold: 26 times fewer samples)."""
        return x_full[self.lo:self.hi]

    def project(self, cols_full: np.ndarray, filtered: bool = True) -> np.ndarray:
        """Columns at full rate (the whole record, or ``win``'s stretch of it), filtered as
        the force was, at the fitted samples."""
        from nanopos_cli.estimators.inverse_dynamics import tail_samples
        from nanopos_cli.estimators.zero_phase import filter_columns
        c = np.asarray(cols_full, float)
        if c.ndim == 1:
            c = c[:, None]
        lo, hi = self.lo, self.hi
        if len(c) == len(self.t_full):
            c = c[lo:hi]
        elif len(c) != hi - lo:
            raise ValueError(f"{len(c)} rows: neither the record ({len(self.t_full)}) nor "
                             f"its filtered stretch ({hi - lo})")
        if filtered and self.ba is not None:
            b, a = self.ba
            c = filter_columns(b, a, c, tail_samples(a))
        return np.ascontiguousarray(c[self.idx - lo])


BASE_NAMES = ("mass_kg", "viscous_Ns_per_m", "coulomb_friction_N", "offset_N")


def base_columns(s: Signals) -> np.ndarray:
    sg = s.project(s.sgn_full)[:, 0]
    return np.column_stack([s.a, s.v, sg, np.ones_like(s.v)])


class Candidate:
    name = ""
    n_params = 0
    profile_key: str | None = None
    refine_span = 1.0          # > 1: polish the best grid shape within shape / r .. shape * r

    def shapes(self, s: Signals, residual: np.ndarray, hints: dict) -> list:
        """Values of the shape parameter to try (None: the candidate has none)."""
        return [None]

    def columns(self, s: Signals, shape) -> np.ndarray:
        raise NotImplementedError

    def params(self, coef: np.ndarray, cov: np.ndarray, shape, base: dict) -> tuple[dict, dict]:
        raise NotImplementedError

    def fragment(self, params: dict) -> dict | None:
        return None


def periodogram_peaks(q, y, min_period, max_period, n=3000, top=3):
    """Lomb-Scargle periodogram of y against position q; the top periods (on at most 5000
    samples: enough to place a peak, which the least-squares shape search then refines)."""
    from nanopos_cli.diagnose.periodogram import lombscargle
    step = max(1, len(q) // 5000)
    q, y = q[::step], y[::step]
    periods = np.geomspace(min_period, max_period, n)
    w = 2 * np.pi / periods
    yy = y - y.mean()
    p = lombscargle(q, yy, w)
    order = np.argsort(p)[::-1]
    picks = []
    for i in order:
        if all(abs(math.log(periods[i] / pp)) > 0.05 for pp in picks):
            picks.append(float(periods[i]))
        if len(picks) >= top:
            break
    return picks, periods, p


class _Periodic(Candidate):
    n_params = 2
    with_sign = True
    refine_span = 1.005        # the grid's step (0.5 %): RSS against period has many minima

    def shapes(self, s, residual, hints):
        span = float(np.ptp(s.q))
        # at least 10 samples a period at the highest speed: a shorter "period" is nearly
        # constant along each constant-speed move and would only fit per-move offsets
        lo = max(10 * float(np.max(np.abs(np.diff(s.q_full)))), span / 2000)
        y = residual * np.sign(s.v) if self.with_sign else residual
        peaks, _, _ = periodogram_peaks(s.q, y, lo, span / 3)
        known = [p for p in hints.get("periods_m", []) if lo <= p <= span / 3]
        out = []
        for p0 in peaks + known:
            out += [p0 * f for f in np.linspace(0.97, 1.03, 13)]
        return out

    def columns(self, s, period):
        th = 2 * np.pi * s.win(s.q_raw_full) / period
        c, sn = np.cos(th), np.sin(th)
        if self.with_sign:
            sg = s.win(s.sgn_full)
            return s.project(np.column_stack([sg * c, sg * sn]))
        return s.project(np.column_stack([c, sn]))


class PositionPeriodic(_Periodic):
    """Friction modulated with position: Fc [1 + a cos(2 pi x / P + phi)] sign(v)."""
    name = "position_periodic"
    profile_key = "position_periodic"

    def params(self, coef, cov, period, base):
        c, s = coef
        fc = base["coulomb_friction_N"]
        amp = math.hypot(c, s)
        sd = math.sqrt(max((c * c * cov[0, 0] + s * s * cov[1, 1] + 2 * c * s * cov[0, 1]), 0)
                       ) / max(amp, 1e-300)
        return ({"amplitude": amp / fc, "amplitude_N": amp, "period_m": period,
                 "phase_rad": math.atan2(-s, c)},
                {"amplitude": sd / fc, "amplitude_N": sd})

    def fragment(self, p):
        return {"amplitude": round(p["amplitude"], 5), "period": f"{p['period_m'] * 1e3:.6g} mm",
                "phase": round(p["phase_rad"], 4)}


class Cogging(_Periodic):
    """A conservative force periodic in position, the same in both directions."""
    name = "cogging"
    profile_key = "cogging"
    with_sign = False

    def params(self, coef, cov, period, base):
        # the drive supplies -F_ext = A sin(theta + phi) = A sin(phi) cos + A cos(phi) sin
        c, s = coef
        amp = math.hypot(c, s)
        sd = math.sqrt(max((c * c * cov[0, 0] + s * s * cov[1, 1] + 2 * c * s * cov[0, 1]), 0)
                       ) / max(amp, 1e-300)
        return ({"amplitude_N": amp, "period_m": period, "phase_rad": math.atan2(c, s)},
                {"amplitude_N": sd})

    def fragment(self, p):
        return {"amplitude": f"{p['amplitude_N']:.6g} N", "period": f"{p['period_m'] * 1e3:.6g} mm",
                "phase": round(p["phase_rad"], 4)}


class PositionLinear(Candidate):
    """A spring such as the paper's preload spring: the drive supplies k (x - x0)."""
    name = "position_linear"
    profile_key = "preload_spring"
    n_params = 1

    def columns(self, s, _):
        self._centre = float(s.q.mean())
        return (s.q - self._centre)[:, None]     # linear in the filtered position

    def params(self, coef, cov, _, base):
        # the rest position is not separable from the base model's offset (a constant force):
        # the offset is attributed to the spring, x0 = mean position - offset / k
        k = float(coef[0])
        x0 = self._centre - base["offset_N"] / k if k else self._centre
        return ({"stiffness_N_per_m": k, "rest_position_m": x0},
                {"stiffness_N_per_m": math.sqrt(cov[0, 0])})

    def fragment(self, p):
        if p["stiffness_N_per_m"] <= 0:
            return None
        return {"stiffness": f"{p['stiffness_N_per_m']:.6g} N/m",
                "rest_position": f"{p['rest_position_m'] * 1e3:.6g} mm"}


class DirectionAsymmetry(Candidate):
    """Viscous friction by direction.  (Coulomb friction by direction is the base model's
    offset already: with an offset, F_c+ = F_c + offset and F_c- = F_c - offset.)"""
    name = "direction_asymmetry"
    n_params = 1

    def columns(self, s, _):
        return (s.v * (s.v > 0))[:, None]        # linear in the filtered velocity

    def params(self, coef, cov, _, base):
        dv = float(coef[0])
        fv, fc, off = base["viscous_Ns_per_m"], base["coulomb_friction_N"], base["offset_N"]
        return ({"viscous_pos_Ns_per_m": fv + dv, "viscous_neg_Ns_per_m": fv,
                 "viscous_difference_Ns_per_m": dv,
                 "coulomb_friction_pos_N": fc + off, "coulomb_friction_neg_N": fc - off},
                {"viscous_difference_Ns_per_m": math.sqrt(cov[0, 0])})


class Stribeck(Candidate):
    """Friction that rises at low speed: + dF exp(-(|v| / v_s)^2) sign(v)."""
    name = "stribeck"
    profile_key = "stribeck_rise"
    n_params = 1
    refine_span = 1.12         # about the grid's step

    def shapes(self, s, residual, hints):
        # only speed scales the record has samples at: below the 5th percentile of the fitted
        # speeds (/1.5, where the shape is still 0.1), the column lives on a handful of samples
        # in the accelerations and would fit the filter's transients at the stops
        speed = np.abs(s.v)
        vmax = float(np.max(speed))
        lo = max(vmax * 2e-3, float(np.percentile(speed, 5)) / 1.5)
        return list(np.geomspace(lo, max(vmax * 0.3, 1.5 * lo), 30))

    def columns(self, s, vs):
        return s.project(s.win(s.sgn_full) * np.exp(-(np.abs(s.win(s.v_full)) / vs) ** 2))

    def params(self, coef, cov, vs, base):
        return ({"extra_N": float(coef[0]), "velocity_m_per_s": float(vs)},
                {"extra_N": math.sqrt(cov[0, 0])})

    def fragment(self, p):
        if p["extra_N"] <= 0:
            return None
        return {"extra": f"{p['extra_N']:.6g} N", "velocity": f"{p['velocity_m_per_s']:.6g} m/s"}


class VelocityNonlinear(Candidate):
    """Quadratic drag: + d v |v|."""
    name = "velocity_nonlinear"
    n_params = 1

    def columns(self, s, _):
        v = s.win(s.v_full)
        return s.project(v * np.abs(v))

    def params(self, coef, cov, _, base):
        return {"quadratic_Ns2_per_m2": float(coef[0])}, {"quadratic_Ns2_per_m2":
                                                          math.sqrt(cov[0, 0])}


class TimeDrift(Candidate):
    """A force that drifts with time (temperature): + d t."""
    name = "time_drift"
    n_params = 1

    def columns(self, s, _):
        return (s.t - s.t.mean())[:, None]

    def params(self, coef, cov, _, base):
        return {"drift_N_per_s": float(coef[0])}, {"drift_N_per_s": math.sqrt(cov[0, 0])}


LIBRARY = (PositionPeriodic(), Cogging(), PositionLinear(), DirectionAsymmetry(), Stribeck(),
           VelocityNonlinear(), TimeDrift())


class FrictionMap(Candidate):
    """Friction along the travel with no named form, data-driven: F_c m(x) sign(v), m linear
    between k knots spread evenly over the record's positions (k chosen by blocked
    cross-validation); the factors are relative to the fitted Coulomb friction of the same
    report (m = 1 at the first knot), and ``mean_level_N`` is the friction's mean over the
    record.  Tried only after the named candidates, and dropped when a named one explains as
    much held out (core.py)."""
    name = "friction_map"
    profile_key = "friction_map"
    shape_by_cv = True
    KNOTS = (6, 12, 24, 48)

    def __init__(self):
        self._means: dict = {}
        self._positions: dict = {}

    def shapes(self, s, residual, hints):
        return list(self.KNOTS)

    def n_params_for(self, k) -> int:
        return int(k) - 1

    @staticmethod
    def variable(s) -> np.ndarray:
        """The variable the friction is a function of, at full rate: position."""
        return s.q_raw_full

    def knots(self, s, k) -> np.ndarray:
        u = self.variable(s)[s.idx]
        return np.linspace(float(np.min(u)), float(np.max(u)), int(k))

    def columns(self, s, k):
        from nanopos_cli.physics.interpolation import hats
        knots = self.knots(s, k)
        h = hats(s.win(self.variable(s)), knots)
        self._means[int(k)] = h[s.idx - s.lo].mean(axis=0)
        self._positions[int(k)] = knots
        # knot 0 is the base model's Coulomb friction: the others are relative to it
        return s.project(h[:, 1:] * s.win(s.sgn_full)[:, None])

    def params(self, coef, cov, k, base):
        fc = base["coulomb_friction_N"]
        levels = fc + np.concatenate([[0.0], np.asarray(coef, float)])
        means = self._means.get(int(k))
        mean_level = float(levels @ means) if means is not None else float(levels.mean())
        sd = np.concatenate([[0.0], np.sqrt(np.clip(np.diag(cov), 0, None))])
        pos = self._positions.get(int(k), np.arange(int(k), dtype=float))
        return ({"knots": int(k), "positions_m": [float(x) for x in pos],
                 "factors": [float(v) for v in levels / fc], "mean_level_N": mean_level},
                {"factors": [float(v) for v in sd / fc]})

    def fragment(self, p):
        f = p["factors"]
        if min(f) <= 0:
            return None
        return {"positions": [f"{x * 1e3:.6g} mm" for x in p["positions_m"]],
                "factors": [round(v, 5) for v in f]}


class FrictionDrift(FrictionMap):
    """Friction that changed during the record with no named form (lubrication, temperature):
    F_c m(t) sign(v), m linear between k knots over the record's time (k by blocked
    cross-validation), relative to the fitted Coulomb friction (m = 1 at the first knot).  The
    windowed re-identification of the Coulomb friction against time, as one least-squares fit.
    Tried with the friction map, after the named candidates; the named time form (time_drift)
    is preferred when it does as well held out (core.py)."""
    name = "friction_drift"
    profile_key = "friction_drift"
    KNOTS = (3, 4, 6, 8, 10, 12, 16, 24)

    @staticmethod
    def variable(s) -> np.ndarray:
        return s.t_full

    def params(self, coef, cov, k, base):
        p, sd = super().params(coef, cov, k, base)
        p["times_s"] = p.pop("positions_m")
        return p, sd

    def fragment(self, p):
        f = p["factors"]
        if min(f) <= 0:
            return None
        return {"times": [f"{t:.6g} s" for t in p["times_s"]], "factors": [round(v, 5) for v in f]}



class ForceMap(FrictionMap):
    """A conservative force along the travel with no named form, data-driven: f(x) linear
    between k knots over the record's positions (k by blocked cross-validation), the same in
    both directions of motion.  The drive supplies -f(x); the base model's constant offset is
    attributed to the map (as to a spring), so ``forces_N`` is the force on the stage at each
    knot.  Tried with the friction map, after the named candidates; cogging and a spring are
    preferred when they do as well held out (core.py)."""
    name = "force_map"
    profile_key = "force_map"
    KNOTS = (4, 6, 12, 24, 48)

    def columns(self, s, k):
        from nanopos_cli.physics.interpolation import hats
        knots = self.knots(s, k)
        self._positions[int(k)] = knots
        # knot 0 is the base model's offset: the others are relative to it
        return s.project(hats(s.win(self.variable(s)), knots)[:, 1:])

    def params(self, coef, cov, k, base):
        drive = base["offset_N"] + np.concatenate([[0.0], np.asarray(coef, float)])
        sd = np.concatenate([[0.0], np.sqrt(np.clip(np.diag(cov), 0, None))])
        pos = self._positions.get(int(k), np.arange(int(k), dtype=float))
        return ({"knots": int(k), "positions_m": [float(x) for x in pos],
                 "forces_N": [float(-v) for v in drive]},
                {"forces_N": [float(v) for v in sd]})

    def fragment(self, p):
        return {"positions": [f"{x * 1e3:.6g} mm" for x in p["positions_m"]],
                "forces": [f"{v:.6g} N" for v in p["forces_N"]]}
