"""The isolated plate's bending-torsion flutter boundary: the library (aero.isolated's Garrick-
Rubinow coefficients into stability.p_k_flutter_boundary on a one-blade BendingTorsionStructure)
against an independent calculation (the Garrick-Rubinow potential integrated here, the k-method's
2 x 2 frequency equation solved by the quadratic formula), and against first-order piston theory
(an exact quadratic eigenvalue problem), which it approaches as 1/M^2."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq
from scipy.special import j0, j1

from detune_sim.aero.isolated import isolated_coefficients
from detune_sim.rotor import BendingTorsionStructure
from detune_sim.stability import p_k_flutter_boundary

X0 = 0.4                       # elastic axis, chords from the leading edge
MU_MACH = 200.0                # mu M held fixed: piston theory's boundary is then one k_ref
NODES, WEIGHTS = np.polynomial.legendre.leggauss(60)


def plate(mach):
    """mu = 200 / M, r_alpha 0.5, x_alpha 0.2, omega_h / omega_alpha 0.5, no damping."""
    return BendingTorsionStructure(MU_MACH / mach, 0.5, 1.0, 0.0, 0.2, 0.5, 0.0)


def library_aero(mach):
    def aero(k):
        cl_h, cm_h = isolated_coefficients(mach, k, X0, "plunge")
        cl_a, cm_a = isolated_coefficients(mach, k, X0, "pitch")
        return np.array([[cl_h, cl_a], [cm_h, cm_a]])
    return aero


def gr_loads(mach, k):
    """[[C_L,h, C_L,a], [C_M,h, C_M,a]] from the upper-surface potential
    phi(x) = -(1/beta) int_0^x V(xi) K(x - xi) d xi, K(u) = exp(-i w u) J0(w u / M),
    w = k M^2 / beta^2, and dCp = 4 (i k phi + phi'), by Gauss-Legendre on [0, 1] and [0, x];
    V = i k per unit h/c (plunge), -(1 + i k (xi - x0)) per rad (pitch, paper eq. 2)."""
    beta = np.sqrt(mach * mach - 1.0)
    w = k * mach * mach / beta ** 2
    x = 0.5 * (NODES + 1.0)
    wx = 0.5 * WEIGHTS
    xi = x[:, None] * x[None, :]                     # nodes on [0, x_i]
    wxi = x[:, None] * wx[None, :]
    u = x[:, None] - xi
    kern = np.exp(-1j * w * u) * j0(w * u / mach)
    dkern = np.exp(-1j * w * u) * (-1j * w * j0(w * u / mach) - (w / mach) * j1(w * u / mach))
    out = np.empty((2, 2), complex)
    for col, v in enumerate((lambda s: 1j * k + 0 * s, lambda s: -(1 + 1j * k * (s - X0)))):
        phi = -(wxi * v(xi) * kern).sum(axis=1) / beta
        dphi = -(v(x) + (wxi * v(xi) * dkern).sum(axis=1)) / beta
        dcp = 4.0 * (1j * k * phi + dphi)
        out[0, col] = (wx * dcp).sum()
        out[1, col] = (wx * dcp * (X0 - x)).sum()
    return out


def piston_matrices(mach):
    """First-order piston theory dCp = -(4/M) V: A(s) = (4/M)(A0 + s A1), s = i k."""
    a0 = np.array([[0.0, 1.0], [0.0, X0 - 0.5]])
    a1 = np.array([[-1.0, 0.5 - X0], [0.5 - X0, -(1 / 3 - X0 + X0 ** 2)]])
    return 4.0 / mach * a0, 4.0 / mach * a1


def independent_gr_boundary(st, mach, k_lo=0.05, k_hi=0.5):
    """k-method neutral point: (M_s + c A(k)) q = gamma K q, gamma by the quadratic formula,
    d = Re(i / sqrt(gamma)); the largest d changes sign at the flutter k (brentq); returns
    (k_ref = k / nu, nu)."""
    m, kd = st.mass_matrix(), st.dof_mass * st.dof_freq ** 2

    def roots(k):
        lhs = m + 8 / (np.pi * k * k) * gr_loads(mach, k)
        gamma = np.roots([kd[0] * kd[1], -(lhs[0, 0] * kd[1] + lhs[1, 1] * kd[0]),
                          np.linalg.det(lhs)])
        return 1j / np.sqrt(gamma)

    ks = np.linspace(k_lo, k_hi, 46)
    d = np.array([roots(k).real.max() for k in ks])
    i = int(np.flatnonzero(np.diff(np.sign(d)))[0])
    k = brentq(lambda x: roots(x).real.max(), ks[i], ks[i + 1], xtol=1e-14, rtol=1e-15)
    nu = roots(k)[np.argmax(roots(k).real)].imag
    return k / nu, nu


def independent_piston_boundary(st, mach):
    """p^2 M_s q = (c (A0 + k_ref p A1) - K) q, c = 8/(pi k_ref^2), linearised (companion),
    flutter where the largest Re p crosses 0 (brentq on k_ref); returns (k_ref, nu)."""
    a0, a1 = piston_matrices(mach)
    m_inv, kd = np.linalg.inv(st.mass_matrix()), np.diag(st.dof_mass * st.dof_freq ** 2)

    def p_of(k_ref):
        c = 8 / (np.pi * k_ref ** 2)
        comp = np.block([[np.zeros((2, 2)), np.eye(2)],
                         [m_inv @ (c * a0 - kd), m_inv @ (c * k_ref * a1)]])
        return np.linalg.eigvals(comp)

    grid = np.linspace(0.05, 0.5, 46)
    d = np.array([p_of(x).real.max() for x in grid])
    i = int(np.flatnonzero(np.diff(np.sign(d)))[-1])
    k_ref = brentq(lambda x: p_of(x).real.max(), grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15)
    p = p_of(k_ref)
    return k_ref, abs(p[np.argmax(p.real)].imag)


def library_boundary(st, aero):
    b = p_k_flutter_boundary(st, aero, 0.1, 0.3, n_grid=11)
    assert len(b.crossings) == 1
    c = b.crossings[0]
    return c.k_ref, c.mode.frequency


def test_independent_coefficients_equal_the_closed_form():
    for mach in (1.15, 2.0, 5.0):
        for k in (0.05, 0.3, 1.0):
            assert_allclose(gr_loads(mach, k), library_aero(mach)(k), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("mach", [1.5, 2.0, 3.0, 5.0, 10.0])
def test_isolated_plate_flutter_boundary_against_an_independent_calculation(mach):
    st = plate(mach)
    k_ref, nu = library_boundary(st, library_aero(mach))
    k_ind, nu_ind = independent_gr_boundary(st, mach)
    assert_allclose([k_ref, nu], [k_ind, nu_ind], rtol=1e-9)
    kp, nup = library_boundary(st, lambda k: sum(piston_matrices(mach)
                                                 * np.array([1.0, 1j * k])[:, None, None]))
    assert_allclose([kp, nup], independent_piston_boundary(st, mach), rtol=1e-9)


def test_flutter_boundary_approaches_piston_theory_as_one_over_mach_squared():
    machs = np.array([3.0, 5.0, 10.0, 20.0, 40.0])
    rel = []
    for mach in machs:
        st = plate(mach)
        k_gr, _ = library_boundary(st, library_aero(mach))
        k_pt, _ = independent_piston_boundary(st, mach)
        rel.append(k_gr / k_pt - 1.0)
    rel = np.array(rel)
    slope = np.diff(np.log(rel)) / np.diff(np.log(machs))
    assert np.all(rel > 0)
    assert_allclose(slope[-2:], -2.0, atol=0.01)
    assert_allclose(rel[-1] * machs[-1] ** 2, rel[-2] * machs[-2] ** 2, rtol=5e-3)
