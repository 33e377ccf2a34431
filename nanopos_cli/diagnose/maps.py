"""Data-driven effects: friction along the travel and against time, viscous friction along the
travel and against time, friction of position and speed together, and a conservative force
along the travel, each a natural cubic spline through knots chosen by blocked
cross-validation.  Tried after the named candidates (core.py)."""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.effects import Candidate


def _count(k) -> int:
    return len(k) if isinstance(k, tuple) else int(k)


def _key(k):
    return k if isinstance(k, tuple) else int(k)


class FrictionMap(Candidate):
    """Friction along the travel with no named form, data-driven: F_c m(x) sign(v), m a natural
    cubic spline through k knots spread evenly over the record's positions (k chosen by blocked
    cross-validation); the factors are relative to the fitted Coulomb friction of the same
    report (m = 1 at the first knot), and ``mean_level_N`` is the friction's mean over the
    record.  Tried only after the named candidates, and dropped when a named one explains as
    much held out (core.py)."""
    name = "friction_map"
    profile_key = "friction_map"
    shape_by_cv = True
    KNOTS = (6, 12, 24, 48, 96)
    FINER = (8, 16, 32, 64)      # tried beside the best of KNOTS: its neighbours in the grid

    def __init__(self):
        self._means: dict = {}
        self._positions: dict = {}

    def _allowed(self, s, hints, counts) -> list:
        # beside a named ripple (hints["min_period_m"]), knots no closer than its period: a
        # map that can draw the ripple would share its amplitude with it
        period = hints.get("min_period_m") if self.variable is FrictionMap.variable else None
        if not period:
            return list(counts)
        span = float(np.ptp(self.variable(s)[s.idx]))
        return [k for k in counts if span / (k - 1) >= period]

    def shapes(self, s, residual, hints):
        return self._allowed(s, hints, self.KNOTS) or [min(self.KNOTS)]

    def neighbours(self, s, hints, k) -> list:
        """The counts of FINER next to ``k`` in the whole grid (the held-out score is smooth
        in the count: the coarse grid finds the region, its neighbours the best)."""
        grid = sorted(self.KNOTS + self.FINER)
        i = grid.index(k)
        return self._allowed(s, hints, [g for g in grid[max(0, i - 1):i + 2] if g in self.FINER])

    def n_params_for(self, k) -> int:
        return _count(k) - 1

    @staticmethod
    def variable(s) -> np.ndarray:
        """The variable the friction is a function of, at full rate: position."""
        return s.q_raw_full

    @staticmethod
    def acting(s) -> np.ndarray:
        """What the map's factor multiplies, at full rate: the friction state sign(v)."""
        return s.sgn_full

    LEVEL = "coulomb_friction_N"      # the base parameter the factors are relative to
    MEAN_KEY = "mean_level_N"         # its mean over the record, in the parameters
    KNOT_KEY = "positions_m"          # the knots, in the parameters

    def knots(self, s, k) -> np.ndarray:
        if isinstance(k, tuple):          # knots placed (a refined map, or a fitted one)
            return np.asarray(k, float)
        u = self.variable(s)[s.idx]
        return np.linspace(float(np.min(u)), float(np.max(u)), int(k))

    def _knots_of(self, k) -> np.ndarray:
        """The knots of shape ``k`` as its columns were built (placed ones as they are)."""
        return self._positions.get(_key(k), self.knots(None, k) if isinstance(k, tuple)
                                   else np.arange(int(k), dtype=float))

    def columns(self, s, k):
        from nanopos_cli.physics.interpolation import splines
        knots = self.knots(s, k)
        h = splines(s.win(self.variable(s)), knots)
        self._means[_key(k)] = h[s.idx - s.lo].mean(axis=0)
        self._positions[_key(k)] = knots
        # knot 0 is the base model's level: the others are relative to it
        return s.project(h[:, 1:] * s.win(self.acting(s))[:, None])

    def params(self, coef, cov, k, base):
        level = base[self.LEVEL]
        levels = level + np.concatenate([[0.0], np.asarray(coef, float)])
        means = self._means.get(_key(k))
        mean_level = float(levels @ means) if means is not None else float(levels.mean())
        sd = np.concatenate([[0.0], np.sqrt(np.clip(np.diag(cov), 0, None))])
        return ({"knots": _count(k), self.KNOT_KEY: [float(x) for x in self._knots_of(k)],
                 "factors": [float(v) for v in levels / level], self.MEAN_KEY: mean_level},
                {"factors": [float(v) for v in sd / abs(level)]})

    def fragment(self, p):
        f = p["factors"]
        if min(f) <= 0:
            return None
        return {"positions": [f"{x * 1e3:.6g} mm" for x in p["positions_m"]],
                "factors": [round(v, 5) for v in f]}


class FrictionDrift(FrictionMap):
    """Friction that changed during the record with no named form (lubrication, temperature):
    F_c m(t) sign(v), m a natural cubic spline through k knots over the record's time (k by
    blocked cross-validation), relative to the fitted Coulomb friction (m = 1 at the first
    knot).  The windowed re-identification of the Coulomb friction against time, as one
    least-squares fit.
    Tried with the friction map, after the named candidates; the named time form (time_drift)
    is preferred when it does as well held out (core.py)."""
    name = "friction_drift"
    profile_key = "friction_drift"
    KNOTS = (3, 4, 6, 8, 10, 12, 16, 24)
    FINER = (14, 20)
    KNOT_KEY = "times_s"

    @staticmethod
    def variable(s) -> np.ndarray:
        return s.t_full

    def fragment(self, p):
        f = p["factors"]
        if min(f) <= 0:
            return None
        return {"times": [f"{t:.6g} s" for t in p["times_s"]], "factors": [round(v, 5) for v in f]}


