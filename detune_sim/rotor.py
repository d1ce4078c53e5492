"""The rotor: cascade geometry and flow (geometry.Cascade), per-blade structure in single-
degree-of-freedom torsion (paper eqs. 6-8) or in bending and torsion (``BendingTorsionStructure``),
dimensional scales and the operating reduced frequency; read from and written to a rotor file
(rotorfile.py).

Nondimensional per blade j: mass ratio mu_j = m_j/(pi rho b^2), radius of gyration r_alpha_j
(about the elastic axis, on the semichord b), natural-frequency ratio omega_alpha_j / omega_0,
structural damping g_j (the paper's ``1 + 2 i g`` stiffness).
Alternate detuning convention: the frequency ratios are 1 + delta/2 on the high set and
1 - delta/2 on the low set (the mean blade frequency is the reference omega_0, on which k is
based); ``high="odd"`` puts odd-numbered blades (1, 3, ...) on the high frequency.

Bending and torsion (two degrees of freedom per blade, the typical section).  Blade j plunges by
h_j (on the chord c, positive +y, towards blade j+1) and pitches by alpha_j (rad, leading edge
up, about the elastic axis); its centre of gravity lies x_alpha_j b aft of the axis, so a point
xi aft of the axis moves y = c h - xi alpha and the kinetic energy is
1/2 m c^2 h'^2 - S c h' alpha' + 1/2 I alpha'^2 with S = m x_alpha b.  Lagrange's equations,
with lift L (+y) and moment M (LE up) the generalised forces of h c and alpha:

    m c h'' - S alpha'' + m c omega_h^2 (1 + 2 i g_h) h = L,
    -S c h'' + I alpha'' + I omega_alpha^2 (1 + 2 i g_alpha) alpha = M.

The first row times c, both divided by pi rho b^4 (c = 2b; L c = 1/2 rho U^2 c^2 C_L and
M = 1/2 rho U^2 c^2 C_M, so the loads become (8/pi) (U/c)^2 [C_L; C_M]): with
q = (h, alpha), in time tau = U t / c and harmonic, exp(i omega t), at reduced frequency
k = omega c / U,

    M_s q'' + K q = (8/pi) [C_L; C_M],      M_s = mu [[4, -2 x_alpha], [-2 x_alpha, r_alpha^2]],
    K = diag(4 mu kappa_h^2 (1 + 2 i g_h), mu r_alpha^2 kappa_alpha^2 (1 + 2 i g_alpha)),

kappa = omega c / U of each uncoupled frequency (kappa = f k_ref, f = omega / omega_0).  In the
paper's form (divided by omega^2 instead, gamma = omega_0^2 / omega^2):

    (M_s + 8/(pi k^2) A(k)) q = gamma diag((1 + 2 i g) m f^2) q,   m = (4 mu, mu r_alpha^2),

A = [[C_L,h, C_L,alpha], [C_M,h, C_M,alpha]] (conventions.MOTIONS order).  With x_alpha = 0 and
A's cross terms C_L,alpha, C_M,h removed the rows decouple: the torsion row is eq. (7) exactly
and the bending row is the same equation with I -> 4 mu.  M_s is positive definite when
|x_alpha| < r_alpha.  A rotor's 2N degrees of freedom are ordered motion-major:
(h_0 .. h_(N-1), alpha_0 .. alpha_(N-1)), as aero.influence.rotor_motion_matrix.
"""
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from .conventions import Scales
from .geometry import Cascade

# Structural defaults, not given by the paper (provenance in cases.py): a 4 %-thick titanium plate
# in sea-level air (mu ~ 190, rounded), a uniform plate about mid-chord (r_alpha^2 = 1/3), g = 0.
DEFAULT_MASS_RATIO = 200.0
DEFAULT_R_ALPHA = float(1.0 / np.sqrt(3.0))
DEFAULT_DAMPING = 0.0


FIELDS = ("mass_ratio", "r_alpha", "freq_ratio", "damping")
BENDING_FIELDS = ("x_alpha", "bending_freq_ratio", "bending_damping")
TORSION, BENDING_TORSION = "torsion", "bending-torsion"      # [structure] model


