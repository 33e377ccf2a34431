"""Tests of a residual for structure: whiteness, periodogram peaks against position,
dependence on speed and direction, a trend in time (each at p < 1e-6)."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from nanopos_cli.diagnose.signals import Signals


def residual_structure(s: Signals, r: np.ndarray, alpha: float = 1e-6) -> dict:
    """Tests of the residual: Ljung-Box whiteness, periodogram peaks against position (of r and
    of r sign(v)), dependence on speed and direction, trend in time."""
    from nanopos_cli.diagnose.periodogram import lombscargle_grid
    out = {}
    n = len(r)
    rc = r - r.mean()
    ac = np.array([float(rc[:-k] @ rc[k:]) / float(rc @ rc) for k in range(1, 21)])
    qlb = n * (n + 2) * float(np.sum(ac ** 2 / (n - np.arange(1, 21))))
    out["ljung_box_p"] = float(stats.chi2.sf(qlb, 20))
    span = float(np.ptp(s.q))
    shortest = max(10 * float(np.max(np.abs(np.diff(s.q_full)))), span / 2000)
    step = max(1, n // 5000)
    for name, y in (("position", rc), ("position_signed", rc * np.sign(s.v))):
        w, p = lombscargle_grid(s.q[::step], (y - y.mean())[::step], 2 * np.pi / (span / 3),
                                2 * np.pi / shortest, 3000)
        periods = 2 * np.pi / w
        # a peak at the edge of the searched range is the record's length or sampling, not an
        # effect: look inside 10 % of either end
        inner = (periods > shortest * 1.1) & (periods < span / 3 / 1.1)
        p = np.where(inner, p, 0.0)
        i = int(np.argmax(p))
        # false-alarm probability of the highest of M ~ independent frequencies
        m_ind = max(len(periods) / 4, 1)
        n_eff = len(s.q[::step])
        fap = 1 - (1 - math.exp(-p[i] * (n_eff - 3) / 2)) ** m_ind if p[i] < 1 else 0.0
        out[f"periodogram_{name}"] = {"peak_period_m": float(periods[i]),
                                     "peak_power": float(p[i]), "false_alarm_p": float(fap)}
    bins = np.quantile(np.abs(s.v), np.linspace(0, 1, 9))
    groups = [r[(np.abs(s.v) >= lo) & (np.abs(s.v) <= hi)] for lo, hi in zip(bins[:-1], bins[1:])]
    groups = [g for g in groups if len(g) > 5]
    out["speed_anova_p"] = float(stats.f_oneway(*groups).pvalue) if len(groups) > 1 else 1.0
    out["direction_t_p"] = float(stats.ttest_ind(r[s.v > 0], r[s.v < 0]).pvalue) \
        if (s.v > 0).sum() > 5 and (s.v < 0).sum() > 5 else 1.0
    slope = stats.linregress(s.t, r)
    out["time_trend_p"] = float(slope.pvalue)
    out["structured"] = bool(
        out["periodogram_position"]["false_alarm_p"] < alpha or
        out["periodogram_position_signed"]["false_alarm_p"] < alpha or
        out["speed_anova_p"] < alpha or out["direction_t_p"] < alpha or
        out["time_trend_p"] < alpha)
    return out
