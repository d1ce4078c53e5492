"""``stream``: what ``detune-sim run`` does.  Set up, simulate in blocks into the sinks (each
block written as it is produced), identify online, analyse at the end.  Memory is bounded by
the block, the part and the identification window, whatever the duration.

A signal (with ``guard`` installed) during the set-up raises RunInterrupted (nothing written);
during the simulation it ends the run after the current block, and the files are finished with
what was simulated; during the final analysis the analysis is dropped.  A failing analysis step
is a warning, never a lost simulation.
"""
import time
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .. import __version__
from ..interrupts import RUN_STARTING
from ..record import ModeEstimate
from ..telemetry.mcap_writer import bending_units
from ..timedomain.simulator import _block as output_block
from ..timedomain.statespace import spurious_growth
from ..tiptiming.probes import TipSection
from .config import MODE_MARGIN, RunConfig
from .online import OnlineIdentification, modal_basis, mode_band
from .outputs import STREAM_FORMATS, check_outputs, check_space, estimate_size
from .parts import PART_SAMPLES
from .setup import Setup, prepare
from .signals import RunInterrupted, SignalGuard
from .sinks import (RERUN_SAMPLES_PER_PERIOD, Block, FoxgloveSink, RunEnd, RunStart, Sinks,
                    rerun_decimation)
from .summary import (RunResult, bending_shares, identification_doubts, locus_json,
                      mode_summaries, references, verdict)
from .tip_timing import TipTimingSink

BLOCK_STEPS = 5_000         # steps per simulated block: ~0.05-0.1 s, the interrupt latency
ID_SPAN_TAU = 500.0         # the summary's identification: the first ID_SPAN_TAU of the run


def stream(cfg: RunConfig, prefix, *, overwrite=False, guard: SignalGuard | None = None,
           progress=None, setup_progress=None, block_steps=BLOCK_STEPS,
           part_samples=PART_SAMPLES, max_size=None, setup: Setup | None = None,
           foxglove=None, foxglove_wait: float = float("inf")) -> RunResult:
    """Simulate cfg and write PREFIX.parts/, PREFIX.mcap and PREFIX.rrd block by block.

    progress(tau, tau_total, bytes_written) after each block; setup_progress(done, total) per
    aerodynamic table sample.  foxglove: a telemetry.foxglove_live.LiveView to serve live
    (started after the set-up, left running for the caller to stop); the simulation starts
    when a client subscribes to /blade_states or after foxglove_wait s."""
    guard = guard or SignalGuard()
    try:            # until the sinks exist, a signal leaves nothing: RunInterrupted says so
        paths = check_outputs(prefix, overwrite, STREAM_FORMATS)
        n_total = int(round(cfg.duration / cfg.dt))
        step = rerun_decimation(cfg.dt, cfg.k_ref,
                                [MODE_MARGIN * cfg.rotor.structure.freq_ratio.max()])
        # bending and torsion: 2N series of each (the parts' columns, the joints, the dashboard)
        check_space(paths["mcap"], estimate_size(n_total + 1, cfg.rotor.n_blades * cfg.rotor.dofs,
                                                 step)["total"], max_size)
        setup = setup or set_up(cfg, guard, setup_progress)
        t_start = time.perf_counter()
        sim = setup.sim
        n_steps = int(round(cfg.duration / sim.dt_tau))
        with guard.deferred():      # a signal from here on stops the run after its first block
            tip = tip_timing_sink(cfg)
            start = run_start(cfg, setup, n_steps, tip)
            live = None if foxglove is None else FoxgloveSink(foxglove, foxglove_wait,
                                                               lambda: guard.stopped)
            sinks, ident = Sinks(paths, overwrite, part_samples, live, tip), None
    except KeyboardInterrupt:
        raise RunInterrupted(RUN_STARTING, guard.signum) from None
    try:
        with guard.deferred():
            sinks.start(start)
            ident = _online(cfg, setup, n_steps, start)
            fault = _simulate(setup, sinks, ident, guard, n_steps, block_steps, progress)
        done = _analyse(setup, ident, sinks, guard, n_steps, fault)
        result = _result(cfg, setup, sinks, ident, done, start, n_steps, guard, t_start)
        with guard.deferred():
            sinks.finish(RunEnd(
                final={"span_tau": result.span_tau, "duration_tau": result.span_tau[1],
                       "duration_tau_requested": result.duration_tau_requested,
                       "interrupted": result.interrupted, "warnings": result.warnings,
                       "io_fault": result.io_fault},
                result=result.as_json(), end_s=result.span_tau[1] * cfg.scales.seconds_per_tau,
                locus=done.locus, modes_eig=sim.eigen_modes(),
                modes_identified=done.identified))
        return result
    finally:
        with guard.deferred():
            if ident is not None:
                ident.close(kill=True)
            sinks.close()


