"""PNG figures of the reproduction (matplotlib, Agg backend).

Every figure stands alone: a title with the parameter set (and case, k, phase where it applies),
units on every axis, the paper's unstable ranges as labelled bars (one row per case, so two cases
never overlap; "stable over the range" a hatched bar), the paper's design-point claims as
markers, and labels only on the least-stable modes of a root locus (placed where they overlap no
other label; a label that finds no free place is left out).  tests/test_plots.py checks that
every text lies inside its figure, that no two texts overlap and that none is smaller than
MIN_FONT points.

One phase convention in every figure, named on it: the phase of blade 1 relative to blade 0,
phi = arg(alpha_1 / alpha_0) (PHASE), the paper's; on a tuned rotor it is the interblade phase
angle sigma of conventions.py.  A root locus labels each case's least-stable mode with it, and
on a tuned rotor the next least-stable ones too (their phi is their sigma); a detuned rotor's
other modes mix two travelling waves and their phi needs the mode shape, which the root locus
does not carry (RootLocus.adjacent_phase_deg, when a locus has it, labels them as well).

Damping axes: symlog, linear within +-LINTHRESH, every decade labelled on both sides of zero,
the unstable side (d > 0) shaded.
"""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FixedLocator, FuncFormatter  # noqa: E402

from .cases import CASES, DESIGN_K  # noqa: E402
from .reproduce import PAPER  # noqa: E402

COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red", 5: "tab:purple"}
LABELLED = 3          # root-locus labels: the least-stable modes of each case
D_AXIS = "damping d (paper eq. 8; > 0 unstable)"
LINTHRESH = 1e-3      # symlog: linear within +-1e-3 (the window near zero), a decade per unit beyond
MIN_FONT = 7.0        # no text smaller (points); tests/test_plots.py checks it
PHASE = "φ = arg(α₁/α₀), blade 1 relative to blade 0"   # the figures' one phase convention
UNSTABLE_SHADE = dict(color="tab:red", alpha=0.07, lw=0, zorder=0)


def _tuned(number) -> bool:
    c = CASES[number]
    return not (c.spacing or c.frequency)


def _design_phase(case):
    """phi of the design point's least-stable mode (deg): the paper's phase."""
    return case.design.ibpa_deg if _tuned(case.case) else case.design.adjacent_phase_deg


def _locus_phases(case):
    """{mode index: phi (deg)} for the modes whose phi is known: every mode when the locus
    carries adjacent_phase_deg or the rotor is tuned (phi = sigma), else the least stable."""
    loc = case.locus
    phi = getattr(loc, "adjacent_phase_deg", None)
    if phi is None and _tuned(case.case):
        phi = loc.ibpa_deg
    if phi is not None:
        return {i: float(x) for i, x in enumerate(np.asarray(phi, float))}
    return {int(loc.least_stable_index): _design_phase(case)}


OFFSETS = [(dx * r, dy * r) for r in (1, 1.8, 2.7, 3.8)
           for dx, dy in ((8, 8), (8, -14), (-36, 8), (-36, -14), (-14, 16), (-14, -22))]