@dataclass(frozen=True, eq=False)
class RotorStructure:
    """Per-blade structural description; arrays of length n_blades.  Equal (and hashed) by
    value: two structures are equal when every per-blade value is."""

    mass_ratio: np.ndarray
    r_alpha: np.ndarray
    freq_ratio: np.ndarray
    damping: np.ndarray

    def __post_init__(self):
        arrays = {}
        for name in FIELDS:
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

    def __eq__(self, other):
        if not isinstance(other, RotorStructure):
            return NotImplemented
        return all(np.array_equal(getattr(self, f), getattr(other, f)) for f in FIELDS)

    def __hash__(self):
        return hash(tuple(getattr(self, f).tobytes() for f in FIELDS))

    def as_dict(self) -> dict:
        """{mass_ratio, r_alpha, freq_ratio, damping: per-blade lists} (JSON, metadata)."""
        return {f: getattr(self, f).tolist() for f in FIELDS}

    def repeats(self, period: int) -> bool:
        """Is the structure unchanged when renumbered by `period` blades?"""
        props = np.stack([getattr(self, f) for f in FIELDS])
        return bool(np.allclose(np.roll(props, period, axis=1), props, rtol=1e-12, atol=0))

    @property
    def inertia(self) -> np.ndarray:
        """mu r_alpha^2 per blade: I_alpha / (pi rho b^4)."""
        return self.mass_ratio * self.r_alpha ** 2

    # the degree-of-freedom view shared with BendingTorsionStructure (one per blade here)
    model = TORSION
    dofs = 1

    @property
    def n_dofs(self) -> int:
        return self.n_blades

    @property
    def dof_mass(self) -> np.ndarray:
        """Uncoupled mass of each degree of freedom, I_alpha / (pi rho b^4) = mu r_alpha^2."""
        return self.inertia

    @property
    def dof_freq(self) -> np.ndarray:
        """omega / omega_0 of each degree of freedom."""
        return self.freq_ratio

    @property
    def dof_damping(self) -> np.ndarray:
        """Structural damping g of each degree of freedom."""
        return self.damping

    def mass_matrix(self) -> np.ndarray:
        """(N, N) diag(mu r_alpha^2)."""
        return np.diag(self.inertia)

    def vacuum_frequencies(self) -> np.ndarray:
        """omega / omega_0 of the modes without air (here the blade frequencies)."""
        return self.freq_ratio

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


