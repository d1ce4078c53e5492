"""Influence coefficients (paper eq. 4) and the rotor's aerodynamic matrix.

Infinite cascade: I_n = moment on the reference blade due to unit motion of blade n alone,
C_M(sigma) = sum_n I_n exp(i n sigma), so I_n = (1/2 pi) int C_M(sigma) exp(-i n sigma) d sigma,
computed by an n_phase-point FFT (aliasing error falls as n_phase^(-3/2) with the cusps;
CascadeSolver.finite_stack gives I_n directly as an independent check).  For alternate spacing
the coefficients are 2x2 matrices B_m per pair offset m (rows: odd, even reference blade;
columns: odd, even set).  An N-blade rotor has exactly N (or N/2) phases, and its coefficients are
the aliased sums, exact from the N phase solutions; its matrix is circulant (block-circulant).
Plunge has the same structure (motion='plunge', per unit h/c); rotor_motion_matrix gives the
two-degree-of-freedom matrix of both motions from one solve per phase.
"""
from dataclasses import dataclass

import numpy as np

from ..conventions import MOTIONS, PITCH
from ..geometry import Cascade
from .cascade import EVEN, ODD, CascadeSolver, Discretisation


@dataclass
class InfluenceCoefficients:
    """offsets m (blade index for P = 1, pair index for P = 2) and coefficients cm[m] (and cl[m]):
    complex scalars (P = 1) or 2x2 matrices (P = 2), C_M on 1/2 rho U^2 c^2 about x0, C_L on
    1/2 rho U^2 c, per rad of pitch or per unit h/c of plunge (motion)."""

    offsets: np.ndarray
    cm: np.ndarray
    cl: np.ndarray | None = None
    motion: str = PITCH

    def reconstruct(self, phi) -> np.ndarray:
        """C_M(sigma) (P = 1) or the 2x2 matrix per pair phase (P = 2): sum_m cm[m] exp(i m phi)."""
        e = np.exp(1j * np.outer(np.atleast_1d(phi), self.offsets))
        return np.tensordot(e, self.cm, axes=(1, 0))


def rotor_phases(n_blades: int, period: int) -> np.ndarray:
    """The rotor's allowed phases (rad): sigma_r = 2 pi r / N, or beta_r = 2 pi r / (N/2)."""
    if period == 2 and n_blades % 2:
        raise ValueError(f"n_blades must be even for alternate spacing, got {n_blades}")
    m = n_blades // period
    return 2.0 * np.pi * np.arange(m) / m


def _phase_response(solver: CascadeSolver, phi, motion=PITCH):
    if solver.types == 1:
        return solver.tuned(phi, motion=motion).cm
    return solver.pair(phi, motion=motion).cm_matrix


def _phase_loads(solver: CascadeSolver, phi, motion):
    """(C_M, C_L) per phase of one motion."""
    if solver.types == 1:
        r = solver.tuned(phi, motion=motion)
        return r.cm, r.cl
    r = solver.pair(phi, motion=motion)
    return r.cm_matrix, r.cl_matrix


def influence_coefficients(solver: CascadeSolver, n_phase: int,
                           motion: str = PITCH) -> InfluenceCoefficients:
    """Coefficients from n_phase equally spaced phases (exact for an n_phase-period rotor), of
    pitch (per rad) or plunge (per unit h/c)."""
    phi = 2.0 * np.pi * np.arange(n_phase) / n_phase
    resp, lift = _phase_loads(solver, phi, motion)
    coef = np.fft.fft(resp, axis=0) / n_phase          # sum_r resp_r exp(-i m phi_r) / n
    coef_l = np.fft.fft(lift, axis=0) / n_phase
    m = np.fft.fftfreq(n_phase, 1.0 / n_phase).astype(int)
    order = np.argsort(m)
    return InfluenceCoefficients(m[order], coef[order], coef_l[order], motion)


def rotor_matrix_from_phases(resp, n_blades: int, period: int) -> np.ndarray:
    """N x N moment matrix A (M_j = sum_l A[j, l] alpha_l) from the phase responses."""
    m = n_blades // period
    coef = np.fft.fft(resp, axis=0) / m                 # coefficient of pair offset q
    if period == 1:
        idx = (np.arange(n_blades)[None, :] - np.arange(n_blades)[:, None]) % n_blades
        return coef[idx]
    blade = np.arange(n_blades)
    pair = blade // 2
    kind = np.where(blade % 2 == 1, ODD, EVEN)
    off = (pair[None, :] - pair[:, None]) % m
    return coef[off, kind[:, None], kind[None, :]]


def rotor_moment_matrix(cascade: Cascade, k: float, n_blades: int,
                        disc: Discretisation = Discretisation()) -> np.ndarray:
    """Aerodynamic moment matrix of an N-blade rotor with the cascade's geometry at k."""
    solver = CascadeSolver(cascade, k, disc)
    phi = rotor_phases(n_blades, solver.types)
    return rotor_matrix_from_phases(_phase_response(solver, phi), n_blades, solver.types)


def rotor_motion_matrix(cascade: Cascade, k: float, n_blades: int,
                        disc: Discretisation = Discretisation()) -> np.ndarray:
    """2N x 2N load matrix of an N-blade rotor in plunge and pitch from one solve per phase:
    [[L_h, L_alpha], [M_h, M_alpha]] (N x N blocks; [C_L; C_M]_j = sum_l A [h; alpha]_l, h per
    unit h/c, alpha per rad, conventions.MOTIONS order); M_alpha is rotor_moment_matrix."""
    solver = CascadeSolver(cascade, k, disc)
    phi = rotor_phases(n_blades, solver.types)
    r = solver.motions(phi)
    out = np.empty((2 * n_blades, 2 * n_blades), complex)
    for a, load in enumerate((r.cl, r.cm)):
        for b in range(len(MOTIONS)):
            resp = load[:, 0, 0, b] if solver.types == 1 else load[..., b]
            out[a * n_blades:(a + 1) * n_blades, b * n_blades:(b + 1) * n_blades] = \
                rotor_matrix_from_phases(resp, n_blades, solver.types)
    return out
