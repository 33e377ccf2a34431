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

from nanopos_cli.control import adaptive_kernel as K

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
    history_: list = field(default_factory=list)

    def __post_init__(self) -> None:
        keys = (1.0, -1.0) if self.per_direction else (0.0,)
        if self.per_direction and self.after_reversal:
            keys = (1.0, -1.0, 2.0, -2.0)
        self.keys = keys
        A = self.state = np.zeros(K.STATE_SIZE)      # the law's state (adaptive_kernel.py)
        A[[K.G_AMP, K.G_AMP0, K.G_B0, K.G_MIN_W, K.G_MAX_W, K.G_B_FLOOR, K.G_LAM, K.G_DEAD,
           K.G_PER_DIR, K.G_AFTER_REV, K.G_ADAPT, K.G_PRIOR_VAR, K.G_T_REF, K.G_P_LO,
           K.G_P_HI]] = (
            self.amplitude_N, self.amplitude_N, self.b0, self.min_width_s, self.max_width_s,
            self.b_floor, self.forgetting, self.dead_zone_m, self.per_direction,
            self.after_reversal, self.adapt, self.exponent_prior_sd ** 2, self.t_ref_s,
            *self.exponent_bounds)
        lnb = math.log(self.b0 * self.t_ref_s ** 2)
        for k in keys:
            A[K.slot(k) + K.EXISTS] = 1.0
            K.reset_key(A, k, lnb)

    @property
    def theta_(self) -> dict:
        """Each key's theta = [ln b', p] (views of the state)."""
        return {k: self.state[K.slot(k) + K.TH:K.slot(k) + K.TH + 2] for k in self.keys}

    @property
    def P_(self) -> dict:
        """Each key's P (2 x 2 copies)."""
        return {k: self.state[K.slot(k) + K.PP:K.slot(k) + K.PP + 4].reshape(2, 2).copy()
                for k in self.keys}

    @property
    def b_(self) -> dict:
        """Quadratic-equivalent b at t_ref for each key, m/s^2 (for reports)."""
        return {k: self._b_of(k, self.t_ref_s) for k in self.keys}

    @property
    def b_labelled(self) -> dict:
        """b_ keyed by KEY_LABELS ("+", "- after reversal", ...)."""
        return {KEY_LABELS[k]: v for k, v in self.b_.items()}

    def _b_of(self, k: float, t: float) -> float:
        return K.b_of(self.state, k, t)

    def b_estimate(self, direction: float, width_s: float | None = None) -> float:
        """b of X = b t^2 that the model implies at ``width_s`` (default t_ref) for the next
        pulse in ``direction``, m/s^2."""
        return self._b_of(K.key_of(self.state, direction), width_s or self.t_ref_s)

    def exponent(self, direction: float) -> float:
        return float(self.state[K.slot(K.key_of(self.state, direction)) + K.TH + 1])

    def predict(self, direction: float, width_s: float) -> float:
        return self._b_of(K.key_of(self.state, direction), width_s) * width_s ** 2

    def escalate(self, factor: float, coulomb_N: float, max_amplitude_N: float) -> bool:
        """Raise the amplitude by ``factor`` (at most ``max_amplitude_N``): where the local
        static friction is above the planned amplitude, a pulse of any width only deforms the
        contact, and b was driven to its floor by pulses that never broke away.  The model
        starts again from the preset b scaled as eq. (2), F (F - F_c); False at the maximum."""
        raised = K.escalate(self.state, factor, coulomb_N, max_amplitude_N)
        self.amplitude_N = float(self.state[K.G_AMP])
        return raised

    def at_floor(self, direction: float, width_s: float) -> bool:
        """b is held at its floor: the pulses have stopped moving the stage."""
        return K.at_floor(self.state, direction, width_s)

    def command(self, error_m: float) -> PulseCommand:
        return PulseCommand(*K.command(self.state, error_m))

    def update(self, cmd: PulseCommand, displacement_m: float) -> bool:
        """Feed the measured displacement of the pulse; True when the model was adapted."""
        rec = np.empty(K.RECORD_SIZE)
        adapted = K.update(self.state, cmd.direction, cmd.width_s, displacement_m, rec)
        self.record(rec)
        return adapted

    def record(self, rec) -> None:
        """A pulse's record (adaptive_kernel.update's) into history_."""
        self.history_.append({"width_s": float(rec[0]), "moved_m": float(rec[1]),
                              "expected_m": float(rec[2]), "b_before": float(rec[3]),
                              "p_before": float(rec[4]), "b_after": float(rec[5]),
                              "p_after": float(rec[6])})
