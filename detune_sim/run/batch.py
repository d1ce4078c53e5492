"""A run in memory (``run``: a SimulationRecord with every analysis; ``save`` writes it as .npz,
.mcap and .rrd) and the one-call Python face ``simulate(rotor, k, ...)``."""
import json

import numpy as np

from .. import __version__
from ..identify import damping_track, identify_decay, identify_noise
from ..timedomain import simulate as simulate_record
from .config import RunConfig
from .online import modal_basis, mode_band
from .outputs import FORMATS, check_outputs
from .setup import WORKERS, prepare
from .summary import (RunResult, bending_shares, locus_json, mode_summaries, references,
                      verdict)


def run(cfg: RunConfig, tables=None):
    """SimulationRecord with eigen and identified modes, the damping track, the references
    and the root locus.  tables: {Cascade: RotorAero} shared between calls (optional)."""
    from ..aero.tables import RotorAero
    rotor, k_ref = cfg.rotor, cfg.k_ref
    tables = {} if tables is None else tables
    key = rotor.cascade if rotor.dofs == 1 else (rotor.cascade, rotor.dofs)
    if key not in tables:                                # keyed by the full cascade
        tables[key] = RotorAero(rotor.cascade, rotor.n_blades, cfg.disc, cache_dir=cfg.cache,
                                dofs=rotor.dofs)
    aero = tables[key]
    ex = cfg.excite()
    rec = simulate_record(rotor.structure, aero, k_ref, cfg.dt, cfg.duration,
                          initial=ex.initial, kicks=ex.kicks, noise_intensity=ex.noise,
                          forcing=ex.forcing, seed=cfg.seed, scales=cfg.scales, workers=WORKERS)
    basis = modal_basis(rotor.structure, rec.params["fit"]["period"], rec.mode_shapes,
                        [m.label for m in rec.modes_eig])
    if cfg.excitation == "eo":
        rec.modes_identified = []
    else:
        options = {} if cfg.method == "noise" else {"band": mode_band(rotor.structure)}
        ident = identify_noise if cfg.method == "noise" else identify_decay
        rec.modes_identified = ident(rec.positions, cfg.dt, k_ref, basis, **options)
        if cfg.track_window < cfg.duration:
            rec.track = damping_track(rec.positions, cfg.dt, k_ref, cfg.track_window,
                                      method=cfg.method, basis=basis,
                                      seconds_per_tau=cfg.scales.seconds_per_tau, **options)
    rec.references = references(rotor.structure, aero, k_ref, rec.modes_eig, rec.mode_shapes)
    rec.bending_shares = bending_shares(rotor.structure, rec.mode_shapes)
    rec.root_locus = locus_json(rotor.structure, aero, k_ref)
    rec.params.update({"rotor": rotor.as_dict(), "case": rotor.paper_case(),
                       "rotor_name": rotor.name, "mach": rotor.cascade.mach, "k": k_ref,
                       "spacing_detuning": rotor.cascade.spacing_detuning,
                       "freq_detuning": float(np.ptp(rotor.structure.freq_ratio)),
                       "excitation": cfg.excitation, "detune_sim_version": __version__})
    return rec


def result_of(rec, files=()) -> RunResult:
    """The RunResult of an in-memory record (run())."""
    modes = mode_summaries(rec.modes_eig, rec.modes_identified, rec.references,
                           rec.bending_shares)
    return RunResult(modes=modes, verdict=verdict(modes), fit=rec.params.get("fit"),
                     files=[str(p) for p in files], rotor=rec.params.get("rotor"),
                     span_tau=[0.0, float(rec.tau[-1])],
                     duration_tau_requested=rec.params.get("duration_tau"),
                     samples=int(rec.tau.size), root_locus=rec.root_locus, record=rec)


def save(rec, prefix, overwrite=False, formats=FORMATS) -> list:
    """Write the record; refuses (before writing anything) if a target exists and not overwrite."""
    from ..telemetry import write_mcap, write_rrd

    paths = check_outputs(prefix, overwrite, formats)
    paths["npz"].parent.mkdir(parents=True, exist_ok=True)
    written = []
    if "npz" in formats:
        bending = {} if rec.bending is None else {
            "bending": rec.bending, "bending_velocity": rec.bending_velocity, "lift": rec.lift}
        np.savez_compressed(paths["npz"], time_s=rec.time_s, tau=rec.tau, angle=rec.angle,
                            velocity=rec.velocity, moment=rec.moment,
                            params=json.dumps(rec.params, default=float), **bending)
        written.append(paths["npz"])
    if "mcap" in formats:
        written.append(write_mcap(rec, paths["mcap"], overwrite=overwrite))
    if "rrd" in formats:
        written.append(write_rrd(rec, paths["rrd"], overwrite=overwrite))
    return written


def simulate(rotor, k=None, *, duration=400.0, out=None, overwrite=False, **options) -> RunResult:
    """One time-domain run of `rotor` at reduced frequency k (None: the rotor's operating k).

    options: RunConfig's (dt, excitation, blade, amplitude, ibpa_deg, noise, engine_order,
    seed, window, disc, cache).  With `out` (a prefix), streamed to OUT.parts/, OUT.mcap and
    OUT.rrd as `detune-sim run` does; without, in memory: the result's ``record`` holds every
    sample.  Worker processes never re-run the calling script (detune_sim.workers)."""
    from .streaming import stream
    cfg = RunConfig(rotor, k, duration, **options)
    if out is not None:
        return stream(cfg, out, overwrite=overwrite, setup=prepare(cfg))
    return result_of(run(cfg))
