"""`nanopos report`: one self-contained HTML page for a run directory (a campaign's too).

What was run (command, status, versions, backend, seed, the resolved spec and profile), the
result with units, every figure embedded as a PNG data URI (the run's own plots, made when
missing, and the journal at a glance), the journal's columns summarised, warnings (an error or
interruption, values the run could not determine), and links to the data files beside the page.
No external asset: the page reads offline, on any machine.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path

from nanopos_cli.errors import DataError
from nanopos_cli.io.files import write_atomic

UNITS = (("_m_per_s2", "m/s^2"), ("_m_per_s", "m/s"), ("_N_per_m", "N/m"), ("_Ns_per_m", "N s/m"),
         ("_Hz", "Hz"), ("_m", "m"), ("_s", "s"), ("_N", "N"), ("_V", "V"), ("_A", "A"),
         ("_kg", "kg"))
STYLE = """body{font:14px/1.45 system-ui,sans-serif;margin:2em auto;max-width:70em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ddd;padding:.2em .6em;
text-align:left;vertical-align:top}th{background:#f4f4f4}td.n{text-align:right;
font-variant-numeric:tabular-nums}.warn{background:#fff4e0;border-left:4px solid #e89b00;
padding:.4em .8em}img{max-width:100%;border:1px solid #eee;margin:.5em 0}
pre{background:#f8f8f8;padding:.6em;overflow:auto;max-height:30em}"""


def unit_of(key: str) -> str:
    for suffix, unit in UNITS:
        if str(key).endswith(suffix):
            return unit
    return ""


def _fmt(v) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.6g}"
    return str(v)


def _read_json(path: Path):
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _rows(summary: dict, prefix: str = "", depth: int = 0) -> list[tuple[str, str, str]]:
    """(key, value, unit) for the summary's values: nested dicts one level deep, lists shown
    by their length and first values."""
    out = []
    for k, v in summary.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and depth < 2:
            out += _rows(v, key + ".", depth + 1)
        elif isinstance(v, list):
            head = ", ".join(_fmt(x) for x in v[:6] if not isinstance(x, (dict, list)))
            more = f" ... ({len(v)} values)" if len(v) > 6 else ""
            shown = head + more if head else f"{len(v)} entries"
            out.append((key, shown, unit_of(k)))
        elif isinstance(v, dict):
            out.append((key, f"{len(v)} entries", ""))
        else:
            out.append((key, "undetermined" if v is None else _fmt(v), unit_of(k)))
    return out


def _table(rows, headers) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(
        f"<td class=\"n\">{html.escape(str(c))}</td>" if i == 1 else
        f"<td>{html.escape(str(c))}</td>" for i, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def _plots(d: Path) -> list[Path]:
    """The run's own figures: those it has, else made now (none for a run of no plot)."""
    have = sorted(d.glob("*.png"))
    if have:
        return have
    try:
        meta = _read_json(d / "metadata.json") or {}
        if meta.get("command") == "campaign":
            from nanopos_cli.io.campaign_plot import plot_campaign
            return [Path(p) for p in plot_campaign(d)]
        from nanopos_cli.io.plots import plot_run
        return [Path(p) for p in plot_run(d)]
    except (DataError, OSError, ValueError, KeyError):
        return []


def _journal_glance(journal) -> bytes | None:
    """The journal's numeric columns against time (or row), one panel each (at most 4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from nanopos_cli.io.data_files import LABELS
    num = [c for c in journal.columns if journal[c].dtype.kind in "fi" and c != "time_s"
           and c not in LABELS and not str(c).endswith("_index")
           and journal[c].notna().any()][:4]
    if not num:
        return None
    x = journal["time_s"] if "time_s" in journal.columns else range(len(journal))
    fig, axes = plt.subplots(len(num), 1, figsize=(8, 1.8 * len(num) + 0.6), sharex=True,
                             squeeze=False)
    for ax, c in zip(axes[:, 0], num):
        ax.plot(x, journal[c], ".", ms=3) if len(journal) > 1 else ax.plot(x, journal[c], "o")
        ax.set_ylabel(f"{c}", fontsize=8)
    axes[-1, 0].set_xlabel("time_s" if "time_s" in journal.columns else "row")
    fig.suptitle("the journal at a glance", fontsize=10)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def build(run_dir: str | Path) -> str:
    """The HTML page of ``run_dir``."""
    from nanopos_cli.io.records import read_journal
    d = Path(run_dir)
    meta = _read_json(d / "metadata.json")
    if meta is None:
        raise DataError(f"{d}: not a run directory (no metadata.json)")
    summary = _read_json(d / "summary.json") or {}
    resolved = _read_json(d / "spec.resolved.json")
    journal = read_journal(d)
    title = f"nanopos {meta.get('command', '?')}: {d.name}"
    parts = [f"<h1>{html.escape(title)}</h1>"]
    warnings = []
    if meta.get("status") != "ok":
        warnings.append(f"status {meta.get('status')}: {meta.get('error', '')}")
    undetermined = [k for k, v, _u in _rows(summary) if v == "undetermined"]
    if undetermined:
        warnings.append("not determined by this run: " + ", ".join(undetermined[:12]))
    for key in ("warnings", "notes", "fallbacks"):
        for w in summary.get(key) or []:
            warnings.append(str(w))
    if warnings:
        parts.append("<h2>Warnings</h2>" + "".join(
            f'<p class="warn">{html.escape(w)}</p>' for w in warnings))
    ident = meta.get("backend") or {}
    run_rows = [(k, _fmt(meta.get(k))) for k in ("command", "status", "started_utc",
                                                 "finished_utc", "rows", "seed",
                                                 "nanopos_version", "python", "numpy",
                                                 "numba", "machine", "spec_sha256")
                if k in meta]
    run_rows += [(f"backend.{k}", _fmt(v)) for k, v in ident.items()]
    parts.append("<h2>What was run</h2>" + _table(run_rows, ("", "")))
    if resolved is not None:
        text = json.dumps(resolved, indent=2)
        parts.append("<details open><summary>the plan: spec and stage profile, resolved in SI"
                     f"</summary><pre>{html.escape(text)}</pre></details>")
    parts.append("<h2>Result</h2>" + (_table(_rows(summary), ("quantity", "value", "unit"))
                                     if summary else "<p>no summary (the run did not end)</p>"))
    figures = [(p.name, p.read_bytes()) for p in _plots(d)]
    if journal is not None and len(journal):
        glance = _journal_glance(journal)
        if glance:
            figures.append(("the journal at a glance", glance))
    parts.append("<h2>Figures</h2>" + ("".join(
        f'<figure><img alt="{html.escape(n)}" src="{_png_uri(b)}"><figcaption>'
        f"{html.escape(n)}</figcaption></figure>" for n, b in figures) or "<p>none</p>"))
    if journal is not None:
        cols = [(c, unit_of(c), _fmt(float(journal[c].min())), _fmt(float(journal[c].max())),
                 _fmt(float(journal[c].mean()))) for c in journal.columns
                if journal[c].dtype.kind in "fi"]
        parts.append(f"<h2>Journal</h2><p>{len(journal)} rows, {len(journal.columns)} "
                     f"columns</p>" + _table(cols, ("column", "unit", "min", "max", "mean")))
    files = sorted(p.name for p in d.iterdir() if p.is_file() and p.name != "report.html"
                   and not p.name.startswith("."))
    parts.append("<h2>Files</h2><ul>" + "".join(
        f'<li><a href="{html.escape(n)}">{html.escape(n)}</a></li>' for n in files) + "</ul>")
    return (f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>"
            f"{html.escape(title)}</title><style>{STYLE}</style></head><body>"
            + "".join(parts) + "</body></html>\n")


def write_report(run_dir: str | Path) -> Path:
    """Write ``report.html`` into ``run_dir`` (atomically) and return its path."""
    d = Path(run_dir)
    page = build(d)
    path = d / "report.html"
    write_atomic(path, page)
    return path
