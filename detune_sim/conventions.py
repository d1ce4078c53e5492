"""The one place for detune_sim's conventions (the README repeats them).

* Time factor: complex amplitudes multiply ``exp(+i omega t)``.
* Reduced frequency ``k = omega c / U`` on the full chord c (the paper's definition); lengths in
  chords.  Nondimensional time ``tau = U t / c``.
* Chord frame: x along the chord and the relative flow, y normal.  Blade n has its leading edge at
  ``n s (sin xi, cos xi)`` (s gap along the leading-edge locus, xi stagger from axial): blade n+1
  lies above and downstream of blade n.  In a compressor's relative frame the locus direction of
  increasing n points *against* the rotation.
* Interblade phase angle sigma: blade n moves as ``alpha_n = alpha exp(i n sigma)``.  The crests of
  ``exp(i(omega t + n sigma))`` move towards decreasing n, i.e. with the rotation, when sigma > 0:
  sigma > 0 is a FORWARD travelling wave, sigma < 0 BACKWARD (the paper's +60 deg forward,
  -38 deg backward).
* Alternate spacing: even blades 2m at locus position 2m s, odd blades 2m+1 at (2m + 1 - d) s, so
  with d > 0 the passage above an even blade (between blade 2m and 2m+1) is the narrow one,
  s (1 - d), and the one above an odd blade is wide, s (1 + d); d < 0 swaps them.  Pair phase
  beta: pair m (blades 2m, 2m+1) moves as ``exp(i m beta)``; with d = 0 a wave sigma is the pair
  phase beta = 2 sigma with alpha_odd / alpha_even = exp(i sigma).
* Torsion (pitch) angle alpha: positive leading edge up, about the elastic axis x0 (chords from
  the LE).  Plunge (bending) h: displacement of the whole blade normal to its chord, in chords,
  positive along +y (towards blade n+1).  Normal velocity of the surface on U, positive +y
  (``normal_velocity``): pitch ``V = -alpha [1 + i k (x - x0)]`` (the paper's eq. 2), plunge
  ``V = i k h``.  Two-degree-of-freedom order: ``MOTIONS = (plunge, pitch)``, i.e. the state
  (h, alpha) and the load matrix [[C_L,h, C_L,alpha], [C_M,h, C_M,alpha]].
* C_M on ``1/2 rho U^2 c^2`` about x0, positive leading edge up; C_L on ``1/2 rho U^2 c``,
  positive along +y; both per radian of pitch, per unit h/c of plunge (``UNIT``).
  ``Im(C_M) > 0`` for pitch: the air does positive work on the blade (destabilising); work per
  cycle = pi |alpha|^2 (1/2 rho U^2 c^2) Im(C_M,alpha); for plunge, pi |h|^2 (1/2 rho U^2 c^2)
  Im(C_L,h) with h on the chord (the force is along +y, as h).
* Pressures: ``Cp = p / (1/2 rho U^2)`` per radian (per unit h/c), ``dCp = Cp_lower - Cp_upper``
  (pushes the blade up).
* Damping: the paper's eq. (8), ``i omega / omega_0 = d +- i nu``; d > 0 is unstable.
* Blade tip timing (detune_sim/tiptiming/probes.py derives it): casing angles in the direction
  of rotation.  Blade j sits at casing angle ``phi + beta_0 - 2 pi j / N`` (phi the rotor
  angle): blade n + 1 lies against the rotation, so it passes a probe after blade n, and a
  probe at theta_p sees blade j at ``phi = 2 pi n + theta_p - beta_0 + 2 pi j / N``.  A
  chord-normal tip displacement w (+y: ``w = -(s - x0) c alpha + h c`` at chord station s)
  moves the point the probe sees by ``u = -w / cos(xi)`` along the rotation, to first order
  (xi the stagger from axial; the probe is fixed axially, so it sees another point of the
  chord), not w cos(xi): the blade arrives u / (Omega R) early.  Tip deflection is u, positive
  along the rotation.
"""
from dataclasses import dataclass

import numpy as np

from .checks import positive

TIME_FACTOR = "exp(+i omega t)"
FORWARD_IF_POSITIVE_IBPA = True
PLUNGE, PITCH = "plunge", "pitch"
MOTIONS = (PLUNGE, PITCH)            # order of the two-degree-of-freedom state (h, alpha)
UNIT = {PLUNGE: "per unit h/c", PITCH: "per rad"}


def check_motion(motion: str) -> str:
    """The motion's name, or ValueError naming the valid ones."""
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
    return motion