@dataclass(frozen=True, eq=False)
class BendingTorsionStructure:
    """Per-blade structure in bending and torsion (module docstring); arrays of length n_blades.

    mass_ratio mu, r_alpha, freq_ratio omega_alpha / omega_0 and damping g_alpha as
    RotorStructure (the torsion part, ``torsion``); x_alpha: centre of gravity aft of the
    elastic axis on the semichord (|x_alpha| < r_alpha); bending_freq_ratio omega_h / omega_0;
    bending_damping g_h.  Degrees of freedom motion-major (h_0 .. h_(N-1), alpha_0 ..
    alpha_(N-1)).  Equal (and hashed) by value."""

    mass_ratio: np.ndarray
    r_alpha: np.ndarray
    freq_ratio: np.ndarray
    damping: np.ndarray
    x_alpha: np.ndarray
    bending_freq_ratio: np.ndarray
    bending_damping: np.ndarray

    model = BENDING_TORSION
    dofs = 2

    def __post_init__(self):
        torsion = RotorStructure(*(getattr(self, f) for f in FIELDS))     # validates those
        n = torsion.n_blades
        arrays = {}
        for name in BENDING_FIELDS:
            a = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite")
            arrays[name] = a
        n = max([n] + [a.size for a in arrays.values()])
        if torsion.n_blades not in (1, n):
            raise ValueError(f"torsion parameters have {torsion.n_blades} values, expected 1 or "
                             f"n_blades = {n}")
        for name in FIELDS:
            object.__setattr__(self, name, np.broadcast_to(getattr(torsion, name), (n,)).copy())
        for name, a in arrays.items():
            if a.size not in (1, n):
                raise ValueError(f"{name} has {a.size} values, expected 1 or n_blades = {n}")
            object.__setattr__(self, name, np.broadcast_to(a, (n,)).copy())
        if np.any(self.bending_freq_ratio <= 0):
            raise ValueError("bending_freq_ratio (omega_h/omega_0) must be > 0")
        if np.any(self.bending_damping < 0):
            raise ValueError("bending_damping g_h must be >= 0")
        if np.any(np.abs(self.x_alpha) >= self.r_alpha):
            raise ValueError("|x_alpha| must be < r_alpha (a positive definite mass matrix)")

    @classmethod
    def from_torsion(cls, torsion: RotorStructure, bending_freq_ratio, x_alpha=0.0,
                     bending_damping=0.0) -> "BendingTorsionStructure":
        """A bending mode added to a torsion structure (scalars or one value per blade)."""
        return cls(torsion.mass_ratio, torsion.r_alpha, torsion.freq_ratio, torsion.damping,
                   x_alpha, bending_freq_ratio, bending_damping)

    @property
    def torsion(self) -> RotorStructure:
        """The torsion part alone (x_alpha and bending dropped)."""
        return RotorStructure(*(getattr(self, f) for f in FIELDS))

    @property
    def n_blades(self) -> int:
        return self.freq_ratio.size

    @property
    def n_dofs(self) -> int:
        return 2 * self.n_blades

    @property
    def inertia(self) -> np.ndarray:
        """mu r_alpha^2 per blade: I_alpha / (pi rho b^4)."""
        return self.mass_ratio * self.r_alpha ** 2

    @property
    def dof_mass(self) -> np.ndarray:
        """(2N,) uncoupled masses: 4 mu (= m c^2 / (pi rho b^4), h on the chord), mu r_alpha^2."""
        return np.concatenate([4.0 * self.mass_ratio, self.inertia])

    @property
    def dof_freq(self) -> np.ndarray:
        """(2N,) omega_h / omega_0, omega_alpha / omega_0."""
        return np.concatenate([self.bending_freq_ratio, self.freq_ratio])

    @property
    def dof_damping(self) -> np.ndarray:
        """(2N,) g_h, g_alpha."""
        return np.concatenate([self.bending_damping, self.damping])

    def mass_matrix(self) -> np.ndarray:
        """(2N, 2N) M_s: diag(dof_mass) and -2 mu x_alpha between h_j and alpha_j."""
        n = self.n_blades
        m = np.diag(self.dof_mass)
        j = np.arange(n)
        m[j, n + j] = m[n + j, j] = -2.0 * self.mass_ratio * self.x_alpha
        return m

    def vacuum_frequencies(self) -> np.ndarray:
        """(2N,) omega / omega_0 of the coupled modes without air (sorted per blade)."""
        k = self.dof_mass * self.dof_freq ** 2
        n = self.n_blades
        out = []
        for j in range(n):
            idx = [j, n + j]
            m = self.mass_matrix()[np.ix_(idx, idx)]
            out.append(np.sqrt(np.linalg.eigvals(np.linalg.solve(m, np.diag(k[idx]))).real))
        return np.sort(np.concatenate(out))

    def _arrays(self):
        return [getattr(self, f) for f in FIELDS + BENDING_FIELDS]

    def __eq__(self, other):
        if not isinstance(other, BendingTorsionStructure):
            return NotImplemented
        return all(np.array_equal(a, b) for a, b in zip(self._arrays(), other._arrays()))

    def __hash__(self):
        return hash(tuple(a.tobytes() for a in self._arrays()))

    def as_dict(self) -> dict:
        """{model, the seven per-blade lists} (JSON, metadata)."""
        return {"model": self.model, **{f: getattr(self, f).tolist()
                                        for f in FIELDS + BENDING_FIELDS}}

    def repeats(self, period: int) -> bool:
        """Is the structure unchanged when renumbered by `period` blades?"""
        props = np.stack(self._arrays())
        return bool(np.allclose(np.roll(props, period, axis=1), props, rtol=1e-12, atol=0))


Structure = RotorStructure | BendingTorsionStructure


