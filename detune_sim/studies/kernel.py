"""The cheap part of every study: the k-method's least damping of many rotors sharing one table.

Paper eq. (8) as in stability.k_sweep, for S structures that differ only in their blade
frequencies (random or intentional mistuning does not change the aerodynamics):
    (diag(I) + 8/(pi k^2) A(k)) alpha = gamma diag((1 + 2ig) I f_s^2) alpha,   p = i/sqrt(gamma),
one stacked eigenvalue solve of shape (S, n_k, N, N).  d = Re p > 0 is unstable; the *least
damping* of a rotor is the largest least-stable d over the k grid (reproduce.min_damping), its
stability margin is -d.  Pure numpy: no dask here (the studies' tasks call it).

Bending and torsion (rotor.BendingTorsionStructure, stability.structure_terms): 2N degrees of
freedom motion-major (h_0 .. h_(N-1), alpha_0 .. alpha_(N-1)), A(k) the (2N, 2N) load matrix,
    (M_s + 8/(pi k^2) A(k)) q = gamma diag((1 + 2ig) m f^2) q,   m = diag(M_s) = (4 mu, mu r_alpha^2),
f the (2N,) uncoupled frequencies (omega_h, omega_alpha)/omega_0: one (S, n_k, 2N, 2N) solve.  The
critical mode's IBPA is taken over the blades with both motions weighted by sqrt(m) (as
stability._eigen_result), its bending share is sum_h m |q|^2 / sum m |q|^2.
"""
from dataclasses import dataclass

import numpy as np

from ..conventions import wrap_deg
from ..stability import AERO_FACTOR, participation


@dataclass(frozen=True)
class AeroTable:
    """A(k) of one geometry on a k grid.  k: full-chord k (aerodynamics and eq. 7), k_paper: the
    paper's k (k = k_scale * k_paper); a: (n_k, N, N) complex (dofs 2: (n_k, 2N, 2N) load
    matrices, motion-major)."""

    k: np.ndarray
    k_paper: np.ndarray
    a: np.ndarray
    dofs: int = 1

    @property
    def n_blades(self) -> int:
        return self.a.shape[-1] // self.dofs


@dataclass(frozen=True)
class LeastDamping:
    """Per rotor s: least damping d (largest least-stable d on the grid), the paper's k where it
    occurs, the dominant IBPA (deg) of that mode; curve: (S, n_k) least-stable d per k;
    bending_share: (S,) that mode's kinetic-energy fraction in bending (None for torsion)."""

    damping: np.ndarray
    k: np.ndarray
    mode_ibpa_deg: np.ndarray
    curve: np.ndarray
    bending_share: np.ndarray | None = None

    def label(self, s: int = 0) -> str:
        """Rotor s's critical mode: 'IBPA +30.0 deg' (bending-torsion: ', torsion 97 %')."""
        text = f"IBPA {self.mode_ibpa_deg[s]:+.1f} deg"
        return text if self.bending_share is None else \
            f"{text}, {participation(self.bending_share[s])}"


def kernel_terms(structure):
    """least_damping's (inertia, freq, g) of a structure: torsion (I = mu r_alpha^2 (N,), f (N,),
    g (N,)); bending-torsion (M_s (2N, 2N), dof_freq (2N,) = (omega_h, omega_alpha)/omega_0,
    dof_damping (2N,))."""
    if structure.dofs == 1:
        return structure.inertia, structure.freq_ratio, structure.damping
    return structure.mass_matrix(), structure.dof_freq, structure.dof_damping


def _system(table: AeroTable, inertia, freq, g):
    """(S, n_k, n, n) matrices whose eigenvalues are gamma (inertia (n,), or M_s (n, n))."""
    freq = np.atleast_2d(np.asarray(freq, dtype=float))
    n = table.a.shape[-1]
    if inertia.shape not in ((n,), (n, n)) or freq.shape[-1] != n:
        raise ValueError(f"structure terms of {inertia.shape} and {freq.shape[-1]} frequencies "
                         f"do not fit a table of {n} x {n} matrices")
    mass, dof_mass = (inertia, np.diagonal(inertia)) if inertia.ndim == 2 else \
        (np.diag(inertia), inertia)
    lhs = mass + (AERO_FACTOR / table.k ** 2)[:, None, None] * table.a                  # (n_k, n, n)
    stiffness = (1.0 + 2j * np.asarray(g)) * dof_mass * freq ** 2                        # (S, n)
    return lhs[None] / stiffness[:, None, :, None]


def _damping(gamma):
    return (1j / np.sqrt(gamma)).real


def least_damping(table: AeroTable, inertia, freq, g=0.0) -> LeastDamping:
    """Least damping of each rotor: freq (S, N) blade frequency ratios; inertia (N,) = mu r_alpha^2;
    g scalar or (N,) structural damping.  Bending-torsion (table.dofs 2): inertia the mass matrix
    M_s (2N, 2N), freq (S, 2N) the uncoupled frequencies, g (2N,) (kernel_terms)."""
    inertia = np.asarray(inertia, dtype=float)
    m = _system(table, inertia, freq, g)
    d = _damping(np.linalg.eigvals(m))                                   # (S, n_k, N)
    curve = d.max(axis=2)
    ik = np.argmax(curve, axis=1)
    s = np.arange(curve.shape[0])
    # the mode's shape at its k only: one N x N eigen-solve per rotor
    gamma, vec = np.linalg.eig(m[s, ik])
    j = np.argmax(_damping(gamma), axis=1)
    shape = vec[s, :, j]                                                 # (S, N)
    n = table.n_blades
    if inertia.ndim == 1:
        power = np.abs(np.fft.fft(shape, axis=1)) ** 2
        ibpa = wrap_deg(360.0 * np.argmax(power, axis=1) / n)
        return LeastDamping(curve[s, ik], table.k_paper[ik], np.asarray(ibpa, dtype=float), curve)
    energy = (np.sqrt(np.diagonal(inertia)) * shape).reshape(-1, table.dofs, n)   # (S, motion, N)
    power = (np.abs(np.fft.fft(energy, axis=2)) ** 2).sum(axis=1)
    ibpa = wrap_deg(360.0 * np.argmax(power, axis=1) / n)
    e2 = np.abs(energy) ** 2
    share = e2[:, 0].sum(axis=1) / e2.sum(axis=(1, 2))
    return LeastDamping(curve[s, ik], table.k_paper[ik], np.asarray(ibpa, dtype=float), curve,
                        share)


def boundaries(k, curve, n_max=4) -> np.ndarray:
    """Zero crossings of a least-stable d(k) curve (linear interpolation between grid points),
    (..., n_max) NaN-padded: the flutter boundary k's."""
    curve = np.atleast_2d(curve)
    out = np.full(curve.shape[:-1] + (n_max,), np.nan)
    for idx in np.ndindex(curve.shape[:-1]):
        d = curve[idx]
        i = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1]))[:n_max]
        out[idx][:i.size] = k[i] - d[i] * (k[i + 1] - k[i]) / (d[i + 1] - d[i])
    return out
