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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from nanopos_cli.diagnose.attribution import FLOOR_FRACTION, structured
from nanopos_cli.diagnose.effects import LIBRARY
from nanopos_cli.diagnose.selection import cv_rms, forward_select, lstsq, param_count
from nanopos_cli.diagnose.signals import (
    BASE_NAMES,
    Signals,
    base_columns,
    diagnosis_processing,
    prepare,
)
from nanopos_cli.estimators.inverse_dynamics import Processing

BACKLASH_GUARD_SUPPORTS = 4   # beside a rest with backlash, 4 filter supports (200 ms) not fitted


DATA_DRIVEN = ("friction_map", "friction_drift", "force_map")
RIPPLES = ("position_periodic", "cogging")     # named ripples: maps beside them stay coarser

POSITION_NAMED = ("position_periodic", "cogging", "position_linear")


def _named_model(X, y, chosen, heldout_rms) -> dict:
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


def _may_go(name: str, chosen: set) -> bool:
    """Whether backward elimination beside the data-driven effects in ``chosen`` may drop
    effect ``name`` (the rule is in Diagnosis._data_driven)."""
    if name in DATA_DRIVEN or (name == "position_linear" and "force_map" in chosen):
        return True
    if "friction_drift" in chosen:
        return not (name in POSITION_NAMED and "friction_map" in chosen)
    return False


