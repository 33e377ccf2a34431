"""The columns a diagnosis builds on one record, built (and filtered) once per fit: a store
the selections fill (forward_select's ``made``) and the designs of chosen lists are stacked
from, with the held-out scores of any part of one such design."""

from __future__ import annotations

import numpy as np

from nanopos_cli.diagnose.selection import Round, stored_columns


class ColumnStore:
    """The columns built on signals ``s`` (``made``, as selection.stored_columns keeps
    them)."""

    def __init__(self, s, Xb: np.ndarray):
        self.s, self.Xb = s, Xb
        self.made: dict = {}

    def columns(self, cand, shape) -> np.ndarray:
        return stored_columns(self.made, cand, self.s, shape)

    def stack(self, chosen) -> np.ndarray:
        """The design of the base columns and ``chosen``'s."""
        return np.column_stack([self.Xb] + [self.columns(cand, shape)
                                            for cand, shape, *_r in chosen])

    def keep(self, chosen):
        """Only the columns of ``chosen`` kept (a selection's other trial shapes go)."""
        keep = {(id(c[0]), c[1]) for c in chosen}
        for key in [k for k in self.made if k not in keep]:
            del self.made[key]

    def subset_scores(self, y, chosen, folds):
        """cv_rms of the design of any sub-list of ``chosen`` (its entries themselves), from
        one Round of chosen's whole design."""
        rnd = Round(self.stack(chosen), y, folds)
        p0 = self.Xb.shape[1]
        spans, col = [], p0
        for entry in chosen:
            width = self.columns(entry[0], entry[1]).shape[1]
            spans.append((entry, np.arange(col, col + width)))
            col += width

        def span(e):
            return next(cols for entry, cols in spans if entry is e)

        def cv_of(sub):
            return rnd.cv_columns(np.concatenate([np.arange(p0)] + [span(e) for e in sub]))
        return cv_of
