"""Candidate effects: each a parametrised extension of the force model, linear in its
parameters once its shape parameter (a period, a velocity scale) is fixed.

Each candidate gives regressor columns for the processed signals and turns the fitted
coefficients back into physical parameters.  The base model is
force = M a + Fv v + Fc sign(v) + offset.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.diagnose.signals import Signals

# what each effect is a function of (the attribution's variable names)
EFFECT_VARIABLES = {"position_periodic": ["position", "direction"], "cogging": ["position"],
                    "position_linear": ["position"], "friction_map": ["position", "direction"],
                    "friction_drift": ["time", "direction"], "force_map": ["position"],
                    "viscous_map": ["position", "speed", "direction"],
                    "viscous_drift": ["time", "speed", "direction"],
                    "friction_speed_map": ["position", "speed", "direction"],
                    "direction_asymmetry": ["speed", "direction"],
                    "stribeck": ["speed", "direction"],
                    "velocity_nonlinear": ["speed", "direction"], "time_drift": ["time"],
                    "reversal_transition": ["history", "direction"],
                    "frictional_memory": ["speed", "history", "direction"]}


class Candidate:
    name = ""
    n_params = 0
    profile_key: str | None = None
    refine_span = 1.0          # > 1: polish the best grid shape within shape / r .. shape * r

    def shapes(self, s: Signals, residual: np.ndarray, hints: dict) -> list:
        """Values of the shape parameter to try (None: the candidate has none)."""
        return [None]

    def neighbours(self, s: Signals, hints: dict, shape) -> list:
        """Shapes to try beside the best of ``shapes`` (a finer grid there; none by default)."""
        return []

    def columns(self, s: Signals, shape) -> np.ndarray:
        raise NotImplementedError

    def params(self, coef: np.ndarray, cov: np.ndarray, shape, base: dict) -> tuple[dict, dict]:
        raise NotImplementedError

    def fragment(self, params: dict) -> dict | None:
        return None

    def fragments(self, params: dict) -> dict:
        """The stage-profile effects this candidate's parameters give, by profile key."""
        frag = self.fragment(params) if self.profile_key else None
        return {self.profile_key: frag} if frag else {}


