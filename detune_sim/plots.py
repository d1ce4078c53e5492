"""PNG figures of the reproduction (matplotlib, Agg backend).

Every figure stands alone: a title with the parameter set (and case, k, phase where it applies),
units on every axis, the paper's unstable ranges as labelled bars (one row per case, so two cases
never overlap), the paper's design-point claims as markers, and labels only on the least-stable
modes of a root locus (placed where they overlap no other label; tests/test_plots.py checks it; a label that finds no
free place is left out).
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .cases import CASES, DESIGN_K  # noqa: E402
from .reproduce import PAPER  # noqa: E402

COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red", 5: "tab:purple"}
LABELLED = 3          # root-locus labels: the least-stable modes of each case
D_AXIS = "damping d (paper eq. 8; > 0 unstable)"
LINTHRESH = 2e-3      # symlog: linear within +-2e-3 (the window near zero), compressed beyond


def _design_phase(case):
    """The phase the paper quotes for the design point and the model's value of it (deg)."""
    c = CASES[case.case]
    return case.design.adjacent_phase_deg if (c.spacing or c.frequency) else case.design.ibpa_deg


OFFSETS = [(dx * r, dy * r) for r in (1, 1.8, 2.7, 3.8)
           for dx, dy in ((8, 8), (8, -14), (-36, 8), (-36, -14), (-14, 16), (-14, -22))]


def _locus(ax, case, requests):
    """Scatter one case's modes; its LABELLED least-stable modes join `requests` (placed by
    _place_labels once every case is drawn)."""
    loc = case.locus
    color = COLORS[case.case]
    ax.scatter(loc.frequency, loc.damping, s=22, color=color, label=f"case {case.case}", zorder=3)
    for i in np.argsort(loc.damping)[::-1][:LABELLED]:
        requests.append((f"{loc.ibpa_deg[i]:+.0f}°", (loc.frequency[i], loc.damping[i]), color))
    ref = PAPER[case.case]
    if "design_ibpa_deg" not in ref:
        return
    i = loc.least_stable_index
    ax.scatter([loc.frequency[i]], [loc.damping[i]], s=120, facecolors="none", edgecolors=color,
               lw=1.2, zorder=4, label=f"case {case.case} least stable: {_design_phase(case):+.0f}°"
                                      f" (paper: {ref['design_ibpa_deg']:+.0f}°, {ref['design']})")
    if not (CASES[case.case].spacing or CASES[case.case].frequency):   # a tuned wave: mark it
        j = int(np.argmin(np.abs((loc.ibpa_deg - ref["design_ibpa_deg"] + 180) % 360 - 180)))
        ax.scatter([loc.frequency[j]], [loc.damping[j]], s=120, marker="D", facecolors="none",
                   edgecolors="k", lw=1.0, zorder=4,
                   label=f"paper's critical wave {ref['design_ibpa_deg']:+.0f}° (model d "
                         f"{loc.damping[j]:+.1e})")


def _place_labels(ax, requests):
    """Annotate each point at the first offset (OFFSETS) whose text box overlaps no label placed
    before it and stays inside the axes."""
    fig = ax.figure
    fig.canvas.draw()                      # runs the layout: the axes are placed for good
    fig.set_layout_engine("none")
    renderer = fig.canvas.get_renderer()
    placed, frame = [], ax.get_window_extent(renderer)
    for text, xy, color in requests:
        for dx, dy in OFFSETS:
            a = ax.annotate(text, xy, fontsize=7, color=color, xytext=(dx, dy),
                            textcoords="offset points",
                            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8),
                            arrowprops=dict(arrowstyle="-", color=color, lw=0.5))
            box = a.get_window_extent(renderer)
            inside = (box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0
                      and box.y1 <= frame.y1)
            if inside and not any(box.overlaps(b) for b in placed):
                placed.append(box)
                break
            a.remove()


def _bands(ax, cases):
    """The paper's unstable k ranges as bars at the top of the axes, one row per case."""
    for row, case in enumerate(cases):
        top = 1.0 - 0.045 * row
        ranges = PAPER[case.case]["unstable_k"]
        for j, (lo, hi) in enumerate(ranges):
            ax.axvspan(lo, hi, ymin=top - 0.035, ymax=top, color=COLORS[case.case], alpha=0.55,
                       lw=0, label=f"paper: case {case.case} unstable" if j == 0 else None)
        if not ranges:
            ax.plot([], [], " ", label=f"paper: case {case.case} stable over the range")


def _damping(ax, case):
    ax.plot(case.k, case.damping, color=COLORS[case.case], lw=1.2,
            label=f"case {case.case}: {CASES[case.case].title}")
    ref = PAPER[case.case]
    if ref.get("design") == "neutral":
        ax.plot([DESIGN_K], [0.0], marker="*", ms=11, color=COLORS[case.case], mec="k", mew=0.5,
                ls="none", label=f"paper: case {case.case} neutral at k = 1")


