"""diagnose: fit the declared model, test the residual for structure, add the candidate
effects that earn their parameters, report the error before and after.

Selection (stated): forward stepwise.  At each step every remaining candidate (with its shape
parameter chosen by the periodogram or a grid, on the training data) is scored by blocked
cross-validation: the record cut into 25 contiguous segments, segment i in fold i mod 5, each
fold held out in turn, the held-out RMS pooled.  The best candidate is accepted only when it lowers the held-out RMS by at least
``min_gain`` (5 %) AND lowers the BIC; otherwise selection stops.  An effect that does not
improve held-out error is never reported.  Remaining structure: after selection, a significant
periodogram peak of the residual (or residual x sign(v)) against position, or a significant
dependence of the residual on speed (one-way ANOVA over speed bins), each at p < 1e-6.

``structured`` (structure left that no effect describes): a flexible learner on every variable
the residual could depend on explains, held out, more than it explains in coloured noise of the
residual's own spectrum (learner.py), or a smooth function of one or two of the motion's
variables explains a share in every fold (attribution.py).

Transfer: an effect of position, speed, dwell or direction is the stage's own and holds on any
record; an effect of the time since the record's start (a drift) is bound to that record.  The
transferable model, the declared form with the stage's effects refitted without the record's
drift, is the one written to the augmented profile and the one a second record validates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nanopos_cli.diagnose.attribution import FLOOR_FRACTION, structured
from nanopos_cli.diagnose.designs import ColumnStore
from nanopos_cli.diagnose.effects import EFFECT_VARIABLES, LIBRARY, history_library
from nanopos_cli.diagnose.final import cumulative_rms, final_fit, named_model
from nanopos_cli.diagnose.selection import (
    cv_rms,
    forward_select,
    lstsq,
    one_blas_thread,
)
from nanopos_cli.diagnose.signals import (
    BASE_NAMES,
    Signals,
    base_columns,
    diagnosis_processing,
    prepare,
)
from nanopos_cli.diagnose.structure import residual_structure
from nanopos_cli.estimators.inverse_dynamics import Processing

BACKLASH_GUARD_SUPPORTS = 4   # beside a rest with backlash, 4 filter supports (200 ms) not fitted
LEARNER_FLOOR_FRACTION = 0.005   # the learner's structure is at least 0.5 % of F_c in RMS


DATA_DRIVEN = ("friction_map", "friction_drift", "force_map", "viscous_map", "viscous_drift",
               "friction_speed_map")
RIPPLES = ("position_periodic", "cogging")     # named ripples: maps beside them stay coarser

POSITION_NAMED = ("position_periodic", "cogging", "position_linear")
# effects of the time since the record's start: bound to the record they were fitted on
RECORD_BOUND = ("friction_drift", "time_drift", "viscous_drift")


def _placed(cand, s, shape):
    """A map's shape as its knots on this record (a count of knots spread over the record's
    span is another map on a record of another span): what a second record is designed with."""
    if hasattr(cand, "knots") and not isinstance(shape, tuple):
        return tuple(float(k) for k in cand.knots(s, shape))
    return shape


def _may_go(name: str, chosen: set) -> bool:
    """Whether backward elimination beside the data-driven effects in ``chosen`` may drop
    effect ``name`` (the rule is in Diagnosis._data_driven)."""
    if name in DATA_DRIVEN or (name == "position_linear" and "force_map" in chosen):
        return True
    if "friction_drift" in chosen:
        return not (name in POSITION_NAMED and "friction_map" in chosen)
    return False




@dataclass
class Diagnosis:
    processing: Processing = field(default_factory=diagnosis_processing)
    min_gain: float = 0.05
    folds: int = 5
    hints: dict = field(default_factory=dict)
    base_: dict = field(init=False, default_factory=dict)
    final_base_: dict = field(init=False, default_factory=dict)
    effects_: list = field(init=False, default_factory=list)
    rms_before_: float = field(init=False, default=float("nan"))
    rms_after_: float = field(init=False, default=float("nan"))
    cv_before_: float = field(init=False, default=float("nan"))
    cv_after_: float = field(init=False, default=float("nan"))
    structure_before_: dict = field(init=False, default_factory=dict)
    structure_after_: dict = field(init=False, default_factory=dict)
    signals_: Signals | None = field(init=False, default=None)
    residual_before_: np.ndarray | None = field(init=False, default=None)
    residual_after_: np.ndarray | None = field(init=False, default=None)
    chosen_: list = field(init=False, default_factory=list)
    rest_: dict | None = field(init=False, default=None)
    reversals_: dict | None = field(init=False, default=None)
    rejected_: dict | None = field(init=False, default=None)
    attribution_: list = field(init=False, default_factory=list)
    data_driven_: dict = field(init=False, default_factory=dict)
    attribution_after_: list = field(init=False, default_factory=list)
    learner_: list = field(init=False, default_factory=list)
    transfer_: dict = field(init=False, default_factory=dict)
    store_: ColumnStore | None = field(init=False, default=None)

    def fit(self, t, q, f):
        """Fit the declared model, then select and attribute the effects it lacks (BLAS on
        one thread: selection.one_blas_thread)."""
        with one_blas_thread():
            return self._fit(t, q, f)

    def _fit(self, t, q, f):
        """Long by design: the pipeline's steps in their order (declared fit, structure
        tests, selection, attribution, error after), each one call; split, the order would
        be scattered."""
        from nanopos_cli.diagnose.rest import diagnose_rest, rest_segments
        s = prepare(t, q, f, self.processing)
        self.signals_ = s
        self.rest_ = diagnose_rest(s.t_full, s.q_raw_full,
                                   rest_segments(s.t_full, s.v_full, s.v_stuck),
                                   self.min_gain, self.folds)
        from nanopos_cli.diagnose.reversal import diagnose_reversals, rest_holds
        holds = rest_holds(s)
        Xb = base_columns(s)
        beta = lstsq(Xb, s.f)
        if diagnose_reversals(s, dict(zip(BASE_NAMES, map(float, beta))), self.min_gain,
                              holds)["effects"]:
            # a backlash gap: where the drive takes it up after a rest, the slide jumps to the
            # drive's speed, an impulse no force column describes (smeared both ways by the
            # filter over a few supports): the samples beside every rest are not fitted
            t = s.t_full
            s.leave_out([(t[r0], t[r1]) for r0, r1 in holds[0]],
                        BACKLASH_GUARD_SUPPORTS * s.support_s)
            Xb = base_columns(s)
            beta = lstsq(Xb, s.f)
        y = s.f
        r0 = y - Xb @ beta
        self.base_ = dict(zip(BASE_NAMES, map(float, beta)))
        self.residual_before_ = r0
        self.rms_before_ = float(np.sqrt(np.mean(r0 ** 2)))
        self.cv_before_ = cv_rms(Xb, y, self.folds)
        self.structure_before_ = residual_structure(s, r0)
        self.store_ = ColumnStore(s, Xb)
        X, chosen, self.rejected_, cur_cv = forward_select(
            s, Xb, y, LIBRARY, self.hints, self.min_gain, self.folds, BASE_NAMES,
            made=self.store_.made)
        X, chosen, cur_cv = self._history(s, Xb, y, X, chosen, cur_cv)
        # final fit, parameters with uncertainties
        beta, self.final_base_, self.effects_ = final_fit(X, y, chosen)
        r = y - X @ beta
        self.chosen_ = chosen
        self.residual_after_ = r
        self.rms_after_ = float(np.sqrt(np.mean(r ** 2)))
        self.cv_after_ = cur_cv
        self.structure_after_ = residual_structure(s, r)
        from nanopos_cli.diagnose.attribution import attribute
        # before and after, one table each, both as fractions of the residual before
        self.attribution_, self.attribution_after_ = attribute(s, [r0, r], self.folds,
                                                               reference=r0)
        self.reversals_ = diagnose_reversals(s, self.final_base_, self.min_gain, holds)
        self._X_cols = [(c[0], _placed(c[0], s, c[1])) for c in chosen]
        self._beta = beta
        self._learn(s, Xb, X, y)
        # the transferable model: the stage's effects refitted without the record's drift
        stage = [c for c in chosen if c[0].name not in RECORD_BOUND]
        if len(stage) < len(chosen):
            Xt = self.store_.stack(stage)
            bt, base_t, eff_t = final_fit(Xt, y, stage)
            self.transfer_ = {"chosen": [(c[0], _placed(c[0], s, c[1])) for c in stage],
                              "beta": bt,
                              "params": base_t, "effects": eff_t,
                              "heldout_rms": cv_rms(Xt, y, self.folds),
                              "rms": float(np.sqrt(np.mean((y - Xt @ bt) ** 2)))}
        else:
            self.transfer_ = {"chosen": self._X_cols, "beta": beta, "params": self.final_base_,
                              "effects": self.effects_, "heldout_rms": cur_cv,
                              "rms": self.rms_after_}
        for e, rms in zip(self.effects_, cumulative_rms(X, y, chosen, Xb.shape[1])):
            e["rms_after"] = rms
        return self

    def _learn(self, s, Xb, X, y):
        """The learner's verdict beside the final model (and what it adds to the declared
        one), held out jointly with the model, against coloured noise of its residual."""
        from nanopos_cli.diagnose.learner import learn
        # the declared model's Coulomb friction: beside maps and drifts the final model's base
        # parameters are not the physical ones
        floor_N = LEARNER_FLOOR_FRACTION * abs(self.base_["coulomb_friction_N"])
        self.learner_ = learn(s, [Xb, X], y, floor_N, null=(1,))

    def _history(self, s, Xb, y, X, chosen, cur_cv):
        """The data-driven effects, then the history effects (effects.history_library) on
        top of them; but where the named effects with the history effects alone do within
        half of min_gain as well held out as that, the named form is preferred (a map along
        the travel draws a friction that recovers after each reversal too, on a record whose
        excitation repeats its moves).  Tried only on a residual above the learner's floor:
        their columns live at the starts of motion, where below it what is left is the
        filter's own transient (a noise-free simulated record leaves 0.05 % of F_c there)."""
        library = history_library([c[0].name for c in chosen])
        floor = LEARNER_FLOOR_FRACTION * abs(self.base_["coulomb_friction_N"])

        def on_top(X_):
            return forward_select(s, X_, y, library, self.hints, self.min_gain, self.folds,
                                  BASE_NAMES, floor)
        X2, chosen2, cv2, self.data_driven_ = self._data_driven(s, Xb, y, X, chosen, cur_cv)
        X2, later, _rej, cv2 = on_top(X2)
        if not any(c[0].name in DATA_DRIVEN for c in chosen2):
            return X2, chosen2 + later, cv2        # the named effects alone: nothing to prefer
        Xh, hist, _rej, cv_h = on_top(X)
        if hist and cv_h <= cv2 * (1 + 0.5 * self.min_gain):
            self.data_driven_.update(preferred="history", heldout_rms_with_history=cv_h,
                                     heldout_rms_with_map_and_history=cv2)
            return Xh, chosen + hist, cv_h
        return X2, chosen2 + later, cv2

    def _data_driven(self, s, Xb, y, X, chosen, cur_cv):
        """After the named effects: a friction map along the travel, when it earns its place
        as any candidate must (held-out gain and BIC).  The map is dropped again when the named
        position effects alone do within half of min_gain as well held out (a named form is
        preferred).  Returns the design, the chosen effects, the held-out RMS and the
        comparison for the report."""
        from nanopos_cli.diagnose.joint_map import joint_map
        from nanopos_cli.diagnose.maps import (
            ForceMap,
            FrictionDrift,
            FrictionMap,
            ViscousDrift,
            ViscousMap,
        )

        def stack(c):
            return self.store_.stack(c)
        ripples = [shape for cand, shape, *_r in chosen if cand.name in RIPPLES]
        hints = dict(self.hints, min_period_m=min(ripples)) if ripples else self.hints
        X2, extra, _rej, cv2 = forward_select(s, X, y, [FrictionMap(), FrictionDrift(),
                                                        ForceMap(), ViscousMap(),
                                                        ViscousDrift()],
                                              hints, self.min_gain, self.folds, BASE_NAMES,
                                              made=self.store_.made)
        self.store_.keep(chosen + extra)       # the maps' other trial sizes: some 100 MB
        note = {"tried": list(DATA_DRIVEN), "accepted": bool(extra),
                "heldout_rms_named": cur_cv, "heldout_rms_with_map": cv2 if extra else None}
        if not extra:
            chosen2, cv_j, note["joint_map"] = joint_map(s, y, chosen, cur_cv, stack, hints,
                                                         self, DATA_DRIVEN)
            if chosen2 is chosen:
                return X, chosen, cur_cv, note
            note.update(accepted=True, heldout_rms_with_map=cv_j,
                        named=named_model(X, y, chosen, cur_cv))
            return stack(chosen2), chosen2, cv_j, note
        note["named"] = named_model(X, y, chosen, cur_cv)
        chosen = chosen + extra
        # a named form of the same variable is preferred when it does as well held out;
        # these designs and the backward elimination's are some of chosen's columns: scored
        # from one round's Gram matrices (cv_of)
        cv_of = self.store_.subset_scores(y, chosen, self.folds)
        families = {"friction_map": POSITION_NAMED, "friction_drift": ("time_drift",),
                    "force_map": ("cogging", "position_linear")}
        for data_driven, family in families.items():
            named = [c for c in chosen if c[0].name != data_driven]
            if len(named) == len(chosen) or not any(c[0].name in family for c in named):
                continue
            cv_named = cv_of(named)
            if cv_named <= cv2 * (1 + 0.5 * self.min_gain):
                note["preferred"] = "named"
                chosen, cv2 = named, cv_named
        # beside a data-driven effect, an effect taken earlier may no longer earn its place:
        # backward elimination, weakest first, of every such effect whose removal costs less
        # than min_gain held out.  Which may go: beside a drift, any named effect (one that
        # soaked up part of a friction change with time, since the excitation's speeds come
        # one after another) but the named position effects beside a friction map (a named
        # form is preferred, above); beside a force map, a spring (which the map describes
        # too); beside a position map alone, no speed effect (a record visits each position
        # at several speeds, so no position function stands in for one).  The named model
        # stays in the report (data_driven.named)
        while any(c[0].name in DATA_DRIVEN for c in chosen) and len(chosen) > 1:
            names = {c[0].name for c in chosen}
            trials = [(cv_of(chosen[:i] + chosen[i + 1:]), i)
                      for i in range(len(chosen)) if _may_go(chosen[i][0].name, names)]
            if not trials:
                break
            cv_r, i = min(trials)
            if cv_r > cv2 * (1 + self.min_gain):
                break
            note.setdefault("dropped_beside_data_driven", []).append(chosen[i][0].name)
            chosen, cv2 = chosen[:i] + chosen[i + 1:], cv_r
        del cv_of                          # its round: two copies of the whole design
        # maps along the travel: finer where the residual asks for it and it pays held out
        from nanopos_cli.diagnose.refine import refine_maps
        chosen, cv2, note["refined"] = refine_maps(s, y, chosen, cv2, stack, self.folds)
        chosen, cv2, note["joint_map"] = joint_map(s, y, chosen, cv2, stack, hints, self,
                                                   DATA_DRIVEN)
        if note["joint_map"]:             # the maps refined and the effects dropped: superseded
            note["heldout_rms_with_map"] = cv2
        # the chosen tuples keep their own before/after figures; the map's "before" is the
        # named model it was tested against
        return self.store_.stack(chosen), chosen, cv2, note

    def design(self, s: Signals, cols: list | None = None) -> np.ndarray:
        """The design on signals ``s`` (another record's too): the base columns and those of
        ``cols`` [(candidate, shape)] (default: the effects found, as fitted)."""
        return np.column_stack([base_columns(s)] + [
            cand.columns(s, shape) for cand, shape in (self._X_cols if cols is None else cols)])

    def report(self) -> dict:
        """The summary ``nanopos diagnose --json`` prints (RMS in N, SI parameters)."""
        effects = [{"name": e["name"], "variables": EFFECT_VARIABLES.get(e["name"], []),
                    "transfer": "record" if e["name"] in RECORD_BOUND else "stage",
                    "params": e["params"], "sd": e["sd"],
                    "rms_after": e["rms_after"], "heldout_rms_before": e["heldout_rms_before"],
                    "heldout_rms_after": e["heldout_rms_after"], "bic_change": e["bic_change"]}
                   for e in self.effects_]
        und = {}
        for e in self.transfer_["effects"]:
            und.update(e["candidate"].fragments(e["params"]))
        from nanopos_cli.diagnose.rest import drift_fragment
        rest_effects = self.rest_["effects"] if self.rest_ else []
        for e in rest_effects:
            und["thermal_drift"] = drift_fragment(e)
            effects.append(dict(e, transfer="stage"))
        for e in (self.reversals_ or {}).get("effects", []):
            und["backlash"] = {"gap": f"{e['params']['gap_m'] * 1e6:.6g} um"}
            effects.append(dict(e, transfer="stage"))
        b = self.final_base_
        bt = self.transfer_["params"]
        fragment = {"mass": f"{bt['mass_kg']:.6g} kg",
                    "friction": {"coulomb": f"{bt['coulomb_friction_N']:.6g} N",
                                 "viscous": f"{bt['viscous_Ns_per_m']:.6g} N s/m"}}
        if und:
            fragment["effects"] = und
        by_bases = structured(self.attribution_after_, FLOOR_FRACTION * abs(
            b["coulomb_friction_N"]))
        before, after = self.learner_
        bound = [e["name"] for e in self.effects_ if e["name"] in RECORD_BOUND]
        return {"rms_before": self.rms_before_, "rms_after": self.rms_after_,
                "heldout_rms_before": self.cv_before_, "heldout_rms_after": self.cv_after_,
                "declared_model": {"params": self.base_}, "final_model": {"params": b},
                "transferable_model": {
                    "params": bt, "effects": [e["name"] for e in self.transfer_["effects"]],
                    "rms": self.transfer_["rms"], "heldout_rms": self.transfer_["heldout_rms"],
                    "record_bound": bound,
                    "note": "the augmented profile and --validate use this model: effects of "
                            "the time since the record's start describe this record only"},
                "effects": effects,
                "attribution": self.attribution_, "attribution_after": self.attribution_after_,
                "structured": bool(after["structured"] or by_bases),
                "structured_by": [n for n, v in (("learner", after["structured"]),
                                                 ("attribution", by_bases)) if v],
                "learner_heldout_explained_fraction": {
                    "before": before["heldout_explained_fraction"],
                    "after": after["heldout_explained_fraction"]},
                "learner": {"before": before, "after": after,
                            "method": "histogram gradient boosting (scikit-learn), blocked "
                                      "5-fold cross-validation, against AR surrogates of the "
                                      "residual"},
                "remaining_structure": bool(self.structure_after_.get("structured")),
                "structure_before": self.structure_before_,
                "structure_after": self.structure_after_,
                "selection": {"method": "forward stepwise, blocked 5-fold cross-validation "
                                        "(25 contiguous segments, segment i in fold i mod 5)",
                              "min_heldout_gain": self.min_gain, "also": "BIC must decrease"},
                "samples": int(len(self.signals_.f)), "profile_fragment": fragment,
                "reversals": self.reversals_,
                "best_rejected": self.rejected_,
                "rest": self.rest_ or {"segments": 0,
                                       "note": "no rest of 2 s or more: reading drift not tested"},
                "processing": self.processing.__dict__,
                "data_driven": self.data_driven_,
                # a motion log's stops are the servo's, not zero-force dwells: the dwell law is
                # measured by slide-hold-slide trials (nanopos breakaway)
                "not_in_library": {"dwell_stiction": "nanopos breakaway"}}

    def validate(self, t, q, f) -> dict:
        """Error before and after on a second record, with the parameters fixed: the
        transferable model (the record-bound drifts left out, the stage's effects refitted
        without them), and the full model with its drifts read at the second record's times."""
        s = prepare(t, q, f, self.processing)
        b0 = np.array([self.base_[k] for k in BASE_NAMES])
        e0 = s.f - base_columns(s) @ b0
        e1 = s.f - self.design(s, self.transfer_["chosen"]) @ self.transfer_["beta"]
        e2 = s.f - self.design(s) @ self._beta
        out = {"rms_before": float(np.sqrt(np.mean(e0 ** 2))),
               "rms_after": float(np.sqrt(np.mean(e1 ** 2))), "samples": int(len(s.f)),
               "model": "transferable"}
        if len(self.transfer_["chosen"]) < len(self._X_cols):
            out["rms_after_with_record_bound"] = float(np.sqrt(np.mean(e2 ** 2)))
        return out