def set_up(cfg: RunConfig, guard: SignalGuard, progress=None) -> Setup:
    """prepare(cfg), turning a signal into RunInterrupted (nothing written)."""
    try:
        setup = prepare(cfg, progress)     # forks table workers: before any threads
        _warm_imports()
    except KeyboardInterrupt:
        raise RunInterrupted("interrupted during the set-up (aerodynamic tables and fit; "
                             "the table samples computed so far are cached): nothing "
                             "simulated, no files written", guard.signum) from None
    if guard.stopped:
        raise RunInterrupted("interrupted during the set-up: nothing simulated, no files "
                             "written", guard.signum)
    return setup


def run_params(cfg: RunConfig, setup: Setup, n_steps: int) -> dict:
    """The run's parameters (every sink's metadata), as simulate() records them plus the
    rotor, the excitation and the versions."""
    sim, scales, rotor, ex = setup.sim, cfg.scales, setup.rotor, setup.excitation
    to_s = scales.seconds_per_tau
    return {
        "k_ref": float(setup.k_ref), "dt_tau": sim.dt_tau, "duration_tau": n_steps * sim.dt_tau,
        "duration_tau_requested": n_steps * sim.dt_tau,
        "omega_0_rad_s": float(setup.k_ref) / to_s, "period": sim.model.period,
        "fit": {**sim.fit.as_json(), "n_states": sim.model.n_states},
        "structure": rotor.structure.as_dict(),
        "initial": None if ex.initial is None else {
            "angle": ex.initial.angle.tolist(), "rate": ex.initial.rate.tolist(),
            **({"bending": ex.initial.bending_or_zero.tolist(),
                "bending_rate": ex.initial.bending_rate_or_zero.tolist()}
               if ex.initial.has_bending else {})},
        "kicks": [asdict(k) for k in ex.kicks], "noise_intensity": float(ex.noise),
        "forcing": None if ex.forcing is None else asdict(ex.forcing), "seed": cfg.seed,
        "scales": asdict(scales), "seconds_per_tau": to_s,
        "structural_damping": "equivalent viscous 2 g kappa alpha' (exact at the blade frequency)",
        "rotor": rotor.as_dict(), "case": rotor.paper_case(), "rotor_name": rotor.name,
        "mach": rotor.cascade.mach, "k": cfg.k_ref,
        "spacing_detuning": rotor.cascade.spacing_detuning,
        "freq_detuning": float(np.ptp(rotor.structure.freq_ratio)),
        "excitation": cfg.excitation, "disc": asdict(cfg.disc),
        "detune_sim_version": __version__,
    }


def tip_timing_sink(cfg: RunConfig) -> TipTimingSink | None:
    """The run's tip-timing rig when its rotor has one (RunConfig checked it), else None."""
    if cfg.rig is None:
        return None
    return TipTimingSink(cfg.rig, TipSection.from_cascade(cfg.rotor.cascade,
                                                          cfg.scales.chord_m),
                         cfg.rotor.n_blades, seed=cfg.seed, bending=cfg.rotor.dofs != 1)


def run_start(cfg: RunConfig, setup: Setup, n_steps: int,
              tip: TipTimingSink | None = None) -> RunStart:
    sim = setup.sim
    eig = sim.eigen_modes()
    eig_args = ([m.label for m in eig], [m.damping for m in eig], [m.frequency for m in eig])
    rr_step = rerun_decimation(sim.dt_tau, setup.k_ref, eig_args[2])
    params = run_params(cfg, setup, n_steps)
    params["records"] = {
        "mcap": "every sample (the record)", "parts": "every sample (the record)",
        "rrd": f"dashboard: blade angle and moment every {rr_step} sample(s) (>= "
               f"{RERUN_SAMPLES_PER_PERIOD} per period of the highest mode) and the last one"}
    params["rrd_decimation"] = rr_step
    if tip is not None:
        tip.shapes = sim.modes.shapes if sim.dofs != 1 else None
        params["tip_timing"] = tip.rig.describe()
        params["records"]["tip_timing"] = ("MCAP /tip_timing/*: every revolution, stamped at "
                                           "its end")
    bending = None
    if sim.dofs != 1:
        bending = bending_units(cfg.scales)
        params["records"]["parts"] += ("; bending (h/c), bending_velocity (1/s) and lift "
                                       f"({cfg.scales.lift_unit}) beside angle, velocity, moment")
        params["records"]["mcap"] += (f"; joints blade_NN/bending ({bending['position']}) "
                                      "and blade_NN/torsion (rad)")
        params["records"]["rrd"] = params["records"]["rrd"].replace(
            "blade angle and moment", f"blade angle, bending ({bending['position']}), lift and "
            "moment")
    return RunStart(params, sim.n_blades, cfg.scales.moment_unit,
                    n_steps * sim.dt_tau * cfg.scales.seconds_per_tau, eig_args, rr_step,
                    None if tip is None else tip.metadata, bending)


