"""Isolated flat plate in supersonic flow, pitching about x0: an analytic check, not a solver.

Garrick & Rubinow form of the upper-surface potential (time factor exp(+i omega t), k on the
full chord): phi_u(x) = -(1/beta) int_0^x V(xi) exp(-i w (x - xi)) J0(w (x - xi) / M) d xi,
w = k M^2 / beta^2, with tangency V = -alpha [1 + i k (x - x0)].  Lift and moment reduce to the
Schwarz functions f_n = int_0^1 u^n exp(-i w u) J0(w u / M) du, computed by Gauss-Legendre
quadrature (the integrands are entire, so 64 points give machine precision for w < 40).
"""
import numpy as np

from ..checks import finite
from ..geometry import validate_k
from .special import j0

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(64)


def schwarz_functions(mach: float, k: float, n_max: int = 3) -> np.ndarray:
    """f_0..f_n_max for the given Mach number and reduced frequency."""
    beta2 = mach * mach - 1.0
    w = k * mach * mach / beta2
    u = 0.5 * (_NODES + 1.0)
    kern = np.exp(-1j * w * u) * j0(w * u / mach) * 0.5 * _WEIGHTS
    return np.array([np.sum(u ** n * kern) for n in range(n_max + 1)])


def isolated_coefficients(mach: float, k: float, x0: float):
    """(C_L, C_M) per radian of pitch about x0 for a single flat plate (conventions.py)."""
    mach = finite("mach", mach)
    if mach <= 1.0:
        raise ValueError(f"mach must be > 1, got {mach}")
    k = validate_k(k)
    x0 = finite("x0", x0)
    beta = np.sqrt(mach * mach - 1.0)
    f0, f1, f2, f3 = schwarz_functions(mach, k)
    v0 = -(1.0 - 1j * k * x0)          # V = v0 + v1 x per unit alpha
    v1 = -1j * k
    phi1 = -((v0 + v1) * f0 - v1 * f1) / beta                       # phi_u(1)
    i0 = -(v0 * (f0 - f1) + v1 * (f0 - 2 * f1 + f2) / 2) / beta     # int phi_u dx
    i1 = -(v0 * (f0 - f2) / 2 + v1 * (f0 / 3 - f1 / 2 + f3 / 6)) / beta  # int x phi_u dx
    # dCp = Cp_lower - Cp_upper = 4 (i k + d/dx) phi_u
    cl = 4.0 * (1j * k * i0 + phi1)
    cm = 4.0 * (1j * k * (x0 * i0 - i1) + (x0 - 1.0) * phi1 + i0)
    return complex(cl), complex(cm)
