"""detune_sim.aero.special (numpy J0, J1, zeta) against scipy.special (Cephes, an independent
implementation), Bessel's integral, the Wronskian, published values and the solver itself.

Tolerances: the power series loses ~ (largest term 51 at z = 7) x eps = 1e-14 to cancellation
(measured max 8.5e-15 over 8e5 points); Hankel's form is limited by cos of arguments up to
~300 (measured 2.4e-15), so 2e-14 absolute holds with margin and fails for any wrong branch,
coefficient or phase (their errors are >= 1e-12, see the fit-degree test)."""
from fractions import Fraction
from math import comb

import numpy as np
import pytest
import scipy.special as sc
from numpy.testing import assert_allclose

from detune_sim.aero import kernels, special

BESSEL_ATOL = 2e-14


def _grid():
    rng = np.random.default_rng(7)
    return np.concatenate([np.linspace(0.0, 400.0, 400_001), rng.uniform(0.0, 30.0, 100_000),
                           np.nextafter(special._SMALL, [0.0, 99.0]), [1e-300, 1e-8]])


def test_bessel_against_scipy():
    z = _grid()
    j0, j1 = special.j0j1(z)
    assert_allclose(j0, sc.j0(z), rtol=0, atol=BESSEL_ATOL)
    assert_allclose(j1, sc.j1(z), rtol=0, atol=BESSEL_ATOL)
    assert_allclose(special.j0(z), j0, rtol=0, atol=0)
    assert_allclose(special.j1(z), j1, rtol=0, atol=0)
    # far out both are limited by cos of a large argument: z eps relative in the phase
    z = np.array([1e4, 3.3e5, 1e6])
    amp = np.sqrt(2 / (np.pi * z))
    assert np.all(np.abs(special.j0(z) - sc.j0(z)) < 4 * np.finfo(float).eps * z * amp)
    assert np.all(np.abs(special.j1(z) - sc.j1(z)) < 4 * np.finfo(float).eps * z * amp)


def test_bessel_parity_shape_and_values_at_zero():
    z = np.linspace(-50.0, 50.0, 1001).reshape(7, 11, 13)
    j0, j1 = special.j0j1(z)
    assert j0.shape == j1.shape == z.shape
    assert_allclose(j0, special.j0(-z), rtol=0, atol=0)
    assert_allclose(j1, -special.j1(-z), rtol=0, atol=0)
    assert special.j0(0.0) == 1.0 and special.j1(0.0) == 0.0
    assert np.ndim(special.j0(2.0)) == 0


def test_bessel_integral():
    """J_n(z) = (1/pi) int_0^pi cos(n t - z sin t) dt: the trapezoidal rule over the full
    period of this integrand is exact to rounding once the points exceed |z| + n + 40."""
    z = np.array([0.3, 2.0, 6.9, 7.1, 12.5, 33.0, 80.0, 250.0])
    for n, f in ((0, special.j0), (1, special.j1)):
        assert_allclose(f(z), _bessel_integral(n, z), rtol=0, atol=BESSEL_ATOL)


def _bessel_integral(n, z, m=512):
    """(1/(2 pi)) sum over the full period [0, 2 pi): exact for trigonometric polynomials."""
    t = 2.0 * np.pi * np.arange(m) / m
    return np.cos(n * t[None, :] - z[:, None] * np.sin(t[None, :])).mean(axis=1)


def test_zeros_of_j0_and_j1():
    """First zeros (Abramowitz & Stegun table 9.5)."""
    j0_zeros = [2.404825557695773, 5.520078110286311, 8.653727912911012, 11.79153443901428]
    j1_zeros = [3.831705970207512, 7.015586669815619, 10.17346813506272]
    assert_allclose(special.j0(np.array(j0_zeros)), 0.0, atol=BESSEL_ATOL)
    assert_allclose(special.j1(np.array(j1_zeros)), 0.0, atol=BESSEL_ATOL)


def test_hankel_integral_wronskian_and_large_z_limit():
    """P_n + i Q_n from the integral: J_1 Y_0 - J_0 Y_1 = 2 / (pi z) (Wronskian), and Hankel's
    asymptotic series P_0 = 1 - 9/(128 z^2), Q_0 = -1/(8 z) + 75/(1024 z^3),
    P_1 = 1 + 15/(128 z^2), Q_1 = 3/(8 z) - 105/(1024 z^3) at z = 1000, where the first terms
    left out are 0.11 z^-4 = 1.1e-13 (P) and O(z^-5) (Q)."""
    z = np.array([7.0, 9.5, 20.0, 150.0])
    amp = np.sqrt(2.0 / (np.pi * z))

    def jy(n):
        c = special.hankel_pq(z, n)
        chi = z - (2 * n + 1) * np.pi / 4
        return (amp * (c.real * np.cos(chi) - c.imag * np.sin(chi)),
                amp * (c.real * np.sin(chi) + c.imag * np.cos(chi)))

    (j0, y0), (j1, y1) = jy(0), jy(1)
    assert_allclose(j1 * y0 - j0 * y1, 2.0 / (np.pi * z), rtol=1e-14)
    big = 1000.0
    c0, c1 = special.hankel_pq(np.array([big]), 0)[0], special.hankel_pq(np.array([big]), 1)[0]
    assert_allclose([c0.real, c0.imag, c1.real, c1.imag],
                    [1 - 9 / (128 * big ** 2), -1 / (8 * big) + 75 / (1024 * big ** 3),
                     1 + 15 / (128 * big ** 2), 3 / (8 * big) - 105 / (1024 * big ** 3)],
                    rtol=0, atol=3e-13)


