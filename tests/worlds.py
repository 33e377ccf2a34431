"""Test worlds for diagnose, made without the package's simulator: a prescribed motion (the
EMPS-like back-and-forth excitation, 0.2 m at two plateau speeds) and the force an inverse
dynamics of the world's own gives it, M a + Fv v + Fc sign(v) + offset + the world's effect +
noise; the position on the EMPS encoder's 50 nm grid.

Effects are of any shape the package's named and data-driven ones do not have by construction:
random smooth functions of two variables, narrow features, lags of the drive and of friction,
the friction's memory of the travel since a reversal.  Noise is coloured (AR(1), 0.8 per
sample at 1 kHz) with normal or heavy-tailed (Student t, 3 degrees of freedom) innovations.

A world also returns its effect as a force at every sample: a model that knows the effect's
shape exactly (fitting its size) gives the record's own floor (``floor``).
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.physics.excitation import emps_reference

MASS_KG, VISCOUS, COULOMB, OFFSET = 95.0, 200.0, 20.0, -3.0
GRID_M = 5e-8
RATE_HZ = 1000.0
KINDS = ("position_speed", "position_time", "viscous_map", "viscous_drift", "spot",
         "friction_lag", "travel_memory")


def motion(speeds=(0.05, 0.1), span_m=0.2):
    x = emps_reference(RATE_HZ, span_m, speeds, accel=1.0, dwell_s=0.3)
    t = np.arange(len(x)) / RATE_HZ
    v = np.gradient(x, t)
    a = np.gradient(v, t)
    return t, x, v, a


def _bumps2(rng, u, w, n=3, height=1.0):
    """A random smooth function of two variables scaled to [0, 1]: Gaussian bumps."""
    out = np.zeros_like(u)
    for _ in range(n):
        cu, cw = rng.uniform(0.1, 0.9, 2)
        su, sw = rng.uniform(0.12, 0.3, 2)
        out += rng.normal(0, height) * np.exp(-0.5 * (((u - cu) / su) ** 2 + ((w - cw) / sw) ** 2))
    return out


def _scaled(x):
    lo, hi = float(np.min(x)), float(np.max(x))
    return (x - lo) / (hi - lo) if hi > lo else np.zeros_like(x)


def _lagged(x, t, lag_s):
    return np.interp(t - lag_s, t, x, left=x[0])


def effect(kind: str, rng, t, x, v, a, base):
    """The world's effect as a force (N) at every sample."""
    sg = np.sign(np.where(np.abs(v) > 1e-6, v, 0.0))
    xs, ts, vs = _scaled(x), _scaled(t), _scaled(np.abs(v))
    if kind == "position_speed":
        return COULOMB * 0.12 * _bumps2(rng, xs, vs) * sg
    if kind == "position_time":
        return COULOMB * 0.12 * _bumps2(rng, xs, ts) * sg
    if kind == "viscous_map":
        return VISCOUS * 0.25 * _bumps2(rng, xs, np.zeros_like(xs) + 0.5, n=2) * v
    if kind == "viscous_drift":
        return VISCOUS * 0.25 * _bumps2(rng, ts, np.zeros_like(ts) + 0.5, n=2) * v
    if kind == "spot":
        c = rng.uniform(0.03, 0.17)
        w = rng.uniform(0.002, 0.004)
        return COULOMB * rng.uniform(0.15, 0.3) * np.exp(-0.5 * ((x - c) / w) ** 2) * sg
    if kind == "friction_lag":
        # a speed-dependent friction (rising over the first few cm/s) that follows the speed
        # through a first-order lag of 0.2 to 0.5 s (a lubricant film's build-up)
        tau = rng.uniform(0.2, 0.5)
        k = 1.0 / (RATE_HZ * tau)
        s = np.zeros(len(v))
        for i in range(1, len(v)):
            s[i] = s[i - 1] + k * (abs(v[i]) - s[i - 1])
        return COULOMB * 0.3 * (np.tanh(s / 0.02) - np.tanh(np.abs(v) / 0.02)) * sg
    if kind == "travel_memory":
        # friction builds up over the first millimetres after each reversal (a Dahl-like
        # transition far wider than sign(v)'s; what lies within a filter support of the stop
        # is not fitted, so it reaches beyond: 5 to 15 mm)
        sigma = rng.uniform(5e-3, 15e-3)
        rev = np.zeros(len(x))
        last, s_prev = x[0], 0.0
        for i in range(len(x)):
            if sg[i] != 0 and sg[i] != s_prev:
                last, s_prev = x[i], sg[i]
            rev[i] = abs(x[i] - last)
        return -COULOMB * 0.3 * np.exp(-rev / sigma) * sg
    raise ValueError(kind)


def noise(rng, n, kind="coloured", rms_N=1.0):
    e = rng.standard_t(3, n) / np.sqrt(3.0) if kind == "heavy" else rng.normal(0.0, 1.0, n)
    out = np.zeros(n)
    for i in range(1, n):
        out[i] = 0.8 * out[i - 1] + e[i]
    return rms_N * out * np.sqrt(1 - 0.64)


def world(kind: str | None, seed: int, noise_kind="coloured", noise_N=1.0) -> dict:
    """A record (time_s, position_m, force_N) with one effect (None: clean), and the effect's
    force at every sample (``effect_N``)."""
    rng = np.random.default_rng([seed, 34, KINDS.index(kind) + 1 if kind else 0])
    t, x, v, a = motion()
    sg = np.sign(np.where(np.abs(v) > 1e-6, v, 0.0))
    base = MASS_KG * a + VISCOUS * v + COULOMB * sg + OFFSET * (sg != 0)
    e = effect(kind, rng, t, x, v, a, base) if kind else np.zeros_like(t)
    f = base + e + noise(rng, len(t), noise_kind, noise_N)
    q = np.round(x / GRID_M) * GRID_M
    return {"time_s": t, "position_m": q, "force_N": f, "effect_N": e}


def floor(diagnosis, w: dict) -> float:
    """The record's own floor: the held-out RMS, on the diagnosis's samples and folds, of the
    base model with the world's effect supplied exactly (its shape known, its size fitted)."""
    from nanopos_cli.diagnose.selection import cv_rms
    from nanopos_cli.diagnose.signals import base_columns
    s = diagnosis.signals_
    b = diagnosis.processing.border
    e = w["effect_N"][b:len(w["effect_N"]) - b] if b else w["effect_N"]
    col = s.project(s.win(e))
    X = np.column_stack([base_columns(s), col])
    return cv_rms(X, s.f, diagnosis.folds)
