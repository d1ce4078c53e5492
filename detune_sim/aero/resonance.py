"""Acoustic resonance (cut-off) interblade phase angles of a cascade.

A cascade acoustic mode exp(i(lambda x + q Y)) (transformed variables, q^2 = lambda^2 - nu^2)
fits the phase condition lambda da + q db = phi + mu da + 2 pi r over one period (da, db);
it is cut off (its two axial wavenumbers merge) where the line is tangent to the hyperbola:
    phi_r = -mu da +- nu sqrt(da^2 - db^2) - 2 pi r.
For the uniform cascade (da, db) = s (sin xi, beta cos xi) this is PHYSICS.md's
    sigma + 2 pi r = -(s k M) / (M sin xi -+ sqrt(1 - M^2 cos^2 xi)).
For alternate spacing the period is two gaps and phi is the pair phase beta.
"""
from dataclasses import dataclass

import numpy as np

from ..geometry import Cascade, validate_k
from .kernels import Wavenumbers


@dataclass
class Resonances:
    """Resonance phases (rad, wrapped to (-pi, pi]) of the two families, '+' and '-'."""

    plus: float
    minus: float

    def as_array(self):
        return np.array([self.plus, self.minus])

    def distance(self, phi) -> np.ndarray:
        """Smallest angular distance (rad) of each phase to a resonance."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        d = np.angle(np.exp(1j * (phi[:, None] - self.as_array()[None, :])))
        return np.min(np.abs(d), axis=1)


def resonance_phases(cascade: Cascade, k: float, period: int | None = None) -> Resonances:
    """Cut-off phases for the cascade's own period (1: sigma, 2: pair phase beta)."""
    k = validate_k(k)
    p = cascade.period if period is None else period
    w = Wavenumbers.of(cascade.mach, k)
    da, dy = cascade.offset(p)
    db = w.beta * dy
    root = w.nu * np.sqrt(da * da - db * db)
    wrap = lambda a: float(np.angle(np.exp(1j * a)))
    return Resonances(wrap(-w.mu * da + root), wrap(-w.mu * da - root))


NEAR_RESONANCE_DEG = 2.0


def resonance_warnings(cascade: Cascade, k: float, phases, period=None, tol_deg=NEAR_RESONANCE_DEG):
    """Messages for phases within tol_deg of a resonance."""
    res = resonance_phases(cascade, k, period)
    dist = np.degrees(res.distance(phases))
    return [f"phase {np.degrees(p):.2f} deg is {d:.2f} deg from an acoustic resonance "
            f"({np.degrees(res.plus):.2f}, {np.degrees(res.minus):.2f} deg)"
            for p, d in zip(np.atleast_1d(phases), dist) if d < tol_deg]


def resonance_crossings(cascade: Cascade, n_blades: int, k_min: float, k_max: float) -> list:
    """(k, phase_deg, family) where one of the rotor's allowed phases sits on a resonance.

    The resonance phases are linear in k, phi = -k c (mod 2 pi), so the crossings are solved
    exactly: k = (phi_r + 2 pi j) / (-c) for each allowed phi_r."""
    p = cascade.period
    m = n_blades // p
    r1 = resonance_phases(cascade, 1.0, p)
    out = []
    for family, rate in (("+", r1.plus), ("-", r1.minus)):
        w = Wavenumbers.of(cascade.mach, 1.0)
        da, dy = cascade.offset(p)
        root = w.nu * np.sqrt(da * da - (w.beta * dy) ** 2)
        c = w.mu * da - (root if family == "+" else -root)   # phi = -c k (unwrapped)
        for r in range(m):
            phi = 2 * np.pi * r / m
            j = np.arange(np.floor((-c * k_max - phi) / (2 * np.pi)) - 1,
                          np.ceil((-c * k_min - phi) / (2 * np.pi)) + 2)
            ks = -(phi + 2 * np.pi * j) / c
            for k in ks[(ks >= k_min) & (ks <= k_max)]:
                out.append((float(k), float(np.degrees(np.angle(np.exp(1j * phi)))), family))
    return sorted(out)
