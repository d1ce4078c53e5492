"""Rotor node parameters: one dataclass, validation with a reason, and what a change re-plans.

The rotor is ``rotor_file`` (a rotor file, README "Your rotor") or, without one, the paper's
``case`` (1-5, detune_sim/rotors/caseN.toml).  The other model parameters override its fields:
``mach``, ``spacing_detuning`` (signed: d > 0 narrows the passages above the even blades),
``mass_ratio``, ``r_alpha``, ``damping_g`` (one value for every blade; NaN keeps the rotor's
per-blade values) and ``freq_detuning`` (alternate frequency detuning, ratios 1 +- delta/2 with
the rotor's stiffer set, odd by default; NaN keeps the rotor's frequencies).  Their defaults are
the rotor's own, so an unset parameter changes nothing.  Model fields re-plan the simulator
(rebuild: new aerodynamic fit); timing fields only re-discretise it (the fit is kept).
"""
import math
import os
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache

import numpy as np

from detune_sim.rotor import BendingTorsionStructure, Rotor, RotorStructure

from .model import model_spec

EXCITATIONS = ("none", "pluck", "noise")
AERO_MODELS = ("cascade", "synthetic")
MAX_PUBLISH_RATE_HZ = 2000.0
MAX_REAL_TIME_FACTOR = 1000.0
MODEL_FIELDS = ("rotor_file", "case", "mach", "k", "spacing_detuning", "freq_detuning",
                "mass_ratio", "r_alpha", "damping_g", "aero_model")
TIMING_FIELDS = ("publish_rate_hz", "real_time_factor")
PER_BLADE = {"mass_ratio": "mass_ratio", "r_alpha": "r_alpha", "damping_g": "damping"}

DESCRIPTIONS = {
    "rotor_file": "rotor file (TOML, README 'Your rotor'); empty: the paper's case",
    "case": "paper configuration 1-5 when no rotor_file (sets the detuning defaults and the "
            "stiffer blade set)",
    "mach": "relative inlet Mach number (> 1, axial Mach < 1)",
    "k": "reduced frequency omega_0 c / U of the operating point (> 0)",
    "spacing_detuning": "alternate spacing d, |d| < 1: gaps s(1 - d) above even blades, "
                        "s(1 + d) above odd ones",
    "freq_detuning": "alternate frequency detuning delta, ratios 1 +- delta/2, [0, 2); NaN: the "
                     "rotor's own frequencies",
    "mass_ratio": "mass ratio mu = m / (pi rho b^2) (> 0; NaN: the rotor's per-blade values)",
    "r_alpha": "radius of gyration on the semichord (> 0; NaN: the rotor's per-blade values)",
    "damping_g": "structural damping g (>= 0; NaN: the rotor's per-blade values)",
    "publish_rate_hz": f"JointState messages per wall-clock second (0, {MAX_PUBLISH_RATE_HZ:g}]",
    "real_time_factor": f"simulated seconds per wall-clock second (0, {MAX_REAL_TIME_FACTOR:g}]",
    "excitation": "none | pluck (blade 0 released from pluck_rad on start/reset) | noise",
    "pluck_rad": "excitation=pluck: the angle blade 0 is released from on start and reset "
                 "(rad, (0, 0.1]; 1e-4 lets a flutter grow for ~150 revolutions of tip timing)",
    "noise_intensity": "white-noise moment intensity S (C_M^2 tau, >= 0) for excitation=noise",
    "publish_clock": "publish the simulated time on /clock",
    "aero_model": "cascade (the paper's solver) | synthetic (model aerodynamics, fast)",
}


@lru_cache(maxsize=16)
def _read_rotor(path: str, mtime_ns: int) -> Rotor:
    return Rotor.from_toml(path)


def base_rotor(rotor_file: str, case: int) -> Rotor:
    """The rotor file's rotor (re-read when the file changes), else the paper case's."""
    if rotor_file:
        try:
            mtime = os.stat(rotor_file).st_mtime_ns
        except OSError:
            mtime = -1                       # from_toml names the problem
        return _read_rotor(rotor_file, mtime)
    return Rotor.paper(case)


def _alternate(freq: np.ndarray):
    """(detuning, high) if freq is the alternate pattern (or tuned: 0), else None."""
    n = freq.size
    if n % 2:
        return None
    for high in ("odd", "even"):
        detuning = 2.0 * ((freq[1] if high == "odd" else freq[0]) - 1.0)
        if not 0.0 <= detuning < 2.0:          # that set is the softer one: not this pattern
            continue
        if np.array_equal(RotorStructure.alternate(n, detuning, high).freq_ratio, freq):
            return float(round(detuning, 12)), high
    return None


def rotor_defaults(rotor: Rotor) -> dict:
    """The model parameters' values that leave `rotor` as it is."""
    st, c = rotor.structure, rotor.cascade
    alt = _alternate(st.freq_ratio)

    def one(a):
        return float(a[0]) if np.all(a == a[0]) else math.nan
    return {"mach": c.mach, "k": rotor.k_operating, "spacing_detuning": c.spacing_detuning,
            "freq_detuning": math.nan if alt is None else alt[0],
            **{name: one(getattr(st, attr)) for name, attr in PER_BLADE.items()}}


