"""Rational-function approximation (Roger form) of the aerodynamic moment matrix.

In nondimensional time tau = U t / c the Laplace variable is s = i k for harmonic motion
(k = omega c / U, time factor exp(+i omega t)), and the moment coefficients (C_M on
1/2 rho U^2 c^2, positive leading edge up, per rad) are approximated by

    A(s) ~ A0 + A1 s + A2 s^2 + sum_l A_{l+3} s / (s + b_l),      b_l > 0 (lag roots, 1/tau),

with real N x N coefficient matrices, so that A(-ik) = conj A(ik) (a real time-domain system).
The coefficients are a weighted linear least-squares fit to samples of A(k) on [k_lo, k_hi]; the
lag roots are given or found by variable projection (nonlinear least squares on log b_l).
"""
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import least_squares

N_POLY = 3   # A0, A1, A2


@dataclass(frozen=True)
class RationalFit:
    """Roger-form fit of A(s).  coeffs: (3 + n_lags, N, N) real [A0, A1, A2, A_lag...].

    max_rel_error / rms_rel_error: ||A_fit(ik) - A(k)||_F / ||A(k)||_F over the fit samples and
    the held-out midpoints between them (the whole band).
    """

    lag_roots: np.ndarray
    coeffs: np.ndarray
    band: tuple
    max_rel_error: float
    rms_rel_error: float

    @property
    def n_blades(self) -> int:
        return self.coeffs.shape[1]

    @property
    def n_lags(self) -> int:
        return self.lag_roots.size

    def __call__(self, s) -> np.ndarray:
        """A(s) for Laplace variable(s) s in 1/tau (s = i k on the imaginary axis): (..., N, N)."""
        return np.tensordot(_basis(np.asarray(s, dtype=complex), self.lag_roots), self.coeffs, 1)


def _basis(s: np.ndarray, roots: np.ndarray) -> np.ndarray:
    """Roger basis functions (..., 3 + n_lags): 1, s, s^2, s/(s + b_l)."""
    s = s[..., None]
    return np.concatenate([s ** np.arange(N_POLY), s / (s + roots)], axis=-1)


def _design(k: np.ndarray, roots: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Real design matrix (2 n_k, n_terms): weighted real and imaginary parts of the basis."""
    phi = _basis(1j * k, roots) * weight[:, None]
    return np.concatenate([phi.real, phi.imag])


def fit_rational(aero: Callable, band, n_lags: int = 4, lag_roots=None, n_k: int = 41,
                 optimize: bool = True) -> RationalFit:
    """Fit ``aero(k) -> (N, N)`` complex on ``band = (k_lo, k_hi)`` (n_k equispaced samples).

    lag_roots: initial (optimize=True) or fixed (optimize=False) roots b_l > 0; default
    geometrically spaced on [max(k_lo, k_hi/10), k_hi].  The error is also measured on the
    n_k - 1 midpoints, which the fit does not see.
    """
    k_lo, k_hi = _check_band(band)
    if int(n_k) != n_k or n_k < 4:
        raise ValueError(f"n_k must be an integer >= 4, got {n_k}")
    k_all = np.linspace(k_lo, k_hi, 2 * int(n_k) - 1)
    a_all = np.array([np.asarray(aero(k), dtype=complex) for k in k_all])
    if a_all.ndim != 3 or a_all.shape[1] != a_all.shape[2]:
        raise ValueError(f"aero(k) must return a square (N, N) matrix, got shape {a_all.shape[1:]}")
    if not np.all(np.isfinite(a_all)):
        raise ValueError("aero(k) returned non-finite values on the band")
    return fit_rational_samples(k_all[::2], a_all[::2], n_lags, lag_roots, optimize,
                                k_check=k_all[1::2], a_check=a_all[1::2])


def fit_rational_samples(k, a, n_lags: int = 4, lag_roots=None, optimize: bool = True,
                         k_check=None, a_check=None) -> RationalFit:
    """Fit precomputed samples ``a[i] = A(k[i])`` (n_k, N, N); optional held-out check samples."""
    k = np.asarray(k, dtype=float)
    a = np.asarray(a, dtype=complex)
    if int(n_lags) != n_lags or n_lags < 0:
        raise ValueError(f"n_lags must be an integer >= 0, got {n_lags}")
    n_terms = N_POLY + int(n_lags)
    if 2 * k.size < n_terms:
        raise ValueError(f"{k.size} samples cannot fit {n_terms} real coefficient matrices")
    if lag_roots is None:
        lag_roots = np.geomspace(max(k.min(), k.max() / 10.0), k.max(), int(n_lags))
    roots = np.asarray(lag_roots, dtype=float).ravel()
    if roots.size != n_lags or np.any(~np.isfinite(roots)) or np.any(roots <= 0):
        raise ValueError(f"lag_roots must be {n_lags} finite values > 0, got {roots}")

    weight = 1.0 / np.maximum(np.linalg.norm(a, axis=(1, 2)), np.finfo(float).tiny)
    n = a.shape[1]
    rhs = np.concatenate([(a.real * weight[:, None, None]).reshape(k.size, -1),
                          (a.imag * weight[:, None, None]).reshape(k.size, -1)])

    def solve(log_roots):
        d = _design(k, np.exp(log_roots), weight)
        c, *_ = np.linalg.lstsq(d, rhs, rcond=None)
        return c, d

    if optimize and roots.size:
        def residual(log_roots):
            c, d = solve(log_roots)
            return (d @ c - rhs).ravel()
        lo, hi = np.log(1e-3 * k.max()), np.log(1e2 * k.max())
        roots = np.exp(least_squares(residual, np.clip(np.log(roots), lo, hi), bounds=(lo, hi),
                                     x_scale=1.0, xtol=1e-12, ftol=1e-14).x)
        order = np.argsort(roots)
        roots = roots[order]
    c, _ = solve(np.log(roots))
    fit = RationalFit(roots, c.reshape(n_terms, n, n), (float(k.min()), float(k.max())), 0.0, 0.0)
    k_err = k if k_check is None else np.concatenate([k, np.asarray(k_check, dtype=float)])
    a_err = a if a_check is None else np.concatenate([a, np.asarray(a_check, dtype=complex)])
    rel = (np.linalg.norm(fit(1j * k_err) - a_err, axis=(1, 2))
           / np.linalg.norm(a_err, axis=(1, 2)))
    return RationalFit(roots, fit.coeffs, fit.band, float(rel.max()),
                       float(np.sqrt(np.mean(rel ** 2))))


def _check_band(band):
    try:
        k_lo, k_hi = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(f"band must be a pair (k_lo, k_hi), got {band!r}") from None
    if not (np.isfinite(k_lo) and np.isfinite(k_hi) and 0.0 <= k_lo < k_hi):
        raise ValueError(f"band must satisfy 0 <= k_lo < k_hi (finite), got {band!r}")
    return k_lo, k_hi
