"""Vector fitting: a rational matrix function with common poles from frequency samples.

    H(s) ~ D + E s + sum_j R_j / (s - p_j),   H, D, E, R_j: (P, P) complex, p_j complex, Re p_j < 0,

fitted to samples H(s_i) on the imaginary axis (s = i k, k of either sign) by Gustavsen and
Semlyen's vector fitting (IEEE Trans. Power Delivery 14, 1999; relaxed form: Gustavsen 2006):
pole relocation by the zeros of a weighting function sigma(s) = d~ + sum_j c~_j/(s - p_j), fitted
together with sigma H by linear least squares, then the residues for the final poles.  Poles
that come out in the right half-plane are flipped into the left (Re p -> -|Re p|), so the fit is
a stable transfer function.  Fixed poles (``fixed``: e.g. timedomain.rfa's poles along a branch
cut) take part in the residue fits but are never relocated: sigma has the free poles only, and
sigma H is fitted on the free and the fixed poles (the partial fractions of sigma times a
fixed-pole term have only those poles).  No symmetry is imposed: for samples at negative k the caller gives
the data the real-valued system must have there (timedomain.rfa).
"""
from dataclasses import dataclass

import numpy as np

ITERATIONS = 12          # pole relocations
MIN_DAMPING = 0.02       # starting poles: Re p = -MIN_DAMPING |Im p| (lightly damped, spread)


@dataclass(frozen=True)
class PoleResidueFit:
    """H(s) = const + linear s + sum_j residues[j] / (s - poles[j]); s in 1/tau."""

    poles: np.ndarray        # (n,) complex, Re < 0
    residues: np.ndarray     # (n, P, P) complex
    const: np.ndarray        # (P, P) complex
    linear: np.ndarray       # (P, P) complex (zero unless fitted with linear=True)

    def __call__(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        basis = 1.0 / (s[..., None] - self.poles)
        return (self.const + s[..., None, None] * self.linear
                + np.tensordot(basis, self.residues, 1))

    @property
    def n_poles(self) -> int:
        return self.poles.size


def vector_fit(s, h, n_poles: int, weight=None, linear: bool = False,
               iterations: int = ITERATIONS, fixed=()) -> PoleResidueFit:
    """Fit samples h (n_s, P, P) at s (n_s,) (imaginary axis) with n_poles common free poles.

    weight: (n_s,) non-negative sample weights (default 1: absolute error).  Starting poles are
    spread evenly over the sampled Im s (as quantiles, so none in a gap between two bands),
    lightly damped.  linear: also fit the term E s.  fixed: poles (Re < 0) kept as given; the
    fit's poles are the free ones followed by the fixed ones.
    """
    s = np.asarray(s, dtype=complex)
    h = np.asarray(h, dtype=complex)
    if h.ndim != 3 or h.shape[0] != s.size or h.shape[1] != h.shape[2]:
        raise ValueError(f"h must be (n_s, P, P) with n_s = {s.size}, got {h.shape}")
    if int(n_poles) != n_poles or n_poles < 1:
        raise ValueError(f"n_poles must be an integer >= 1, got {n_poles}")
    fixed = np.asarray(fixed, dtype=complex).ravel()
    if np.any(fixed.real >= 0):
        raise ValueError("fixed poles must have Re p < 0")
    if s.size < n_poles + fixed.size + 1:
        raise ValueError(f"{s.size} samples cannot fit {n_poles} + {fixed.size} poles")
    w = np.ones(s.size) if weight is None else np.asarray(weight, dtype=float)
    p = h.shape[1]
    f = h.reshape(s.size, p * p)
    omega = _spread(s.imag, int(n_poles))
    poles = -MIN_DAMPING * np.maximum(np.abs(omega), 1e-2 * np.abs(s.imag).max()) + 1j * omega
    for _ in range(int(iterations)):
        poles = _relocate(s, f, w, poles, fixed, linear)
    poles = np.concatenate([poles, fixed])
    residues, const, lin = _residues(s, f, w, poles, linear)
    return PoleResidueFit(poles, residues.reshape(-1, p, p), const.reshape(p, p),
                          lin.reshape(p, p))


def _spread(k, n):
    """n values spread evenly over the sampled k (quantiles: none in gaps between bands)."""
    return np.quantile(np.sort(k), (np.arange(n) + 0.5) / n)


def _basis(s, poles):
    return 1.0 / (s[:, None] - poles[None, :])


def _polynomial(s, linear):
    return np.stack([np.ones_like(s), s], axis=1) if linear else np.ones((s.size, 1), complex)


def _relocate(s, f, w, poles, fixed, linear):
    """One relaxed pole relocation: new free poles = zeros of sigma, flipped into Re < 0."""
    n_s, n_e = f.shape
    n = poles.size
    phi = _basis(s, poles)                                  # (n_s, n)
    a_f = np.concatenate([phi, _basis(s, fixed), _polynomial(s, linear)], axis=1)  # per entry
    n_f = a_f.shape[1]
    # per entry: [a_f, -f_e sig] [c_e; c~, d~] = 0, sigma's constant d~ free (relaxed) with the
    # normalisation sum_i sigma(s_i) = n_s; the c_e are eliminated by QR, keeping the rows
    # that involve sigma's unknowns only
    sig = np.concatenate([phi, np.ones((n_s, 1))], axis=1)  # sigma unknowns c~, d~
    blocks = np.empty((n_e, n_s, n_f + n + 1), complex)      # every entry's QR in one call
    blocks[:, :, :n_f] = a_f
    blocks[:, :, n_f:] = -f.T[:, :, None] * sig
    blocks *= w[:, None]
    r = np.linalg.qr(blocks, mode="r")[:, n_f:, n_f:]
    scale = np.linalg.norm(f * w[:, None]) / n_s
    m = np.concatenate([r.reshape(-1, n + 1), scale * np.sum(sig, axis=0, keepdims=True)])
    b = np.zeros(m.shape[0], complex)
    b[-1] = scale * n_s
    x = np.linalg.lstsq(m, b, rcond=None)[0]
    c_t, d_t = x[:n], x[n]
    if abs(d_t) < 1e-8:
        d_t = 1e-8
    zeros = np.linalg.eigvals(np.diag(poles) - np.outer(np.ones(n), c_t) / d_t)
    return np.where(zeros.real > 0, -zeros.real + 1j * zeros.imag, zeros)


def _residues(s, f, w, poles, linear):
    """Residues (n, n_e), constants and linear terms (n_e,) of every entry for fixed poles."""
    phi = np.concatenate([_basis(s, poles), _polynomial(s, linear)], axis=1) * w[:, None]
    x = np.linalg.lstsq(phi, f * w[:, None], rcond=None)[0]
    n = poles.size
    return x[:n], x[n], (x[n + 1] if linear else np.zeros_like(x[n]))
