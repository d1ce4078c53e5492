"""One time-domain run of a paper case: simulate, identify, save .npz / .mcap / .rrd.

The aerodynamics are the cascade solver's rotor matrices at the band's sample frequencies
(reproduce.RotorAero, cached per geometry), fitted by the Roger approximation of timedomain.rfa
over [0.5, 1.5] k_ref (the same band for every case, so cases sharing a geometry share samples).
"""
from dataclasses import dataclass, field
import json
from pathlib import Path

import numpy as np

from . import __version__
from .cases import CALIBRATED, ModelParameters, build, get_case
from .identify import ModalBasis, damping_track, identify_decay, identify_noise
from .aero.cascade import Discretisation
from .reproduce import SWEEP_DISC, RotorAero
from .stability import root_locus
from .timedomain import MAX_OMEGA_DT, EngineOrderForcing, Kick, Scales, pluck, random_state, simulate, travelling_wave

EXCITATIONS = ("pluck", "wave", "random", "kick", "noise", "eo")


@dataclass(frozen=True)
class RunConfig:
    """case 1-5; k: reference reduced frequency (paper's k, full chord); duration and dt in tau
    = U t / c; excitation one of EXCITATIONS with blade / amplitude / ibpa_deg / noise / eo;
    params: the model's unknowns (default: the set calibrated on case 1, as in reproduce)."""

    case: int = 5
    k: float = 1.0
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
    scales: Scales = field(default_factory=Scales)
    params: ModelParameters = CALIBRATED
    disc: Discretisation = SWEEP_DISC

    def __post_init__(self):
        get_case(self.case)
        if self.excitation not in EXCITATIONS:
            raise ValueError(f"excitation must be one of {', '.join(EXCITATIONS)}, got {self.excitation!r}")
        for name in ("k", "duration", "dt"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if self.dt >= self.duration:
            raise ValueError(f"dt = {self.dt} must be smaller than duration = {self.duration}")
        omega = self.k * self.params.k_scale * 1.1   # highest blade frequency (1.04) with margin
        if omega * self.dt > MAX_OMEGA_DT:
            raise ValueError(f"dt = {self.dt} is too coarse for the highest mode (omega dt must be "
                             f"<= {MAX_OMEGA_DT}): use dt <= {MAX_OMEGA_DT / omega:.3g}")


def _excite(cfg: RunConfig, n: int, k_ref: float):
    init, kicks, noise, forcing = None, (), 0.0, None
    if cfg.excitation == "pluck":
        init = pluck(n, cfg.blade, cfg.amplitude)
    elif cfg.excitation == "wave":
        init = travelling_wave(n, cfg.ibpa_deg, cfg.amplitude, k_ref)
    elif cfg.excitation == "random":
        init = random_state(n, cfg.amplitude, cfg.seed, k_ref)
    elif cfg.excitation == "kick":
        kicks = (Kick(0.0, cfg.blade, cfg.amplitude),)
    elif cfg.excitation == "noise":
        noise = cfg.noise
    else:
        forcing = EngineOrderForcing(cfg.engine_order, cfg.amplitude)
    return init, kicks, noise, forcing


def run(cfg: RunConfig, tables=None):
    """SimulationRecord with eigen and identified modes, the damping track and the root locus."""
    cascade, structure = build(cfg.case, cfg.params)
    n = structure.n_blades
    tables = {} if tables is None else tables
    aero = tables.setdefault(cascade, RotorAero(cascade, n, cfg.disc))  # keyed by the full cascade
    k_ref = cfg.params.k_scale * cfg.k
    init, kicks, noise, forcing = _excite(cfg, n, k_ref)
    rec = simulate(structure, aero, k_ref, cfg.dt, cfg.duration, initial=init, kicks=kicks,
                   noise_intensity=noise, forcing=forcing, seed=cfg.seed,
                   band=(0.5 * k_ref, 1.5 * k_ref), scales=cfg.scales)
    period = 2 if (cascade.period == 2 or np.ptp(structure.freq_ratio) > 0) else 1
    basis = ModalBasis.travelling_waves(n, period)
    angle = rec.angle
    method = "noise" if cfg.excitation in ("noise", "eo") else "decay"
    if cfg.excitation == "eo":
        rec.modes_identified = []
    else:
        ident = identify_noise if method == "noise" else identify_decay
        rec.modes_identified = ident(angle, cfg.dt, k_ref, basis)
        window = cfg.window or min(cfg.duration / 2, 40 * 2 * np.pi / k_ref)
        if window < cfg.duration:
            rec.track = damping_track(angle, cfg.dt, k_ref, window, method=method, basis=basis,
                                      seconds_per_tau=cfg.scales.seconds_per_tau)
    loc = root_locus(structure, aero, k_ref)
    rec.root_locus = {"k": float(loc.k), "ibpa_deg": np.asarray(loc.ibpa_deg).tolist(),
                      "damping": np.asarray(loc.damping).tolist(),
                      "frequency": np.asarray(loc.frequency).tolist(), "labels": list(loc.labels)}
    rec.params.update({"case": cfg.case, "mach": cascade.mach, "k": cfg.k,
                       "spacing_detuning": cascade.spacing_detuning,
                       "freq_detuning": float(np.ptp(structure.freq_ratio)),
                       "excitation": cfg.excitation, "model": cfg.params.as_dict(),
                       "detune_sim_version": __version__})
    return rec


def output_paths(prefix) -> dict:
    p = Path(prefix)
    return {ext: p.with_name(p.name + "." + ext) for ext in ("npz", "mcap", "rrd")}


FORMATS = ("npz", "mcap", "rrd")


def check_outputs(prefix, overwrite=False, formats=FORMATS) -> dict:
    """The output paths; FileExistsError if one exists and not overwrite (nothing is touched)."""
    paths = output_paths(prefix)
    existing = [str(paths[f]) for f in formats if paths[f].exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{', '.join(existing)} exist(s); pass --overwrite to replace")
    return paths


def save(rec, prefix, overwrite=False, formats=FORMATS) -> list:
    """Write the record; refuses (before writing anything) if a target exists and not overwrite."""
    from .telemetry import write_mcap, write_rrd

    paths = check_outputs(prefix, overwrite, formats)
    paths["npz"].parent.mkdir(parents=True, exist_ok=True)
    written = []
    if "npz" in formats:
        np.savez_compressed(paths["npz"], time_s=rec.time_s, tau=rec.tau, angle=rec.angle,
                            velocity=rec.velocity, moment=rec.moment,
                            params=json.dumps(rec.params, default=float))
        written.append(paths["npz"])
    if "mcap" in formats:
        written.append(write_mcap(rec, paths["mcap"], overwrite=overwrite))
    if "rrd" in formats:
        written.append(write_rrd(rec, paths["rrd"], overwrite=overwrite))
    return written


def summary(rec, written) -> dict:
    ident = {m.label: m for m in rec.modes_identified}
    modes = []
    for m in rec.modes_eig:
        i = ident.get(m.label)
        modes.append({"label": m.label, "damping_eig": m.damping, "frequency_eig": m.frequency,
                      "damping_identified": None if i is None else i.damping,
                      "damping_identified_std": None if i is None else i.damping_std,
                      "frequency_identified": None if i is None else i.frequency})
    return {"outputs": [str(p) for p in written], "modes": modes,
            "fit_max_rel_error": rec.params.get("fit_max_rel_error")}
