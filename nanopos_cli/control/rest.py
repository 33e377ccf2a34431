"""Where the stage will rest, before it does: the spring-back the model predicts after a pulse,
fitted to the readings as they come (issue 15).

After a pulse the drive coasts to a macro stop; then the slide's pre-sliding contact springs
back (on the paper stage a damped oscillation: 723 t reflected mass on 2.3 N/um, period 3.8 s,
decay 0.67 /s; the last nanometres take seconds).  Waiting for a window of stable readings
spends most of a positioning there.  Instead:

* the controller's model (its profile, without scatter) is run through the same pulse from rest:
  its coasting time to the stop and the shape of its spring-back y(tau) (1 at the stop, 0 at
  rest, the Maxwell-slip hysteresis included: a saturated contact's return is not the linear
  oscillation, by up to 7 % of its amplitude);
* the readings after the stop are fitted by  x(t) = x_rest + D y(t - t_stop)  (linear least
  squares in x_rest and D: the amplitude is free, since friction scatter changes it), with the
  standard error of x_rest from the residual (never below the sensor's own noise and
  quantisation);
* a sequential rule (``decide``) ends the observation as soon as the answer is known: stop,
  within tolerance both at rest and now, with 3 standard errors to spare; or pulse again,
  clearly outside and known well enough to plan the width; else read on.

The shape is the model's from a virgin contact.  Whether that is good enough depends on the
stage, and ``history_spread`` says so before anything moves: the same pulses run from a contact
fully slipped with the pulse and against it.  On the paper stage (pre-sliding range 44 nm)
every pulse longer than a few ms slips the contact through and the three histories agree to
19 % of the spring-back at worst (a 13 ms pulse); on paper-slide (a range of micrometres) they
differ by 90 % and more: there the prediction would be wrong by tens of nanometres, and
positioning uses the window rule (``rest: auto``).

Measured on the paper stage (8 seeds, pulses of 2 to 60 ms, 1 kHz readings): the rest position
after 0.6 s to 2.0 nm RMS, after 1 s to 0.7 nm (the linear oscillation alone: 2.7 nm, biased
by the hysteresis).  Library code: no backend, no terminal.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from nanopos_cli.config.params import effects_of, plant_params
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.control.rest_fit import PULSE, READ_ON, STOP, decide_code
from nanopos_cli.control.rest_fit import fit as _fit
from nanopos_cli.physics.plant import Plant

SHAPE_DT_S = 0.01        # the model's spring-back is tabulated at this step (interpolated)
K_SIGMA = 3.0            # standard errors kept to spare in both decisions
PLAN_PRECISION = 0.15    # a pulse is planned once the error is known to this fraction
PRELOAD_WIDTH_TAU = 0.3  # the histories' preloading pulse: this many M / c long
HISTORY_SPREAD_MAX = 0.3  # rest: auto predicts where the histories agree to this fraction


@dataclass(frozen=True)
class SpringBack:
    """The model's answer for one pulse: the coasting time from the pulse's end to the stop,
    and the spring-back after it, y(tau) on a grid (1 at the stop, 0 at rest)."""
    stop_after_s: float
    tau_s: np.ndarray
    shape: np.ndarray
    amplitude_m: float          # the model's spring-back, stop to rest, m (signed)

    def y(self, tau_s: np.ndarray) -> np.ndarray:
        if self.shape.size == 0:
            return np.zeros_like(tau_s)
        return np.interp(tau_s, self.tau_s, self.shape, left=1.0, right=0.0)


@dataclass(frozen=True)
class RestEstimate:
    position_m: float        # where the stage will rest
    now_m: float             # where the fit puts it at the last reading
    se_m: float              # standard error of position_m
    samples: int
    consistent: bool         # the residual is no larger than the sensor's noise allows


class RestModel:
    """The controller's model of what follows a pulse at the target ``at_m``: the profile
    without scatter and with its declared effects only (an undeclared one is unknown to the
    controller); its pulses carry the feed-forward ``bias_N`` the controller adds (which
    cancels the declared conservative force there while the pulse lasts; during the coast the
    force acts, as on the stage)."""

    def __init__(self, profile: StageProfile, observe_s: float = 5.0, at_m: float = 0.0,
                 bias_N: float = 0.0):
        # a declared dwell stiction only delays a breakaway, and the controller's amplitude is
        # above the aged static friction by design (position.py): the model's pulses break away
        e = dataclasses.replace(effects_of(profile, declared_only=True), dwell_stiction=None)
        self.params = dataclasses.replace(plant_params(profile), macro_scatter=0.0,
                                          micro_scatter=0.0, effects=e)
        self.at_m, self.bias_N = at_m, bias_N
        s = profile.sensor
        # one reading's spread: noise and the quantiser (q^2 / 12)
        self.reading_sd_m = math.sqrt(s.noise_rms ** 2 + s.resolution ** 2 / 12.0)
        p = self.params
        c = p.friction.viscous_Ns_per_m + (p.presliding.damping_Ns_per_m if p.presliding else 0)
        self.tau_m_s = p.mass_kg / max(c, 1e-12)
        # the shape is tabulated as far as anyone observes; the rest position comes from a
        # longer run (the spring-back decays at c / 2M or faster: 24 M / c leave 6e-6 of it)
        self.observe_s = observe_s
        self.horizon_s = max(observe_s, min(120.0, 24.0 * self.tau_m_s))
        self._cache: dict[tuple[float, float], SpringBack] = {}
        # the model's plant at rest at the target, never moved (each pulse runs on a clone),
        # and the shape's grid
        self.virgin = Plant(self.params, x0_m=self.at_m)
        self.tau_s = np.arange(int(math.ceil(self.observe_s / SHAPE_DT_S)) + 1) * SHAPE_DT_S

    def after_pulse(self, force_N: float, width_s: float) -> SpringBack:
        key = (float(f"{force_N:.4g}"), float(f"{width_s:.3g}"))   # 4 and 3 digits: one shape
        if key not in self._cache:
            if len(self._cache) > 512:
                self._cache.clear()
            self._cache[key] = self._simulate(self.virgin.clone(), *key)
        return self._cache[key]

    def largest_amplitude_m(self, force_N: float, max_width_s: float) -> float:
        """The largest spring-back the model knows: after its longest pulse, m (>= 0)."""
        return abs(self.after_pulse(abs(force_N), max_width_s).amplitude_m)

    def _spread(self, force_N: float, widths_s: tuple) -> float:
        """See history_spread (which caches it)."""
        if self.params.presliding is None:
            return 0.0
        starts = [self.virgin.clone(), self.preloaded(1.0),
                  self.preloaded(-1.0)]
        worst = 0.0
        for w in widths_s:
            amps = [self._simulate(p.clone(), force_N, w, shape=False).amplitude_m
                    for p in starts]
            top = max(abs(a) for a in amps)
            if top > 0:
                worst = max(worst, (max(amps) - min(amps)) / top)
        return worst

    def preloaded(self, direction: float) -> Plant:
        """A plant at rest after a long pulse in ``direction`` (its contact fully slipped)."""
        p = self.virgin.clone()
        p.advance(direction * 1.25 * self.params.friction.static_N + self.bias_N,
                  PRELOAD_WIDTH_TAU * self.tau_m_s)
        p.advance(0.0, self.horizon_s)
        return p

    def _simulate(self, plant: Plant, force_N: float, width_s: float,
                  shape: bool = True) -> SpringBack:
        tau = self.tau_s if shape else self.tau_s[:1]
        # the plant's own steps (exact within each), read at SHAPE_DT_S by a cubic Hermite
        # through the steps' end points and velocities (as the simulator's fine captures)
        t_end, t_stop, xs, x_rest = plant.pulse_response(force_N + self.bias_N, width_s, tau,
                                                         self.horizon_s)
        amp = xs[0] - x_rest
        if abs(amp) < 1e-15 or not shape:
            return SpringBack(t_stop - t_end, tau[:0], tau[:0], float(amp))
        return SpringBack(t_stop - t_end, tau, (xs - x_rest) / amp, float(amp))


_SPREADS: dict[tuple, float] = {}


def history_spread(model: RestModel, force_N: float, widths_s) -> float:
    """How much the contact's history changes the spring-back: over these pulse widths, the
    largest range of the amplitudes from three histories (virgin, fully slipped with the
    pulse, against it), as a fraction of the largest amplitude (0 without pre-sliding).
    Cached per model and widths (a Monte Carlo plans the same run many times)."""
    force = float(f"{abs(force_N):.4g}")
    widths = tuple(float(f"{w:.4g}") for w in widths_s)
    key = (model.params, model.at_m, model.bias_N, model.horizon_s, force, widths)
    if key not in _SPREADS:
        if len(_SPREADS) > 64:
            _SPREADS.clear()
        _SPREADS[key] = model._spread(force, widths)
    return _SPREADS[key]


def fit_rest(sb: SpringBack, tau_s: np.ndarray, position_m: np.ndarray,
             reading_sd_m: float, start: int = 0) -> RestEstimate | None:
    """Least squares x = x_rest + D y(tau) over readings at tau (s after the model's stop,
    increasing), from index ``start`` on.  None with fewer than 4 readings.

    By the centred normal equations (two columns, well conditioned where y varies):
    D = S_xy / S_yy, x_rest = mean(x) - D mean(y), and the variance factor of x_rest
    (A^T A)^-1 [0, 0] = 1 / n + mean(y)^2 / S_yy; where y does not vary (no spring-back,
    or all readings past it), the mean, with 1 / n.  The standard error is the residual's
    (never below the sensor's own spread).  Misfit check: the residual no larger than the
    sensor allows, and no trend left in the latest third (motion the model does not have:
    creep, a stage still coasting).  The arithmetic is rest_fit.fit's."""
    tau_s, x = np.asarray(tau_s, float)[start:], np.asarray(position_m, float)[start:]
    rest, now, se, n, consistent = _fit(sb.tau_s, sb.shape, tau_s, x, float(reading_sd_m),
                                        K_SIGMA)
    if n == 0:
        return None
    return RestEstimate(float(rest), float(now), float(se), int(n), bool(consistent))


def decide(est: RestEstimate | None, target_m: float, tolerance_m: float,
           guard_m: float, se_at_end_m: float | None = None) -> str | None:
    """"stop" (within tolerance at rest and now, with K_SIGMA standard errors to spare),
    "pulse" (outside by more than K_SIGMA standard errors, and known to PLAN_PRECISION), or
    None: read on.  With ``se_at_end_m`` (the watch has read for a rest window; the standard
    error it would reach by its end): "pulse" also where a stop cannot be shown even then and
    the rest is known to PLAN_PRECISION.  A rest just inside the guarded tolerance (within
    K_SIGMA standard errors of its edge) is otherwise undecidable: the standard error stops
    shrinking at the fit's floor (0.07 nm on the paper stage), and such rests are common,
    since short pulses there only strain the contact.  The rule is rest_fit.decide_code."""
    if est is None:
        return None
    code = decide_code(est.position_m, est.now_m, est.se_m, est.consistent, target_m,
                       tolerance_m, guard_m, K_SIGMA, PLAN_PRECISION, se_at_end_m)
    return DECISIONS[code]


# the names of rest_fit's decision codes
DECISIONS = {READ_ON: None, STOP: "stop", PULSE: "pulse"}
