"""PNG plots of run records (matplotlib, Agg backend; no screen needed)."""

from __future__ import annotations

import json
from pathlib import Path

from nanopos_cli.errors import DataError


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_position(run_dir: str | Path) -> list[Path]:
    """Position vs time with the target band (the paper's Fig. 11), pulses marked."""
    from nanopos_cli.io.reading import read_samples
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    df = read_samples(d)
    plt = _plt()
    target = summary["target_m"]
    tol = summary.get("tolerance_m", 10e-9)
    fig, (ax, axz) = plt.subplots(2, 1, figsize=(8, 6.5), constrained_layout=True)
    t = df["time_s"] - df["time_s"].iloc[0]
    for a, zoom in ((ax, False), (axz, True)):
        ref = target if zoom else 0.0
        scale = 1e9 if zoom else 1e6
        unit = "nm" if zoom else "um"
        a.plot(t, (df["position_m"] - ref) * scale, lw=0.8, label="measured")
        if "position_true_m" in df and df["position_true_m"].notna().any():
            a.plot(t, (df["position_true_m"] - ref) * scale, lw=0.8, alpha=0.7, label="true (sim)")
        a.axhspan((target - tol - ref) * scale, (target + tol - ref) * scale, color="g",
                  alpha=0.2, label=f"target +-{tol * 1e9:g} nm")
        a.axhspan((target - 2 * tol - ref) * scale, (target + 2 * tol - ref) * scale, color="g",
                  alpha=0.08, label=f"+-{2 * tol * 1e9:g} nm")
        if "phase" in df:
            for k, (_, g) in enumerate(df[df["phase"] == "pulse"].groupby("pulse_index")):
                a.axvline(t[g.index[0]], color="k", lw=0.4, alpha=0.4,
                          label="pulse starts" if k == 0 else None)
        a.set_xlabel("time (s)")
        a.set_ylabel(f"position - target ({unit})" if zoom else f"position ({unit})")
        a.grid(alpha=0.3)
    axz.set_ylim(-120, 120)
    ax.legend(loc="lower right", fontsize=8)
    axz.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{summary['controller']} to {target * 1e6:g} um: final error "
                 f"{summary.get('final_error_true_m', summary['final_error_m']) * 1e9:.1f} nm, "
                 f"{summary['pulses']} pulses, stop: {summary['stop_reason']}")
    out = d / "position.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_pulse(run_dir: str | Path) -> list[Path]:
    from nanopos_cli.io.reading import read_samples
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    df = read_samples(d)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.plot(df["time_s"], df["position_m"] * 1e6, lw=0.8, label="measured")
    if "position_true_m" in df:
        ax.plot(df["time_s"], df["position_true_m"] * 1e6, lw=0.8, alpha=0.7, label="true (sim)")
    ax.axhline(summary["eq3_m"] * 1e6, color="r", ls="--", lw=0.8, label="eq. (3)")
    ax.axhline(summary["eq2_m"] * 1e6, color="m", ls=":", lw=0.8, label="eq. (2)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position (um)")
    ax.set_title(f"pulse {summary['amplitude_N']:g} N x {summary['width_s'] * 1e3:g} ms")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    out = d / "pulse.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_breakaway(run_dir: str | Path) -> list[Path]:
    """Breakaway force against the dwell (log axis), per previous direction, with the law."""
    import pandas as pd
    d = Path(run_dir)
    summary = json.loads((d / "summary.json").read_text())
    df = pd.read_csv(d / "trial_rows.csv")
    f = summary["fit"]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for prev, m in (("same", "o"), ("opposite", "s")):
        sel = df["previous"] == prev
        ax.semilogx(df["age_s"][sel], df["breakaway_force_N"][sel], m, ms=4, alpha=0.7,
                    label=f"after a slide the {prev} way")
    if f["law"] != "none":
        c = f["curve"]
        ax.semilogx(c["dwell_s"], c["force_N"], "k-", lw=1, label=f"{f['law']} law")
    ax.set_xlabel("age of the contact at breakaway: dwell + ramp (s)")
    ax.set_ylabel("breakaway force (N)")
    ax.set_title(f"breakaway against dwell, {summary['stage']}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    out = d / "breakaway.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_mc(run_dir: str | Path) -> list[Path]:
    import pandas as pd
    d = Path(run_dir)
    p = d / "runs.parquet" if (d / "runs.parquet").exists() else d / "runs.csv"
    df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for name, g in df.groupby("controller", sort=False):
        err = (g["final_error_true_m"] if "final_error_true_m" in g else g["final_error_m"]).abs()
        a.hist(err * 1e9, bins=40, alpha=0.6, label=name, range=(0, max(50, err.max() * 1e9)))
        b.hist(g["pulses"], bins=range(0, int(g["pulses"].max()) + 2), alpha=0.6, label=name)
    a.axvline(10, color="k", lw=0.8)
    a.axvline(20, color="k", lw=0.8, ls="--")
    a.set_xlabel("|final error| (nm)")
    a.set_ylabel("runs")
    b.set_xlabel("pulses after the P phase")
    a.legend()
    b.legend()
    out = d / "monte_carlo.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_sweep(run_dir: str | Path) -> list[Path]:
    """Displacement vs pulse width with confidence intervals, eq. (2), eq. (3): Fig. 10."""
    import numpy as np
    d = Path(run_dir)
    r = json.loads((d / "summary.json").read_text())
    plt = _plt()
    w = np.asarray(r["widths_s"])
    m = np.asarray(r["mean_displacement_m"])
    ci = np.asarray(r["ci_half_m"])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    for ax, log in ((a, False), (b, True)):
        sel = w <= 0.3 if not log else np.ones_like(w, bool)
        ax.errorbar(w[sel] * 1e3, m[sel] * 1e6, yerr=ci[sel] * 1e6, fmt="o", ms=3, capsize=2,
                    label=f"sweep mean +- {r['confidence'] * 100:g} % CI")
        tt = np.geomspace(w.min(), w.max(), 300) if log else np.linspace(0, 0.3, 300)
        b_st = r["b_stage"]
        ax.plot(tt * 1e3, b_st * tt ** 2 * 1e6, "m:", label="eq. (2), b from the stage")
        from nanopos_cli.physics import pulse as closed
        if "eq3_fit" in r and "mass_kg" in r["eq3_fit"]:
            f = r["eq3_fit"]
            ax.plot(tt * 1e3, [closed.eq3_displacement(r["amplitude_N"], t, f["mass_kg"],
                                                       f["coulomb_friction_N"],
                                                       f["viscous_Ns_per_m"]) * 1e6 for t in tt],
                    "g-", lw=0.8, label="eq. (3) fitted to the sweep")
        ax.plot(w[sel] * 1e3, np.asarray(r["eq3_m"])[sel] * 1e6, "r--", lw=0.8,
                label="eq. (3), stage parameters")
        if r.get("b_fit"):
            ax.plot(tt * 1e3, r["b_fit"] * tt ** 2 * 1e6, "c-.", lw=0.8, label="eq. (2), b fitted")
        ax.set_xlabel("pulse width (ms)")
        ax.set_ylabel("displacement (um)")
        ax.grid(alpha=0.3, which="both")
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
        else:
            ax.set_ylim(0, max(m[sel].max() * 1.3, 1e-9) * 1e6)
            ax.set_xlim(0, 300)
    a.legend(fontsize=7)
    a.set_title(f"{r['stage']}: {r['amplitude_N']:g} N pulses, {r['pulses']} pulses")
    out = d / "sweep.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_friction(run_dir: str | Path) -> list[Path]:
    """Friction vs speed with its scatter band across positions: the paper's Fig. 3."""
    import numpy as np

    from nanopos_cli.io.reading import read_samples
    d = Path(run_dir)
    r = json.loads((d / "summary.json").read_text())
    df = read_samples(d)
    df = df[df["steady"] > 0]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.5), constrained_layout=True)
    for p, g in df.groupby("position_index"):
        ax.plot(g["speed_m_per_s"] * 1e6, g["force_N"], ".", ms=3, alpha=0.6,
                color=plt.cm.viridis(p / max(df["position_index"].max(), 1)))
    vv = np.linspace(df["speed_m_per_s"].min(), df["speed_m_per_s"].max(), 400)
    P = r["params"]
    fc, c = P["coulomb_friction_N"], P["viscous_Ns_per_m"]
    band = r.get("scatter", {}).get("coulomb_friction_N", {}).get("relative_sd", 0.0)
    model = np.sign(vv) * fc + c * vv
    ax.plot(vv * 1e6, model, "k-", lw=1, label="fit: F_c sgn(v) + c v")
    ax.fill_between(vv * 1e6, model - 2 * band * fc * np.sign(vv),
                    model + 2 * band * fc * np.sign(vv), color="k", alpha=0.12,
                    label="+-2 sd scatter across positions")
    if "static_friction_N" in P:
        ax.plot([0, 0], [-P["static_friction_N"], P["static_friction_N"]], "r_", ms=20, mew=2,
                label=f"static friction (breakaway) {P['static_friction_N']:.1f} N")
    ax.set_xlabel("slide speed (um/s)")
    ax.set_ylabel("friction referred to the slide (N)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("friction vs speed, points coloured by position")
    out = d / "friction.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_presliding(run_dir: str | Path) -> list[Path]:
    """Load vs displacement, loading and unloading branches (Fig. 7), and the creep tests."""
    from nanopos_cli.io.reading import read_samples
    d = Path(run_dir)
    df = read_samples(d)
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    g = df[df["test"] == "loading"]
    a.plot(g["position_m"] * 1e9, g["load_N"], "k.-", ms=3, lw=0.8, label="loading to breakaway")
    for lv, g in df[df["test"].isin(["unload_loading", "unloading"])].groupby("level"):
        a.plot(g["position_m"] * 1e9, g["load_N"], ".-", ms=2, lw=0.7, label=f"unloading from level {int(lv) + 1}")
    summary = json.loads((d / "summary.json").read_text()) if (d / "summary.json").exists() \
        else {}
    for i, c in enumerate(summary.get("fitted_branches") or []):
        a.plot([x * 1e9 for x in c["position_m"]], c["load_N"], "--", color="0.35", lw=0.9,
               label="fitted model" if i == 0 else None)
    a.set_xlabel("displacement (nm)")
    a.set_ylabel("load (N)")
    a.grid(alpha=0.3)
    a.legend(fontsize=7)
    a.set_title("pre-sliding: load vs displacement, measured and fitted")
    for lv, g in df[df["test"] == "creep"].groupby("level"):
        b.plot(g["time_s"], (g["position_m"] - g["position_m"].iloc[0]) * 1e9, lw=0.8,
               label=f"{g['load_N'].iloc[0]:.3g} N")
    b.set_xlabel("time under constant load (s)")
    b.set_ylabel("creep (nm)")
    b.grid(alpha=0.3)
    b.legend(fontsize=7)
    b.set_title("creep")
    out = d / "presliding.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_fig11(runs: list[dict], out_dir: str | Path) -> list[Path]:
    """The paper's Fig. 11: P control alone vs the adaptive scheme, 10 um and 1 mm."""
    import numpy as np
    plt = _plt()
    targets = sorted({r["target_m"] for r in runs})
    fig, axes = plt.subplots(2, len(targets), figsize=(6 * len(targets), 7),
                             constrained_layout=True, squeeze=False)
    for j, tgt in enumerate(targets):
        these = sorted((r for r in runs if r["target_m"] == tgt),
                       key=lambda r: r["controller"] == "p")      # P drawn last, on top
        t_end = max(np.concatenate([f["time_s"] for f in r["frames"]])[-1] for r in these)
        for r in these:
            t = np.concatenate([f["time_s"] for f in r["frames"]])
            x = np.concatenate([f["position_m"] for f in r["frames"]])
            is_p = r["controller"] == "p"
            if is_p:       # P control has stalled: its position stays put from here on
                t = np.append(t, t_end)
                x = np.append(x, x[-1])
            lab = "P control alone (stalled)" if is_p else "P, then adaptive pulses"
            style = dict(lw=1.6, ls="--", color="C3") if is_p else dict(lw=0.9, color="C0")
            e = r["summary"].get("final_error_true_m", r["summary"]["final_error_m"])
            axes[0, j].plot(t, x * 1e6, label=f"{lab}: final error {e * 1e9:.0f} nm", **style)
            axes[1, j].plot(t, (x - tgt) * 1e9, label=lab, **style)
        axes[0, j].axhline(tgt * 1e6, color="g", lw=0.8)
        axes[0, j].set_title(f"target {tgt * 1e6:g} um")
        axes[0, j].set_ylabel("position (um)")
        axes[1, j].axhspan(-20, 20, color="g", alpha=0.15, label="+-20 nm")
        axes[1, j].axhspan(-10, 10, color="g", alpha=0.25)
        # P control's stall (about 1.5 um on the 1 mm move) inside the axis, whatever it is
        worst = max(abs(r["summary"].get("final_error_true_m", r["summary"]["final_error_m"]))
                    for r in these) * 1e9
        lim = max(1500.0, 1.15 * worst)
        axes[1, j].set_ylim(-lim, lim)
        axes[1, j].set_ylabel("position - target (nm)")
        for a in axes[:, j]:
            a.set_xlabel("time (s)")
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
    out = Path(out_dir) / "fig11.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_diagnose(run_dir: str | Path) -> list[Path]:
    """Residual against position before and after, and the periodogram of the residual."""
    import numpy as np

    from nanopos_cli.diagnose.periodogram import lombscargle_grid
    from nanopos_cli.io.reading import read_samples
    d = Path(run_dir)
    r = json.loads((d / "summary.json").read_text())
    df = read_samples(d)
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5), constrained_layout=True)
    step = max(1, len(df) // 6000)
    g = df.iloc[::step]
    a.plot(g["position_m"] * 1e3, g["residual_before_N"], ".", ms=1, alpha=0.4,
           label=f"declared model (rms {r['rms_before']:.3g} N)")
    a.plot(g["position_m"] * 1e3, g["residual_before_N"] - g["residual_after_N"], ".", ms=1,
           label="fitted effects")
    a.plot(g["position_m"] * 1e3, g["residual_after_N"], ".", ms=1, alpha=0.4,
           label=f"after (rms {r['rms_after']:.3g} N)")
    a.set_xlabel("position (mm)")
    a.set_ylabel("force residual (N)")
    a.grid(alpha=0.3)
    a.legend(fontsize=7, markerscale=8)
    q = g["position_m"].to_numpy()
    span = np.ptp(q)
    for col, lab in (("residual_before_N", "before"), ("residual_after_N", "after")):
        y = g[col].to_numpy() * np.sign(g["velocity_m_per_s"].to_numpy())
        w, p = lombscargle_grid(q, y - y.mean(), 2 * np.pi / (span / 3),
                                2 * np.pi / (span / 1000), 2000)
        b.semilogx(2 * np.pi / w * 1e3, p, lw=0.8, label=lab)
    b.set_xlabel("period in position (mm)")
    b.set_ylabel("normalised power (residual x sign v)")
    b.grid(alpha=0.3, which="both")
    b.legend(fontsize=8)
    names = ", ".join(e["name"] for e in r["effects"]) or "none"
    a.set_title(f"effects found: {names}")
    out = d / "diagnose.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def plot_run(run_dir: str | Path) -> list[Path]:
    d = Path(run_dir)
    meta_p = d / "metadata.json"
    if not meta_p.exists():
        raise DataError(f"{d}: not a run directory (no metadata.json)")
    meta = json.loads(meta_p.read_text())
    cmd = meta.get("command")
    if cmd == "position":
        return plot_mc(d) if (d / "runs.csv").exists() or (d / "runs.parquet").exists() \
            else plot_position(d)
    if cmd == "pulse":
        return plot_pulse(d)
    if cmd == "sweep":
        return plot_sweep(d)
    if cmd == "presliding":
        return plot_presliding(d)
    if cmd == "diagnose":
        return plot_diagnose(d)
    if cmd == "breakaway":
        return plot_breakaway(d)
    if cmd == "identify" and (d / "samples.csv").exists() and (d / "samples.csv").stat().st_size:
        return plot_friction(d)
    raise DataError(f"{d}: no plot for runs of {cmd!r}")
