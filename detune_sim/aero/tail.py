"""Remainder of the sum over the blades below the reference blade.

Far below, a blade's kernel (velocity or pressure, any u) behaves like two cylindrical waves,
    G_j ~ sum_{+-} exp(+- i j theta) (A0 j^-1/2 + A1 j^-3/2 + A2 j^-5/2),
theta = nu sqrt(da^2 - db^2) for a period displacement (da, db) in (x, Y).  The amplitudes are
fitted by least squares on the last ``window`` explicit periods; the remainder
sum_{j>J} z^j j^-s is the polylogarithm Li_s(z) less the first J terms.  Li_1/2 diverges at an
acoustic resonance (z -> 1), where the cascade coefficients have their cusps; |psi| is floored
at ``_PSI_FLOOR`` there, which reaches the limit to solver precision (tests/test_cascade.py
checks continuity across the resonance).

The velocity kernel has, besides the cylindrical waves, a hydrodynamic part that is geometric
in j, exp(i kappa X - q |Y|) (kernels.hydrodynamic_antiderivatives): it decays like
exp(-k j dy) over the periods (dy: the period's normal offset in chords), slowly at low k, and
the cylindrical-wave fit cannot represent it: it leaks into the fitted amplitudes.
``GeometricTail`` sums it exactly and the cylindrical waves are fitted to what is left, when
``Discretisation.hydrodynamic`` is set (errors with and without: cascade.py, PRESETS).
"""
from dataclasses import dataclass
import math

import numpy as np

from .special import zeta

_POWERS = (0.5, 1.5, 2.5)
_SERIES = 60          # terms of the polylogarithm expansion about z = 1
_PSI_FLOOR = 1e-6     # |psi| floor at an exact resonance (rad)
_ZETA = {s: zeta(s - np.arange(_SERIES)) / np.array([float(math.factorial(n)) for n in range(_SERIES)])
         for s in _POWERS}


def polylog(psi, s):
    """Li_s(exp(i psi)) for non-integer s and real psi, by the expansion about z = 1:
    Li_s(e^m) = Gamma(1 - s) (-m)^(s-1) + sum_n zeta(s - n) m^n / n!, m = i psi, |psi| <= pi."""
    psi = np.angle(np.exp(1j * np.atleast_1d(np.asarray(psi, dtype=float))))
    psi = np.where(np.abs(psi) < _PSI_FLOOR, _PSI_FLOOR, psi)
    m = 1j * psi
    series = np.polynomial.polynomial.polyval(m, _ZETA[s])
    return math.gamma(1.0 - s) * (-m) ** (s - 1.0) + series


def remainder(psi, s, last):
    """sum_{j > last} exp(i j psi) j^-s for an array psi (rad)."""
    psi = np.atleast_1d(np.asarray(psi, dtype=float))
    j = np.arange(1, last + 1)
    head = np.exp(1j * np.outer(psi, j)) @ j ** -s
    return polylog(psi, s) - head


@dataclass
class WaveTail:
    """Fitted far-field model of one (target, kind) group of blade kernels."""

    last: int            # last explicit period index j (blades at pair = -j)
    theta: float         # Bessel phase advance per period (rad)
    period_dx: float     # x displacement per period (chords)
    dx_ref: float        # dx_j + j period_dx, the same for every member
    coef: np.ndarray     # (6, n_values): amplitudes for (+, -) x powers

    @classmethod
    def fit(cls, js, values, theta, period_dx, dx_ref):
        """values: (n_periods, n_values) kernel data of the last periods js (positive ints)."""
        cols = [js ** -p * np.exp(sg * 1j * js * theta) for sg in (1, -1) for p in _POWERS]
        a = np.array(cols).T
        coef = np.linalg.pinv(a) @ values
        return cls(int(js.max()), theta, period_dx, dx_ref, coef)

    def sum(self, phi, mu):
        """Tail of sum_j c_j G_j, c_j = exp(-i j phi) exp(i mu dx_j): (n_values,) for a scalar
        phase phi, (n_phi, n_values) for an array of phases (one vectorised evaluation)."""
        scalar = np.ndim(phi) == 0
        base = -(np.atleast_1d(np.asarray(phi, dtype=float)) + mu * self.period_dx)
        psi = np.concatenate([base + self.theta, base - self.theta])       # (+, -) signs
        j = np.arange(1, self.last + 1)
        e = np.exp(1j * np.outer(psi, j))                                  # shared by the powers
        heads = e @ (j[:, None] ** -np.array(_POWERS)[None, :])            # (2 n_phi, powers)
        w = np.stack([polylog(psi, p) for p in _POWERS], axis=1) - heads
        n = base.size
        weights = np.concatenate([w[:n], w[n:]], axis=1)                   # (n_phi, 6): (+, -) x p
        out = np.exp(1j * mu * self.dx_ref) * (weights @ self.coef)
        return out[0] if scalar else out


@dataclass
class GeometricTail:
    """sum_{j > last} c_j G_j of a kernel part that is geometric in j, for the phase weights
    c_j = exp(-i j phi) exp(i mu dx_j) of WaveTail.sum: exp(i mu dx_j) G_j = values
    ratio^(j - last) for j >= last (values: that of the last explicit period, |ratio| < 1)."""

    last: int
    values: np.ndarray   # (n_values,)
    ratio: complex

    def sum(self, phi):
        """(n_phi, n_values) for an array of phases phi (rad):
        values exp(-i last phi) z / (1 - z), z = ratio exp(-i phi)."""
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        z = self.ratio * np.exp(-1j * phi)
        return (np.exp(-1j * self.last * phi) * z / (1.0 - z))[:, None] * self.values[None, :]
