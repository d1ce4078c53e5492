"""Rotor node parameters: one dataclass, validation with a reason, and what a change re-plans.

``case`` (1-5, the paper's configurations) supplies the defaults of the detuning parameters and
which blade set is stiffer; ``mach``, ``k`` (reduced frequency omega_0 c / U), the detunings and
the structure override it.  Model fields re-plan the simulator (rebuild: new aerodynamic fit);
timing fields only re-discretise it (the fit is kept).
"""
import math
from dataclasses import asdict, dataclass, fields, replace

from detune_sim.cases import get_case

from .model import BASE, case_spec

EXCITATIONS = ("none", "pluck", "noise")
AERO_MODELS = ("cascade", "synthetic")
MAX_PUBLISH_RATE_HZ = 2000.0
MAX_REAL_TIME_FACTOR = 1000.0
MODEL_FIELDS = ("case", "mach", "k", "spacing_detuning", "freq_detuning", "mass_ratio",
                "r_alpha", "damping_g", "aero_model")
TIMING_FIELDS = ("publish_rate_hz", "real_time_factor")

DESCRIPTIONS = {
    "case": "paper configuration 1-5 (sets the detuning defaults and the stiffer blade set)",
    "mach": "relative inlet Mach number (> 1, axial Mach < 1)",
    "k": "reduced frequency omega_0 c / U of the operating point (> 0)",
    "spacing_detuning": "alternate spacing d, |d| < 1: gaps s(1 - d) above even blades, "
                        "s(1 + d) above odd ones",
    "freq_detuning": "alternate frequency detuning delta, ratios 1 +- delta/2, [0, 2)",
    "mass_ratio": "mass ratio mu = m / (pi rho b^2) (> 0)",
    "r_alpha": "radius of gyration on the semichord (> 0)",
    "damping_g": "structural damping g (>= 0)",
    "publish_rate_hz": f"JointState messages per wall-clock second (0, {MAX_PUBLISH_RATE_HZ:g}]",
    "real_time_factor": f"simulated seconds per wall-clock second (0, {MAX_REAL_TIME_FACTOR:g}]",
    "excitation": "none | pluck (blade 0 released from PLUCK_RAD on start/reset) | noise",
    "noise_intensity": "white-noise moment intensity S (C_M^2 tau, >= 0) for excitation=noise",
    "publish_clock": "publish the simulated time on /clock",
    "aero_model": "cascade (the paper's solver) | synthetic (model aerodynamics, fast)",
}


@dataclass(frozen=True)
class RotorParams:
    case: int = 1
    mach: float = BASE.mach
    k: float = 1.0
    spacing_detuning: float = 0.0
    freq_detuning: float = 0.0
    mass_ratio: float = BASE.mass_ratio
    r_alpha: float = BASE.r_alpha
    damping_g: float = BASE.damping_g
    publish_rate_hz: float = 100.0
    real_time_factor: float = 10.0
    excitation: str = "pluck"
    noise_intensity: float = 1e-6
    publish_clock: bool = False
    aero_model: str = "cascade"

    def validate(self) -> "RotorParams":
        """Return self, or raise ValueError naming the bad value."""
        get_case(self.case)
        for name in ("mach", "k", "spacing_detuning", "freq_detuning", "mass_ratio", "r_alpha",
                     "damping_g", "publish_rate_hz", "real_time_factor", "noise_intensity"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)}")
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
        if self.aero_model not in AERO_MODELS:
            raise ValueError(f"aero_model must be one of {'|'.join(AERO_MODELS)}, "
                             f"got {self.aero_model!r}")
        spec = case_spec(self)
        spec.cascade(), spec.structure()                  # each raises naming the bad value
        return self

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
