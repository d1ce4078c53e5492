"""The special functions the cascade kernels need, in numpy alone: J0, J1 and the Riemann zeta.

Why not ``scipy.special``: importing it costs 0.15-0.2 s (it clones the numpy namespace for its
array-API layer, which imports numpy.testing, numpy.f2py and numpy.ma), more than the whole
``detune-sim aero`` solve; these functions are as accurate (tests/test_special.py checks them
against scipy.special and against identities) and as fast on the solver's arguments.

Bessel functions of real argument z (|z| in the kernels' unit, nu r):
  |z| <= _SMALL: the power series J0 = sum (-1)^i (z^2/4)^i / i!^2,
                 J1 = (z/2) sum (-1)^i (z^2/4)^i / (i! (i+1)!), truncated where the next term
                 is below 1e-18 (the largest term, ~50, costs ~1e-14 by cancellation);
  |z| >  _SMALL: Hankel's form J_n = sqrt(2/(pi z)) (P_n cos chi - Q_n sin chi)
                 = sqrt(2/(pi z)) M_n cos(chi + phi_n), chi = z - (2n + 1) pi/4, with the
                 modulus M_n = |P_n + i Q_n| and (z/_SMALL) times the phase phi_n polynomials in
                 t = (_SMALL/z)^2 fitted (least squares on Chebyshev nodes of t in (0, 1]) to
                 P_n + i Q_n = 2/Gamma(n + 1/2) int_0^inf exp(-s^2) s^2n (1 + i s^2/(2z))^(n-1/2) ds
                 (DLMF 10.17 / Watson 7.2), which the trapezoidal rule gives to machine
                 precision (even analytic integrand; nearest singularity at |Im s| >= 2.6).
                 One cosine per function.
Zeta of real x != 1: Euler-Maclaurin with _EM_TERMS explicit terms and _EM_CORRECTIONS
Bernoulli corrections for x >= 0 (cancellation below 12 eps there), the functional equation
below.
"""
from functools import lru_cache
import math

import numpy as np

_SMALL = 7.0           # series below, Hankel's form above
_SERIES_TERMS = 22     # (z^2/4)^22 / 22!^2 < 1e-18 at z = 7
_FIT_DEGREE = 10       # M, z phi in t: 3e-15 against the integral (tests/test_special.py)
_FIT_NODES = 48
_QUAD_STEP, _QUAD_END = 0.125, 9.0     # trapezoidal rule in s; exp(-81) truncation
_EM_TERMS = 12
_EM_CORRECTIONS = 10


def _horner(coef, t):
    """sum coef[i] t^(n-1-i), highest power first, in place on one array."""
    p = np.full(t.shape, coef[0])
    for c in coef[1:]:
        p *= t
        p += c
    return p


@lru_cache(maxsize=None)
def _series_coefficients():
    i = range(_SERIES_TERMS)
    a0 = [(-1) ** n / math.factorial(n) ** 2 for n in i]
    a1 = [(-1) ** n / (2.0 * math.factorial(n) * math.factorial(n + 1)) for n in i]
    return np.array(a0[::-1]), np.array(a1[::-1])


def hankel_pq(z, n: int):
    """P_n(z) + i Q_n(z) for real z > 0 (array), from the integral of the module docstring."""
    s = np.arange(0.0, _QUAD_END, _QUAD_STEP)
    w = np.full(s.size, _QUAD_STEP)
    w[0] *= 0.5
    z = np.atleast_1d(np.asarray(z, dtype=float))
    f = np.exp(-s * s) * s ** (2 * n) * (1.0 + 0.5j * s * s / z[:, None]) ** (n - 0.5)
    return 2.0 / math.gamma(n + 0.5) * (f @ w)


@lru_cache(maxsize=None)
def _hankel_coefficients():
    """((M0, phi0), (M1, phi1)), highest power of t first; phi_n = (_SMALL/z) * poly(t)."""
    t = 0.5 * (1.0 + np.cos(np.pi * (np.arange(_FIT_NODES) + 0.5) / _FIT_NODES))
    z = _SMALL / np.sqrt(t)
    vander = np.vander(t, _FIT_DEGREE + 1)
    out = []
    for n in (0, 1):
        pq = hankel_pq(z, n)
        rhs = np.stack([np.abs(pq), np.angle(pq) * z / _SMALL], axis=1)
        coef = np.linalg.lstsq(vander, rhs, rcond=None)[0]
        out.append((coef[:, 0].copy(), coef[:, 1].copy()))
    return tuple(out)