def test_fit_degree_converges():
    """Convergence of Hankel's form in the fit degree (the study behind _FIT_DEGREE): the error
    against scipy falls with the degree and reaches rounding at the chosen one."""
    z = np.linspace(special._SMALL, 60.0, 2001)[1:]
    ref = sc.j0(z)
    errors = []
    degrees = (special._FIT_DEGREE - 6, special._FIT_DEGREE - 4, special._FIT_DEGREE - 2,
               special._FIT_DEGREE)
    old = special._FIT_DEGREE
    try:
        for degree in degrees:
            special._FIT_DEGREE = degree
            special._hankel_coefficients.cache_clear()
            errors.append(np.abs(special.j0(z) - ref).max())
    finally:
        special._FIT_DEGREE = old
        special._hankel_coefficients.cache_clear()
    assert all(a > 4 * b for a, b in zip(errors[:-2], errors[1:-1])), errors
    assert errors[-1] < errors[-2] and errors[-1] < 2e-15, errors
    assert errors[0] > 1e-12, errors


def test_euler_maclaurin_weights_are_exact_bernoulli_numbers():
    """B_2k / (2k)! against the Bernoulli numbers from the exact recurrence in fractions."""
    b = [Fraction(1)]
    for m in range(1, 2 * special._EM_CORRECTIONS + 1):
        b.append(-sum(comb(m + 1, j) * b[j] for j in range(m)) / (m + 1))
    from math import factorial
    exact = [float(b[2 * k] / factorial(2 * k)) for k in range(1, special._EM_CORRECTIONS + 1)]
    assert_allclose(special._em_weights(), exact, rtol=1e-13)


def test_zeta_published_values_and_the_tail_arguments():
    assert_allclose(special.zeta(2.0), np.pi ** 2 / 6, rtol=1e-15)
    assert_allclose(special.zeta(4.0), np.pi ** 4 / 90, rtol=1e-15)
    assert_allclose(special.zeta(0.0), -0.5, rtol=1e-15)
    assert_allclose(special.zeta(-1.0), -1.0 / 12, rtol=1e-14)
    assert_allclose(special.zeta(-3.0), 1.0 / 120, rtol=1e-14)
    assert_allclose(special.zeta(0.5), -1.4603545088095868, rtol=1e-15)
    assert_allclose(special.zeta(1.5), 2.612375348685488, rtol=1e-15)
    # every argument the far-field tail uses: s - n, s in (1/2, 3/2, 5/2), n < 60
    x = np.concatenate([s - np.arange(60) for s in (0.5, 1.5, 2.5)])
    assert_allclose(special.zeta(x), sc.zeta(x), rtol=5e-14)
    # elsewhere, away from the trivial zeros (near -2n the relative error is |sin(pi x/2)|
    # conditioned in both): x = n/2 + 1/4, where |sin(pi x/2)| >= sin(pi/8)
    x = np.arange(-60, 81) / 2 + 0.25
    assert_allclose(special.zeta(x), sc.zeta(x), rtol=5e-14)
    with pytest.raises(ValueError, match="pole"):
        special.zeta(1.0)


def test_solver_with_scipy_special_gives_the_same_coefficients(monkeypatch):
    """The cascade solve with scipy's J0 and J1 instead: the same C_M to rounding."""
    from detune_sim.aero.cascade import CascadeSolver, Discretisation
    from detune_sim.geometry import Cascade

    phases = np.radians(np.arange(0, 360, 30))
    ours = CascadeSolver(Cascade(), 1.0, Discretisation.preset("fast")).tuned(phases).cm
    monkeypatch.setattr(kernels, "j0", sc.j0)
    monkeypatch.setattr(kernels, "j1", sc.j1)
    monkeypatch.setattr(kernels, "j0j1", lambda z: (sc.j0(z), sc.j1(z)))
    theirs = CascadeSolver(Cascade(), 1.0, Discretisation.preset("fast")).tuned(phases).cm
    assert_allclose(ours, theirs, rtol=0, atol=1e-11 * np.abs(theirs).max())
    assert not np.array_equal(ours, theirs)          # the functions really were swapped


def test_aero_command_imports_no_scipy():
    """`detune-sim aero` (start-up plus one solve) runs without importing scipy (0.15-0.2 s)."""
    import subprocess
    import sys
    code = ("import sys; from detune_sim.cli import main; import contextlib, io\n"
            "with contextlib.redirect_stdout(io.StringIO()): main(['aero', '--k', '1.0', '--json'])\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
