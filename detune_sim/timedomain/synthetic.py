"""Exactly rational model aerodynamics: a stand-in for the cascade solver in tests and demos.

The influence of blade j+m on blade j (C_M on 1/2 rho U^2 c^2, per rad, positive leading edge
up) is ``a + b s + c s^2 + d/(s + e)`` with s = i k (time factor exp(+i omega t)); indices wrap
around the rotor.  A term with ``parity`` acts only on rows j with j % 2 == parity, which makes the
matrix block-circulant with period 2 (alternate-spacing rotors).  For a tuned rotor the
travelling-wave coefficient is ``C_M(sigma, s) = sum_m (a + b s + c s^2 + d/(s+e)) exp(i m sigma)``.
These are not a cascade: they only have the right conventions and a plausible size.
"""
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Influence:
    """Influence coefficient of blade j+offset on blade j; e > 0 (1/tau) if d != 0."""

    offset: int
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    d: float = 0.0
    e: float = 1.0
    parity: int | None = None

    def at_s(self, s):
        s = np.asarray(s, dtype=complex)
        return self.a + self.b * s + self.c * s ** 2 + self.d / (s + self.e)


@dataclass(frozen=True)
class SyntheticAero:
    """A(s) = sum of Influence terms as an (N, N) matrix; call with real k for A(k) = A(s=ik)."""

    n_blades: int
    terms: tuple

    def __post_init__(self):
        if self.n_blades < 1:
            raise ValueError(f"n_blades must be >= 1, got {self.n_blades}")
        if any(t.parity is not None for t in self.terms) and self.n_blades % 2:
            raise ValueError(f"parity terms need an even n_blades, got {self.n_blades}")

    def at_s(self, s) -> np.ndarray:
        """A at Laplace variable(s) s (1/tau): (..., N, N) complex."""
        s = np.asarray(s, dtype=complex)
        n = self.n_blades
        out = np.zeros(s.shape + (n, n), dtype=complex)
        rows = np.arange(n)
        for t in self.terms:
            r = rows if t.parity is None else rows[rows % 2 == t.parity]
            out[..., r, (r + t.offset) % n] += t.at_s(s)[..., None]
        return out

    def __call__(self, k) -> np.ndarray:
        return self.at_s(1j * np.asarray(k, dtype=float))

    @property
    def lag_roots(self) -> np.ndarray:
        return np.unique([t.e for t in self.terms if t.d != 0.0])


def demo_aero(n_blades: int = 12, period: int = 1) -> SyntheticAero:
    """Smooth model aerodynamics, unstable near sigma = 0..60 deg at k ~ 1 (period 1 or 2).

    No s^2 (apparent mass) terms: each cell-phase group is then exactly D + E s + 2 poles, the
    form timedomain.rfa fits, so tests can check the fit and the model against exact roots."""
    base = (Influence(0, a=-0.3, b=-0.3, d=0.05, e=0.3),
            Influence(1, a=0.1, b=0.25, d=0.04, e=0.8),
            Influence(-1, a=-0.05, b=0.1),
            Influence(2, b=0.05))
    if period == 1:
        return SyntheticAero(n_blades, base)
    if period != 2:
        raise ValueError(f"period must be 1 or 2, got {period}")
    # odd rows see a stiffer, better damped neighbour (the other passage width)
    odd = (Influence(0, a=0.08, b=-0.06, d=-0.02, e=0.3, parity=1),
           Influence(1, b=-0.05, parity=1))
    return SyntheticAero(n_blades, base + odd)