def _online(cfg, setup, n_steps, start) -> OnlineIdentification | None:
    """The online identification (none under engine-order forcing: a forced response)."""
    if cfg.excitation == "eo":
        return None
    sim, dt, window = setup.sim, setup.sim.dt_tau, cfg.track_window
    labels, damping, frequency = start.eig
    return OnlineIdentification(
        sim.n_blades * sim.dofs, dt, setup.k_ref,
        modal_basis(setup.structure, sim.model.period, sim.modes.shapes, sim.modes.labels),
        cfg.method, window, window / 2,
        min(n_steps + 1, int(round(min(ID_SPAN_TAU, cfg.duration) / dt)) + 1),
        {lab: complex(d, f) for lab, d, f in zip(labels, damping, frequency)},
        cfg.scales.seconds_per_tau, track=window < cfg.duration,
        band=mode_band(setup.structure))


def _simulate(setup, sinks, ident, guard, n_steps, block_steps, progress) -> OSError | None:
    """Step until n_steps or a signal; every block to the sinks and the identification.  A
    failed write (a full disk) ends the run like a signal: it is returned, the files keep what
    reached them."""
    try:
        _step(setup, sinks, ident, guard, n_steps, block_steps, progress)
    except OSError as exc:
        return exc
    return None


def _step(setup, sinks, ident, guard, n_steps, block_steps, progress):
    sim, n, scales = setup.sim, setup.sim.n_blades, setup.rotor.scales
    to_s, factor = scales.seconds_per_tau, scales.moment_factor

    def emit(b):
        block = Block(b.tau, b.tau * to_s, b.angle, b.velocity / to_s, b.moment * factor)
        if b.bending is not None:        # h/c, 1/s and the lift unit (the record's)
            block = replace(block, bending=b.bending, bending_velocity=b.bending_velocity / to_s,
                            lift=b.lift * scales.lift_factor)
        sinks.states(block)
        if ident is not None:
            ident.feed(block.positions)
            sinks.identified(ident.poll())

    ex = setup.excitation
    sim.reset(ex.initial)
    for k in ex.kicks:               # run's kicks are at tau = 0
        sim.kick(k.blade, k.amplitude)
    emit(output_block(np.zeros(1), sim.output()[None], n, sim.dofs))
    while sim.steps < n_steps and not guard.stopped:
        emit(sim.step(min(block_steps, n_steps - sim.steps), ex.noise))
        if progress:
            progress(sim.tau, n_steps * sim.dt_tau, sinks.bytes)


@dataclass
class _Analysis:
    identified: list = field(default_factory=list)
    refs: dict | None = None
    locus: dict | None = None
    interrupted: bool = False
    failed: bool = False
    warnings: list = field(default_factory=list)
    fault: str | None = None        # the write that failed and stopped the run
    tip_timing: dict | None = None  # the identification from the probes alone


def _analyse(setup, ident, sinks, guard, n_steps, fault=None) -> _Analysis:
    """The end of a run: the summary's identification, the references and the root locus;
    each failure a warning, a signal or a failed write skips what is left."""
    out = _Analysis(interrupted=guard.stopped)
    sim = setup.sim
    if fault is not None:
        where = getattr(fault, "filename", None)
        out.fault = (f"writing {where or 'the outputs'} failed at tau = "
                     f"{sim.steps * sim.dt_tau:.6g} of {n_steps * sim.dt_tau:.6g} "
                     f"({fault.strerror or fault})")
        return out                      # said by the caller, in one line
    if out.interrupted:
        out.warnings.append(f"interrupted at tau = {sim.steps * sim.dt_tau:.6g} of "
                            f"{n_steps * sim.dt_tau:.6g}: the files hold the simulation up to "
                            "there; identification of the whole run, references and root "
                            "locus skipped")
        return out
    try:
        try:
            rows = ident.finish() if ident is not None else None
        finally:
            if ident is not None:
                with guard.deferred():
                    sinks.identified(ident.poll())
        if rows is not None:
            out.identified = [ModeEstimate(*r) for r in rows]
            lost = [m.label for m in out.identified if not np.isfinite(m.damping)]
            if lost:
                out.warnings.append(f"identification: {len(lost)} mode(s) not visible in the "
                                    f"record (outgrown or decayed): {', '.join(lost)}")
    except KeyboardInterrupt:
        out.interrupted = True
        out.warnings.append("interrupted during the identification: skipped")
        return out
    except Exception as exc:   # noqa: BLE001 - reported, never losing the data
        out.failed = True
        out.warnings.append(f"identification failed: {' '.join(str(exc).split())}")
    steps = (("references", "refs", lambda: references(
                 setup.structure, setup.aero, setup.k_ref, sim.eigen_modes(), sim.modes.shapes)),
             ("root locus", "locus", lambda: locus_json(setup.structure, setup.aero,
                                                        setup.k_ref)))
    if sinks.tip_timing is not None:
        steps += (("tip-timing identification", "tip_timing",
                   lambda: _tip_timing(sinks.tip_timing, out.warnings)),)
    for name, attr, job in steps:
        try:
            setattr(out, attr, job())
        except KeyboardInterrupt:
            out.interrupted = True
            out.warnings.append(f"interrupted during the {name}: skipped")
            break
        except Exception as exc:   # noqa: BLE001
            out.failed = True
            out.warnings.append(f"{name} failed: {' '.join(str(exc).split())}")
    return out


