"""Figures stand alone: every text inside the figure, no two texts overlapping, none too small,
units on axes, one phase convention named on the figure.

The reproduction's figures are drawn from a real (coarse) reproduction, the study figures from
small results of the studies' own types; each is inspected with matplotlib's own text extents
(its renderer) just before it is saved.
"""
from pathlib import Path

import matplotlib.text as mtext
import matplotlib.transforms as mtransforms
import numpy as np
import pytest

from detune_sim import plots
from detune_sim.aero.cascade import Discretisation
from detune_sim.cases import CALIBRATED
from detune_sim.reproduce import design_pressures, reproduce

DISC = Discretisation(cells=20, periods=20)


def _inside(box, fig):
    return box.x0 >= -1 and box.y0 >= -1 and box.x1 <= fig.bbox.width + 1 and \
        box.y1 <= fig.bbox.height + 1


def _texts(fig):
    """Every drawn, non-empty text of the figure with its extent: the tick labels matplotlib
    draws (those within the view), offset texts, titles, axis labels, legend entries,
    annotations, colour-bar labels, the figure title."""
    renderer = fig.canvas.get_renderer()
    ticks, drawn = set(), []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                ticks.update({id(tick.label1), id(tick.label2)})
            drawn += [lab for tick in axis._update_ticks() for lab in (tick.label1, tick.label2)
                      if tick.get_visible() and lab.get_visible()]
    others = [t for t in fig.findobj(mtext.Text) if id(t) not in ticks]
    out = []
    for t in drawn + others:
        if not t.get_visible() or not t.get_text().strip():
            continue
        box = t.get_window_extent(renderer)
        if t.get_clip_on() and t.get_clip_box() is not None:   # only its visible part counts
            box = mtransforms.Bbox.intersection(box, t.get_clip_box())
        if box is not None and box.width > 0 and box.height > 0:
            out.append((t, box))
    return out


def check_text_layout(fig, name):
    """No text outside the figure, no two texts overlapping (a shrink of 1 px each way allows
    touching), none smaller than plots.MIN_FONT points."""
    fig.canvas.draw()
    texts = _texts(fig)
    for t, box in texts:
        assert _inside(box, fig), f"{name}: '{t.get_text()}' outside the figure {box}"
        assert t.get_fontsize() >= plots.MIN_FONT, f"{name}: '{t.get_text()}' {t.get_fontsize()} pt"
    shrunk = [(t, mtransforms.Bbox.from_extents(b.x0 + 1, b.y0 + 1, b.x1 - 1, b.y1 - 1))
              for t, b in texts]
    for i, (t1, b1) in enumerate(shrunk):
        for t2, b2 in shrunk[i + 1:]:
            assert not b1.overlaps(b2), f"{name}: '{t1.get_text()}' and '{t2.get_text()}' overlap"