def periodogram_peaks(q, y, min_period, max_period, n=3000, top=3):
    """Lomb-Scargle periodogram of y against position q; the top periods (on at most 5000
    samples: enough to place a peak, which the least-squares shape search then refines)."""
    from nanopos_cli.diagnose.periodogram import lombscargle_grid
    step = max(1, len(q) // 5000)
    q, y = q[::step], y[::step]
    w, p = lombscargle_grid(q, y - y.mean(), 2 * np.pi / max_period, 2 * np.pi / min_period, n)
    periods = 2 * np.pi / w
    order = np.argsort(p)[::-1]
    picks = []
    for i in order:
        if all(abs(math.log(periods[i] / pp)) > 0.05 for pp in picks):
            picks.append(float(periods[i]))
        if len(picks) >= top:
            break
    return picks, periods, p


MIN_CYCLES = 5      # a named ripple needs this many periods over the record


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
        # and at least MIN_CYCLES periods over the record: a few cycles of a long "period" are
        # no evidence of a period (a smooth map along the travel describes them)
        hi = span / MIN_CYCLES
        peaks, _, _ = periodogram_peaks(s.q, y, lo, hi)
        known = [p for p in hints.get("periods_m", []) if lo <= p <= hi]
        out = []
        for p0 in peaks + known:
            out += [p0 * f for f in np.linspace(0.97, 1.03, 13) if p0 * f <= hi]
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
        # linear in the position, filtered as the force was (zero while stuck: project)
        self._centre = float(s.q.mean())
        return s.project(s.win(s.q_raw_full) - self._centre)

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
        return s.project(s.win(s.sgn_full) * np.exp(-(np.abs(s.win(s.v_state_full)) / vs) ** 2))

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
        v = s.win(s.v_state_full)
        return s.project(v * np.abs(v))

    def params(self, coef, cov, _, base):
        return {"quadratic_Ns2_per_m2": float(coef[0])}, {"quadratic_Ns2_per_m2":
                                                          math.sqrt(cov[0, 0])}


class TimeDrift(Candidate):
    """A force that drifts with time (temperature): + d t."""
    name = "time_drift"
    n_params = 1

    def columns(self, s, _):
        return s.project(s.win(s.t_full) - s.t.mean())

    def params(self, coef, cov, _, base):
        return {"drift_N_per_s": float(coef[0])}, {"drift_N_per_s": math.sqrt(cov[0, 0])}


class ReversalTransition(Candidate):
    """Friction that builds up (or falls) over the travel after each change of direction or
    start from rest: + dF exp(-s / s_0) sign(v), s the travel since then (Dahl's transition,
    seen over millimetres: a ball guide's rolling elements re-seating, a lubricant film)."""
    name = "reversal_transition"
    n_params = 1
    refine_span = 1.15         # about the grid's step

    def shapes(self, s, residual, hints):
        # from a few of the fastest moves' samples (shorter lies within the filter's support
        # of the stop, where nothing is fitted) to a tenth of the travel
        step = float(np.max(np.abs(np.diff(s.q_full))))
        lo = max(20 * step, float(np.ptp(s.q)) * 1e-3)
        return list(np.geomspace(lo, max(float(np.ptp(s.q)) * 0.1, 2 * lo), 20))

    def columns(self, s, length_m):
        from nanopos_cli.diagnose.attribution import history
        travel, _ = history(s.t_full, s.q_raw_full, s.sgn_full)
        return s.project(s.win(s.sgn_full * np.exp(-travel / length_m)))

    def params(self, coef, cov, length_m, base):
        return ({"extra_N": float(coef[0]), "length_m": float(length_m)},
                {"extra_N": math.sqrt(cov[0, 0])})


class FrictionalMemory(Candidate):
    """Low-speed friction that follows the speed with a lag (frictional memory: Hess and Soom;
    Armstrong-Helouvry's seven-parameter model, the Stribeck term at a lagged speed):
    + [a exp(-(|v| / v_s)^2) + b exp(-(u / v_s)^2)] sign(v), u the speed through a first-order
    lag of time constant tau.  Both parts free: a Stribeck rise at the present speed, and what
    the friction's memory of the speed adds or takes after each change of speed."""
    name = "frictional_memory"
    n_params = 2
    LAGS_S = (0.02, 0.05, 0.1, 0.2, 0.35, 0.6)

    def __init__(self, present: bool = True):
        # beside a chosen stribeck the present part is its column again: the lagged part alone
        self.present = present
        self.n_params = 2 if present else 1

    def shapes(self, s, residual, hints):
        speeds = Stribeck().shapes(s, residual, hints)[::4]
        dt = float(np.median(np.diff(s.t_full)))
        return [(lag, vs) for lag in self.LAGS_S if lag > 5 * dt for vs in speeds]

    def columns(self, s, shape):
        from scipy.signal import lfilter
        lag, vs = shape
        speed = np.abs(s.v_state_full)
        k = 1.0 - math.exp(-float(np.median(np.diff(s.t_full))) / lag)
        u = lfilter([k], [1.0, k - 1.0], speed, zi=[speed[0] * (1.0 - k)])[0]
        sg = s.sgn_full
        cols = [sg * np.exp(-(u / vs) ** 2)]
        if self.present:
            cols.insert(0, sg * np.exp(-(speed / vs) ** 2))
        return s.project(s.win(np.column_stack(cols)))

    def params(self, coef, cov, shape, base):
        lag, vs = shape
        k = 1 if self.present else 0
        return ({"present_N": float(coef[0]) if k else 0.0, "lagged_N": float(coef[k]),
                 "lag_s": float(lag), "velocity_m_per_s": float(vs)},
                {"present_N": math.sqrt(cov[0, 0]) if k else 0.0,
                 "lagged_N": math.sqrt(cov[k, k])})


LIBRARY = (PositionPeriodic(), Cogging(), PositionLinear(), DirectionAsymmetry(), Stribeck(),
           VelocityNonlinear(), TimeDrift())


def history_library(chosen: list[str]) -> tuple:
    """The effects of the motion's history, tried last, on top of the named and data-driven
    ones (a map or a drift describes the same record's position or time as well, the
    excitation repeating its moves: a history effect taken first would stand in for part of
    them); the frictional memory without its present part beside a chosen ``stribeck``."""
    return (ReversalTransition(), FrictionalMemory(present="stribeck" not in chosen))
