"""The paper's five cases, the model's unknowns, and where their values come from.

The paper gives M = 1.15, k = 1.0 (design point), 12 blades, 8 % alternate frequency detuning and
13.3 % alternate spacing, and nothing else.  Everything below that the paper does not state is a
documented choice:
* geometry: a working default recalled for Verdon's cascade B, unverified (stagger 59.53 deg, gap 0.7889,
  elastic axis at mid-chord);
* mass ratio mu = 200: a 4 %-thick titanium plate in sea-level air, m/(pi rho b^2) =
  4500 * 0.04 / (pi * 1.225 / 4) ~ 190, rounded;  r_alpha = 1/sqrt(3): a uniform plate about
  mid-chord (I = m c^2/12 on m b^2);  g = 0 (the paper's eq. 6 allows it, its cases do not say);
* frequency detuning split +-delta/2 about the reference frequency (rotor.py);
* narrow passage: above the even blades (d > 0, conventions.py); the other arrangement is the
  sign flip and is reported by ``reproduce --narrow above-odd``.
``CALIBRATED`` moves the elastic axis to 0.3275 chord, where case 1 is neutral at k = 1: it then
has the paper's unstable window (about 1.0-1.25 against 1.0-1.3) but its critical wave is 150 deg,
not 60, and it is also unstable below k = 0.935; see README 'Reproducing the paper'.
"""
from dataclasses import asdict, dataclass, replace


from .geometry import Cascade
from .rotor import DEFAULT_DAMPING, DEFAULT_MASS_RATIO, DEFAULT_R_ALPHA, RotorStructure

N_BLADES = 12
DESIGN_K = 1.0
FREQ_DETUNING = 0.08
SPACING_DETUNING = 0.133


@dataclass(frozen=True)
class PaperCase:
    number: int
    title: str
    spacing: bool          # alternate spacing (aerodynamic detuning)
    frequency: bool        # alternate frequency (structural detuning)
    high: str = "odd"      # which set has the higher frequency

    def __post_init__(self):
        if self.high not in ("odd", "even"):
            raise ValueError(f"high must be 'odd' or 'even', got {self.high!r}")


CASES = {
    1: PaperCase(1, "tuned baseline", False, False),
    2: PaperCase(2, "alternate frequency detuning 8 %", False, True, "odd"),
    3: PaperCase(3, "alternate spacing 13.3 %", True, False),
    4: PaperCase(4, "both, odd blades high frequency", True, True, "odd"),
    5: PaperCase(5, "both, even blades high frequency", True, True, "even"),
}


@dataclass(frozen=True)
class ModelParameters:
    """The unknowns of the paper's rotor.  k_scale: our full-chord k = k_scale * the paper's k."""

    label: str
    mach: float = 1.15
    stagger_deg: float = 59.53
    gap: float = 0.7889
    x0: float = 0.5
    mass_ratio: float = DEFAULT_MASS_RATIO
    r_alpha: float = DEFAULT_R_ALPHA
    damping_g: float = DEFAULT_DAMPING
    narrow: str = "above-even"
    k_scale: float = 1.0
    provenance: str = ""

    def __post_init__(self):
        if self.narrow not in ("above-even", "above-odd"):
            raise ValueError(f"narrow must be 'above-even' or 'above-odd', got {self.narrow!r}")
        if not self.k_scale > 0:
            raise ValueError(f"k_scale must be > 0, got {self.k_scale}")

    def as_dict(self):
        return asdict(self)


DEFAULTS = ModelParameters(
    "documented defaults",
    provenance="geometry: a recollection of Verdon's cascade B (unverified; stagger 59.53 deg, "
               "solidity 1.268, mid-chord axis); mu, r_alpha from a 4 % titanium plate; g = 0")

CALIBRATED = ModelParameters(
    "calibrated on case 1 (x0 = 0.3275)", x0=0.3275,
    provenance="elastic axis where the tuned rotor is neutral at the design point k = 1 "
               "(brentq on max Im C_M(sigma_r), 0.32747 at 50 and 100 cells); the scan of "
               "x0, gap, stagger, k basis and stacking found nothing closer (README)")


def get_case(number) -> PaperCase:
    try:
        n = int(number)
    except (TypeError, ValueError):
        n = None
    if n not in CASES or float(number) != n:
        raise ValueError(f"case must be one of 1, 2, 3, 4, 5, got {number!r}")
    return CASES[n]


def build(number, params: ModelParameters = DEFAULTS, n_blades: int = N_BLADES,
          freq_detuning: float = FREQ_DETUNING, spacing_detuning: float = SPACING_DETUNING):
    """(Cascade, RotorStructure) of paper case ``number`` for the given parameters."""
    case = get_case(number)
    d = spacing_detuning if case.spacing else 0.0
    d = d if params.narrow == "above-even" else -d
    if case.spacing and n_blades % 2:
        raise ValueError(f"n_blades must be even for alternate spacing, got {n_blades}")
    cascade = Cascade(params.mach, params.stagger_deg, params.gap, params.x0, d)
    if case.frequency:
        structure = RotorStructure.alternate(n_blades, freq_detuning, case.high, params.mass_ratio,
                                             params.r_alpha, params.damping_g)
    else:
        structure = RotorStructure.tuned(n_blades, params.mass_ratio, params.r_alpha, params.damping_g)
    return cascade, structure


def with_overrides(params: ModelParameters, **kw) -> ModelParameters:
    return replace(params, **{k: v for k, v in kw.items() if v is not None})


def paper_rotor(number, params: ModelParameters = CALIBRATED):
    """Paper case `number` as a rotor.Rotor for the given parameters (CALIBRATED: the shipped
    detune_sim/rotors/caseN.toml describes the same machine; tests/test_rotor.py)."""
    from .rotor import Rotor
    cascade, structure = build(number, params)
    tag = "" if params is CALIBRATED else f" ({params.label})"
    return Rotor(cascade, structure, name=f"paper case {number}: {CASES[number].title}{tag}",
                 k=DESIGN_K)
