"""The cheap part of every study: the k-method's least damping of many rotors sharing one table.

Paper eq. (8) as in stability.k_sweep, for S structures that differ only in their blade
frequencies (random or intentional mistuning does not change the aerodynamics):
    (diag(I) + 8/(pi k^2) A(k)) alpha = gamma diag((1 + 2ig) I f_s^2) alpha,   p = i/sqrt(gamma),
one stacked eigenvalue solve of shape (S, n_k, N, N).  d = Re p > 0 is unstable; the *least
damping* of a rotor is the largest least-stable d over the k grid (reproduce.min_damping), its
stability margin is -d.  Pure numpy: no dask here (the studies' tasks call it).
"""
from dataclasses import dataclass

import numpy as np

from ..conventions import wrap_deg
from ..stability import AERO_FACTOR


@dataclass(frozen=True)
class AeroTable:
    """A(k) of one geometry on a k grid.  k: full-chord k (aerodynamics and eq. 7), k_paper: the
    paper's k (k = k_scale * k_paper); a: (n_k, N, N) complex."""

    k: np.ndarray
    k_paper: np.ndarray
    a: np.ndarray

    @property
    def n_blades(self) -> int:
        return self.a.shape[-1]


@dataclass(frozen=True)
class LeastDamping:
    """Per rotor s: least damping d (largest least-stable d on the grid), the paper's k where it
    occurs, the dominant IBPA (deg) of that mode; curve: (S, n_k) least-stable d per k."""

    damping: np.ndarray
    k: np.ndarray
    mode_ibpa_deg: np.ndarray
    curve: np.ndarray


def _system(table: AeroTable, inertia, freq, g):
    """(S, n_k, N, N) matrices whose eigenvalues are gamma."""
    freq = np.atleast_2d(np.asarray(freq, dtype=float))
    lhs = np.diag(inertia) + (AERO_FACTOR / table.k ** 2)[:, None, None] * table.a       # (n_k, N, N)
    stiffness = (1.0 + 2j * np.asarray(g)) * inertia * freq ** 2                          # (S, N)
    return lhs[None] / stiffness[:, None, :, None]


def _damping(gamma):
    return (1j / np.sqrt(gamma)).real


def least_damping(table: AeroTable, inertia, freq, g=0.0) -> LeastDamping:
    """Least damping of each rotor: freq (S, N) blade frequency ratios; inertia (N,) = mu r_alpha^2;
    g scalar or (N,) structural damping."""
    m = _system(table, np.asarray(inertia, dtype=float), freq, g)
    d = _damping(np.linalg.eigvals(m))                                   # (S, n_k, N)
    curve = d.max(axis=2)
    ik = np.argmax(curve, axis=1)
    s = np.arange(curve.shape[0])
    # the mode's shape at its k only: one N x N eigen-solve per rotor
    gamma, vec = np.linalg.eig(m[s, ik])
    j = np.argmax(_damping(gamma), axis=1)
    shape = vec[s, :, j]                                                 # (S, N)
    power = np.abs(np.fft.fft(shape, axis=1)) ** 2
    n = table.n_blades
    ibpa = wrap_deg(360.0 * np.argmax(power, axis=1) / n)
    return LeastDamping(curve[s, ik], table.k_paper[ik], np.asarray(ibpa, dtype=float), curve)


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