@dataclass(frozen=True, eq=False)
class Rotor:
    """One rotor, as a rotor file describes it (rotorfile.py): what every command takes.

    cascade: geometry and flow (Cascade; its spacing_detuning d > 0 narrows the passages above
    the even blades); structure: per-blade mass ratio, r_alpha, frequency ratio, g; name;
    scales: chord, speed, density for seconds and N m/m (default: nondimensional); k: the
    operating reduced frequency omega_0 c / U the commands use when none is given (None: 1.0).
    tip_timing: the rotor file's tip-timing rig (a tiptiming.config.TipTimingConfig), or None.
    source: the file it was read from (not part of equality).
    """

    cascade: Cascade
    structure: RotorStructure
    name: str = "rotor"
    scales: Scales = field(default_factory=Scales)
    k: float | None = None
    source: str | None = None
    tip_timing: object = None

    def __post_init__(self):
        if not isinstance(self.cascade, Cascade):
            raise TypeError(f"cascade must be a Cascade, got {type(self.cascade).__name__}")
        if not isinstance(self.structure, (RotorStructure, BendingTorsionStructure)):
            raise TypeError(f"structure must be a RotorStructure or BendingTorsionStructure, "
                            f"got {type(self.structure).__name__}")
        if self.n_blades < 2:
            raise ValueError(f"a rotor needs at least 2 blades, got {self.n_blades}")
        if self.cascade.period == 2 and self.n_blades % 2:
            raise ValueError(f"alternate spacing needs an even blade count, got "
                             f"{self.n_blades}")

    @property
    def n_blades(self) -> int:
        return self.structure.n_blades

    @property
    def dofs(self) -> int:
        """Degrees of freedom per blade: 1 (torsion) or 2 (bending and torsion)."""
        return self.structure.dofs

    @property
    def k_operating(self) -> float:
        """The reduced frequency to use when a command is given none."""
        return 1.0 if self.k is None else float(self.k)

    def _key(self):
        return (self.cascade, self.structure, self.name, self.scales, self.k, self.tip_timing)

    def __eq__(self, other):
        if not isinstance(other, Rotor):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def same_machine(self, other: "Rotor") -> bool:
        """Same geometry, flow and structure (whatever the name, scales and operating k)."""
        return self.cascade == other.cascade and self.structure == other.structure

    def replace(self, **changes) -> "Rotor":
        return replace(self, **changes)

    def as_dict(self) -> dict:
        """JSON description (run metadata, /rotor_config)."""
        c = self.cascade
        return {"name": self.name, "blades": self.n_blades, "mach": c.mach,
                "stagger_deg": c.stagger_deg, "gap": c.gap, "elastic_axis": c.x0,
                "spacing_detuning": c.spacing_detuning, "structure": self.structure.as_dict(),
                "scales": {"chord_m": self.scales.chord_m, "speed_m_s": self.scales.speed_m_s,
                           "density_kg_m3": self.scales.density_kg_m3},
                "k": self.k, "source": self.source, "paper_case": self.paper_case(),
                "tip_timing": None if self.tip_timing is None else self.tip_timing.as_dict()}

    # ------------------------------------------------------------------ files

    @classmethod
    def from_toml(cls, path) -> "Rotor":
        """The rotor of a rotor file (errors.BadInput naming the file, line and key)."""
        from . import rotorfile
        return rotorfile.read(path)

    @classmethod
    def from_text(cls, text: str, source: str = "<rotor>") -> "Rotor":
        from . import rotorfile
        return rotorfile.loads(text, source)

    def to_toml(self) -> str:
        """The rotor file's text; Rotor.from_text(r.to_toml()) == r."""
        from . import rotorfile
        return rotorfile.dumps(self)

    @classmethod
    def paper(cls, case: int) -> "Rotor":
        """The paper's case 1-5 as shipped (detune_sim/rotors/caseN.toml, calibrated set)."""
        return _paper(int(paper_case_file(case).stem[4:]))

    def paper_case(self) -> int | None:
        """The paper case (1-5) whose shipped rotor file describes the same machine, if any."""
        for n in PAPER_CASES:
            if self.same_machine(Rotor.paper(n)):
                return n
        return None


@lru_cache(maxsize=None)
def _paper(n: int) -> Rotor:
    return Rotor.from_toml(ROTORS_DIR / f"case{n}.toml")


ROTORS_DIR = Path(__file__).with_name("rotors")
PAPER_CASES = (1, 2, 3, 4, 5)


def paper_case_file(case) -> Path:
    """detune_sim/rotors/caseN.toml; ValueError naming --case if N is not 1-5."""
    try:
        n = int(case)
    except (TypeError, ValueError):
        n = None
    if n not in PAPER_CASES or float(case) != n:
        raise ValueError(f"case must be one of 1, 2, 3, 4, 5, got {case!r}")
    return ROTORS_DIR / f"case{n}.toml"
