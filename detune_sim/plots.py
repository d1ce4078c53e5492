"""PNG figures of the reproduction (matplotlib, Agg backend)."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .reproduce import PAPER  # noqa: E402


def _locus(ax, case):
    loc = case.locus
    ax.scatter(loc.frequency, loc.damping, s=18, label=f"case {case.case}")
    for f, d, a in zip(loc.frequency, loc.damping, loc.ibpa_deg):
        ax.annotate(f"{a:.0f}", (f, d), fontsize=6, xytext=(2, 2), textcoords="offset points")


def _damping(ax, case):
    ax.plot(case.k, case.damping, label=f"case {case.case}")
    for lo, hi in PAPER[case.case]["unstable_k"]:
        ax.axvspan(lo, hi, alpha=0.06, color=ax.lines[-1].get_color())


def figures(rep, outdir: Path, tag: str) -> list:
    """Paper-like figures 8-12 for one parameter set; returns the written paths."""
    by = {c.case: c for c in rep.cases}
    layout = {"fig08_baseline": ((1,), (1,)), "fig09_10_single_detuning": ((1, 2, 3), (1, 2, 3)),
              "fig11_12_combined_detuning": ((1, 4, 5), (1, 4, 5))}
    paths = []
    for name, (loci, curves) in layout.items():
        fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
        for n in loci:
            _locus(a, by[n])
        for n in curves:
            _damping(b, by[n])
        a.axhline(0, color="k", lw=0.6)
        a.set(xlabel="frequency nu = omega/omega_0", ylabel="damping d (> 0 unstable)",
              title="root locus, M = 1.15, k = 1 (labels: IBPA deg)")
        b.axhline(0, color="k", lw=0.6)
        b.set_yscale("symlog", linthresh=2e-3)   # linear near 0; the low-k branch and the
        b.set(xlabel="reduced frequency k (paper)", ylabel="least-stable d (symlog)",   # spikes compressed
              title="least-stable damping (shaded: paper's unstable ranges)")
        a.legend(fontsize=7)
        b.legend(fontsize=7)
        fig.suptitle(f"{rep.params.label}", fontsize=9)
        fig.tight_layout()
        path = outdir / f"{name}_{tag}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def pressure_figure(pressures, outdir: Path, tag: str) -> Path:
    """Figs. 13-16: real/imaginary Cp on the suction (upper) and pressure (lower) surfaces of R_o and
    R_e for the design-point least-stable mode of cases 1-3.  pressures: {case: [odd, even]}."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [(0, "cp_upper", "R_o suction (upper)"), (0, "cp_lower", "R_o pressure (lower)"),
              (1, "cp_upper", "R_e suction (upper)"), (1, "cp_lower", "R_e pressure (lower)")]
    for ax, (blade, attr, title) in zip(axes.ravel(), panels):
        for n, (odd_even) in pressures.items():
            sp = odd_even[blade]
            x = np.repeat(sp.x, 2)[1:-1]
            cp = np.repeat(getattr(sp, attr), 2)
            line, = ax.plot(x, cp.real, label=f"case {n} Re")
            ax.plot(x, cp.imag, ls="--", color=line.get_color(), label=f"case {n} Im")
        ax.set(title=title, xlabel="x / c", ylabel="Cp per rad")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    path = outdir / f"fig13_16_pressures_{tag}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