# what each effect is a function of (the attribution's variable names)
EFFECT_VARIABLES = {"position_periodic": ["position", "direction"], "cogging": ["position"],
                    "position_linear": ["position"], "friction_map": ["position", "direction"],
                    "friction_drift": ["time", "direction"], "force_map": ["position"],
                    "direction_asymmetry": ["speed", "direction"],
                    "stribeck": ["speed", "direction"],
                    "velocity_nonlinear": ["speed", "direction"], "time_drift": ["time"]}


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

    def fit(self, t, q, f):
        """Fit the declared model, then select and attribute the effects it lacks.  Long by
        design: the pipeline's steps in their order (declared fit, structure tests,
        selection, attribution, error after), each one call; split, the order would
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
        X, chosen, self.rejected_, cur_cv = forward_select(
            s, Xb, y, LIBRARY, self.hints, self.min_gain, self.folds, BASE_NAMES)
        X, chosen, cur_cv, self.data_driven_ = self._data_driven(s, Xb, y, X, chosen, cur_cv)
        # final fit, parameters with uncertainties
        beta = lstsq(X, y)
        r = y - X @ beta
        dof = max(len(y) - X.shape[1], 1)
        s2 = float(r @ r / dof)
        cov = s2 * np.linalg.pinv(X.T @ X)
        self.final_base_ = dict(zip(BASE_NAMES, map(float, beta[:4])))
        col = 4
        self.effects_ = []
        for cand, shape, cv_a, cv_b, bic_a, bic_b in chosen:
            k = param_count(cand, shape)
            coef = beta[col:col + k]
            cv_sub = cov[col:col + k, col:col + k]
            params, sd = cand.params(coef, cv_sub, shape, self.final_base_)
            # the error this effect alone removes from the final model
            Xminus = np.delete(X, range(col, col + k), axis=1)
            rm = y - Xminus @ lstsq(Xminus, y)
            self.effects_.append({
                "name": cand.name, "params": params, "sd": sd,
                "rms_without_m": float(np.sqrt(np.mean(rm ** 2))),
                "heldout_rms_before": cv_a, "heldout_rms_after": cv_b,
                "bic_change": bic_b - bic_a, "candidate": cand})
            col += k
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
        self._X_cols = [(c[0], c[1]) for c in chosen]
        self._beta = beta
        # rms after each effect is added (cumulative)
        Xcum = Xb
        for e, (cand, shape, *_rest) in zip(self.effects_, chosen):
            Xcum = np.column_stack([Xcum, cand.columns(s, shape)])
            rc = y - Xcum @ lstsq(Xcum, y)
            e["rms_after"] = float(np.sqrt(np.mean(rc ** 2)))
        return self

    def _data_driven(self, s, Xb, y, X, chosen, cur_cv):
        """After the named effects: a friction map along the travel, when it earns its place
        as any candidate must (held-out gain and BIC).  The map is dropped again when the named
        position effects alone do within half of min_gain as well held out (a named form is
        preferred).  Returns the design, the chosen effects, the held-out RMS and the
        comparison for the report."""
        from nanopos_cli.diagnose.maps import ForceMap, FrictionDrift, FrictionMap
        ripples = [shape for cand, shape, *_r in chosen if cand.name in RIPPLES]
        hints = dict(self.hints, min_period_m=min(ripples)) if ripples else self.hints
        X2, extra, _rej, cv2 = forward_select(s, X, y, [FrictionMap(), FrictionDrift(),
                                                        ForceMap()],
                                              hints, self.min_gain, self.folds, BASE_NAMES)
        note = {"tried": list(DATA_DRIVEN), "accepted": bool(extra),
                "heldout_rms_named": cur_cv, "heldout_rms_with_map": cv2 if extra else None}
        if not extra:
            return X, chosen, cur_cv, note
        note["named"] = _named_model(X, y, chosen, cur_cv)
        chosen = chosen + extra
        # a named form of the same variable is preferred when it does as well held out
        families = {"friction_map": POSITION_NAMED, "friction_drift": ("time_drift",),
                    "force_map": ("cogging", "position_linear")}
        for data_driven, family in families.items():
            named = [c for c in chosen if c[0].name != data_driven]
            if len(named) == len(chosen) or not any(c[0].name in family for c in named):
                continue
            cv_named = cv_rms(self._stack(s, Xb, named), y, self.folds)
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
            trials = [(cv_rms(self._stack(s, Xb, chosen[:i] + chosen[i + 1:]), y, self.folds), i)
                      for i in range(len(chosen)) if _may_go(chosen[i][0].name, names)]
            if not trials:
                break
            cv_r, i = min(trials)
            if cv_r > cv2 * (1 + self.min_gain):
                break
            note.setdefault("dropped_beside_data_driven", []).append(chosen[i][0].name)
            chosen, cv2 = chosen[:i] + chosen[i + 1:], cv_r
        # the chosen tuples keep their own before/after figures; the map's "before" is the
        # named model it was tested against
        return self._stack(s, Xb, chosen), chosen, cv2, note

    @staticmethod
    def _stack(s, Xb, chosen):
        X = Xb
        for cand, shape, *_r in chosen:
            X = np.column_stack([X, cand.columns(s, shape)])
        return X

    def design(self, s: Signals, with_effects: bool = True) -> np.ndarray:
        X = base_columns(s)
        if with_effects:
            for cand, shape in self._X_cols:
                X = np.column_stack([X, cand.columns(s, shape)])
        return X

    def report(self) -> dict:
        """The summary ``nanopos diagnose --json`` prints (RMS in N, SI parameters)."""
        effects = [{"name": e["name"], "variables": EFFECT_VARIABLES.get(e["name"], []),
                    "params": e["params"], "sd": e["sd"],
                    "rms_after": e["rms_after"], "heldout_rms_before": e["heldout_rms_before"],
                    "heldout_rms_after": e["heldout_rms_after"], "bic_change": e["bic_change"]}
                   for e in self.effects_]
        und = {}
        for e in self.effects_:
            key = e["candidate"].profile_key
            frag = e["candidate"].fragment(e["params"]) if key else None
            if frag:
                und[key] = frag
        from nanopos_cli.diagnose.rest import drift_fragment
        rest_effects = self.rest_["effects"] if self.rest_ else []
        for e in rest_effects:
            und["thermal_drift"] = drift_fragment(e)
            effects.append(e)
        for e in (self.reversals_ or {}).get("effects", []):
            und["backlash"] = {"gap": f"{e['params']['gap_m'] * 1e6:.6g} um"}
            effects.append(e)
        b = self.final_base_
        fragment = {"mass": f"{b['mass_kg']:.6g} kg",
                    "friction": {"coulomb": f"{b['coulomb_friction_N']:.6g} N",
                                 "viscous": f"{b['viscous_Ns_per_m']:.6g} N s/m"}}
        if und:
            fragment["effects"] = und
        return {"rms_before": self.rms_before_, "rms_after": self.rms_after_,
                "heldout_rms_before": self.cv_before_, "heldout_rms_after": self.cv_after_,
                "declared_model": {"params": self.base_}, "final_model": {"params": b},
                "effects": effects,
                "attribution": self.attribution_, "attribution_after": self.attribution_after_,
                "structured": structured(self.attribution_after_, FLOOR_FRACTION * abs(
                    b["coulomb_friction_N"])),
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
        """Error before and after on a second record, with the parameters fixed."""
        s = prepare(t, q, f, self.processing)
        Xb = base_columns(s)
        b0 = np.array([self.base_[k] for k in BASE_NAMES])
        e0 = s.f - Xb @ b0
        e1 = s.f - self.design(s) @ self._beta
        return {"rms_before": float(np.sqrt(np.mean(e0 ** 2))),
                "rms_after": float(np.sqrt(np.mean(e1 ** 2))), "samples": int(len(s.f))}


def augmented_profile(profile, fragment: dict) -> dict:
    """The declared profile plus the effects diagnose found, as a complete stage profile
    (YAML-ready): what ``position --model`` and ``sweep --stage`` take.  Mass and friction stay
    the declared ones (the diagnosis's refit of them is in the report), so the two models
    differ by the effects alone; ``undeclared`` is dropped: the model does not know it."""
    d = profile.model_dump(mode="json", by_alias=True, exclude_none=True)
    d.pop("undeclared", None)
    d["name"] = f"{profile.name}-augmented"
    d["description"] = f"{profile.name} with the effects nanopos diagnose found."
    eff = dict(d.get("effects") or {})
    eff.update(fragment.get("effects", {}))
    for key in ("friction_map", "friction_drift"):
        fm = eff.get(key)
        if fm and fragment.get("friction", {}).get("coulomb"):
            # the factors are relative to the diagnosis's own Coulomb friction; the profile
            # keeps its declared one, so the factors carry the ratio and the levels stay
            # measured
            from nanopos_cli.units import parse
            ratio = parse(fragment["friction"]["coulomb"], "force") / profile.friction.coulomb
            eff[key] = {**fm, "factors": [round(v * ratio, 5) for v in fm["factors"]]}
    d["effects"] = eff
    from nanopos_cli.config.profile import StageProfile
    StageProfile.model_validate(d)          # it must load back
    return d


def residual_structure(s: Signals, r: np.ndarray, alpha: float = 1e-6) -> dict:
    """Tests of the residual: Ljung-Box whiteness, periodogram peaks against position (of r and
    of r sign(v)), dependence on speed and direction, trend in time."""
    from nanopos_cli.diagnose.periodogram import lombscargle
    out = {}
    n = len(r)
    rc = r - r.mean()
    ac = np.array([float(rc[:-k] @ rc[k:]) / float(rc @ rc) for k in range(1, 21)])
    qlb = n * (n + 2) * float(np.sum(ac ** 2 / (n - np.arange(1, 21))))
    out["ljung_box_p"] = float(stats.chi2.sf(qlb, 20))
    span = float(np.ptp(s.q))
    periods = np.geomspace(max(10 * float(np.max(np.abs(np.diff(s.q_full)))), span / 2000),
                           span / 3, 3000)
    w = 2 * np.pi / periods
    step = max(1, n // 5000)
    for name, y in (("position", rc), ("position_signed", rc * np.sign(s.v))):
        p = lombscargle(s.q[::step], (y - y.mean())[::step], w)
        # a peak at the edge of the searched range is the record's length or sampling, not an
        # effect: look inside 10 % of either end
        inner = (periods > periods[0] * 1.1) & (periods < periods[-1] / 1.1)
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
