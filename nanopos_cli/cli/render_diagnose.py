"""What diagnose prints: the effects table, the rest and reversal tables, the selection's
and the learner's verdicts, the validation record."""

from __future__ import annotations

from nanopos_cli.cli.render import err, si, table


def _params_text(e: dict) -> str:
    """name value (+- standard error where known), for the numeric parameters."""
    sd = e.get("sd") or {}
    out = []
    for k, v in e["params"].items():
        if not isinstance(v, (int, float)) or v is None:
            continue
        u = sd.get(k)
        out.append(f"{k} {v:.4g}" + (f" +- {u:.2g}" if isinstance(u, (int, float)) else ""))
    return ", ".join(out)


def _selection_lines(r: dict) -> None:
    """What selection did not accept: nothing at all, or the best candidate below the bar."""
    if not r["effects"]:
        err.print("no candidate effect lowers the held-out error: none reported")
    rej = r.get("best_rejected")
    if rej:
        err.print(f"best candidate below the bar: {rej['name']} (held-out gain "
                  f"{rej['heldout_gain'] * 100:.1f} %, BIC change {rej['bic_change']:.1f})")


def diagnose_report(r: dict) -> None:
    rows = [("declared model", f"{r['rms_before']:.4g}", f"{r['heldout_rms_before']:.4g}", "-",
             "")]
    force = [e for e in r["effects"] if e.get("quantity", "force_N") == "force_N"]
    for e in force:
        ps = _params_text(e)
        rows.append((f"+ {e['name']}", f"{e['rms_after']:.4g}", f"{e['heldout_rms_after']:.4g}",
                     f"{e['bic_change']:.1f}", ps))
    table("diagnosis (RMS of the force residual, N)", rows,
          ("model", "rms", "held-out rms", "BIC change", "parameters"))
    for key, title in (("rest", "at rest: the reading (RMS, m)"),
                       ("reversals", "lost motion at starts (RMS, m)")):
        part = r.get(key) or {}
        if "rms_before" not in part:
            err.print(f"{title.split(':')[0].split(' (')[0]}: {part.get('note', 'not tested')}")
            continue
        rows = [("declared model", si(part["rms_before"], "m"),
                 si(part["heldout_rms_before"], "m"), "")]
        for e in part["effects"]:
            ps = _params_text(e)
            rows.append((f"+ {e['name']}", si(e["rms_after"], "m"),
                         si(e["heldout_rms_after"], "m"), ps))
        table(title, rows, ("model", "rms", "held-out rms", "parameters"))
    _selection_lines(r)
    err.print("remaining structure: " + ("YES (no candidate explains it)" if
                                         r["remaining_structure"] else "none detected"))
    _learner_lines(r)
    if "validation" in r:
        v = r["validation"]
        err.print(f"validation record (transferable model): rms {v['rms_before']:.4g} -> "
                  f"{v['rms_after']:.4g} N ({1 - v['rms_after'] / v['rms_before']:.0%} less)")
    bound = (r.get("transferable_model") or {}).get("record_bound")
    if bound:
        err.print(f"bound to this record (time since its start; not in the augmented model): "
                  f"{', '.join(bound)}")
    if r.get("augmented_model"):
        err.print(f"augmented model: {r['augmented_model']}")


def _learner_lines(r: dict) -> None:
    lr = r.get("learner")
    if not lr:
        return
    a = lr["after"]
    where = ", ".join(k for k, v in list(a.get("importance", {}).items())[:3] if v > 0.005)
    err.print(f"learner (any shape, held out with the model): removes "
              f"{lr['before']['heldout_explained_fraction']:.1%} of the declared model's "
              f"held-out error, {a['heldout_explained_fraction']:.1%} of the final model's "
              f"(with coloured noise of its residual's spectrum: "
              f"{a['surrogate_explained_fraction']:.1%})"
              + (f"; relies on {where}" if where and a["structured"] else ""))
    err.print("structured: " + ("YES, by " + " and ".join(r["structured_by"])
                                if r.get("structured") else "no"))


def diagnose_table_report(r: dict) -> None:
    unit = {"force_N": "N", "log_displacement": "relative (log)"}[r["quantity"]]
    rows = [("declared model", f"{r['rms_before']:.4g}", f"{r['heldout_rms_before']:.4g}", "-",
             "")]
    for e in r["effects"]:
        rows.append((f"+ {e['name']}", f"{e['rms_after']:.4g}", f"{e['heldout_rms_after']:.4g}",
                     f"{e['bic_change']:.1f}", _params_text(e)))
    table(f"diagnosis of {r['record'].replace('_', ' ')} (RMS, {unit})", rows,
          ("model", "rms", "held-out rms", "BIC change", "parameters"))
    if "rms_before_m" in r:
        err.print(f"displacement rms {si(r['rms_before_m'], 'm')} -> {si(r['rms_after_m'], 'm')}")
    _selection_lines(r)
    err.print("remaining structure: " + ("YES (the residual is correlated in record order)"
                                         if r["remaining_structure"] else "none detected"))
