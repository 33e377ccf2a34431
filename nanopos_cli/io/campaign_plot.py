"""The plot of a campaign: each figure of merit against each varied field, one line per
combination of the other fields (PNG, matplotlib Agg)."""

from __future__ import annotations

import json
from pathlib import Path

from nanopos_cli.errors import DataError

MAX_LINES = 8


def _number(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def plot_campaign(run_dir: str | Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    d = Path(run_dir)
    try:
        s = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError) as exc:
        raise DataError(f"{d}: no readable summary.json: {exc}") from exc
    points, factors = s["points"], s["factors"]
    figures = [f for f in s["figures"] if any(f"{f}_mean" in p for p in points)][:3]
    fig, axes = plt.subplots(len(figures), len(factors), squeeze=False,
                             figsize=(4.2 * len(factors), 3.0 * len(figures)))
    for j, x in enumerate(factors):
        others = [f for f in factors if f != x]
        groups: dict = {}
        for p in points:
            groups.setdefault(tuple(p[o] for o in others), []).append(p)
        xs_all = sorted({p[x] for p in points}, key=lambda v: (_number(v) is None, _number(v)
                                                               if _number(v) is not None
                                                               else str(v)))
        numeric = all(_number(v) is not None for v in xs_all)
        for i, f in enumerate(figures):
            ax = axes[i][j]
            for key, ps in list(groups.items())[:MAX_LINES]:
                ps = sorted(ps, key=lambda p: xs_all.index(p[x]))
                xv = [_number(p[x]) if numeric else xs_all.index(p[x]) for p in ps]
                label = ", ".join(f"{o.split('.')[-1]}={_fmt(v)}" for o, v in zip(others, key))
                ax.plot(xv, [p.get(f"{f}_mean") for p in ps], "o-", label=label or None)
            if not numeric:
                ax.set_xticks(range(len(xs_all)), [str(v) for v in xs_all])
            ax.set_xlabel(x)
            ax.set_ylabel(f"{f} (mean over seeds)")
            _si_axis(ax.yaxis, f)
            if numeric:
                _si_axis(ax.xaxis, x)
            # the lines of a column are the combinations of the other fields: each column
            # has its own legend
            if i == 0 and groups and others:
                ax.legend(fontsize=7)
    fig.suptitle(f"campaign: {s['base']}, {s['runs']} runs")
    fig.tight_layout()
    path = d / "campaign.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


UNITS = {"_m": "m", "_s": "s", "_N": "N", "_A": "A", "_V": "V", "_Hz": "Hz"}


def _si_axis(axis, name: str) -> None:
    """Tick labels in SI with a prefix ("1 nm", not "1e-09") for a name with a unit suffix."""
    from matplotlib.ticker import EngFormatter
    for suffix, unit in UNITS.items():
        if name.endswith(suffix) or name.endswith(suffix + "_mean"):
            axis.set_major_formatter(EngFormatter(unit=unit))
            return


def _fmt(v):
    n = _number(v)
    return f"{n:.3g}" if n is not None else str(v)
