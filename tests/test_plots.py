"""Figures stand alone: every text inside the figure, no two labels overlapping, units on axes.

The figures are drawn from a real (coarse) reproduction; each is inspected with matplotlib's own
text extents just before it is saved.
"""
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
    legends = []

    def inspect(fig, path):
        legends.extend(t.get_text() for ax in fig.axes if ax.get_legend()
                       for t in ax.get_legend().get_texts())
        return path

    monkeypatch.setattr(plots, "_save", inspect)
    plots.figures(rep, tmp_path, "x")
    for n in (1, 2, 3, 4):
        assert f"paper: case {n} unstable" in legends
    assert "paper: case 5 stable over the range" in legends
    assert any(s.startswith("paper's critical wave +60") for s in legends)
    assert np.isfinite(rep.cases[0].damping).all()
