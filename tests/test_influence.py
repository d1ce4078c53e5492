"""Influence coefficients: FFT of the periodic solver against the direct finite stack."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.aero.cascade import CascadeSolver, Discretisation
from detune_sim.aero.influence import (influence_coefficients, rotor_matrix_from_phases,
                                       rotor_moment_matrix, rotor_phases)
from detune_sim.geometry import Cascade

DISC = Discretisation(cells=40, periods=40)


@pytest.fixture(scope="module")
def solver():
    return CascadeSolver(Cascade(), 1.0, DISC)


def test_fft_coefficients_match_single_blade_motion(solver):
    """I_n from 128 phases of the periodic solver = moment on blade 0 with blade n alone moving,
    solved as a non-periodic stack (measured agreement 1e-4; aliasing ~ n_phase^-3/2)."""
    ic = influence_coefficients(solver, 128)
    table = dict(zip(ic.offsets.tolist(), ic.cm))
    for n in (1, 0, -1, -2, -6):
        direct = solver.finite_stack(n, above=10)[0]
        assert_allclose(table[n], direct, atol=1e-3)
    assert abs(table[2]) < 1e-3 and abs(table[3]) < 1e-3   # blades 2, 3 do not reach blade 0


def test_reconstruction_between_samples(solver):
    ic = influence_coefficients(solver, 128)
    phi = np.array([0.37, 2.2])
    assert_allclose(ic.reconstruct(phi), solver.tuned(phi).cm, atol=5e-3)


def test_rotor_matrix_is_circulant_with_the_phase_values(solver):
    n = 12
    sig = rotor_phases(n, 1)
    cm = solver.tuned(sig).cm
    a = rotor_matrix_from_phases(cm, n, 1)
    for s, c in zip(sig, cm):
        v = np.exp(1j * np.arange(n) * s)
        assert_allclose(a @ v, c * v, atol=1e-12)
    assert_allclose(a[3, 4], a[0, 1])


def test_block_circulant_rotor_matrix():
    cascade = Cascade(spacing_detuning=0.133)
    n = 8
    a = rotor_moment_matrix(cascade, 1.0, n, Discretisation(cells=30, periods=30))
    beta = rotor_phases(n, 2)
    s = CascadeSolver(cascade, 1.0, Discretisation(cells=30, periods=30))
    pm = s.pair(beta).cm_matrix               # rows/cols (odd, even)
    for b, m in zip(beta, pm):
        for col, amp in ((0, np.array([1.0, 0.0])), (1, np.array([0.0, 1.0]))):
            # set `col` moves: odd blades 2p+1 (index 0) or even blades 2p (index 1)
            alpha = np.zeros(n, complex)
            sel = np.arange(n) % 2 == (1 if col == 0 else 0)
            alpha[sel] = np.exp(1j * b * (np.arange(n)[sel] // 2))
            moment = a @ alpha
            assert_allclose(moment[1], m[0, col], atol=1e-10)   # odd reference blade 1
            assert_allclose(moment[0], m[1, col], atol=1e-10)   # even reference blade 0
    with pytest.raises(ValueError, match="even"):
        rotor_moment_matrix(cascade, 1.0, 7)