def normal_velocity(motion: str, k: float, x0: float, x):
    """Normal velocity V(x) of the surface (on U, positive +y) per unit motion at chord stations
    x (chords from the LE): pitch about x0 per rad, ``-[1 + i k (x - x0)]`` (the paper's eq. 2);
    plunge per unit h/c, ``i k`` (y = h exp(i k tau), V = dy/dtau, tau = U t / c)."""
    x = np.asarray(x, dtype=float)
    if check_motion(motion) == PITCH:
        return -(1.0 + 1j * k * (x - x0))
    return np.full(x.shape, 1j * k)


def wave_direction(ibpa_rad: float) -> str:
    """'forward', 'backward' or 'standing' for an interblade phase angle (rad), wrapped to (-pi, pi]."""
    s = np.angle(np.exp(1j * ibpa_rad))
    if np.isclose(s, 0.0, atol=1e-9) or np.isclose(abs(s), np.pi, atol=1e-9):
        return "standing"
    return "forward" if s > 0 else "backward"


def wrap_deg(angle_deg):
    """Wrap degrees to (-180, 180]."""
    a = np.mod(np.asarray(angle_deg, dtype=float) + 180.0, 360.0) - 180.0
    return np.where(a == -180.0, 180.0, a)


SUMMARY = {
    "time_factor": TIME_FACTOR,
    "reduced_frequency": "k = omega c / U, full chord",
    "ibpa": "alpha_n = alpha exp(i n sigma); blade n+1 above and downstream of blade n; "
            "sigma > 0 forward travelling wave (with rotation)",
    "cm": "C_M on 1/2 rho U^2 c^2 about x0, positive leading edge up, per rad of pitch or per unit "
          "h/c of plunge; Im(C_M) > 0 destabilising in pitch",
    "cl": "C_L on 1/2 rho U^2 c, positive +y, per rad of pitch or per unit h/c of plunge",
    "motion": "pitch alpha LE up about x0; plunge h normal to the chord, positive +y (towards "
              "blade n+1), in chords",
    "spacing": "odd blade 2m+1 at (2m+1-d) s: d > 0 makes the passage above even blades narrow",
    "damping": "i omega/omega_0 = d +- i nu, d > 0 unstable",
    "tip_timing": "blade j at casing angle phi + beta_0 - 2 pi j / N (passes a probe after "
                  "blade j - 1); arrival shifted by -w / cos(stagger) of tip travel for a "
                  "chord-normal tip displacement w; deflection positive along the rotation",
}


@dataclass(frozen=True)
class Scales:
    """Dimensional scales of a run: chord (m), relative speed (m/s), density (kg/m^3) or None.

    Everything inside is nondimensional (tau = U t / c, rad, C_M); t = tau c / U s, rates times
    U / c give rad/s, moments times 1/2 rho U^2 c^2 give N m per metre span (with a density).
    The default (c = 1 m, U = 1 m/s) makes seconds equal tau units."""

    chord_m: float = 1.0
    speed_m_s: float = 1.0
    density_kg_m3: float | None = None

    def __post_init__(self):
        optional = () if self.density_kg_m3 is None else ("density_kg_m3",)
        for name in ("chord_m", "speed_m_s") + optional:
            positive(name, getattr(self, name))

    @property
    def seconds_per_tau(self) -> float:
        return self.chord_m / self.speed_m_s

    @property
    def moment_unit(self) -> str:
        return "C_M" if self.density_kg_m3 is None else "N m/m"

    @property
    def moment_factor(self) -> float:
        if self.density_kg_m3 is None:
            return 1.0
        return 0.5 * self.density_kg_m3 * self.speed_m_s ** 2 * self.chord_m ** 2

    @property
    def lift_unit(self) -> str:
        """The lift's unit (bending and torsion): C_L, or N/m with a density."""
        return "C_L" if self.density_kg_m3 is None else "N/m"

    @property
    def lift_factor(self) -> float:
        """C_L -> the lift unit: 1, or 1/2 rho U^2 c (N per metre span) with a density."""
        if self.density_kg_m3 is None:
            return 1.0
        return 0.5 * self.density_kg_m3 * self.speed_m_s ** 2 * self.chord_m

    @property
    def dimensional(self) -> bool:
        """Scales given (not the nondimensional default c = 1 m, U = 1 m/s, no density): a
        bending displacement is then told in metres (h c), else on the chord (h/c)."""
        return self != Scales()

    @property
    def bending_unit(self) -> str:
        return "m" if self.dimensional else "h/c"

    @property
    def bending_factor(self) -> float:
        """h/c -> the bending unit: the chord (m) when dimensional, else 1."""
        return self.chord_m if self.dimensional else 1.0