def _locus(ax, case, requests):
    """Scatter one case's modes; its LABELLED least-stable modes join `requests` (placed by
    _place_labels once every case is drawn)."""
    loc = case.locus
    color = COLORS[case.case]
    ax.scatter(loc.frequency, loc.damping, s=22, color=color, label=f"case {case.case}", zorder=3)
    phases = _locus_phases(case)
    for i in [i for i in np.argsort(loc.damping)[::-1] if i in phases][:LABELLED]:
        requests.append((f"φ {phases[i]:+.0f}°", (loc.frequency[i], loc.damping[i]), color))
    ref = PAPER[case.case]
    if "design_ibpa_deg" not in ref:
        return
    i = loc.least_stable_index
    ax.scatter([loc.frequency[i]], [loc.damping[i]], s=120, facecolors="none", edgecolors=color,
               lw=1.2, zorder=4, label=f"case {case.case} least stable: φ {_design_phase(case):+.0f}°"
                                      f" (paper: φ {ref['design_ibpa_deg']:+.0f}°, {ref['design']})")
    if _tuned(case.case):                                      # a tuned wave: mark it
        j = int(np.argmin(np.abs((loc.ibpa_deg - ref["design_ibpa_deg"] + 180) % 360 - 180)))
        ax.scatter([loc.frequency[j]], [loc.damping[j]], s=120, marker="D", facecolors="none",
                   edgecolors="k", lw=1.0, zorder=4,
                   label=f"paper's critical wave φ {ref['design_ibpa_deg']:+.0f}° (model d "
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


def _bands(ax, cases, k_range=None):
    """The paper's unstable k ranges as bars at the top of the axes, one row per case; a case
    the paper finds stable over the range gets a hatched, unfilled bar over the whole range."""
    for row, case in enumerate(cases):
        top = 1.0 - 0.045 * row
        ranges = PAPER[case.case]["unstable_k"]
        for j, (lo, hi) in enumerate(ranges):
            ax.axvspan(lo, hi, ymin=top - 0.035, ymax=top, color=COLORS[case.case], alpha=0.55,
                       lw=0, label=f"paper: case {case.case} unstable" if j == 0 else None)
        if not ranges:
            lo, hi = k_range if k_range is not None else (case.k[0], case.k[-1])
            ax.axvspan(lo, hi, ymin=top - 0.035, ymax=top, facecolor="none",
                       edgecolor=COLORS[case.case], hatch="///", lw=0.6, alpha=0.7,
                       label=f"paper: case {case.case} stable over the range")


def _damping(ax, case):
    ax.plot(case.k, case.damping, color=COLORS[case.case], lw=1.2,
            label=f"case {case.case}: {CASES[case.case].title}")
    ref = PAPER[case.case]
    if ref.get("design") == "neutral":
        ax.plot([DESIGN_K], [0.0], marker="*", ms=11, color=COLORS[case.case], mec="k", mew=0.5,
                ls="none", label=f"paper: case {case.case} neutral at k = 1")


def _decade_label(v, _pos=None) -> str:
    if v == 0:
        return "0"
    e = int(round(np.log10(abs(v))))
    return f"{'+' if v > 0 else '−'}1e{e}"


def _damping_axes(ax, ylabel=True):
    """Symlog d axis, linear within +-LINTHRESH: 0 and every decade on both sides labelled,
    2..9 x each decade as minor ticks; the unstable side (d > 0) shaded and named."""
    ax.axhline(0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=LINTHRESH, linscale=1.0)
    lo, hi = ax.get_ylim()
    top = max(hi, 2 * LINTHRESH)
    bottom = min(lo, -2 * LINTHRESH)
    ax.set_ylim(bottom, top)
    e0 = int(round(np.log10(LINTHRESH)))
    decades = [10.0 ** e for e in range(e0, 2) if 10.0 ** e <= max(top, -bottom) * 1.0001]
    major = sorted([0.0] + [s * v for v in decades for s in (1, -1) if bottom <= s * v <= top])
    minor = [s * m * v for v in decades for m in range(2, 10) for s in (1, -1)
             if bottom <= s * m * v <= top]
    ax.yaxis.set_major_locator(FixedLocator(major))
    ax.yaxis.set_minor_locator(FixedLocator(minor))
    ax.yaxis.set_major_formatter(FuncFormatter(_decade_label))
    ax.grid(axis="y", which="major", color="0.88", lw=0.6, zorder=0)
    ax.axhspan(0, top, **UNSTABLE_SHADE)
    ax.text(0.01, 0.5 * LINTHRESH, "d > 0: unstable", transform=ax.get_yaxis_transform(),
            color="tab:red", fontsize=8, va="center", ha="left", alpha=0.8)
    ax.set(xlabel="reduced frequency k = ω c / U (paper's k)",
           ylabel=f"least-stable d (symlog, linear within ±{LINTHRESH:g})" if ylabel else "")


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
        lo, hi = a.get_ylim()
        if hi > 0:
            a.axhspan(0, hi, **UNSTABLE_SHADE)
            a.set_ylim(lo, hi)
        a.set(xlabel="frequency ν = ω / ω₀", ylabel=D_AXIS,
              title=f"Root locus at k = {DESIGN_K:g}; labels: phase φ of the least stable")
        _legend_below(a)
        for n in numbers:
            _damping(b, by[n])
        _bands(b, [by[n] for n in numbers])
        _damping_axes(b)
        b.set_title("Least-stable damping against k")
        _legend_below(b)
        fig.suptitle(f"{_case_list(numbers)}, M = {rep.params.mach:g}, 12 blades — "
                     f"{rep.params.label}\nphase: {PHASE}", fontsize=10)
        _place_labels(a, requests)
        paths.append(_save(fig, outdir / f"{name}_{tag}.png"))
    paths.append(summary_figure(rep, outdir, tag))
    return paths


def summary_figure(rep, outdir: Path, tag: str) -> Path:
    """All five cases' least damping vs k side by side, each with the paper's range."""
    fig, axes = plt.subplots(1, 5, figsize=(18, 5.8), sharey=True, layout="constrained")
    for ax, case in zip(axes, sorted(rep.cases, key=lambda c: c.case)):
        _damping(ax, case)
        _bands(ax, [case])
    lo = min(ax.get_ylim()[0] for ax in axes)
    hi = max(ax.get_ylim()[1] for ax in axes)
    for ax, case in zip(axes, sorted(rep.cases, key=lambda c: c.case)):
        ax.set_ylim(lo, hi)
        _damping_axes(ax, ylabel=ax is axes[0])
        ax.set_title(_wrap(f"case {case.case}: {CASES[case.case].title}", 34), fontsize=10)
        ax.set_xlabel("reduced frequency k = ω c / U")
        _legend_below(ax, ncol=1, fontsize=8.5)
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


def _legend_below(ax, ncol=2, fontsize=8):
    ax.legend(fontsize=fontsize, ncol=ncol, loc="upper center", bbox_to_anchor=(0.5, -0.14),
              frameon=False)


def _wrap(text: str, width: int) -> str:
    import textwrap
    text = text.replace(" %", "\u00a0%")         # "8 %" stays on one line
    return "\n".join(textwrap.wrap(text, width)) or text


def _case_list(numbers) -> str:
    return "Case " + str(numbers[0]) if len(numbers) == 1 else \
        "Cases " + ", ".join(str(n) for n in numbers)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------ `detune-sim stability`

METHOD_STYLE = {"exact": dict(color="tab:green", marker="o", label="exact continued root"),
                "pk": dict(color="tab:blue", marker="s", label="p-k"),
                "k_method": dict(color="tab:orange", marker="^",
                                 label="k-method (paper eq. 8)")}


def stability_figures(report, outdir: Path) -> list:
    """`detune-sim stability --out DIR` figures: the root locus of every mode by the three
    methods at each point (a single k; over a range, its least-stable point by p-k and the
    rotor's operating k when the file gives one inside the range), and the least-stable d
    against k of each method over a range; written paths."""
    outdir = Path(outdir)
    written = []
    points = report.points
    if report.sweep is not None and len(points) > 2:
        worst = int(np.argmax([p.damping for p in points]))
        picked = {worst: "least-stable point"}
        k_op = report.rotor.k
        ks = np.array([p.k_ref for p in points])
        if k_op is not None and ks.min() <= k_op <= ks.max():
            picked.setdefault(int(np.argmin(np.abs(ks - k_op))), "operating point")
        for i, why in picked.items():
            written.append(_stability_locus(report.rotor, points[i], outdir, why))
        points = ()
    for p in points:
        written.append(_stability_locus(report.rotor, p, outdir))
    if report.sweep is not None:
        written.append(_stability_sweep(report.rotor, report.sweep, outdir))
    return written


def _room(ax, values):
    """y limits with room above and below the data on a symlog axis (half a decade beyond
    LINTHRESH, a third of it within)."""
    v = np.asarray([x for x in values if np.isfinite(x)])
    pad = lambda x: x * 3.0 if abs(x) > LINTHRESH else x + np.sign(x or 1) * LINTHRESH / 3  # noqa: E731
    ax.set_ylim(min(pad(v.min()), -LINTHRESH) if v.min() < 0 else -LINTHRESH,
                max(pad(v.max()), LINTHRESH) if v.max() > 0 else LINTHRESH)


def _stability_locus(rotor, point, outdir: Path, why: str = "") -> Path:
    fig, ax = plt.subplots(figsize=(7.2, 5.0))
    _room(ax, [getattr(m, f"damping_{k}") for m in point.modes for k in METHOD_STYLE])
    for method, style in METHOD_STYLE.items():
        d = [getattr(m, f"damping_{method}") for m in point.modes]
        nu = [getattr(m, f"frequency_{method}") for m in point.modes]
        ax.plot(nu, d, ls="none", ms=6, mfc="none" if method != "exact" else style["color"],
                **style)
    least = point.least_stable
    ax.annotate(f"least stable: {least.label}", (least.frequency_exact, point.damping),
                xytext=(-10, 8), textcoords="offset points", fontsize=8, ha="right")
    _damping_axes(ax)
    ax.set(xlabel="frequency ν = ω / ω₀ (mode)",
           ylabel=f"d of each mode (symlog, linear within ±{LINTHRESH:g})")
    ax.set_title(_wrap(f"{rotor.name}: every mode at k = {point.k_ref:g}"
                       f"{f' ({why})' if why else ''} by the three methods "
                       f"({'STABLE' if point.stable else 'UNSTABLE'})", 70), fontsize=10)
    _legend_below(ax, ncol=3)
    fig.tight_layout()
    return _save(fig, outdir / f"stability_locus_k{point.k_ref:g}.png")


def _stability_sweep(rotor, sweep, outdir: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7.2, 5.0))
    _room(ax, np.concatenate([sweep.damping_k_method, sweep.damping_pk, sweep.damping_exact]))
    ax.plot(sweep.k, sweep.damping_k_method, color=METHOD_STYLE["k_method"]["color"], lw=1.0,
            label="k-method (paper eq. 8; k of the motion)")
    ax.plot(sweep.k_ref, sweep.damping_pk, **{**METHOD_STYLE["pk"], "label": "p-k (k_ref)"},
            lw=1.0, ms=4)
    conv = sweep.exact_converged
    ax.plot(sweep.k_ref[conv], sweep.damping_exact[conv],
            **{**METHOD_STYLE["exact"], "label": "exact continued root (k_ref)"}, ls="none",
            ms=5)
    for lo, hi in sweep.intervals_pk:
        ax.axvspan(lo, hi, color="tab:red", alpha=0.10, lw=0)
    _damping_axes(ax)
    ax.set(xlabel="reduced frequency k = ω₀ c / U (k_ref; the k-method: the motion's k)")
    ranges = ", ".join(f"{a:.3g}..{b:.3g}" for a, b in sweep.intervals_pk) or "none"
    ax.set_title(_wrap(f"{rotor.name}: least-stable d; flutter (p-k, shaded): {ranges}", 70),
                 fontsize=10)
    _legend_below(ax, ncol=2)
    fig.tight_layout()
    return _save(fig, outdir / "stability_damping_vs_k.png")
