"""Reproduction pipeline: edges, resonance-aware grid, verdicts, command line."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from detune_sim import cli
from detune_sim.aero.cascade import CascadeSolver, Discretisation
from detune_sim.aero.influence import rotor_phases
from detune_sim.aero.resonance import resonance_crossings, resonance_phases
from detune_sim.cases import DEFAULTS, build
from detune_sim.reproduce import RotorAero, analyse_case, compare, sweep_grid

DISC = Discretisation(cells=30, periods=30)


def test_case1_edge_matches_the_aerodynamic_sign_rule():
    """Tuned, g = 0: the flutter edge is where max_r Im C_M(sigma_r) = 0, whatever the structure."""
    cascade, structure = build(1, DEFAULTS)
    aero = RotorAero(cascade, 12, DISC)
    grid = np.array([0.85, 0.9, 0.95])
    res = analyse_case(1, structure, aero, grid, 1.0)
    sig = rotor_phases(12, 1)
    im = lambda k: CascadeSolver(cascade, k, DISC).tuned(sig).cm.imag.max()
    edge = brentq(im, 0.85, 0.95, xtol=1e-6)
    assert len(res.unstable_k) == 1
    assert_allclose(res.unstable_k[0], [0.85, edge], atol=2e-4)
    assert res.design.wave in ("forward", "backward", "standing")


def test_grid_contains_resonance_crossings():
    cascade, _ = build(1, DEFAULTS)
    grid = sweep_grid(cascade, (0.5, 1.6), 0.05, 1.0)
    cross = resonance_crossings(cascade, 12, 0.5, 1.6)
    assert len(cross) >= 5
    for k, phase, family in cross:
        assert np.min(np.abs(grid - k)) < 1e-9
        r = resonance_phases(cascade, k)
        hit = r.plus if family == "+" else r.minus
        assert_allclose(np.exp(1j * hit), np.exp(1j * np.radians(phase)), atol=1e-9)


def _fake(case, unstable, damping=-1e-3, worst=1e-2, adj=0.0):
    from detune_sim.reproduce import CaseResult, DesignPoint
    d = DesignPoint(damping, 1.0, adj, adj, 2 * adj, "forward", np.ones(12))
    return CaseResult(case, "", np.array([1.0]), np.array([0.0]), np.array([0.0]), unstable, d,
                      worst, 1.0, None)


def test_verdicts_follow_the_numbers():
    paper_like = [_fake(1, [[1.0, 1.3]], 0.0, 3e-2, 60.0), _fake(2, [[1.06, 1.18]], worst=1e-2),
                  _fake(3, [[1.02, 1.25]], worst=2e-2), _fake(4, [[1.0, 1.2]], 0.0, 2e-2, 142.0),
                  _fake(5, [], -5e-3, -1e-3, -38.0)]
    rows = compare(paper_like)
    assert all(r["verdict"] == "agrees" for r in rows), [r for r in rows if r["verdict"] != "agrees"]
    paper_like[4] = _fake(5, [[0.5, 0.6]], -5e-3, 1e-3, -38.0)
    verdicts = {r["claim"]: r["verdict"] for r in compare(paper_like)}
    assert verdicts["only case 5 is stable over the whole range"] == "differs"
    assert verdicts["case 5: unstable k range"] == "differs"


@pytest.mark.parametrize("argv", [["--dk", "0"], ["--k-range", "1.6:0.5"], ["--k-range", "x"],
                                  ["--mu", "-3"], ["--r-alpha", "0"]])
def test_reproduce_bad_input_exits_2(argv, tmp_path, capsys):
    assert cli.main(["reproduce", "--out", str(tmp_path), "--no-plots"] + argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
