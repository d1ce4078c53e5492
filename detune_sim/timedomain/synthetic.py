"""Exactly rational model aerodynamics: a stand-in for the cascade solver in tests and demos.

The influence of blade j+m on blade j (C_M on 1/2 rho U^2 c^2, per rad, positive leading edge
up) is ``a + b s + c s^2 + d/(s + e)`` with s = i k (time factor exp(+i omega t)); indices wrap
around the rotor.  A term with ``parity`` acts only on rows j with j % 2 == parity, which makes the
matrix block-circulant with period 2 (alternate-spacing rotors).  For a tuned rotor the
travelling-wave coefficient is ``C_M(sigma, s) = sum_m (a + b s + c s^2 + d/(s+e)) exp(i m sigma)``.
These are not a cascade: they only have the right conventions and a plausible size.

Bending and torsion: ``SyntheticMotionAero`` holds one such set of terms per block of the
(2N, 2N) load matrix [[C_L,h, C_L,alpha], [C_M,h, C_M,alpha]] (conventions.MOTIONS order, C_L
on 1/2 rho U^2 c per unit h/c or per rad); ``demo_motion_aero`` is a plausible one.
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


LOADS = ("lift", "moment")           # rows of the load matrix; columns: conventions.MOTIONS


@dataclass(frozen=True)
class SyntheticMotionAero:
    """(2N, 2N) load matrix from four SyntheticAero-like term sets: blocks[(load, motion)] with
    load 0 lift, 1 moment and motion 0 plunge, 1 pitch (missing blocks are zero)."""

    n_blades: int
    blocks: tuple                    # ((load, motion, terms), ...)

    def __post_init__(self):
        for load, motion, terms in self.blocks:
            if load not in (0, 1) or motion not in (0, 1):
                raise ValueError(f"block indices must be 0 or 1, got ({load}, {motion})")
            SyntheticAero(self.n_blades, tuple(terms))        # validates the terms

    def at_s(self, s) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        n = self.n_blades
        out = np.zeros(s.shape + (2 * n, 2 * n), dtype=complex)
        for load, motion, terms in self.blocks:
            out[..., load * n:(load + 1) * n, motion * n:(motion + 1) * n] += \
                SyntheticAero(n, tuple(terms)).at_s(s)
        return out

    def __call__(self, k) -> np.ndarray:
        return self.at_s(1j * np.asarray(k, dtype=float))

    @property
    def lag_roots(self) -> np.ndarray:
        return np.unique([t.e for _, _, terms in self.blocks for t in terms if t.d != 0.0])

    def without_coupling(self) -> "SyntheticMotionAero":
        """The same with the cross blocks C_L,alpha and C_M,h removed."""
        return SyntheticMotionAero(self.n_blades, tuple(b for b in self.blocks if b[0] == b[1]))

    def block(self, load: int, motion: int) -> SyntheticAero:
        """One block as an (N, N) SyntheticAero."""
        return SyntheticAero(self.n_blades, tuple(t for ld, mo, terms in self.blocks
                                                  if (ld, mo) == (load, motion) for t in terms))


def demo_motion_aero(n_blades: int = 12, period: int = 1) -> SyntheticMotionAero:
    """Bending-torsion model aerodynamics: demo_aero for C_M,alpha; the lift in plunge mostly
    damping (C_L,h ~ -3 s, the isolated plate's -4 i k / beta at M = 1.15 is -7 i k), the lift
    in pitch a lift slope with a lag, small cross moments; period 1 or 2 (odd rows stiffer, as
    demo_aero).  Each block is exactly D + E s + poles (no s^2 terms)."""
    lift_h = (Influence(0, a=-0.05, b=-3.0, d=0.1, e=0.5), Influence(1, b=0.5),
              Influence(-1, b=0.3))
    lift_a = (Influence(0, a=3.0, b=0.5, d=-0.1, e=0.4), Influence(1, a=-0.5, b=0.2))
    moment_h = (Influence(0, b=-0.4, d=0.03, e=0.6), Influence(1, b=0.1), Influence(-1, a=0.02))
    blocks = [(0, 0, lift_h), (0, 1, lift_a), (1, 0, moment_h),
              (1, 1, demo_aero(n_blades, period).terms)]
    if period == 2:
        blocks.append((0, 0, (Influence(0, b=0.4, d=-0.02, e=0.5, parity=1),)))
    return SyntheticMotionAero(n_blades, tuple(blocks))
