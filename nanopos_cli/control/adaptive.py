"""Adaptive pulse-width control (Yang and Tomizuka 1988, reconstructed; docs/physics.md 4).

The stage is at rest before each pulse k, with error e_k.  The single-pulse model is the
paper's law generalised to  d = b t^p  (the paper: p = 2, X = b t^2).  Width:
    t_k = clip( (|e_k| / b_k)^(1/p_k), t_min, t_max ),  force sign = sign(e_k)

Parameter adaptation algorithm (PAA): recursive least squares with exponential forgetting in
the log domain, theta = [ln b', p] with b' = b t_ref^p (the displacement of a t_ref pulse),
regressor phi = [1, ln(t / t_ref)], measurement ln d:
    eps   = ln d - phi . theta
    K     = P phi / (lambda + phi' P phi)
    theta <- theta + K eps,   P <- (P - K phi' P) / lambda
Why this one:
* the model is linear in theta, so RLS is the optimal recursive estimator, and in the log
  domain every pulse weighs by its relative error, not by t^4 as RLS on b t^2 would;
* forgetting (lambda = 0.8 by default; 0.5 and 0.9 measured in the README) lets b follow friction that varies with position and
  time (the paper's +-15 %);
* p starts at the paper's 2 with a prior standard deviation of 0.7: in the pre-sliding range
  the slide springs back after a short pulse (only slipped elements and the plastic part stay),
  so the small-move law is steeper than t^2 (about t^4 below ~100 nm on the paper stage), and
  a secant on b alone oscillates there; with two pulses of different widths p is measured.
Robustness: b above a floor, p kept in [1.5, 4.5] (what a clip removes from p goes into
ln b, so the model still passes through the latest point); a pulse that moved (almost) nothing or went
backwards, because the contact only deformed and sprang back, counts as a quarter of the
predicted move, so the width grows instead of repeating a useless pulse; moves within the dead
zone are not used otherwise; P is bounded.  With per_direction, a direction's first pulse
starts from the other direction's estimate.  With after_reversal as well, a pulse against the
previous one has a model of its own (keys +-2): fired before the last pulse's spring-back has
ended (the predict rest rule), the same width moves the stage less after a reversal, which
undoes the contact's strain first, than after a pulse the same way.  With a frozen estimate,
e_{k+1} = (1 - d/d_hat) e_k: the loop converges for 0 < d/d_hat < 2.  ``adapt=False`` is the fixed-b baseline (p = 2, b = b0)
on the same code path.

Below the sensor's step (a tolerance finer than the sensor's resolution, on a stage with
pre-sliding) the power law is not what a pulse leaves: the widths come from the model's twin of
the contact instead (``planner``, control/net_move.py), and b reports the planner's width scale
as b0 c^2.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

# the models' keys, as reports name them: per direction (or one shared), and per direction
# after a reversal
KEY_LABELS = {1.0: "+", -1.0: "-", 0.0: "shared", 2.0: "+ after reversal",
              -2.0: "- after reversal"}
PRIOR_LNB_VAR = 9.0        # the prior variance of ln b' (a factor e^3 either way)
P_CAP = 4.0                # P is bounded at this many times its prior variances


@dataclass(frozen=True)
class PulseCommand:
    direction: float      # +1 or -1
    width_s: float
    force_N: float        # signed amplitude


@dataclass
class _Model:
    """One key's model: theta = [ln b', p] and its covariance P (2 x 2, row-major)."""
    lnb: float
    p: float
    P: list
    used: bool = False

    def copy_from(self, other: "_Model") -> None:
        self.lnb, self.p, self.P = other.lnb, other.p, list(other.P)


@dataclass
class AdaptivePulseWidth:
    b0: float                         # preset b of X = b t^2, m/s^2
    amplitude_N: float
    min_width_s: float = 2e-3
    max_width_s: float = 0.2
    b_floor: float = 0.0
    forgetting: float = 0.8
    dead_zone_m: float = 0.0
    per_direction: bool = True
    after_reversal: bool = True
    adapt: bool = True
    exponent_prior_sd: float = 0.7
    t_ref_s: float = 0.02
    exponent_bounds: tuple = (1.5, 4.5)
    history_: list = field(default_factory=list)
    # below the sensor's step: widths from the model's twin of the contact (control/net_move.py)
    planner: object | None = field(default=None, metadata={"internal": True})

    def __post_init__(self) -> None:
        keys = (1.0, -1.0) if self.per_direction else (0.0,)
        if self.per_direction and self.after_reversal:
            keys = (1.0, -1.0, 2.0, -2.0)
        self.keys = keys
        self._amplitude0 = self.amplitude_N
        self._last_direction = 0.0
        lnb = math.log(self.b0 * self.t_ref_s ** 2)
        self._models = {k: self._prior(lnb) for k in keys}

    def fresh(self) -> "AdaptivePulseWidth":
        """The same law as planned, before any pulse: its preset, its amplitude, no history
        (a plan's runs each start from it)."""
        return dataclasses.replace(self, amplitude_N=self._amplitude0, history_=[],
                                   planner=self.planner.fresh() if self.planner else None)

    def _prior(self, lnb: float) -> _Model:
        return _Model(lnb, 2.0, [PRIOR_LNB_VAR, 0.0, 0.0, self.exponent_prior_sd ** 2])

    def _key(self, direction: float) -> float:
        """The key the next pulse in ``direction`` uses."""
        if not self.per_direction:
            return 0.0
        if self.after_reversal and self._last_direction * direction < 0:
            return 2.0 * direction
        return direction

    @property
    def b_(self) -> dict:
        """Quadratic-equivalent b at t_ref for each key, m/s^2 (for reports)."""
        return {k: self._b_of(k, self.t_ref_s) for k in self.keys}

    @property
    def b_labelled(self) -> dict:
        """b_ keyed by KEY_LABELS ("+", "- after reversal", ...)."""
        return {KEY_LABELS[k]: v for k, v in self.b_.items()}

    def _b_of(self, k: float, t: float) -> float:
        if self.planner is not None:       # the model's b scaled as the planner's width scale
            return self.b0 * self.planner.scale(1.0 if k >= 0 else -1.0) ** 2
        m = self._models[k]
        return math.exp(m.lnb + m.p * math.log(t / self.t_ref_s)) / (t * t)

    def b_estimate(self, direction: float, width_s: float | None = None) -> float:
        """b of X = b t^2 that the model implies at ``width_s`` (default t_ref) for the next
        pulse in ``direction``, m/s^2."""
        return self._b_of(self._key(direction), width_s or self.t_ref_s)

    def escalate(self, factor: float, coulomb_N: float, max_amplitude_N: float) -> bool:
        """Raise the amplitude by ``factor`` (at most ``max_amplitude_N``): where the local
        static friction is above the planned amplitude, a pulse of any width only deforms the
        contact, and b was driven to its floor by pulses that never broke away.  The model
        starts again from the preset b scaled as eq. (2), F (F - F_c); False at the maximum."""
        amp = self.amplitude_N
        new = min(amp * factor, max_amplitude_N)
        if new <= amp * (1 + 1e-9):
            return False
        a0 = self._amplitude0
        b_new = self.b0 * new * max(new - coulomb_N, 1e-12) / (a0 * max(a0 - coulomb_N, 1e-12))
        lnb = math.log(b_new * self.t_ref_s ** 2)
        for m in self._models.values():
            m.copy_from(self._prior(lnb))        # a key keeps whether a pulse has used it
        self.amplitude_N = new
        if self.planner is not None:
            self.planner.escalated(new)
        return True

    def at_floor(self, direction: float, width_s: float) -> bool:
        """b is held at its floor: the pulses have stopped moving the stage."""
        t = width_s or self.t_ref_s
        return self._b_of(self._key(direction), t) <= 1.05 * max(self.b_floor, 1e-300)

    def command(self, error_m: float, since_pulse_s: float | None = None) -> PulseCommand:
        """The next pulse; a key's first pulse starts from its nearest used relative (the
        same direction's other key, then the other direction's of the same kind, then its
        other one)."""
        d = 1.0 if error_m >= 0 else -1.0
        if self.planner is not None and self.adapt:
            return PulseCommand(d, self.planner.width(error_m, since_pulse_s),
                                d * self.amplitude_N)
        k = self._key(d)
        m = self._models[k]
        if self.per_direction and not m.used and any(o.used for o in self._models.values()):
            if not self.after_reversal:
                m.copy_from(self._models[-k])
            else:
                twin = math.copysign(3.0 - abs(k), k)
                for other in (twin, -k, -twin):
                    if self._models[other].used:
                        m.copy_from(self._models[other])
                        break
        m.used = True
        w = self.t_ref_s * math.exp((math.log(abs(error_m)) - m.lnb) / m.p)
        w = min(max(w, self.min_width_s), self.max_width_s)
        return PulseCommand(d, w, d * self.amplitude_N)

    def update(self, cmd: PulseCommand, displacement_m: float) -> bool:
        """Feed the measured displacement of the pulse; True when the model was adapted."""
        k = self._key(cmd.direction)
        m = self._models[k]
        width = cmd.width_s
        moved = displacement_m * cmd.direction
        b_before, p_before = self._b_of(k, width), m.p
        expected = b_before * width * width
        adapted = False
        sprang_back = moved < 0.25 * expected
        if self.planner is not None and self.adapt:
            self.planner.update(cmd.direction, width, moved)
            adapted = True
        elif self.adapt and (abs(moved) > self.dead_zone_m or sprang_back):
            floor = math.log(max(self.b_floor, 1e-300) * self.t_ref_s ** 2)
            self._rls(m, math.log(width / self.t_ref_s), math.log(max(moved, 0.25 * expected)),
                      floor)
            adapted = True
        self.history_.append({"width_s": width, "moved_m": moved, "expected_m": expected,
                              "b_before": b_before, "p_before": p_before,
                              "b_after": self._b_of(k, width), "p_after": m.p})
        self._last_direction = cmd.direction
        return adapted

    def _rls(self, m: _Model, phi1: float, y: float, floor: float) -> None:
        """One step of recursive least squares with forgetting on theta = [ln b', p],
        regressor phi = [1, phi1], measurement y; then P bounded (where both its variances
        exceed P_CAP times the prior's), p clipped to its bounds with what the clip took put
        into ln b' (the model still passes through the measurement), ln b' above ``floor``."""
        lam = self.forgetting
        p00, p01, p10, p11 = m.P
        eps = y - (m.lnb + phi1 * m.p)
        q0, q1 = p00 + p01 * phi1, p10 + p11 * phi1           # P phi
        den = lam + q0 + phi1 * q1                            # lam + phi' P phi
        g0, g1 = q0 / den, q1 / den
        t0, t1 = m.lnb + g0 * eps, m.p + g1 * eps
        n00, n01 = (p00 - g0 * q0) / lam, (p01 - g0 * q1) / lam
        n10, n11 = (p10 - g1 * q0) / lam, (p11 - g1 * q1) / lam
        cap0, cap1 = P_CAP * PRIOR_LNB_VAR, P_CAP * self.exponent_prior_sd ** 2
        if n00 > cap0 and n11 > cap1:
            n00, n01, n10, n11 = min(n00, cap0), min(n01, 0.0), min(n10, 0.0), min(n11, cap1)
        lo, hi = self.exponent_bounds
        p_free, t1 = t1, min(max(t1, lo), hi)
        t0 += (p_free - t1) * phi1
        m.lnb, m.p, m.P = max(t0, floor), t1, [n00, n01, n10, n11]