def _tip_timing(tip: TipTimingSink, warnings: list) -> dict:
    result, said = tip.analyse()
    warnings += said
    return result


def _result(cfg, setup, sinks, ident, done, start, n_steps, guard, t_start) -> RunResult:
    sim = setup.sim
    warnings = list(done.warnings)
    track = None
    if ident is not None and not done.fault:
        if ident.skipped or ident.max_stride > 1:
            cost = "" if ident.cost is None else f", {ident.cost:.2g} s per window"
            warnings.append(
                f"damping track: {ident.identified} windows of {cfg.track_window:.4g} "
                f"tau identified, every {ident.stride_tau:.4g} tau at the sparsest (instead of "
                f"{ident.n_step * sim.dt_tau:.4g}: the identification is slower than the "
                f"simulation{cost}); {ident.skipped} skipped")
        for reason, count in ident.failures.items():
            warnings.append(f"damping track: {count} window(s) not identified ({reason})")
        if ident.track:
            track = {"window_tau": ident.n_win * sim.dt_tau, "step_tau": ident.n_step * sim.dt_tau,
                     "sparsest_step_tau": ident.stride_tau, "due": ident.windows,
                     "identified": ident.identified, "skipped": ident.skipped,
                     "seconds_per_window": ident.cost}
    grows = spurious_growth(sim.model)
    if grows is not None:
        warnings.append(
            f"time-domain model: its fitted aerodynamics keeps a growing eigenvalue that is no "
            f"structural mode (d = {grows.real:+.3g}, omega/omega_0 = {grows.imag:.4g}) after "
            f"the planner's refits; a long run grows from it (the modes, their exact roots and "
            f"`detune-sim stability` are not affected)")
    modes = mode_summaries(sim.eigen_modes(), done.identified, done.refs,
                           bending_shares(setup.structure, sim.modes.shapes))
    if cfg.method == "decay" and done.identified:
        warnings += identification_doubts(modes, sim.model, setup.rotor.cascade,
                                          setup.rotor.n_blades, setup.k_ref,
                                          min(ID_SPAN_TAU, sim.steps * sim.dt_tau))
    elapsed = time.perf_counter() - t_start
    return RunResult(
        modes=modes, verdict=verdict(modes), fit=start.params["fit"],
        files=[str(p) for p in sinks.files],
        rotor={"name": setup.rotor.name, "source": setup.rotor.source,
               "paper_case": start.params["case"]},
        span_tau=[0.0, sim.steps * sim.dt_tau], duration_tau_requested=n_steps * sim.dt_tau,
        samples=sim.steps + 1, interrupted=bool(done.interrupted or done.fault),
        signal=guard.signal_name, io_fault=done.fault,
        warnings=warnings, analysis_failed=done.failed, elapsed_s=elapsed,
        blade_steps_per_s=sim.steps * sim.n_blades / max(elapsed, 1e-9),
        rrd_decimation=start.rrd_step, damping_track=track, root_locus=done.locus,
        tip_timing=done.tip_timing)


def _warm_imports():
    """Import (and let rerun load lazily what it needs) now, where a signal still interrupts at
    once, not inside the deferred parts of the run."""
    import rerun as rr

    from ..telemetry import mcap_writer, replay, rerun_log  # noqa: F401
    rr.LineStrips2D([[[0.0, 0.0], [1.0, 1.0]]])
    rr.Points2D([[0.0, 0.0]], labels=["x"])
    rr.Scalars.columns(scalars=np.zeros(2))
    rr.TextDocument("x", media_type="text/markdown")
