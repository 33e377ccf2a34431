"""Adaptive pulse-width control (Yang and Tomizuka 1988, reconstructed; physics.md 4).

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.control.adaptive_rls import rls_step

# the models' keys, as reports name them: per direction (or one shared), and per direction
# after a reversal
KEY_LABELS = {1.0: "+", -1.0: "-", 0.0: "shared", 2.0: "+ after reversal",
              -2.0: "- after reversal"}


@dataclass(frozen=True)
class PulseCommand:
    direction: float      # +1 or -1
    width_s: float
    force_N: float        # signed amplitude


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
    theta_: dict = field(default_factory=dict)
    P_: dict = field(default_factory=dict)
    history_: list = field(default_factory=list)

    def __post_init__(self) -> None:
        keys = (1.0, -1.0) if self.per_direction else (0.0,)
        if self.per_direction and self.after_reversal:
            keys = (1.0, -1.0, 2.0, -2.0)
        for k in keys:
            self.theta_[k] = np.array([math.log(self.b0 * self.t_ref_s ** 2), 2.0])
            self.P_[k] = self._P0()
        self._used: set = set()
        self._amplitude0 = self.amplitude_N
        self._last_direction = 0.0

    def _P0(self) -> np.ndarray:
        # ln b' prior sd 3 (a factor 20: a preset is a guess), p prior sd exponent_prior_sd
        return np.diag([9.0, self.exponent_prior_sd ** 2])

    def _key(self, direction: float) -> float:
        """The model the next pulse in ``direction`` uses: one per direction, and with
        ``after_reversal`` one more for a pulse against the previous one (keys +-2): the
        contact it starts from is strained the other way and takes more of the pulse."""
        if not self.per_direction:
            return 0.0
        if self.after_reversal and self._last_direction * direction < 0:
            return 2.0 * direction
        return direction

    def _relatives(self, k: float) -> list:
        """Where a key's first pulse starts from, nearest first: the same direction's other
        key, then the other direction's of the same kind, then its other one."""
        if not self.after_reversal:
            return [-k]
        twin = math.copysign(3.0 - abs(k), k)
        return [twin, -k, -twin]

    @property
    def b_(self) -> dict:
        """Quadratic-equivalent b at t_ref for each key, m/s^2 (for reports)."""
        return {k: self._b_of(k, self.t_ref_s) for k in self.theta_}

    @property
    def b_labelled(self) -> dict:
        """b_ keyed by KEY_LABELS ("+", "- after reversal", ...)."""
        return {KEY_LABELS[k]: v for k, v in self.b_.items()}

    def _b_of(self, k: float, t: float) -> float:
        lnb, p = self.theta_[k]
        return math.exp(lnb + p * math.log(t / self.t_ref_s)) / t ** 2

    def b_estimate(self, direction: float, width_s: float | None = None) -> float:
        """b of X = b t^2 that the model implies at ``width_s`` (default t_ref) for the next
        pulse in ``direction``, m/s^2."""
        return self._b_of(self._key(direction), width_s or self.t_ref_s)

    def exponent(self, direction: float) -> float:
        return float(self.theta_[self._key(direction)][1])

    def predict(self, direction: float, width_s: float) -> float:
        return self._b_of(self._key(direction), width_s) * width_s ** 2

    def escalate(self, factor: float, coulomb_N: float, max_amplitude_N: float) -> bool:
        """Raise the amplitude by ``factor`` (at most ``max_amplitude_N``): where the local
        static friction is above the planned amplitude, a pulse of any width only deforms the
        contact, and b was driven to its floor by pulses that never broke away.  The model
        starts again from the preset b scaled as eq. (2), F (F - F_c); False at the maximum."""
        new = min(self.amplitude_N * factor, max_amplitude_N)
        if new <= self.amplitude_N * (1 + 1e-9):
            return False
        a0 = self._amplitude0
        b_new = self.b0 * new * max(new - coulomb_N, 1e-12) / (a0 * max(a0 - coulomb_N, 1e-12))
        for k in self.theta_:
            self.theta_[k] = np.array([math.log(b_new * self.t_ref_s ** 2), 2.0])
            self.P_[k] = self._P0()
        self.amplitude_N = new
        return True

    def at_floor(self, direction: float, width_s: float) -> bool:
        """b is held at its floor: the pulses have stopped moving the stage."""
        return self.b_estimate(direction, width_s) <= 1.05 * max(self.b_floor, 1e-300)

    def command(self, error_m: float) -> PulseCommand:
        d = 1.0 if error_m >= 0 else -1.0
        k = self._key(d)
        if self.per_direction and k not in self._used and self._used:
            other = next(j for j in self._relatives(k) if j in self._used)
            self.theta_[k] = self.theta_[other].copy()
            self.P_[k] = self.P_[other].copy()
        self._used.add(k)
        lnb, p = self.theta_[k]
        w = self.t_ref_s * math.exp((math.log(abs(error_m)) - lnb) / p)
        w = min(max(w, self.min_width_s), self.max_width_s)
        return PulseCommand(d, w, d * self.amplitude_N)

    def update(self, cmd: PulseCommand, displacement_m: float) -> bool:
        """Feed the measured displacement of the pulse; True when the model was adapted."""
        k = self._key(cmd.direction)
        moved = displacement_m * cmd.direction
        expected = self._b_of(k, cmd.width_s) * cmd.width_s ** 2
        rec = {"width_s": cmd.width_s, "moved_m": moved, "expected_m": expected,
               "b_before": self._b_of(k, cmd.width_s), "p_before": float(self.theta_[k][1])}
        adapted = False
        sprang_back = moved < 0.25 * expected
        if self.adapt and (abs(moved) > self.dead_zone_m or sprang_back):
            y = math.log(max(moved, 0.25 * expected))
            phi1 = math.log(cmd.width_s / self.t_ref_s)          # phi = [1, ln(t / t_ref)]
            th, P = self.theta_[k], self.P_[k]
            caps = self._P0().diagonal() * 4                      # no wind-up of P
            floor = math.log(max(self.b_floor, 1e-300) * self.t_ref_s ** 2)
            t0, t1, p00, p01, p10, p11 = rls_step(
                float(th[0]), float(th[1]), float(P[0, 0]), float(P[0, 1]), float(P[1, 0]),
                float(P[1, 1]), phi1, y, self.forgetting, float(caps[0]), float(caps[1]),
                *map(float, self.exponent_bounds), floor)
            self.theta_[k] = np.array([t0, t1])
            self.P_[k] = np.array([[p00, p01], [p10, p11]])
            adapted = True
        rec["b_after"] = self._b_of(k, cmd.width_s)
        rec["p_after"] = float(self.theta_[k][1])
        self.history_.append(rec)
        self._last_direction = cmd.direction
        return adapted
