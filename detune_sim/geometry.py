"""Cascade geometry and flow condition, validated on construction.

Default geometry: a working default recalled for Verdon's cascade B, unverified (stagger
59.53 deg, gap/chord 0.7889, elastic axis at mid-chord), which the paper's text does not state;
M = 1.15 is the paper's design point.
"""
from dataclasses import dataclass, field

import numpy as np

from .checks import finite

DEFAULT_MACH = 1.15
DEFAULT_STAGGER_DEG = 59.53
DEFAULT_GAP = 0.7889
DEFAULT_X0 = 0.5


@dataclass(frozen=True)
class Cascade:
    """Flat-plate cascade in supersonic flow with a subsonic leading-edge locus.

    mach: relative inlet Mach number along the chord, > 1; axial Mach ``mach cos(stagger)`` < 1.
    stagger_deg: stagger angle xi (deg) between chord and axial direction, in (0, 90).
    gap: mean gap s along the leading-edge locus, in chords, > 0.
    x0: elastic axis, chords from the leading edge (any finite value).
    spacing_detuning: d, |d| < 1; gaps alternate s(1-d) (above even blades) and s(1+d).
    """

    mach: float = DEFAULT_MACH
    stagger_deg: float = DEFAULT_STAGGER_DEG
    gap: float = DEFAULT_GAP
    x0: float = DEFAULT_X0
    spacing_detuning: float = 0.0
    beta: float = field(init=False)

    def __post_init__(self):
        m = finite("mach", self.mach)
        xi = finite("stagger_deg", self.stagger_deg)
        s = finite("gap", self.gap)
        finite("x0", self.x0)
        d = finite("spacing_detuning", self.spacing_detuning)
        if m <= 1.0:
            raise ValueError(f"mach must be > 1 (supersonic relative flow), got {m}")
        if not 0.0 < xi < 90.0:
            raise ValueError(f"stagger_deg must be in (0, 90), got {xi}")
        if m * np.cos(np.radians(xi)) >= 1.0:
            raise ValueError(
                f"axial Mach number mach*cos(stagger) = {m * np.cos(np.radians(xi)):.4f} must be < 1: "
                "a supersonic leading-edge locus is outside the model")
        if s <= 0.0:
            raise ValueError(f"gap must be > 0 chords, got {s}")
        if not -1.0 < d < 1.0:
            raise ValueError(f"spacing_detuning must be in (-1, 1), got {d}")
        object.__setattr__(self, "beta", float(np.sqrt(m * m - 1.0)))

    @property
    def period(self) -> int:
        """Blades per geometric period: 1 uniform, 2 alternate spacing."""
        return 1 if self.spacing_detuning == 0.0 else 2

    @property
    def axial_mach(self) -> float:
        return self.mach * float(np.cos(np.radians(self.stagger_deg)))

    def locus_position(self, n):
        """Leading-edge position of blade n along the locus, in gaps (float array)."""
        n = np.asarray(n)
        return n - self.spacing_detuning * (np.mod(n, 2) == 1)

    def offset(self, t):
        """Chord-frame (x, y) of a leading edge at locus position t (gaps)."""
        xi = np.radians(self.stagger_deg)
        t = np.asarray(t, dtype=float)
        return t * self.gap * np.sin(xi), t * self.gap * np.cos(xi)


def validate_k(k) -> float:
    v = finite("k", k)
    if v < 0.0:
        raise ValueError(f"reduced frequency k must be >= 0, got {v}")
    return v
