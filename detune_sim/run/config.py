"""What one time-domain run is: a rotor, its operating point and the excitation (RunConfig)."""
from dataclasses import dataclass

import numpy as np

from ..aero.cascade import Discretisation
from ..aero.tables import SWEEP_DISC
from ..rotor import Rotor
from ..timedomain import MAX_OMEGA_DT, EngineOrderForcing, Kick, pluck, random_state, \
    travelling_wave
from ..timedomain.excitation import EXCITATIONS
from ..tiptiming.config import rig_scales
from ..tiptiming.rig import Rig

MODE_MARGIN = 1.06     # a structural mode's frequency over its blade's, at most (the dt check)


@dataclass(frozen=True)
class Excitation:
    """What starts the motion: an initial state, impulsive kicks at tau = 0, white-noise
    moments of intensity `noise` (C_M^2 tau), an engine-order forcing."""

    initial: object = None
    kicks: tuple = ()
    noise: float = 0.0
    forcing: EngineOrderForcing | None = None


@dataclass(frozen=True)
class RunConfig:
    """rotor: what is simulated (rotor.Rotor; its scales give seconds and N m/m; its
    tip_timing, when set, adds a virtual tip-timing rig, and a rotor without [scales] then runs
    at a rig's, tiptiming.config.rig_scales); k: reference reduced frequency omega_0 c / U
    (None: the rotor's operating k); duration and dt in tau = U t / c; excitation one of
    EXCITATIONS with blade / amplitude / ibpa_deg / noise / engine_order / seed (also the
    tip-timing noise's seed when its rig gives none); window: the damping track's window (tau;
    None: automatic); disc: the aerodynamic tables' discretisation; cache: their directory,
    "default" or None (memory).  A rig is checked here: probes that resolve the nodal
    diameter, enough revolutions in the duration (errors.BadInput)."""

    rotor: Rotor
    k: float | None = None
    duration: float = 400.0
    dt: float = 0.05
    excitation: str = "pluck"
    blade: int = 0
    amplitude: float = 0.01
    ibpa_deg: float = 60.0
    noise: float = 1e-6
    engine_order: int = 3
    seed: int = 1
    window: float | None = None
    disc: Discretisation = SWEEP_DISC
    cache: object = "default"

    def __post_init__(self):
        if not isinstance(self.rotor, Rotor):
            raise TypeError(f"rotor must be a detune_sim Rotor, got {type(self.rotor).__name__}")
        if self.excitation not in EXCITATIONS:
            raise ValueError(f"excitation must be one of {', '.join(EXCITATIONS)}, "
                             f"got {self.excitation!r}")
        for name in ("k_ref", "duration", "dt"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name.removesuffix('_ref')} must be finite and > 0, got {v}")
        if self.dt >= self.duration:
            raise ValueError(f"dt = {self.dt} must be smaller than duration = {self.duration}")
        n = self.rotor.n_blades
        if self.excitation in ("pluck", "kick") and not (
                int(self.blade) == self.blade and 0 <= self.blade < n):
            raise ValueError(f"blade must be an integer in [0, {n - 1}], got {self.blade}")
        if self.window is not None and not (np.isfinite(self.window) and
                                            0 < self.window < self.duration):
            raise ValueError(f"window must be in (0, duration = {self.duration}), got "
                             f"{self.window}")
        omega = self.k_ref * MODE_MARGIN * float(self.rotor.structure.freq_ratio.max())
        if omega * self.dt > MAX_OMEGA_DT:
            raise ValueError(f"dt = {self.dt} is too coarse for the highest mode (omega dt must be "
                             f"<= {MAX_OMEGA_DT}): use dt <= {MAX_OMEGA_DT / omega:.3g}")
        if self.rotor.tip_timing is not None:
            object.__setattr__(self, "rotor", self.rotor.replace(
                scales=rig_scales(self.rotor.scales)))
            self.rig.check(self.duration)

    @property
    def rig(self) -> Rig | None:
        """The tip-timing rig at this operating point (None without one)."""
        if self.rotor.tip_timing is None:
            return None
        return Rig.of(self.rotor.tip_timing, self.k_ref, self.scales.seconds_per_tau)

    @property
    def k_ref(self) -> float:
        """The reference reduced frequency omega_0 c / U of the run."""
        return self.rotor.k_operating if self.k is None else float(self.k)

    @property
    def scales(self):
        return self.rotor.scales

    @property
    def method(self) -> str:
        """How the modes are identified: 'noise' under random forcing, else 'decay'."""
        return "noise" if self.excitation in ("noise", "eo") else "decay"

    @property
    def track_window(self) -> float:
        """The damping track's window (tau): 40 reference periods, at most half the run."""
        return self.window or min(self.duration / 2, 40 * 2 * np.pi / self.k_ref)

    def excite(self) -> Excitation:
        n, k_ref = self.rotor.n_blades, self.k_ref
        both = self.rotor.dofs == 2             # bending and torsion: both motions, h/c = rad
        if self.excitation == "pluck":
            return Excitation(initial=pluck(n, self.blade, self.amplitude,
                                            self.amplitude if both else None))
        if self.excitation == "wave":
            return Excitation(initial=travelling_wave(n, self.ibpa_deg, self.amplitude, k_ref,
                                                      both))
        if self.excitation == "random":
            return Excitation(initial=random_state(n, self.amplitude, self.seed, k_ref, both))
        if self.excitation == "kick":
            return Excitation(kicks=(Kick(0.0, self.blade, self.amplitude),))
        if self.excitation == "noise":
            return Excitation(noise=self.noise)
        return Excitation(forcing=EngineOrderForcing(self.engine_order, self.amplitude))
