"""Long verification runs (pytest -m slow): the README's convergence figures."""
import numpy as np
import pytest

from detune_sim.aero.cascade import CascadeSolver, Discretisation
from detune_sim.aero.influence import rotor_phases
from detune_sim.geometry import Cascade

pytestmark = pytest.mark.slow
SIGMA = rotor_phases(12, 1)


def test_cell_convergence_study():
    """Second order in the cells up to 400 (README table), against 800 cells."""
    ref = CascadeSolver(Cascade(), 1.0, Discretisation(cells=800, periods=60)).tuned(SIGMA).cm
    err = [np.abs(CascadeSolver(Cascade(), 1.0, Discretisation(cells=n, periods=60)).tuned(SIGMA).cm
                  - ref).max() / np.abs(ref).max() for n in (50, 100, 200, 400)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all(orders > 1.6), orders
    assert err[1] < 3e-4 and err[3] < 2e-5


def test_period_convergence_near_resonance():
    """80 periods are within 1e-4 of 320 at 1e-3 rad from a resonance."""
    from detune_sim.aero.resonance import resonance_phases
    r = resonance_phases(Cascade(), 1.0).minus + np.array([-1e-3, 1e-3])
    a = CascadeSolver(Cascade(), 1.0, Discretisation(cells=50, periods=80)).tuned(r).cm
    b = CascadeSolver(Cascade(), 1.0, Discretisation(cells=50, periods=320)).tuned(r).cm
    assert np.abs(a - b).max() < 1e-4
