"""SimulationRecord: what a time-domain run hands to telemetry, files and the ROS node.

Units: time ``tau`` nondimensional (U t / c); ``time_s`` seconds for the run's chord and speed;
angles in rad (positive leading edge up); velocities in rad/s; moments in N m per metre span
when chord/speed/density are given, else as C_M on 1/2 rho U^2 c^2 (``moment_unit`` says which).
A bending-torsion run also has bending (h on the chord, positive +y), its rate (chords per s) and
the lift (N per metre span, or C_L on 1/2 rho U^2 c: ``lift_unit``); None for torsion.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ModeEstimate:
    """One mode: damping d (paper eq. 8, > 0 unstable) and frequency omega/omega_0."""

    label: str
    damping: float
    frequency: float
    damping_std: float = float("nan")
    frequency_std: float = float("nan")


@dataclass
class DampingTrack:
    """Damping identified on sliding windows: arrays (n_windows, n_modes); time at window end."""

    time_s: np.ndarray
    labels: list
    damping: np.ndarray
    frequency: np.ndarray


@dataclass
class SimulationRecord:
    time_s: np.ndarray          # (nt,)
    tau: np.ndarray             # (nt,)
    angle: np.ndarray           # (nt, n_blades) rad
    velocity: np.ndarray        # (nt, n_blades) rad/s
    moment: np.ndarray          # (nt, n_blades)
    moment_unit: str
    params: dict                # case, mach, k, structure, detuning, versions ...
    modes_eig: list = field(default_factory=list)         # [ModeEstimate] from the model
    modes_identified: list = field(default_factory=list)  # [ModeEstimate] from the signals
    track: DampingTrack | None = None
    root_locus: dict | None = None   # {"ibpa_deg": [...], "damping": [...], "frequency": [...]}
    mode_shapes: np.ndarray | None = None   # (n_blades, n_modes) angle shapes of modes_eig
    references: dict | None = None   # label -> frequency-domain dampings (run.references)
    bending: np.ndarray | None = None           # (nt, n_blades) h/c (bending-torsion runs)
    bending_velocity: np.ndarray | None = None  # (nt, n_blades) d(h/c)/dt, 1/s
    lift: np.ndarray | None = None              # (nt, n_blades)
    lift_unit: str | None = None
    bending_shares: list | None = None          # each model mode's kinetic energy in bending

    @property
    def n_blades(self) -> int:
        return self.angle.shape[1]

    @property
    def positions(self) -> np.ndarray:
        """(nt, N) angles, or (nt, 2N) (h, alpha) of a bending-torsion run (identify's input)."""
        return self.angle if self.bending is None else np.concatenate([self.bending, self.angle],
                                                                      axis=1)
