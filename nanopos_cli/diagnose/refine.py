"""Maps whose resolution follows the data: after a map along the travel is chosen with evenly
spread knots, knots are added where the residual says the map is too coarse, as long as the
held-out error says they pay.

Each round: the residual of the whole model, weighted as the map acts (x sign(v) for friction,
x v for viscous friction, as it is for a force), is averaged in 200 bins over the map's span;
at each of the three bins where it is largest (by its mean times the square root of its
count, where the knots are still wider apart than 3 bin widths) seven knots are placed two
bin widths apart around it, replacing the old knots within one bin width of them, and the
best of the three held out is the round's.  The refined map is kept
when it lowers the held-out RMS by at least ``REFINE_GAIN`` and the BIC; the rounds stop at
the first that does not, or after ``ROUNDS``.  A feature of a few millimetres on a
0.2 m travel is drawn this way without 100 knots everywhere else.
"""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.selection import Round, bic, param_count

POSITION_MAPS = ("friction_map", "viscous_map", "force_map")
ROUNDS = 4
REFINE_GAIN = 0.01      # a refinement lowers the held-out RMS by 1 % at least (and the BIC)
BINS = 200


def _weight(name: str, s) -> np.ndarray:
    if name == "friction_map":
        return s.project(s.sgn_full)[:, 0]
    if name == "viscous_map":
        return s.v
    return np.ones(len(s.idx))


def _where(u, g, knots, width, top=3):
    """The centres of the ``top`` bins (at least 6 bin widths apart) where the weighted
    residual g stands out most, among the bins where the knots are wider apart than 3 bin
    widths (a side lobe of a feature a coarse map half-drew can stand out more than the
    feature: each is tried)."""
    edges = np.linspace(knots[0], knots[-1], BINS + 1)
    which = np.clip(np.digitize(u, edges) - 1, 0, BINS - 1)
    sums = np.bincount(which, g, BINS)
    counts = np.bincount(which, minlength=BINS)
    score = np.abs(sums) / np.sqrt(np.maximum(counts, 1))
    centres = 0.5 * (edges[1:] + edges[:-1])
    gaps = np.diff(knots)
    local = gaps[np.clip(np.searchsorted(knots, centres) - 1, 0, len(gaps) - 1)]
    score = np.where((local > 3 * width) & (counts > 0), score, 0.0)
    picks = []
    for i in np.argsort(score)[::-1]:
        if score[i] <= 0 or len(picks) == top:
            break
        if all(abs(centres[i] - c) >= 6 * width for c in picks):
            picks.append(float(centres[i]))
    return picks


def refine_maps(s, y, chosen: list, cv: float, stack, folds: int):
    """``chosen`` with its position maps refined (the rule in the module docstring), from the
    map chosen and from the coarsest evenly spread one (a feature on a flat travel is best
    drawn by a few knots and fine ones where it is); the better held out is kept.  Returns the
    chosen list, its held-out RMS and what was added (for the report)."""
    added = []
    for i, entry in enumerate(chosen):
        cand = entry[0]
        if cand.name not in POSITION_MAPS:
            continue
        # the rest of the design's Gram matrices, formed once for both starts
        rnd = Round(stack(chosen[:i] + chosen[i + 1:]), y, folds)
        best = _refine_one(s, y, chosen, i, cv, rnd)
        coarse = min(cand.KNOTS)
        if not isinstance(entry[1], tuple) and entry[1] != coarse:
            start = chosen[:i] + [(cand, coarse, *entry[2:])] + chosen[i + 1:]
            from_coarse = _refine_one(s, y, start, i, rnd.cv(cand.columns(s, coarse)), rnd)
            if from_coarse[1] < best[1] * (1 - REFINE_GAIN) and from_coarse[2]:
                best = from_coarse
        chosen, cv = best[0], best[1]
        added += best[2]
    return chosen, cv, added


def _refine_one(s, y, chosen, i, cv, rnd):
    """Refinement rounds of the map ``chosen[i]``, each trial map's columns scored against
    ``rnd``: the Gram matrices of the rest of the design (selection.Round)."""
    entry = chosen[i]
    cand, shape = entry[0], entry[1]
    added = []
    rest = rnd.X
    Z = cand.columns(s, shape)
    cur_bic = bic(rnd.rss(Z), len(y), rest.shape[1] + Z.shape[1])
    b = rnd.beta(Z)
    r = y - rest @ b[:rest.shape[1]] - Z @ b[rest.shape[1]:]
    u = cand.variable(s)[s.idx]
    w8 = _weight(cand.name, s)
    for _ in range(ROUNDS):
        knots = cand.knots(s, shape)
        width = (knots[-1] - knots[0]) / BINS * 2
        trials = []
        for c in _where(u, r * w8, knots, width / 2):
            new = np.clip(c + width * np.arange(-3.0, 4.0), knots[0], knots[-1])
            old = knots[np.min(np.abs(knots[:, None] - new[None, :]), axis=1) > width / 2]
            trial_shape = tuple(float(k) for k in np.unique(np.concatenate([old, new])))
            trials.append((c, trial_shape, cand.columns(s, trial_shape)))
        if not trials:
            break
        cvs = rnd.cv_many([t[2] for t in trials])     # the trials scored together
        k = int(np.argmin(cvs))                          # the first of the best, as in order
        best = (cvs[k], *trials[k])
        cv2, c, trial_shape, Z2 = best
        bic2 = bic(rnd.rss(Z2), len(y), rest.shape[1] + Z2.shape[1])
        if not (cv2 < cv * (1 - REFINE_GAIN) and bic2 < cur_bic):
            break
        # the map's own figures: held out and BIC after it, now the refined map's
        chosen = chosen[:i] + [(cand, trial_shape, entry[2], cv2, entry[4], bic2)] + \
            chosen[i + 1:]
        added.append({"effect": cand.name, "at": c, "knots": param_count(cand, trial_shape)
                      + 1, "heldout_rms_before": cv, "heldout_rms_after": cv2})
        b = rnd.beta(Z2)
        r = y - rest @ b[:rest.shape[1]] - Z2 @ b[rest.shape[1]:]
        cv, shape, cur_bic = cv2, trial_shape, bic2
        entry = chosen[i]
    return chosen, cv, added
