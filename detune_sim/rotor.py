"""Per-blade structure of an N-blade rotor in single-degree-of-freedom torsion (paper eqs. 6-8).

Nondimensional per blade j: mass ratio mu_j = m_j/(pi rho b^2), radius of gyration r_alpha_j
(about the elastic axis, on the semichord b), natural-frequency ratio omega_alpha_j / omega_0,
structural damping g_j (the paper's ``1 + 2 i g`` stiffness).
Alternate detuning convention: the frequency ratios are 1 + delta/2 on the high set and
1 - delta/2 on the low set (the mean blade frequency is the reference omega_0, on which k is
based); ``high="odd"`` puts odd-numbered blades (1, 3, ...) on the high frequency.
"""
from dataclasses import dataclass

import numpy as np

# Structural defaults, not given by the paper (provenance in cases.py): a 4 %-thick titanium plate
# in sea-level air (mu ~ 190, rounded), a uniform plate about mid-chord (r_alpha^2 = 1/3), g = 0.
DEFAULT_MASS_RATIO = 200.0
DEFAULT_R_ALPHA = float(1.0 / np.sqrt(3.0))
DEFAULT_DAMPING = 0.0


@dataclass(frozen=True)
class RotorStructure:
    """Per-blade structural description; arrays of length n_blades."""

    mass_ratio: np.ndarray
    r_alpha: np.ndarray
    freq_ratio: np.ndarray
    damping: np.ndarray

    def __post_init__(self):
        arrays = {}
        for name in ("mass_ratio", "r_alpha", "freq_ratio", "damping"):
            a = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite")
            arrays[name] = a
        n = max(a.size for a in arrays.values())
        for name, a in arrays.items():
            if a.size not in (1, n):
                raise ValueError(f"{name} has {a.size} values, expected 1 or n_blades = {n}")
            object.__setattr__(self, name, np.broadcast_to(a, (n,)).copy())
        if n < 1:
            raise ValueError("n_blades must be >= 1")
        if np.any(self.mass_ratio <= 0):
            raise ValueError("mass_ratio must be > 0")
        if np.any(self.r_alpha <= 0):
            raise ValueError("r_alpha must be > 0")
        if np.any(self.freq_ratio <= 0):
            raise ValueError("freq_ratio (omega_alpha/omega_0) must be > 0")
        if np.any(self.damping < 0):
            raise ValueError("damping g must be >= 0")

    @property
    def n_blades(self) -> int:
        return self.freq_ratio.size

    def repeats(self, period: int) -> bool:
        """Is the structure unchanged when renumbered by `period` blades?"""
        props = np.stack([self.mass_ratio, self.r_alpha, self.freq_ratio, self.damping])
        return bool(np.allclose(np.roll(props, period, axis=1), props, rtol=1e-12, atol=0))

    @property
    def inertia(self) -> np.ndarray:
        """mu r_alpha^2 per blade: I_alpha / (pi rho b^4)."""
        return self.mass_ratio * self.r_alpha ** 2

    @classmethod
    def tuned(cls, n_blades, mass_ratio=DEFAULT_MASS_RATIO, r_alpha=DEFAULT_R_ALPHA,
              damping=DEFAULT_DAMPING):
        _check_n(n_blades)
        return cls(np.full(n_blades, float(mass_ratio)), np.full(n_blades, float(r_alpha)),
                   np.ones(n_blades), np.full(n_blades, float(damping)))

    @classmethod
    def alternate(cls, n_blades, detuning, high="odd", mass_ratio=DEFAULT_MASS_RATIO,
                  r_alpha=DEFAULT_R_ALPHA, damping=DEFAULT_DAMPING):
        """Alternate-blade frequency detuning: high set 1 + detuning/2, low set 1 - detuning/2."""
        _check_n(n_blades)
        if n_blades % 2:
            raise ValueError(f"n_blades must be even for alternate detuning, got {n_blades}")
        if high not in ("odd", "even"):
            raise ValueError(f"high must be 'odd' or 'even', got {high!r}")
        if not 0.0 <= detuning < 2.0:
            raise ValueError(f"detuning must be in [0, 2), got {detuning}")
        odd = np.arange(n_blades) % 2 == 1
        is_high = odd if high == "odd" else ~odd
        f = np.where(is_high, 1.0 + detuning / 2.0, 1.0 - detuning / 2.0)
        return cls(np.full(n_blades, float(mass_ratio)), np.full(n_blades, float(r_alpha)), f,
                   np.full(n_blades, float(damping)))

    @classmethod
    def from_frequencies(cls, freq_ratio, mass_ratio=DEFAULT_MASS_RATIO, r_alpha=DEFAULT_R_ALPHA,
                         damping=DEFAULT_DAMPING):
        """Arbitrary per-blade mistuning: freq_ratio[j] = omega_alpha_j/omega_0, one per blade.

        mass_ratio, r_alpha, damping: scalars or one value per blade.
        """
        f = np.asarray(freq_ratio, dtype=float)
        if f.ndim != 1 or f.size < 1:
            raise ValueError(f"freq_ratio must be a non-empty 1-D sequence (one per blade), "
                             f"got shape {f.shape}")
        return cls(mass_ratio, r_alpha, f, damping)


def random_mistuning(n_blades, std, seed=None, mass_ratio=DEFAULT_MASS_RATIO,
                     r_alpha=DEFAULT_R_ALPHA, damping=DEFAULT_DAMPING) -> RotorStructure:
    """Random (manufacturing) mistuning: freq_ratio = 1 + std * N(0, 1) per blade, seeded."""
    _check_n(n_blades)
    if not (np.isfinite(std) and 0 <= std < 0.3):
        raise ValueError(f"std must be in [0, 0.3), got {std}")
    f = 1.0 + std * np.random.default_rng(seed).standard_normal(int(n_blades))
    return RotorStructure.from_frequencies(f, mass_ratio, r_alpha, damping)


def _check_n(n):
    if int(n) != n or n < 1:
        raise ValueError(f"n_blades must be a positive integer, got {n}")
