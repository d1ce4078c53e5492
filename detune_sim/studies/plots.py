"""Figures of the studies (matplotlib, Agg): mistuning sensitivity, stability map, optimised pattern.

Damping axes are scaled by a power of ten named in the axis label ("d × 10³"), so no offset
text sits above an axis (where it met the title); the unstable side (d > 0) is shaded; legends
sit outside the data; tests/test_plots.py checks that no two texts overlap.
"""
import math
from pathlib import Path
import textwrap

import numpy as np

UNSTABLE_SHADE = dict(color="tab:red", alpha=0.07, lw=0, zorder=0)
SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _title(ax, text: str, size: float) -> None:
    """A title wrapped to the axes' width (a rotor's long name otherwise runs off the figure)."""
    ax.set_title("\n".join(textwrap.wrap(text, 95)), fontsize=size)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def d_scale(*values) -> tuple:
    """(factor, label suffix): d times 10^e reads in units, e from the largest |d|."""
    v = np.concatenate([np.ravel(np.asarray(x, float)) for x in values])
    v = np.abs(v[np.isfinite(v)])
    top = float(v.max()) if v.size and v.max() > 0 else 1.0
    e = -math.floor(math.log10(top))
    if e == 0:
        return 1.0, ""
    return 10.0 ** e, f" × 10{str(e).translate(SUPERSCRIPT)}"


def shade_unstable(ax):
    """Shade d > 0 and name it (the y limits kept)."""
    lo, hi = ax.get_ylim()
    if hi > 0:
        ax.axhspan(0, hi, **UNSTABLE_SHADE)
        ax.text(0.01, 0.0, "d > 0: unstable ↑", transform=ax.get_yaxis_transform(),
                color="tab:red", fontsize=8, va="bottom", ha="left", alpha=0.8)
    ax.set_ylim(lo, hi)