def _check(fig, path):
    """Everything drawn (each axes with its titles, labels, drawn tick labels, annotations and
    legend; the figure title) lies inside the figure; no two annotation boxes overlap."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        box = ax.get_tightbbox(renderer)
        assert _inside(box, fig), f"{path.name}: '{ax.get_title()}' axes run outside {box}"
    sup = fig._suptitle
    assert sup is not None and _inside(sup.get_window_extent(renderer), fig)
    labels = [(a, a.get_window_extent(renderer)) for ax in fig.axes for a in ax.texts
              if a.__class__.__name__ == "Annotation"]
    for i, (t1, b1) in enumerate(labels):
        for t2, b2 in labels[i + 1:]:
            assert not b1.overlaps(b2), f"{path.name}: labels '{t1.get_text()}' and " \
                                        f"'{t2.get_text()}' overlap"
    for ax in fig.axes:
        assert ax.get_xlabel() and (ax.get_ylabel() or len(ax.get_shared_y_axes().get_siblings(ax)) > 1)
    assert fig.get_suptitle()
    check_text_layout(fig, path.name)


@pytest.fixture(scope="module")
def rep():
    return reproduce(CALIBRATED, k_range=(0.9, 1.3), dk=0.05, disc=DISC, workers=1)


def test_figures_stand_alone(rep, tmp_path, monkeypatch):
    saved = []
    original = plots._save

    def inspect(fig, path):
        _check(fig, path)
        saved.append(path)
        return original(fig, path)

    monkeypatch.setattr(plots, "_save", inspect)
    plots.figures(rep, tmp_path, "calibrated")
    pressures = {c.case: design_pressures(c, rep.params, DISC) for c in rep.cases if c.case <= 3}
    plots.pressure_figure(pressures, tmp_path, "calibrated", rep=rep)
    assert len(saved) == 5 and all(p.exists() and p.stat().st_size > 10_000 for p in saved)


def test_bands_name_each_case(rep, tmp_path, monkeypatch):
    """The paper's ranges: one legend entry per case, bars in separate rows (no overlap)."""
    legends, handles, damping_axes = [], [], []

    def inspect(fig, path):
        fig.canvas.draw()
        for ax in fig.axes:
            if ax.get_legend():
                texts = [t.get_text() for t in ax.get_legend().get_texts()]
                legends.extend(texts)
                handles.extend(zip(ax.get_legend().legend_handles, texts))
            if ax.get_yscale() == "symlog":
                damping_axes.append(ax)
        return path

    monkeypatch.setattr(plots, "_save", inspect)
    plots.figures(rep, tmp_path, "x")
    for n in (1, 2, 3, 4):
        assert f"paper: case {n} unstable" in legends
    assert "paper: case 5 stable over the range" in legends
    for handle, text in handles:                  # every entry has a symbol: the stable range's
        if text == "paper: case 5 stable over the range":     # is a hatched bar
            assert handle.get_hatch() and handle.get_facecolor()[3] == 0
    checked = 0
    for ax in damping_axes:                       # 0 and every decade labelled on both sides
        ticks = {t.get_text() for t in ax.get_yticklabels() if t.get_visible()} - {""}
        if not ax.yaxis.get_tick_params()["labelleft"] or not ticks:
            continue                              # a shared axis: its neighbour labels it
        checked += 1
        lo, hi = ax.get_ylim()
        want = {"0"} | {f"{'+' if s > 0 else '−'}1e{e}" for e in (-3, -2, -1) for s in (1, -1)
                        if lo <= s * 10.0 ** e <= hi}
        assert want <= ticks and len(want) >= 3, (want, ticks)
    assert checked >= 4          # figs 8, 9-10, 11-12 and the summary's first panel
    assert any(s.startswith("paper's critical wave φ +60") for s in legends)
    assert np.isfinite(rep.cases[0].damping).all()


def test_one_phase_convention_per_figure(rep, tmp_path, monkeypatch):
    """fig11_12 (and every root locus): the labels and the legend give one phase, phi, named in
    the figure's title; the least-stable mode's label is the legend's value for that case."""
    import re
    seen = {}

    def inspect(fig, path):
        ann = [a for ax in fig.axes for a in ax.texts if a.__class__.__name__ == "Annotation"]
        legend = [t.get_text() for ax in fig.axes if ax.get_legend()
                  for t in ax.get_legend().get_texts()]
        seen[path.name] = (fig.get_suptitle(), ann, legend)
        return path

    monkeypatch.setattr(plots, "_save", inspect)
    plots.figures(rep, tmp_path, "x")
    by = {c.case: c for c in rep.cases}
    for name, (title, ann, legend) in seen.items():
        if "summary" in name:
            continue
        assert plots.PHASE in title, name
        assert ann and all(a.get_text().startswith("φ ") for a in ann), name
        for text in legend:
            assert not re.search(r"IBPA|pair phase|σ|β", text), (name, text)
            m = re.match(r"case (\d) least stable: φ ([+-]\d+)° \(paper: φ [+-]\d+°", text)
            if not m:
                continue
            case = by[int(m.group(1))]
            i = case.locus.least_stable_index
            xy = (case.locus.frequency[i], case.locus.damping[i])
            labels = [a.get_text() for a in ann if np.allclose(a.xy, xy)]
            assert labels == [f"φ {m.group(2)}°"], (name, text, labels)
    title, ann, legend = seen["fig11_12_combined_detuning_x.png"]
    assert any("case 4 least stable: φ" in t for t in legend)


# ---------------------------------------------------------------- study figures

