"""Isolated flat plate in supersonic flow, pitching or plunging: an analytic check, not a solver.

Garrick & Rubinow form of the upper-surface potential (time factor exp(+i omega t), k on the
full chord): phi_u(x) = -(1/beta) int_0^x V(xi) exp(-i w (x - xi)) J0(w (x - xi) / M) d xi,
w = k M^2 / beta^2, for a normal velocity V = v0 + v1 x (conventions.normal_velocity: pitch
about x0 ``-[1 + i k (x - x0)]`` per rad, plunge ``i k`` per unit h/c).  Lift and moment reduce
to the Schwarz functions f_n = int_0^1 u^n exp(-i w u) J0(w u / M) du, computed by
Gauss-Legendre quadrature (the integrands are entire, so 64 points give machine precision for
w <= 40; above, ceil(w / 40) panels of 64 points).  With g(u) = exp(-i w u) J0(w u / M):
    phi_u(1)          = -[(v0 + v1) f0 - v1 f1] / beta,
    int_0^1 phi_u     = -[v0 (f0 - f1) + v1 (f0 - 2 f1 + f2) / 2] / beta,
    int_0^1 x phi_u   = -[v0 (f0 - f2) / 2 + v1 (f0 / 3 - f1 / 2 + f3 / 6)] / beta,
and dCp = Cp_lower - Cp_upper = 4 (i k + d/dx) phi_u.  Low-frequency limits (f_n -> 1/(n+1)):
pitch C_L -> 4/beta per rad (Ackeret), plunge C_L,h -> -4 i k / beta per unit h/c (the plunge
velocity i k h is an angle of attack -i k h).
"""
import numpy as np

from ..checks import finite
from ..conventions import PITCH, normal_velocity
from ..geometry import validate_k
from .special import j0

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(64)
_PANEL_W = 40.0      # largest w per 64-point panel


def schwarz_functions(mach: float, k: float, n_max: int = 3) -> np.ndarray:
    """f_0..f_n_max for the given Mach number and reduced frequency."""
    beta2 = mach * mach - 1.0
    w = k * mach * mach / beta2
    panels = max(1, int(np.ceil(w / _PANEL_W)))
    u, weights = 0.5 * (_NODES + 1.0), _WEIGHTS
    if panels > 1:
        u = (np.arange(panels)[:, None] / panels + u / panels).ravel()
        weights = np.tile(_WEIGHTS / panels, panels)
    kern = np.exp(-1j * w * u) * j0(w * u / mach) * 0.5 * weights
    return np.array([np.sum(u ** n * kern) for n in range(n_max + 1)])


def isolated_coefficients(mach: float, k: float, x0: float, motion: str = PITCH):
    """(C_L, C_M about x0) of a single flat plate, per rad of pitch about x0 or per unit h/c of
    plunge (motion 'pitch' or 'plunge'; conventions.py)."""
    mach = finite("mach", mach)
    if mach <= 1.0:
        raise ValueError(f"mach must be > 1, got {mach}")
    k = validate_k(k)
    x0 = finite("x0", x0)
    beta = np.sqrt(mach * mach - 1.0)
    f0, f1, f2, f3 = schwarz_functions(mach, k)
    # V = v0 + v1 x per unit motion; V is linear in x and its slope does not depend on x0
    v0 = complex(normal_velocity(motion, k, x0, 0.0))
    v1 = complex(normal_velocity(motion, k, 0.0, 1.0) - normal_velocity(motion, k, 0.0, 0.0))
    phi1 = -((v0 + v1) * f0 - v1 * f1) / beta                       # phi_u(1)
    i0 = -(v0 * (f0 - f1) + v1 * (f0 - 2 * f1 + f2) / 2) / beta     # int phi_u dx
    i1 = -(v0 * (f0 - f2) / 2 + v1 * (f0 / 3 - f1 / 2 + f3 / 6)) / beta  # int x phi_u dx
    # dCp = Cp_lower - Cp_upper = 4 (i k + d/dx) phi_u
    cl = 4.0 * (1j * k * i0 + phi1)
    cm = 4.0 * (1j * k * (x0 * i0 - i1) + (x0 - 1.0) * phi1 + i0)
    return complex(cl), complex(cm)
