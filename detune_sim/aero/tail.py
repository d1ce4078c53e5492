"""Remainder of the sum over the blades below the reference blade.

Far below, a blade's kernel (velocity or pressure, any u) behaves like two cylindrical waves,
    G_j ~ sum_{+-} exp(+- i j theta) (A0 j^-1/2 + A1 j^-3/2 + A2 j^-5/2),
theta = nu sqrt(da^2 - db^2) for a period displacement (da, db) in (x, Y).  The amplitudes are
fitted by least squares on the last ``window`` explicit periods; the remainder
sum_{j>J} z^j j^-s is summed directly for ``_DIRECT`` more terms and closed by two steps of
summation by parts.  The sum diverges at an acoustic resonance (z -> 1), where the cascade
coefficients have their cusps; |1 - z| is floored at ``_Z_FLOOR`` there, which reaches the limit
to solver precision (tests/test_cascade.py checks continuity across the resonance).
"""
from dataclasses import dataclass

import numpy as np

_POWERS = (0.5, 1.5, 2.5)
_DIRECT = 4096
_Z_FLOOR = 1e-10


def remainder(psi, s, last):
    """sum_{j > last} exp(i j psi) j^-s for an array psi (rad)."""
    psi = np.atleast_1d(psi)
    j = np.arange(last + 1, last + _DIRECT + 1)
    z = np.exp(1j * psi)
    direct = np.exp(1j * np.outer(psi, j)) @ j ** -s
    n = last + _DIRECT
    one_z = 1.0 - z
    small = np.abs(one_z) < _Z_FLOOR
    one_z = np.where(small, _Z_FLOOR * np.where(one_z == 0, 1.0, one_z / np.where(small, np.abs(one_z) + 1e-300, 1.0)), one_z)
    f1 = (n + 1.0) ** -s
    df2 = (n + 2.0) ** -s - f1
    rest = (z ** (n + 1) * f1 + z ** (n + 2) * df2 / one_z) / one_z
    return direct + rest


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
        coef, *_ = np.linalg.lstsq(a, values, rcond=None)
        return cls(int(js.max()), theta, period_dx, dx_ref, coef)

    def sum(self, phi, mu):
        """Tail of sum_j c_j G_j, c_j = exp(-i j phi) exp(i mu dx_j), for one phase phi."""
        base = -(phi + mu * self.period_dx)
        weights = []
        for sg in (1, -1):
            for p in _POWERS:
                weights.append(remainder(base + sg * self.theta, p, self.last)[0])
        return np.exp(1j * mu * self.dx_ref) * (np.array(weights) @ self.coef)
