"""The floor a positioning run can promise, from the controller's model, before anything moves:
what a tolerance below it would need that the stage and sensor cannot give.

Three terms, each from the profile (docs/validation/positioning-floor.md measures them):

* the reading: the bound on a mean of ``average_samples`` readings (twice its standard error
  and the quantiser's dither bias, ``reading_uncertainty``);
* the step: half the move of the shortest pulse, b t_min^2 / 2, made larger by the profile's
  pre-sliding scatter (no pulse lands finer than that);
* the creep the stop cannot see: with the window rule the model's spring-back of the shortest
  pulse left after one rest window; with the predict rule the part of that pulse's spring-back
  by which the model's histories disagree (its shape may be wrong by that much).

On the paper stage: 1.39 + 0.64 + 0.21 = 2.2 nm (measured at 2.3 nm on 200 runs: held within
it in every run, within it at the stop in 97 % at 1 mm and 99 % at 10 um).
"""

from __future__ import annotations

import math

import numpy as np

from nanopos_cli.errors import LimitError


def reading_uncertainty(noise_rms_m: float, resolution_m: float, n_avg: int) -> float:
    """Bound on the error of a mean of n_avg quantised noisy readings, m: twice the standard
    error of the mean plus the dither bias of the quantiser (its first harmonic,
    (q / pi) exp(-2 pi^2 s^2 / q^2), or q/2 without noise)."""
    return 2 * noise_rms_m / math.sqrt(n_avg) + dither_bias(noise_rms_m, resolution_m)


def dither_bias(noise_rms_m: float, resolution_m: float) -> float:
    """The quantiser's bias on a mean of readings (reading_uncertainty's systematic part), m."""
    q, s = resolution_m, noise_rms_m
    if q <= 0:
        return 0.0
    return q / 2 if s <= 0 else min(q / 2, q / math.pi * math.exp(-2 * math.pi ** 2 * s * s
                                                                  / (q * q)))


def floor_terms(guard_m: float, adaptive, rest_model, rest_rule: str, spread: float,
                window_s: float, micro_scatter: float) -> dict:
    """The floor's terms (m): reading, step, creep; the step and creep 0 without pulses."""
    terms = {"reading": guard_m, "step": 0.0, "creep": 0.0}
    if adaptive is None or rest_model is None:
        return terms
    w = adaptive.min_width_s
    terms["step"] = 0.5 * adaptive.b0 * w * w * (1 + micro_scatter)
    sb = rest_model.after_pulse(adaptive.amplitude_N, w)
    if rest_rule == "window":
        terms["creep"] = abs(float(sb.amplitude_m * sb.y(np.array([window_s]))[0]))
    else:
        terms["creep"] = spread * abs(sb.amplitude_m)
    return terms


def check_tolerance(tolerance_m: float, terms: dict, n_avg: int) -> None:
    """LimitError, naming the terms, when the tolerance is below the reading's bound or the
    model's floor."""
    if terms["reading"] >= tolerance_m:
        raise LimitError(f"tolerance {tolerance_m * 1e9:g} nm is below what the mean of "
                         f"{n_avg} readings resolves ({terms['reading'] * 1e9:.2g} nm: "
                         f"twice its standard error and the quantiser's dither bias): "
                         f"average more samples (average_samples) or allow more")
    floor = sum(terms.values())
    if floor > tolerance_m:
        raise LimitError(f"tolerance {tolerance_m * 1e9:g} nm is below the floor the model "
                         f"predicts for this stage, {floor * 1e9:.2g} nm (the reading's "
                         f"{terms['reading'] * 1e9:.2g} nm, the shortest pulse's step "
                         f"{terms['step'] * 1e9:.2g} nm, creep the stop cannot see "
                         f"{terms['creep'] * 1e9:.2g} nm): allow more")
