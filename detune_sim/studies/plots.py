"""Figures of the studies (matplotlib, Agg): mistuning sensitivity, stability map, optimised pattern."""
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def mistuning_figure(result, path) -> Path:
    """Least damping d against sigma: median and 5-95 % band of the samples, the case's own value
    (sigma = 0) and the tuned rotor's; d > 0 is flutter."""
    plt = _plt()
    s = np.array([x.sigma for x in result.summary])
    q = {p: np.array([[(y.value, *y.ci) for y in x.quantiles if y.q == p][0] for x in result.summary])
         for p in (5.0, 50.0, 95.0)}
    pf = np.array([x.p_flutter for x in result.summary])
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": [3, 1.2]})
    xs = np.concatenate([[0.0], s])
    band_lo = np.concatenate([[result.case_damping], q[5.0][:, 0]])
    band_hi = np.concatenate([[result.case_damping], q[95.0][:, 0]])
    med = np.concatenate([[result.case_damping], q[50.0][:, 0]])
    ax.fill_between(xs, band_lo, band_hi, color="tab:blue", alpha=0.25, label="5-95 % of samples")
    ax.plot(xs, med, "o-", color="tab:blue", label="median")
    pos = lambda v: np.maximum(0.0, np.nan_to_num(v, posinf=0.0, neginf=0.0))
    ax.errorbar(s, q[50.0][:, 0], yerr=[pos(q[50.0][:, 0] - q[50.0][:, 1]), pos(q[50.0][:, 2] - q[50.0][:, 0])],
                fmt="none", ecolor="tab:blue", capsize=3)
    what = "= tuned rotor" if result.case == 1 else "(its own detuning, no random part)"
    ax.axhline(result.case_damping, color="tab:green", ls="--",
               label=f"case {result.case} {what}: {result.case_damping:+.2e}")
    if result.case != 1:
        ax.axhline(result.tuned_damping, color="tab:red", ls=":",
                   label=f"tuned rotor (case 1): {result.tuned_damping:+.2e}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.text(xs[-1], 0.0, " flutter above", va="bottom", ha="right", fontsize=8)
    ax.set_ylabel("least damping d over k (d > 0 unstable)")
    ax.set_title(f"Random mistuning of case {result.case}: {result.summary[0].n} samples per sigma, "
                 f"k = {result.k[0]:g}..{result.k[-1]:g}", fontsize=10)
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    lo = np.array([x.p_flutter_ci[0] for x in result.summary])
    hi = np.array([x.p_flutter_ci[1] for x in result.summary])
    axp.errorbar(s, pf, yerr=[pos(pf - lo), pos(hi - pf)], fmt="s-", color="tab:purple", capsize=3)
    axp.set_ylim(-0.05, 1.05)
    axp.set_ylabel("P(flutter)\n(95 % CI)")
    axp.set_xlabel("frequency mistuning std sigma (fraction of the reference frequency)")
    axp.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _label(name):
    from .maps import PARAMETERS
    long, units, _ = PARAMETERS[name]
    return f"{name}: {long}" + ("" if units == "1" else f" ({units})")


def map_figure(result, path) -> Path:
    """Heat map of the least damping (1 parameter: a curve) with the zero-damping contour and the
    paper case's design point."""
    plt = _plt()
    from matplotlib.colors import TwoSlopeNorm

    d = result.least_damping
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    design = result.design
    if len(result.names) == 1:
        (name,), (x,) = result.names, result.values
        ax.plot(x, d, "o-", color="tab:blue", ms=3, label="least damping d over k")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(design[name], color="tab:red", ls="--", label=f"paper case {result.case}: {name} = {design[name]:g}")
        ax.set_xlabel(_label(name))
        ax.set_ylabel("least damping d (> 0 unstable)")
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    else:
        (nx, ny), (x, y) = result.names, result.values
        lim = float(np.nanmax(np.abs(d))) or 1.0
        norm = TwoSlopeNorm(vcenter=0.0, vmin=min(float(np.nanmin(d)), -1e-12 * lim),
                            vmax=max(float(np.nanmax(d)), 1e-12 * lim))
        mesh = ax.pcolormesh(x, y, d.T, cmap="RdBu_r", norm=norm, shading="nearest")
        cb = fig.colorbar(mesh, ax=ax)
        cb.set_label("least damping d over k (> 0 unstable, red)")
        cb.formatter.set_powerlimits((-2, 2))
        if x.size > 1 and y.size > 1 and np.nanmin(d) < 0 < np.nanmax(d):
            cs = ax.contour(x, y, d.T, levels=[0.0], colors="k", linewidths=1.5)
            ax.clabel(cs, fmt={0.0: "d = 0"}, fontsize=8)
        ax.plot(design[nx], design[ny], marker="*", ms=16, color="gold", mec="k",
                label=f"paper case {result.case} design point ({nx} = {design[nx]:g}, {ny} = {design[ny]:g})",
                ls="none")
        ax.set_xlabel(_label(nx))
        ax.set_ylabel(_label(ny))
    ax.set_title(f"Stability map of case {result.case} (k-method, least damping over the k range)",
                 fontsize=10)
    if len(result.names) == 2:
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.05, 1, 1))
    else:
        fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def optimise_figure(result, path) -> Path:
    """The optimised pattern's least-stable d(k) against the paper's five cases, and the pattern."""
    plt = _plt()
    from ..cases import CASES

    fig, (ax, axf) = plt.subplots(2, 1, figsize=(7.5, 7.0), gridspec_kw={"height_ratios": [3, 1.3]})
    colours = ["tab:gray", "tab:orange", "tab:green", "tab:purple", "tab:brown"]
    for (n, (d, k, curve)), col in zip(result.cases.items(), colours):
        ax.plot(k, curve, color=col, lw=1.2, label=f"case {n}: {CASES[n].title} (worst {d:+.2e})")
    ax.plot(result.k, result.curve, color="tab:blue", lw=2.4,
            label=f"optimised {result.pattern} (worst {result.least_damping:+.2e})")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("reduced frequency k (paper's)")
    ax.set_ylabel("least-stable d (> 0 unstable)")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
    ax.legend(fontsize=7.5, loc="best")
    ax.grid(alpha=0.3)
    extra = f", robust to sigma = {result.robust:g}" if result.robust else ""
    ax.set_title(f"Optimised detuning for case {result.case}: {result.pattern}, spread <= "
                 f"{result.max_detuning:g}, spacing detuning {result.spacing:g}{extra}", fontsize=9.5)
    j = np.arange(result.freq.size)
    axf.bar(j, result.freq - 1.0, color=np.where(j % 2, "tab:blue", "tab:cyan"))
    axf.axhline(0.0, color="k", lw=0.8)
    axf.set_xticks(j)
    axf.set_xlabel("blade")
    axf.set_ylabel("f - 1 (frequency\nratio - 1)")
    axf.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
