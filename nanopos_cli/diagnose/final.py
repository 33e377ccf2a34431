"""The fitted models a diagnosis reports: the final one (every effect with its parameters
and their standard deviations) and the named one (before the data-driven effects)."""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.selection import gram_solve, lstsq, param_count
from nanopos_cli.diagnose.signals import BASE_NAMES


def named_model(X, y, chosen, heldout_rms) -> dict:
    """The named model (before the data-driven effects) as the report shows it beside the
    final one: its effects with their parameters and held-out RMS before and after each (as
    selected), and its held-out RMS."""
    beta = lstsq(X, y)
    base = dict(zip(BASE_NAMES, map(float, beta[:4])))
    effects, col = [], 4
    for cand, shape, cv_before, cv_after, *_r in chosen:
        k = param_count(cand, shape)
        params, _sd = cand.params(beta[col:col + k], np.zeros((k, k)), shape, base)
        effects.append({"name": cand.name, "params": params, "heldout_rms_before": cv_before,
                        "heldout_rms_after": cv_after})
        col += k
    return {"effects": effects, "params": base, "heldout_rms": heldout_rms}


def final_fit(X, y, chosen):
    """The fit of design X (base columns and ``chosen``'s): coefficients, the base
    parameters and each effect's parameters with their standard deviations."""
    G, c = X.T @ X, X.T @ y
    beta = gram_solve(G, c)
    r = y - X @ beta
    dof = max(len(y) - X.shape[1], 1)
    cov = float(r @ r / dof) * np.linalg.pinv(G)
    base = dict(zip(BASE_NAMES, map(float, beta[:4])))
    col, effects = 4, []
    for cand, shape, cv_a, cv_b, bic_a, bic_b in chosen:
        k = param_count(cand, shape)
        params, sd = cand.params(beta[col:col + k], cov[col:col + k, col:col + k], shape,
                                 base)
        # the error this effect alone removes from the final model
        keep = np.delete(np.arange(X.shape[1]), range(col, col + k))
        rm = y - X[:, keep] @ gram_solve(G[np.ix_(keep, keep)], c[keep])
        effects.append({
            "name": cand.name, "params": params, "sd": sd,
            "rms_without_m": float(np.sqrt(np.mean(rm ** 2))),
            "heldout_rms_before": cv_a, "heldout_rms_after": cv_b,
            "bic_change": bic_b - bic_a, "candidate": cand})
        col += k
    return beta, base, effects


def cumulative_rms(X, y, chosen, p0: int) -> list[float]:
    """The RMS after each effect of ``chosen`` is added to the first ``p0`` columns of X (the
    base), in order: the leading columns of X, from one Gram matrix."""
    G, c, col, out = X.T @ X, X.T @ y, p0, []
    for cand, shape, *_r in chosen:
        col += param_count(cand, shape)
        rc = y - X[:, :col] @ gram_solve(G[:col, :col], c[:col])
        out.append(float(np.sqrt(np.mean(rc ** 2))))
    return out
