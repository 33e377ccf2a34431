"""Pulses planned for moves below the pre-sliding range: the controller's model of the contact
(a twin of the stage's), asked what net move a width leaves once the slide has sprung back.

Below a few tens of nanometres the law X = b t^2 no longer says what a pulse leaves behind.
The slide moves b t^2 while the force lasts, then its pre-sliding contact springs back: on the
paper stage a pulse shorter than about 11 ms returns almost all of its 35 nm, and the net move
then rises steeply (2 nm at 12 ms, 10 nm at 14 ms, 17 nm at 15 ms; beyond, what it moved less
a spring-back of about 45 nm).  What a width leaves also depends on how the last pulses
strained the contact (a few nanometres at 10 to 14 ms, more after a reversal).  So the plan asks the model itself:

* the twin: the controller's model plant (control/rest.py RestModel: the profile without
  scatter) taken through the same pulses as the stage, from a contact strained the way the P
  phase last pushed it, each pulse followed by its rest;
* the width: the twin's net move is found for the wanted move by bisection over the width
  (each trial a clone of the twin, 0.1 ms of compiled simulation), in the twin's time units,
  then divided by the stage's width scale c;
* the width scale: d_stage(t) = d_twin(c t), c = sqrt(b_stage / b_model) (friction that
  varies with position and time changes the drive's acceleration, not the contact's shape),
  one per direction, estimated by recursive least squares on ln c with forgetting, from the
  width at which the twin would have made the measured move.  A move too small to tell the
  width (the contact only deformed) bounds c from above: the next width for a larger move
  grows.

Library code: no backend, no terminal.
"""

from __future__ import annotations

import copy
import math

import numpy as np

BISECTIONS = 14            # log-width bisection steps: a relative width of 3e-4
SCALE_PRIOR_SD = 0.1       # of ln c: the friction's scatter (+-15 %) changes b by +-12 %
SCALE_NOISE_SD = 0.02      # of one measured ln c: the contact's scatter (+-6 %), the estimate
SCALE_BOUNDS = (0.5, 2.0)
NULL_STEP = math.log(1.05)  # ln c taken off after a null pulse for a move below the informative


