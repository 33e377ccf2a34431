"""Friction from a table of steady constant-speed steps (and breakaways): the analysis behind
identify's experiment and identify --data on step tables."""

from __future__ import annotations

from nanopos_cli.estimators.friction import SteadyStateFriction


def analyse_steps(steps: list[dict], breaks: list[dict], stribeck: str = "auto") -> dict:
    ok = [r for r in steps if r["steady"]]
    rejected = len(steps) - len(ok)
    if len(ok) < 3:
        from nanopos_cli.errors import DataError
        raise DataError(f"only {len(ok)} of {len(steps)} steps reached steady state")
    est = SteadyStateFriction(stribeck=stribeck).fit(
        {"speed_m_per_s": [r["speed_m_per_s"] for r in ok],
         "force_N": [r["force_N"] for r in ok],
         "position_index": [r["position_index"] for r in ok]},
        {"force_N": [b["force_N"] for b in breaks],
         "position_index": [b["position_index"] for b in breaks]} if breaks else None)
    return {"method": "steady-state", "params": est.params_, "intervals": est.intervals_,
            "scatter": est.scatter_, "directions": est.directions_,
            "per_position": est.per_position_, "notes": est.notes_,
            "steps_used": len(ok), "steps_rejected": rejected,
            "profile_fragment": {"friction": {
                "static": f"{est.params_.get('static_friction_N', float('nan')):.6g} N",
                "coulomb": f"{est.params_['coulomb_friction_N']:.6g} N",
                "viscous": f"{est.params_['viscous_Ns_per_m']:.6g} N s/m"}}}


def poorly_determined(params: dict, intervals: dict) -> list[str]:
    """Parameters whose 95 % interval is wider than +-50 % of the value."""
    out = []
    for k, v in params.items():
        iv = intervals.get(k)
        if iv is None or v == 0:
            continue
        if (iv[1] - iv[0]) / 2 > 0.5 * abs(v):
            out.append(k)
    return out