def _hankel_form(x, r, t, modulus, phase, quarter_periods: int):
    """sqrt(2/(pi x)) M cos(x - q pi/4 + phi) for x > _SMALL (r = _SMALL/x, t = r^2)."""
    arg = _horner(phase, t)
    arg *= r
    arg += x
    arg -= 0.25 * np.pi * quarter_periods
    out = np.cos(arg)
    out *= _horner(modulus, t)
    out *= np.sqrt((2.0 / np.pi) / x)
    return out


def _bessel(z, orders):
    """[J_n(z) for n in orders], orders a tuple of 0 and/or 1."""
    z = np.asarray(z, dtype=float)
    x = np.abs(z).ravel()
    out = {n: np.empty(x.size) for n in orders}
    small = x <= _SMALL
    n_small = int(np.count_nonzero(small))
    if n_small:
        series = _series_coefficients()
        xs = x[small] if n_small < x.size else x
        t = 0.25 * xs * xs
        for n in orders:
            out[n][small] = _horner(series[n], t) * (xs if n else 1.0)
    if n_small < x.size:
        fits = _hankel_coefficients()
        big = ~small
        xb = x[big] if n_small else x
        r = _SMALL / xb
        t = r * r
        for n in orders:
            out[n][big] = _hankel_form(xb, r, t, *fits[n], 2 * n + 1)
    if 1 in orders and np.any(z < 0):
        out[1] *= np.sign(z).ravel()
    return [out[n].reshape(z.shape) for n in orders]


def j0(z):
    """Bessel function J0 of real z (array or scalar), absolute error below 1e-14."""
    return _bessel(z, (0,))[0]


def j1(z):
    """Bessel function J1 of real z, absolute error below 1e-14."""
    return _bessel(z, (1,))[0]


def j0j1(z):
    """(J0(z), J1(z)) of real z, evaluated together (they share the branches and 1/z^2)."""
    return tuple(_bessel(z, (0, 1)))


@lru_cache(maxsize=None)
def _em_weights():
    """B_2k / (2k)! for k = 1.._EM_CORRECTIONS, from b_m = B_m / m!: sum_{j<=m} b_j/(m+1-j)! = 0."""
    b = [1.0]
    for m in range(1, 2 * _EM_CORRECTIONS + 1):
        b.append(-sum(b[j] / math.factorial(m + 1 - j) for j in range(m)))
    return [b[2 * k] for k in range(1, _EM_CORRECTIONS + 1)]


def _zeta_em(x: float) -> float:
    """Euler-Maclaurin for real x != 1, x >= 0: truncation below 1e-20 at N = 12."""
    n = _EM_TERMS
    total = math.fsum(j ** -x for j in range(1, n)) + n ** (1.0 - x) / (x - 1.0) + 0.5 * n ** -x
    rising = x                                     # x (x + 1) ... (x + 2k - 2)
    for k, w in enumerate(_em_weights(), start=1):
        total += w * rising * n ** (-x - 2 * k + 1)
        rising *= (x + 2 * k - 1) * (x + 2 * k)
    return total


def zeta(x):
    """Riemann zeta of real x != 1 (scalar or array): relative error ~1e-15."""
    def one(v: float) -> float:
        if v == 1.0:
            raise ValueError("zeta has a pole at x = 1")
        if v >= 0.0:
            return _zeta_em(v)
        # functional equation: zeta(x) = 2^x pi^(x-1) sin(pi x / 2) Gamma(1 - x) zeta(1 - x)
        return (2.0 ** v * math.pi ** (v - 1.0) * math.sin(0.5 * math.pi * v)
                * math.gamma(1.0 - v) * _zeta_em(1.0 - v))

    arr = np.asarray(x, dtype=float)
    out = np.array([one(float(v)) for v in arr.ravel()]).reshape(arr.shape)
    return out if arr.ndim else float(out)
