"""One time-domain run of a paper case: simulate, identify, save .npz / .mcap / .rrd.

The aerodynamics are the cascade solver's rotor matrices on the lattice of the fit band
(aero.tables.RotorAero, cached in memory and on disk), fitted per cell-phase group by
timedomain.rfa.  Beside the model's eigenvalues and the identified modes, every mode carries
the frequency-domain references computed from the same tables: the p-k root, the k-method
(paper eq. 8 at k = k_ref) and the exact root of the continued aerodynamics (continuation.py),
which is what the time-domain eigenvalues converge to.
"""
from dataclasses import dataclass, field
import json
from pathlib import Path

import numpy as np

from . import __version__
from .cases import CALIBRATED, ModelParameters, build, get_case
from .identify import ModalBasis, damping_track, identify_decay, identify_noise
from .aero.cascade import Discretisation
from .aero.resonance import resonance_crossings
from .aero.tables import SWEEP_DISC, RotorAero
from .stability import k_method, p_k_method, root_locus, tabulated_aero
from .timedomain import MAX_OMEGA_DT, EngineOrderForcing, Kick, Scales, pluck, random_state, simulate, travelling_wave

WORKERS = 2               # processes for missing table samples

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
    cache: object = "default"     # aero.tables cache directory, "default" or None (memory only)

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
    if cascade not in tables:                            # keyed by the full cascade
        tables[cascade] = RotorAero(cascade, n, cfg.disc, cache_dir=cfg.cache)
    aero = tables[cascade]
    k_ref = cfg.params.k_scale * cfg.k
    init, kicks, noise, forcing = _excite(cfg, n, k_ref)
    rec = simulate(structure, aero, k_ref, cfg.dt, cfg.duration, initial=init, kicks=kicks,
                   noise_intensity=noise, forcing=forcing, seed=cfg.seed, scales=cfg.scales,
                   workers=WORKERS)
    period = rec.params["fit"]["period"]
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
    rec.references = references(structure, aero, k_ref, rec)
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


def references(structure, aero, k_ref, rec) -> dict:
    """{label: {damping_pk, frequency_pk, damping_k_method, frequency_k_method, damping_exact,
    frequency_exact, exact_converged}} of the frequency-domain references, matched to the model's
    modes by shape and frequency.  p-k and the continuation use the table samples of the fit band
    (cubic spline between them for p-k)."""
    from scipy.optimize import linear_sum_assignment

    from .continuation import continued_roots

    ks = np.array(sorted(k for k in aero.cache if rec.params["fit"]["band"][0] <= k
                         <= rec.params["fit"]["band"][1]))
    table = tabulated_aero(ks, [aero(k) for k in ks])
    pk = p_k_method(structure, table, k_ref)
    km = k_method(structure, aero, k_ref)
    exact = continued_roots(structure, aero, k_ref, branch_points=resonance_crossings(
        aero.cascade, structure.n_blades, 0.5 * k_ref, 1.6 * k_ref), aero_many=aero.many)
    labels = [m.label for m in rec.modes_eig]
    p_model = np.array([complex(m.damping, m.frequency) for m in rec.modes_eig])
    shapes = rec.mode_shapes
    out = {lab: {} for lab in labels}
    for name, shapes_r, p_r in (("pk", pk.shapes, pk.p), ("k_method", km.shapes, km.p),
                                ("exact", exact.shapes, exact.p)):
        mac = np.abs(shapes.conj().T @ shapes_r) ** 2 / (
            np.linalg.norm(shapes, axis=0)[:, None] ** 2 * np.linalg.norm(shapes_r, axis=0)[None] ** 2)
        cost = (1.0 - mac) + np.abs(p_model[:, None] - p_r[None, :]) / 1e-2
        rows, cols = linear_sum_assignment(cost)
        for i, j in zip(rows, cols):
            out[labels[i]][f"damping_{name}"] = float(p_r[j].real)
            out[labels[i]][f"frequency_{name}"] = float(p_r[j].imag)
            if name == "exact":
                out[labels[i]]["exact_converged"] = bool(exact.converged[j])
                out[labels[i]]["exact_estimate"] = float(exact.estimate[j])
    return out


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
    """The run's JSON summary: outputs, modes (every damping with its source), fit, verdict."""
    ident = {m.label: m for m in rec.modes_identified}
    refs = getattr(rec, "references", None) or {}
    modes = []
    for m in rec.modes_eig:
        i = ident.get(m.label)
        modes.append({"label": m.label, "damping_eig": m.damping, "frequency_eig": m.frequency,
                      "damping_identified": None if i is None else i.damping,
                      "damping_identified_std": None if i is None else i.damping_std,
                      "frequency_identified": None if i is None else i.frequency,
                      **refs.get(m.label, {})})
    least = max(modes, key=lambda m: m["damping_eig"])
    verdict = {"stable": bool(least["damping_eig"] < 0), "least_stable": least["label"],
               "damping_eig": least["damping_eig"],
               "damping_exact": least.get("damping_exact"), "damping_pk": least.get("damping_pk")}
    return {"outputs": [str(p) for p in written], "modes": modes, "fit": rec.params.get("fit"),
            "verdict": verdict}


def verdict_line(out) -> str:
    """One line: STABLE / UNSTABLE, the least-stable mode and its d."""
    v = out["verdict"]
    exact = "" if v.get("damping_exact") is None else f", exact root {v['damping_exact']:+.3e}"
    return (f"{'STABLE' if v['stable'] else 'UNSTABLE'}: least-stable mode {v['least_stable']}, "
            f"d = {v['damping_eig']:+.3e} (time-domain model{exact})")
