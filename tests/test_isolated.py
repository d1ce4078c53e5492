"""Single flat plate: the analytic function's own checks."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad
from scipy.special import j0

from detune_sim.aero.isolated import isolated_coefficients, schwarz_functions


@pytest.mark.parametrize("mach", [1.1, 1.15, 1.5, 2.5])
def test_steady_ackeret(mach):
    beta = np.sqrt(mach ** 2 - 1)
    for x0 in (0.0, 0.5, 0.3):
        cl, cm = isolated_coefficients(mach, 0.0, x0)
        assert_allclose(cl, 4 / beta, rtol=1e-13)
        # centre of pressure at mid-chord
        assert_allclose(cm, 4 / beta * (x0 - 0.5), atol=1e-13)


def test_schwarz_functions_against_quadrature():
    for mach, k in ((1.15, 1.0), (1.5, 3.0), (2.0, 0.2)):
        w = k * mach ** 2 / (mach ** 2 - 1)
        f = schwarz_functions(mach, k)
        for n in range(4):
            g = lambda u, part: part(u ** n * np.exp(-1j * w * u) * j0(w * u / mach))
            ref = quad(g, 0, 1, args=(np.real,))[0] + 1j * quad(g, 0, 1, args=(np.imag,))[0]
            assert_allclose(f[n], ref, rtol=1e-12, atol=1e-14)


def test_pitch_damping_changes_sign_at_sqrt2():
    """First order in k, mid-chord pitch: Im C_M / k changes sign at M = sqrt(2)."""
    k = 1e-4
    damping = lambda m: isolated_coefficients(m, k, 0.5)[1].imag / k
    assert damping(1.3) > 0.1 and damping(1.6) < -0.05
    assert abs(damping(np.sqrt(2.0))) < 1e-5
    assert damping(np.sqrt(2.0) - 0.01) > 0 > damping(np.sqrt(2.0) + 0.01)


def test_moment_transfer_between_axes():
    """C_M about x0 = C_M about 0 + x0 C_L for the same motion: checks the x0 bookkeeping
    (the motion itself changes with x0, so compare at fixed motion via linearity)."""
    mach, k = 1.3, 0.7
    # motion about x0 = pitch about 0 plus plunge; use k = 0 where the plunge term vanishes
    cl0, cm0 = isolated_coefficients(mach, 0.0, 0.0)
    cl1, cm1 = isolated_coefficients(mach, 0.0, 0.25)
    assert_allclose(cm1, cm0 + 0.25 * cl0, rtol=1e-13)
    assert_allclose(cl1, cl0, rtol=1e-13)
    assert np.isfinite(isolated_coefficients(mach, k, 0.25)[1])


@pytest.mark.parametrize("bad", [dict(mach=1.0), dict(mach=float("nan")), dict(k=-1.0), dict(x0=np.inf)])
def test_bad_input(bad):
    args = dict(mach=1.2, k=0.5, x0=0.5) | bad
    with pytest.raises(ValueError):
        isolated_coefficients(**args)


@pytest.mark.parametrize("mach,k", [(1.15, 30.0), (1.5, 60.0)])
def test_schwarz_functions_at_high_frequency(mach, k):
    """Above w = 40 the quadrature uses panels of 64 points (a single 64-point rule loses the
    oscillation exp(-i w u)): against scipy's quad at w = 123 and 108."""
    w = k * mach ** 2 / (mach ** 2 - 1)
    f = schwarz_functions(mach, k)
    for n in range(4):
        g = lambda u, part: part(u ** n * np.exp(-1j * w * u) * j0(w * u / mach))
        ref = (quad(g, 0, 1, args=(np.real,), limit=500)[0]
               + 1j * quad(g, 0, 1, args=(np.imag,), limit=500)[0])
        assert_allclose(f[n], ref, rtol=1e-11, atol=1e-13)