@pytest.fixture
def checked_saves(monkeypatch):
    """Every figure the studies save goes through check_text_layout first; {name: figure}."""
    import matplotlib.figure
    seen = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        check_text_layout(fig, Path(path).name)
        seen[Path(path).name] = fig
        return original(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return seen


def test_map_colour_bar_labelled_on_both_sides_of_zero(tmp_path, checked_saves):
    """A map mostly unstable with a thin stable corner: the colour bar still has labelled ticks
    below d = 0 (TwoSlopeNorm squeezes that side), 0 itself, and ticks above."""
    from detune_sim.studies.maps import MapResult
    from detune_sim.studies.plots import map_figure
    mach, gap = np.linspace(1.1, 1.3, 5), np.linspace(0.75, 0.85, 4)
    d = 2e-2 * (mach[:, None] - 1.12) / 0.18 + 1e-3 * (gap[None, :] - 0.8) / 0.05
    result = MapResult(1, ("mach", "gap"), (mach, gap), d, np.ones_like(d), np.zeros_like(d),
                       np.full(d.shape + (2,), np.nan), {"mach": 1.15, "gap": 0.7889})
    map_figure(result, tmp_path / "map.png")
    fig = checked_saves["map.png"]
    bar = fig.axes[1]
    values = [float(t.get_text().replace("−", "-")) for t in bar.get_yticklabels() if t.get_text()]
    assert min(values) < 0 and 0 in values and max(values) > 0
    assert sum(v < 0 for v in values) >= 1 and sum(v > 0 for v in values) >= 3
    assert "10" in bar.get_ylabel() and "unstable" in bar.get_ylabel()
    assert not bar.yaxis.get_offset_text().get_text()          # no offset text to misread


def test_best_pattern_figure_every_case_visible(tmp_path, checked_saves):
    """The optimised curve lies under the paper's cases (a case equal to it stays visible);
    the title clear of the axis (no offset text); the unstable side shaded."""
    from detune_sim.studies.optimise import OptimiseResult
    from detune_sim.studies.plots import optimise_figure
    k = np.linspace(0.9, 1.3, 41)
    curve = 3e-3 * np.sin(6 * k)
    cases = {n: (float(c.max()), k, c) for n, c in
             ((n, curve + (0 if n == 5 else 1e-3 * n)) for n in range(1, 6))}
    result = OptimiseResult(4, "alternate", 0.1, 0.0, 0.133, np.array([0.05]),
                            1 + 0.05 * np.array([1, -1] * 6), -1e-3, float(curve.max()), k,
                            curve, cases, [])
    optimise_figure(result, tmp_path / "best.png")
    ax = checked_saves["best.png"].axes[0]
    best = [ln for ln in ax.get_lines() if ln.get_label().startswith("optimised")][0]
    case5 = [ln for ln in ax.get_lines() if ln.get_label().startswith("case 5")][0]
    assert case5.get_zorder() > best.get_zorder() and best.get_alpha() < 1
    assert not ax.yaxis.get_offset_text().get_text() and "× 10" in ax.get_ylabel()
    assert any(getattr(p, "get_facecolor", None) and p.get_facecolor()[0] > 0.5
               for p in ax.patches)                             # the shaded d > 0 side


def test_mistuning_figure_layout(tmp_path, checked_saves):
    from types import SimpleNamespace as NS
    from detune_sim.studies.plots import mistuning_figure
    quantiles = lambda m: tuple(NS(q=q, value=m + (q - 50) * 1e-5, ci=(m - 1e-4, m + 1e-4))
                                for q in (5.0, 50.0, 95.0))
    summary = [NS(sigma=s, n=200, p_flutter=p, p_flutter_ci=(max(0, p - .1), min(1, p + .1)),
                  quantiles=quantiles(-1e-3 + 2e-2 * s))
               for s, p in ((0.005, 0.1), (0.01, 0.3), (0.02, 0.6), (0.04, 0.9))]
    result = NS(case=4, label="case 4", summary=summary, case_damping=-1.5e-3, tuned_damping=2e-3,
                k=np.array([0.9, 1.3]))
    mistuning_figure(result, tmp_path / "mistuning.png")
    assert "mistuning.png" in checked_saves