class ViscousMap(FrictionMap):
    """Viscous friction along the travel with no named form, data-driven: F_v m(x) v, m a
    natural cubic spline through k knots over the record's positions (k by blocked
    cross-validation), relative to the fitted viscous coefficient (m = 1 at the first knot).
    Tried with the friction map, after the named candidates."""
    name = "viscous_map"
    profile_key = "viscous_map"
    KNOTS = (4, 6, 12, 24, 48)
    FINER = (8, 16, 32)
    LEVEL = "viscous_Ns_per_m"
    MEAN_KEY = "mean_level_Ns_per_m"

    @staticmethod
    def acting(s) -> np.ndarray:
        """What the factor multiplies: the velocity."""
        return s.v_full


class FrictionSpeedMap(FrictionMap):
    """Friction as a function of position and speed together, with no named form:
    (F_c m(x) sign(v) + F_v n(x) v), the friction map's and the viscous map's splines through
    the same k knots along the travel (k by blocked cross-validation).  At each position the
    friction then changes linearly with the speed, by a slope that itself varies along the
    travel: what a contact whose lubrication or preload changes along the screw gives, and
    what neither map alone draws (forward selection takes one effect at a time, and each alone
    explains too little of such a friction to pass).  Tried after the data-driven selection, in
    place of the data-driven effects it chose (joint_map.py: they, each map at its own
    resolution, are kept where it does not do better).  Its parameters are the two maps', and
    so is its stage-profile fragment (friction_map and viscous_map, which the simulator and
    the controller use)."""
    name = "friction_speed_map"
    profile_key = "friction_map"
    KNOTS = (4, 6, 12, 24, 48)
    FINER = (8, 16, 32)

    def __init__(self):
        super().__init__()
        self._viscous = ViscousMap()

    def columns(self, s, k):
        return np.column_stack([super().columns(s, k), self._viscous.columns(s, k)])

    def n_params_for(self, k) -> int:
        return 2 * (_count(k) - 1)

    def params(self, coef, cov, k, base):
        m = _count(k) - 1
        coef, cov = np.asarray(coef, float), np.asarray(cov, float)
        pf, sf = super().params(coef[:m], cov[:m, :m], k, base)
        pv, sv = self._viscous.params(coef[m:], cov[m:, m:], k, base)
        return ({"knots": pf["knots"], "positions_m": pf["positions_m"],
                 "friction_factors": pf["factors"], "viscous_factors": pv["factors"],
                 "mean_level_N": pf["mean_level_N"],
                 "mean_level_Ns_per_m": pv["mean_level_Ns_per_m"]},
                {"friction_factors": sf["factors"], "viscous_factors": sv["factors"]})

    def fragments(self, p):
        """Both maps, or neither (a factor <= 0 in either: the two were fitted together, and
        one alone is another model)."""
        out = {key: self.fragment({"positions_m": p["positions_m"], "factors": p[factors]})
               for key, factors in (("friction_map", "friction_factors"),
                                    ("viscous_map", "viscous_factors"))}
        return out if all(out.values()) else {}


class ViscousDrift(ViscousMap):
    """Viscous friction that changed during the record with no named form (a lubricant
    warming up): F_v m(t) v, m a natural cubic spline through k knots over the record's time
    (k by blocked cross-validation), relative to the fitted viscous coefficient."""
    name = "viscous_drift"
    profile_key = "viscous_drift"
    KNOTS = (3, 6, 12)
    FINER = ()
    KNOT_KEY = "times_s"
    variable = staticmethod(FrictionDrift.variable)
    fragment = FrictionDrift.fragment


class ForceMap(FrictionMap):
    """A conservative force along the travel with no named form, data-driven: f(x) a natural
    cubic spline through k knots over the record's positions (k by blocked cross-validation),
    the same in both directions of motion.  The drive supplies -f(x); the base model's
    constant offset is attributed to the map (as to a spring), so ``forces_N`` is the force on
    the stage at each knot.  Tried with the friction map, after the named candidates; cogging
    and a spring are preferred when they do as well held out (core.py)."""
    name = "force_map"
    profile_key = "force_map"
    KNOTS = (4, 6, 12, 24, 48, 96)

    def columns(self, s, k):
        from nanopos_cli.physics.interpolation import splines
        knots = self.knots(s, k)
        self._positions[_key(k)] = knots
        # knot 0 is the base model's offset: the others are relative to it
        return s.project(splines(s.win(self.variable(s)), knots)[:, 1:])

    def params(self, coef, cov, k, base):
        drive = base["offset_N"] + np.concatenate([[0.0], np.asarray(coef, float)])
        sd = np.concatenate([[0.0], np.sqrt(np.clip(np.diag(cov), 0, None))])
        return ({"knots": _count(k), "positions_m": [float(x) for x in self._knots_of(k)],
                 "forces_N": [float(-v) for v in drive]},
                {"forces_N": [float(v) for v in sd]})

    def fragment(self, p):
        return {"positions": [f"{x * 1e3:.6g} mm" for x in p["positions_m"]],
                "forces": [f"{v:.6g} N" for v in p["forces_N"]]}