def _damping_axes(ax):
    ax.axhline(0, color="k", lw=0.6)
    ax.set_yscale("symlog", linthresh=LINTHRESH)
    ax.set(xlabel="reduced frequency k = ω c / U (paper's k)",
           ylabel=f"least-stable d (symlog, linear within ±{LINTHRESH:g})")


def figures(rep, outdir: Path, tag: str) -> list:
    """Paper-like figures 8-12 and the five-case summary for one parameter set; written paths."""
    by = {c.case: c for c in rep.cases}
    layout = {"fig08_baseline": (1,), "fig09_10_single_detuning": (1, 2, 3),
              "fig11_12_combined_detuning": (1, 4, 5)}
    paths = []
    for name, numbers in layout.items():
        fig, (a, b) = plt.subplots(1, 2, figsize=(13, 6.4), layout="constrained")
        requests = []
        for n in numbers:
            _locus(a, by[n], requests)
        a.axhline(0, color="k", lw=0.6)
        a.set(xlabel="frequency ν = ω / ω₀", ylabel=D_AXIS,
              title=f"Root locus at k = {DESIGN_K:g} (labels: IBPA of the {LABELLED} least stable)")
        _legend_below(a)
        for n in numbers:
            _damping(b, by[n])
        _bands(b, [by[n] for n in numbers])
        _damping_axes(b)
        b.set_title("Least-stable damping against k")
        _legend_below(b)
        fig.suptitle(f"{_case_list(numbers)}, M = {rep.params.mach:g}, 12 blades — "
                     f"{rep.params.label}", fontsize=10)
        _place_labels(a, requests)
        paths.append(_save(fig, outdir / f"{name}_{tag}.png"))
    paths.append(summary_figure(rep, outdir, tag))
    return paths


def summary_figure(rep, outdir: Path, tag: str) -> Path:
    """All five cases' least damping vs k side by side, each with the paper's range."""
    fig, axes = plt.subplots(1, 5, figsize=(17, 5.0), sharey=True, layout="constrained")
    for ax, case in zip(axes, sorted(rep.cases, key=lambda c: c.case)):
        _damping(ax, case)
        _bands(ax, [case])
        _damping_axes(ax)
        ax.set_title(f"case {case.case}: {CASES[case.case].title}", fontsize=8)
        _legend_below(ax, ncol=1, fontsize=6)
        if ax is not axes[0]:
            ax.set_ylabel("")
    fig.suptitle(f"Least-stable damping of the five cases, M = {rep.params.mach:g} — "
                 f"{rep.params.label}", fontsize=10)
    return _save(fig, outdir / f"fig_summary_five_cases_{tag}.png")


def pressure_figure(pressures, outdir: Path, tag: str, rep=None) -> Path:
    """Figs. 13-16: real/imaginary Cp on the suction (upper) and pressure (lower) surfaces of R_o and
    R_e for the design-point least-stable mode of cases 1-3.  pressures: {case: [odd, even]};
    rep: the Reproduction (for the title: parameter set, k, each case's pair phase)."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True, layout="constrained")
    panels = [(0, "cp_upper", "R_o (odd blade) suction surface"),
              (0, "cp_lower", "R_o (odd blade) pressure surface"),
              (1, "cp_upper", "R_e (even blade) suction surface"),
              (1, "cp_lower", "R_e (even blade) pressure surface")]
    for ax, (blade, attr, title) in zip(axes.ravel(), panels):
        for n, odd_even in pressures.items():
            sp = odd_even[blade]
            x = np.repeat(sp.x, 2)[1:-1]
            cp = np.repeat(getattr(sp, attr), 2)
            ax.plot(x, cp.real, color=COLORS[n], label=f"case {n} real part")
            ax.plot(x, cp.imag, ls="--", color=COLORS[n], label=f"case {n} imaginary part")
        ax.set(title=title, xlabel="x / c (from the leading edge)",
               ylabel="Cp = p / (½ ρ U²) per rad")
        ax.tick_params(labelbottom=True)
    axes[0, 0].legend(fontsize=7)
    phases = ""
    if rep is not None:
        by = {c.case: c for c in rep.cases}
        phases = "\n" + ", ".join(f"case {n}: pair phase {by[n].design.pair_phase_deg:+.0f}°"
                                   for n in pressures)
    label = rep.params.label if rep is not None else tag
    fig.suptitle(f"Unsteady surface pressure of the least-stable mode at k = {DESIGN_K:g}, "
                 f"M = 1.15 — {label}{phases}", fontsize=10)
    return _save(fig, outdir / f"fig13_16_pressures_{tag}.png")


def _legend_below(ax, ncol=2, fontsize=7):
    ax.legend(fontsize=fontsize, ncol=ncol, loc="upper center", bbox_to_anchor=(0.5, -0.14),
              frameon=False)


def _case_list(numbers) -> str:
    return "Case " + str(numbers[0]) if len(numbers) == 1 else \
        "Cases " + ", ".join(str(n) for n in numbers)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
