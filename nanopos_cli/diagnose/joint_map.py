"""Friction of position and speed together (maps.FrictionSpeedMap), tried after the maps and
drifts were chosen and refined, in place of them."""

from __future__ import annotations

from nanopos_cli.diagnose.selection import forward_select


def joint_map(s, y, chosen: list, cv: float, stack, hints: dict, diagnosis, note: dict):
    """``chosen`` with its data-driven effects replaced by a friction map of position and
    speed, then the drifts and the force map on top of it (a drift over time can stand in for
    part of such a friction, on a record whose speeds come one after another, and once taken
    leaves the joint map too little to earn its place): kept where the joint map earns its
    place as any candidate must and the whole does better held out by half of min_gain.
    ``stack`` builds a design from a chosen list; returns the chosen list and its held-out
    RMS."""
    from nanopos_cli.diagnose.core import BASE_NAMES, DATA_DRIVEN
    from nanopos_cli.diagnose.maps import ForceMap, FrictionDrift, FrictionSpeedMap, ViscousDrift
    gain, folds = diagnosis.min_gain, diagnosis.folds
    rest = [c for c in chosen if c[0].name not in DATA_DRIVEN]
    Xj, joint, _rej, _cv = forward_select(s, stack(rest), y, [FrictionSpeedMap()], hints, gain,
                                          folds, BASE_NAMES)
    if not joint:
        return chosen, cv
    _X, more, _rej, cv_j = forward_select(s, Xj, y, [FrictionDrift(), ViscousDrift(), ForceMap()],
                                          hints, gain, folds, BASE_NAMES)
    if cv_j < cv * (1 - 0.5 * gain):
        note.update(accepted=True, joint_map={"heldout_rms_before": cv, "heldout_rms_after": cv_j})
        return rest + joint + more, cv_j
    return chosen, cv
