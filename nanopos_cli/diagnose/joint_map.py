"""Friction of position and speed together (maps.FrictionSpeedMap), tried after the
data-driven selection, in place of the data-driven effects it chose."""

from __future__ import annotations

from nanopos_cli.diagnose.selection import forward_select
from nanopos_cli.diagnose.signals import BASE_NAMES


def joint_map(s, y, chosen: list, cv: float, stack, hints: dict, diagnosis, data_driven):
    """``chosen`` with its data-driven effects (names in ``data_driven``; none, where none was
    chosen) replaced by a friction map of position and speed, then the drifts and the force map
    on top of it (a drift over time can stand in for part of such a friction, on a record whose
    speeds come one after another, and once taken leaves the joint map too little to earn its
    place).  The named effects are those ``chosen`` kept (an effect the backward elimination
    dropped beside a map stays out).  Kept where the joint map earns its place as any
    candidate must and the whole does better held out by half of min_gain.  ``stack`` builds a
    design from a chosen list.  Returns the chosen list, its held-out RMS and, where the joint
    map is kept, what it replaced (else None)."""
    from nanopos_cli.diagnose.maps import ForceMap, FrictionDrift, FrictionSpeedMap, ViscousDrift
    gain, folds = diagnosis.min_gain, diagnosis.folds
    rest = [c for c in chosen if c[0].name not in data_driven]
    Xj, joint, _rej, _cv = forward_select(s, stack(rest), y, [FrictionSpeedMap()], hints, gain,
                                          folds, BASE_NAMES)
    if not joint:
        return chosen, cv, None
    _X, more, _rej, cv_j = forward_select(s, Xj, y, [FrictionDrift(), ViscousDrift(), ForceMap()],
                                          hints, gain, folds, BASE_NAMES)
    if cv_j < cv * (1 - 0.5 * gain):
        replaced = [c[0].name for c in chosen if c[0].name in data_driven]
        return rest + joint + more, cv_j, {"heldout_rms_before": cv, "heldout_rms_after": cv_j,
                                           "replaced": replaced}
    return chosen, cv, None