class NetMovePlanner:
    """Widths for wanted net moves from the twin, and the stage's width scale per direction.

    ``model`` is a control.rest.RestModel (its ``preloaded`` plant, its ``bias_N`` and rest
    horizon); ``direction`` the way the contact was last strained (the P phase's motion);
    ``min_scale`` the law's floor (sqrt of its b floor over b0: a scale held there means the
    pulses no longer break away).

    The twin is kept at the end of the last pulse; a pulse fired ``since_s`` later (the rest
    rule may fire it while the last one still springs back) starts from the twin advanced by
    that long.  A net move is rest to rest: the rest after the pulse less the rest without
    it."""

    def __init__(self, model, amplitude_N: float, min_width_s: float, max_width_s: float,
                 forgetting: float, direction: float, min_scale: float = 0.5):
        self.model, self.amplitude_N = model, amplitude_N
        self.bounds = (min(min_scale, SCALE_BOUNDS[0]), SCALE_BOUNDS[1])
        self.min_width_s, self.max_width_s = min_width_s, max_width_s
        self.forgetting = forgetting
        self._start = model.preloaded(direction)
        self._amplitude0 = amplitude_N
        self.reset()
        self._floor = self._floor0 = {d: self._informative_m(d) for d in (1.0, -1.0)}

    @classmethod
    def for_law(cls, law, model, forward: bool) -> "NetMovePlanner":
        """The planner of a control.adaptive law (its amplitude, widths, forgetting and b
        floor) after a P phase forward (+x) or back."""
        return cls(model, law.amplitude_N, law.min_width_s, law.max_width_s, law.forgetting,
                   1.0 if forward else -1.0, math.sqrt(law.b_floor / law.b0))

    def fresh(self) -> "NetMovePlanner":
        twin = copy.copy(self)
        twin.amplitude_N, twin._floor = self._amplitude0, self._floor0
        twin.reset()
        return twin

    def reset(self) -> None:
        """Before any pulse: the twin at its start, c = 1."""
        self.twin = self._start.clone()
        self._scales()

    def _scales(self) -> None:
        self._base = self._rest0 = None
        self._wanted = 0.0
        self.lnc = {1.0: 0.0, -1.0: 0.0}
        self.var = {1.0: SCALE_PRIOR_SD ** 2, -1.0: SCALE_PRIOR_SD ** 2}
        self.used = {1.0: False, -1.0: False}

    def restart(self, direction: float) -> None:
        """Before the first pulse: the contact last strained in ``direction`` (the P
        phase's last force; 0: not known, a virgin contact)."""
        self._start = self.model.preloaded(direction) if direction else self.model.virgin
        self.twin = self._start.clone()

    def escalated(self, amplitude_N: float) -> None:
        """The law's amplitude changed: the scales start again (the twin keeps the contact's
        history), and the informative move is the new amplitude's."""
        self.amplitude_N = amplitude_N
        self._scales()
        self._floor = {d: self._informative_m(d) for d in (1.0, -1.0)}

    def scale(self, direction: float) -> float:
        return math.exp(self.lnc[direction])

    def _rest(self, plant) -> float:
        p = plant.clone()
        p.advance(0.0, self.model.horizon_s)
        return p.xs

    def _pulse(self, plant, width_s: float, direction: float) -> None:
        plant.advance(direction * self.amplitude_N + self.model.bias_N, width_s)

    def net_move(self, width_s: float, direction: float, base=None, rest0=None) -> float:
        """The twin's net move (m, along ``direction``) after a pulse of ``width_s`` (model
        units) from ``base`` (default: the twin at rest) whose rest without it is ``rest0``."""
        if base is None:
            base = self.twin
        if rest0 is None:
            rest0 = self._rest(base)
        p = base.clone()
        self._pulse(p, width_s, direction)
        return (self._rest(p) - rest0) * direction

    def model_width(self, move_m: float, direction: float, base, rest0: float) -> float:
        """The twin's width for a net move of ``move_m`` (> 0), by bisection in log width
        between half the law's shortest and twice its longest pulse."""
        lo, hi = math.log(self.min_width_s * 0.5), math.log(self.max_width_s * 2.0)
        if self.net_move(math.exp(lo), direction, base, rest0) >= move_m:
            return math.exp(lo)
        if self.net_move(math.exp(hi), direction, base, rest0) <= move_m:
            return math.exp(hi)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            if self.net_move(math.exp(mid), direction, base, rest0) < move_m:
                lo = mid
            else:
                hi = mid
        return math.exp(0.5 * (lo + hi))

    def width(self, error_m: float, since_s: float | None = None) -> float:
        """The stage's width for the move ``error_m`` (signed) of a pulse fired ``since_s``
        after the last one ended (None: from rest), clipped to the law's range; a direction's
        first pulse takes the other direction's scale where it has one."""
        d = 1.0 if error_m >= 0 else -1.0
        if not self.used[d] and self.used[-d]:
            self.lnc[d], self.var[d] = self.lnc[-d], self.var[-d]
        self.used[d] = True
        base = self.twin.clone()
        base.advance(0.0, self.model.horizon_s if since_s is None else max(since_s, 0.0))
        self._base, self._rest0, self._wanted = base, self._rest(base), abs(error_m)
        w = self.model_width(abs(error_m), d, base, self._rest0) / self.scale(d)
        return min(max(w, self.min_width_s), self.max_width_s)

    def _informative_m(self, direction: float) -> float:
        """The smallest net move that tells the width: where the twin's net move rises
        fastest against the width (its local exponent d ln X / d ln t is largest), below it
        the contact only deforms and springs back.  From the twin's start (once per plan)."""
        ws = np.geomspace(self.min_width_s, self.max_width_s, 64)
        rest0 = self._rest(self.twin)
        x = np.array([self.net_move(w, direction, self.twin, rest0) for w in ws])
        ok = x > 0
        if ok.sum() < 3:
            return float("inf")
        lw, lx = np.log(ws[ok]), np.log(x[ok])
        slope = np.diff(lx) / np.diff(lw)
        return float(x[ok][int(np.argmax(slope)) + 1])

    def update(self, direction: float, width_s: float, moved_m: float) -> None:
        """The measured net move (m, along ``direction``) of the pulse just planned (``width``
        called first): the scale from the twin's width for it, or its bound when the move was
        too small to tell and under half the wanted one (between, c stays); then the twin
        takes the pulse the scale now says was fired."""
        d = direction
        base, rest0 = self._base, self._rest0
        if base is None:
            base = self.twin.clone()
            base.advance(0.0, self.model.horizon_s)
            rest0 = self._rest(base)
        floor = self._floor[d]
        if moved_m >= floor:
            lnc_obs = math.log(self.model_width(moved_m, d, base, rest0) / width_s)
            lam, r = self.forgetting, SCALE_NOISE_SD ** 2
            k = self.var[d] / (self.var[d] + r)
            self.lnc[d] += k * (lnc_obs - self.lnc[d])
            self.var[d] = (1 - k) * self.var[d] / lam
        elif moved_m < 0.5 * self._wanted:
            # the contact only deformed: c was at most what makes this width's move the
            # informative one (for a wanted move below that, one step of NULL_STEP less)
            bound = math.log(self.model_width(floor, d, base, rest0) / width_s)
            self.lnc[d] = min(self.lnc[d] - NULL_STEP, bound) if self._wanted < floor \
                else min(self.lnc[d], bound)
        lo, hi = (math.log(b) for b in self.bounds)
        self.lnc[d] = min(max(self.lnc[d], lo), hi)
        self.twin = base.clone()
        self._pulse(self.twin, width_s * self.scale(d), d)
        self._base = self._rest0 = None