def case_defaults(case: int) -> dict:
    """The detuning parameters of paper case `case` (what setting `case` sets with it)."""
    d = rotor_defaults(Rotor.paper(case))
    return {"freq_detuning": d["freq_detuning"], "spacing_detuning": d["spacing_detuning"]}


_PAPER = rotor_defaults(Rotor.paper(1))


@dataclass(frozen=True)
class RotorParams:
    rotor_file: str = ""
    case: int = 1
    mach: float = _PAPER["mach"]
    k: float = 1.0
    spacing_detuning: float = 0.0
    freq_detuning: float = 0.0
    mass_ratio: float = _PAPER["mass_ratio"]
    r_alpha: float = _PAPER["r_alpha"]
    damping_g: float = _PAPER["damping_g"]
    publish_rate_hz: float = 100.0
    real_time_factor: float = 10.0
    excitation: str = "pluck"
    pluck_rad: float = 0.01
    noise_intensity: float = 1e-6
    publish_clock: bool = False
    aero_model: str = "cascade"

    def validate(self) -> "RotorParams":
        """Return self, or raise ValueError naming the bad value."""
        if self.case not in (1, 2, 3, 4, 5):
            raise ValueError(f"case must be one of 1, 2, 3, 4, 5, got {self.case!r}")
        for name in ("mach", "k", "spacing_detuning", "publish_rate_hz", "real_time_factor",
                     "noise_intensity"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
        for name in ("freq_detuning", *PER_BLADE):           # NaN: the rotor's own
            if math.isinf(getattr(self, name)):
                raise ValueError(f"{name} must be finite (or NaN: the rotor's own), got "
                                 f"{getattr(self, name)}")
        if self.k <= 0:
            raise ValueError(f"k must be > 0, got {self.k}")
        if not 0 < self.publish_rate_hz <= MAX_PUBLISH_RATE_HZ:
            raise ValueError(f"publish_rate_hz must be in (0, {MAX_PUBLISH_RATE_HZ:g}], "
                             f"got {self.publish_rate_hz}")
        if not 0 < self.real_time_factor <= MAX_REAL_TIME_FACTOR:
            raise ValueError(f"real_time_factor must be in (0, {MAX_REAL_TIME_FACTOR:g}], "
                             f"got {self.real_time_factor}")
        if self.excitation not in EXCITATIONS:
            raise ValueError(f"excitation must be one of {'|'.join(EXCITATIONS)}, "
                             f"got {self.excitation!r}")
        if self.noise_intensity < 0:
            raise ValueError(f"noise_intensity must be >= 0, got {self.noise_intensity}")
        if not 0 < self.pluck_rad <= 0.1:
            raise ValueError(f"pluck_rad must be in (0, 0.1] rad, got {self.pluck_rad}")
        if self.aero_model not in AERO_MODELS:
            raise ValueError(f"aero_model must be one of {'|'.join(AERO_MODELS)}, "
                             f"got {self.aero_model!r}")
        self.rotor()                                      # raises naming the bad value
        return self

    def rotor(self) -> Rotor:
        """The base rotor (rotor_file, else the paper case) with the parameters applied."""
        base = base_rotor(self.rotor_file, self.case)
        n = base.n_blades
        cascade = replace(base.cascade, mach=self.mach, spacing_detuning=self.spacing_detuning)
        if cascade.period == 2 and n % 2:
            raise ValueError(f"spacing_detuning needs an even blade count, the rotor has {n}")
        values = {attr: getattr(base.structure, attr) if math.isnan(getattr(self, name))
                  else np.full(n, getattr(self, name)) for name, attr in PER_BLADE.items()}
        freq = base.structure.freq_ratio
        if not math.isnan(self.freq_detuning):
            alt = _alternate(freq)
            high = alt[1] if alt is not None and alt[0] > 0 else "odd"
            freq = RotorStructure.alternate(n, self.freq_detuning, high).freq_ratio
        structure = RotorStructure(values["mass_ratio"], values["r_alpha"], freq,
                                   values["damping"])
        if base.structure.dofs != 1:           # a bending-torsion rotor file keeps its bending
            b = base.structure
            structure = BendingTorsionStructure.from_torsion(
                structure, b.bending_freq_ratio, b.x_alpha, b.bending_damping)
        return base.replace(cascade=cascade, structure=structure, k=self.k)

    def update(self, changes: dict) -> "RotorParams":
        """A validated copy with `changes` ({field: value}) applied."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}")
        return replace(self, **changes).validate()

    def replan(self, new: "RotorParams") -> str | None:
        """'model' if new needs a new aerodynamic fit, 'timing' a new time step, else None."""
        if any(getattr(self, f) != getattr(new, f) for f in MODEL_FIELDS):
            return "model"
        if any(getattr(self, f) != getattr(new, f) for f in TIMING_FIELDS):
            return "timing"
        return None

    def as_dict(self) -> dict:
        return asdict(self)