def mistuning_figure(result, path) -> Path:
    """Least damping d against sigma: median and 5-95 % band of the samples, the case's own value
    (sigma = 0) and the tuned rotor's; d > 0 is flutter."""
    plt = _plt()
    s = np.array([x.sigma for x in result.summary])
    q = {p: np.array([[(y.value, *y.ci) for y in x.quantiles if y.q == p][0] for x in result.summary])
         for p in (5.0, 50.0, 95.0)}
    pf = np.array([x.p_flutter for x in result.summary])
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(8, 7.2), sharex=True, layout="constrained",
                                  gridspec_kw={"height_ratios": [3, 1.2]})
    xs = np.concatenate([[0.0], s])
    f, unit = d_scale(q[5.0][:, 0], q[95.0][:, 0], [result.case_damping, result.tuned_damping])
    band_lo = f * np.concatenate([[result.case_damping], q[5.0][:, 0]])
    band_hi = f * np.concatenate([[result.case_damping], q[95.0][:, 0]])
    med = f * np.concatenate([[result.case_damping], q[50.0][:, 0]])
    ax.fill_between(xs, band_lo, band_hi, color="tab:blue", alpha=0.25, label="5-95 % of samples")
    ax.plot(xs, med, "o-", color="tab:blue", label="median")
    pos = lambda v: np.maximum(0.0, np.nan_to_num(v, posinf=0.0, neginf=0.0))
    ax.errorbar(s, f * q[50.0][:, 0], yerr=[f * pos(q[50.0][:, 0] - q[50.0][:, 1]),
                                            f * pos(q[50.0][:, 2] - q[50.0][:, 0])],
                fmt="none", ecolor="tab:blue", capsize=3)
    tuned = result.case_damping == result.tuned_damping      # the rotor is its own reference
    what = "= tuned rotor" if tuned else "(its own detuning, no random part)"
    ax.axhline(f * result.case_damping, color="tab:green", ls="--",
               label=f"{result.label} {what}: d = {result.case_damping:+.2e}")
    if not tuned:
        ax.axhline(f * result.tuned_damping, color="tab:red", ls=":",
                   label=f"the same rotor tuned: d = {result.tuned_damping:+.2e}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel(f"least damping d{unit} over k")
    _title(ax, f"Random mistuning of {result.label}: {result.summary[0].n} samples per sigma, "
           f"k = {result.k[0]:g}..{result.k[-1]:g}", 10)
    ax.grid(alpha=0.3)
    shade_unstable(ax)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower center", ncol=2,
               frameon=False)
    lo = np.array([x.p_flutter_ci[0] for x in result.summary])
    hi = np.array([x.p_flutter_ci[1] for x in result.summary])
    axp.errorbar(s, pf, yerr=[pos(pf - lo), pos(hi - pf)], fmt="s-", color="tab:purple", capsize=3)
    axp.set_ylim(-0.05, 1.05)
    axp.set_ylabel("P(flutter)\n(95 % CI)")
    axp.set_xlabel("frequency mistuning std sigma (fraction of the reference frequency)")
    axp.grid(alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _label(name):
    from .maps import PARAMETERS
    long, units, _ = PARAMETERS[name]
    return f"{name}: {long}" + ("" if units == "1" else f" ({units})")


def _side_ticks(lo: float, hi: float, n: int = 4) -> list:
    """Ticks for a colour bar centred on 0: about n round values on each side of zero (a side
    shorter than a tenth of the other still gets its end value)."""
    from matplotlib.ticker import MaxNLocator
    ticks = [0.0]
    for end in (lo, hi):
        if end == 0:
            continue
        side = [v for v in MaxNLocator(n).tick_values(min(0, end), max(0, end))
                if v != 0 and min(0, end) <= v <= max(0, end)]
        ticks += side or [end]
    return sorted(set(ticks))


def map_figure(result, path) -> Path:
    """Heat map of the least damping (1 parameter: a curve) with the zero-damping contour and the
    paper case's design point; the colour bar labelled on both sides of d = 0."""
    plt = _plt()
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.ticker import FixedLocator, FuncFormatter

    d = result.least_damping
    fig, ax = plt.subplots(figsize=(8, 6), layout="constrained")
    design = result.design
    f, unit = d_scale(d)
    if len(result.names) == 1:
        (name,), (x,) = result.names, result.values
        ax.plot(x, f * d, "o-", color="tab:blue", ms=3, label="least damping d over k")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axvline(design[name], color="tab:red", ls="--", label=f"{result.label}: {name} = {design[name]:g}")
        ax.set_xlabel(_label(name))
        ax.set_ylabel(f"least damping d{unit}")
        ax.grid(alpha=0.3)
        shade_unstable(ax)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), frameon=False,
                  ncol=2)
    else:
        (nx, ny), (x, y) = result.names, result.values
        lim = float(np.nanmax(np.abs(d))) or 1.0
        lo = min(float(np.nanmin(d)), -1e-12 * lim)
        hi = max(float(np.nanmax(d)), 1e-12 * lim)
        norm = TwoSlopeNorm(vcenter=0.0, vmin=f * lo, vmax=f * hi)
        mesh = ax.pcolormesh(x, y, f * d.T, cmap="RdBu_r", norm=norm, shading="nearest")
        cb = fig.colorbar(mesh, ax=ax)
        cb.set_label(f"least damping d{unit} over k (> 0 unstable, red)")
        cb.ax.yaxis.set_major_locator(FixedLocator(_side_ticks(f * lo, f * hi)))
        cb.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: "0" if v == 0 else f"{v:+.3g}"))
        cb.ax.yaxis.set_minor_locator(FixedLocator([]))
        if x.size > 1 and y.size > 1 and np.nanmin(d) < 0 < np.nanmax(d):
            cs = ax.contour(x, y, d.T, levels=[0.0], colors="k", linewidths=1.5)
            ax.clabel(cs, fmt={0.0: "d = 0"}, fontsize=8)
        ax.plot(design[nx], design[ny], marker="*", ms=16, color="gold", mec="k",
                label=f"{result.label} design point ({nx} = {design[nx]:g}, {ny} = {design[ny]:g})",
                ls="none")
        ax.set_xlabel(_label(nx))
        ax.set_ylabel(_label(ny))
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), frameon=False)
    _title(ax, f"Stability map of {result.label} (k-method, least damping over the k range)", 10)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def optimise_figure(result, path) -> Path:
    """The optimised pattern's least-stable d(k) against the paper's five cases (drawn over it,
    so none hides under it), and the pattern."""
    plt = _plt()
    from ..cases import CASES

    fig, (ax, axf) = plt.subplots(2, 1, figsize=(8, 8.2), layout="constrained",
                                  gridspec_kw={"height_ratios": [3, 1.2]})
    f, unit = d_scale(result.curve, *[c for _, _, c in result.cases.values()])
    ax.plot(result.k, f * result.curve, color="tab:blue", lw=6, alpha=0.35, zorder=2,
            solid_capstyle="round",
            label=f"optimised {result.pattern} (worst {result.least_damping:+.2e})")
    colours = ["tab:gray", "tab:orange", "tab:green", "tab:purple", "tab:brown"]
    styles = [("-", ""), ("--", ""), ("-.", ""), (":", ""), ("-", "o")]
    for (n, (d, k, curve)), col, (ls, marker) in zip(result.cases.items(), colours, styles):
        ax.plot(k, f * np.asarray(curve), color=col, lw=1.4, ls=ls, zorder=3, marker=marker,
                ms=3.5, markevery=max(1, len(k) // 12),
                label=(f"case {n}: {CASES[n].title}" if n in CASES else f"{result.label} as it is")
                + f" (worst {d:+.2e})")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("reduced frequency k (paper's)")
    ax.set_ylabel(f"least-stable d{unit}")
    ax.grid(alpha=0.3)
    shade_unstable(ax)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.11), frameon=False, ncol=2)
    extra = f", robust to sigma = {result.robust:g}" if result.robust else ""
    _title(ax, f"Optimised detuning for {result.label}: {result.pattern}, spread <= "
           f"{result.max_detuning:g}, spacing detuning {result.spacing:g}{extra}", 9.5)
    j = np.arange(result.freq.size)
    axf.bar(j, result.freq - 1.0, color=np.where(j % 2, "tab:blue", "tab:cyan"))
    axf.axhline(0.0, color="k", lw=0.8)
    axf.set_xticks(j)
    axf.set_xlabel("blade")
    axf.set_ylabel("f - 1 (frequency\nratio - 1)")
    axf.grid(alpha=0.3, axis="y")
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
