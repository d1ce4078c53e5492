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
    ax.errorbar(s, q[50.0][:, 0], yerr=[q[50.0][:, 0] - q[50.0][:, 1], q[50.0][:, 2] - q[50.0][:, 0]],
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
    axp.errorbar(s, pf, yerr=[pf - lo, hi - pf], fmt="s-", color="tab:purple", capsize=3)
    axp.set_ylim(-0.05, 1.05)
    axp.set_ylabel("P(flutter)\n(95 % CI)")
    axp.set_xlabel("frequency mistuning std sigma (fraction of the reference frequency)")
    axp.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
