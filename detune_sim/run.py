"""One time-domain run of a paper case: simulate, identify, save .npz / .mcap / .rrd.

``stream`` is what ``detune-sim run`` uses: the simulation goes in blocks, each block is written
as it is produced (PREFIX.parts/ .npz parts, PREFIX.mcap, PREFIX.rrd), the damping track is
identified online on a sliding window in a worker process, and memory is bounded by the block,
the part and the window, whatever the duration.  ``run`` + ``save`` is the in-memory batch form
(a SimulationRecord, PREFIX.npz).

The aerodynamics are the cascade solver's rotor matrices on the lattice of the fit band
(aero.tables.RotorAero, cached in memory and on disk), fitted per cell-phase group by
timedomain.rfa.  Beside the model's eigenvalues and the identified modes, every mode carries
the frequency-domain references computed from the same tables: the p-k root, the k-method
(paper eq. 8 at k = k_ref) and the exact root of the continued aerodynamics (continuation.py),
which is what the time-domain eigenvalues converge to.
"""
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np

from . import __version__
from .cases import CALIBRATED, ModelParameters, build, get_case
from .identify import ModalBasis, damping_track, identify_decay, identify_noise, match_modes
from .aero.cascade import Discretisation
from .aero.resonance import resonance_crossings
from .aero.tables import SWEEP_DISC, RotorAero
from .stability import k_method, root_locus
from .timedomain import MAX_OMEGA_DT, EngineOrderForcing, Kick, Scales, pluck, random_state, simulate, travelling_wave
from .timedomain.excitation import EXCITATIONS

WORKERS = 2               # processes for missing table samples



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
        options = {} if method == "noise" else {"band": mode_band(structure)}
        ident = identify_noise if method == "noise" else identify_decay
        rec.modes_identified = ident(angle, cfg.dt, k_ref, basis, **options)
        window = cfg.window or min(cfg.duration / 2, 40 * 2 * np.pi / k_ref)
        if window < cfg.duration:
            rec.track = damping_track(angle, cfg.dt, k_ref, window, method=method, basis=basis,
                                      seconds_per_tau=cfg.scales.seconds_per_tau, **options)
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
    """{label: {damping_exact, frequency_exact, exact_converged, exact_estimate, damping_pk,
    frequency_pk, damping_k_method, frequency_k_method}} of the frequency-domain references,
    matched to the model's modes by shape and frequency (identify.match_modes).  The p-k root is
    the one the continuation starts from (continuation.py, on the same table samples)."""
    from .continuation import continued_roots

    km = k_method(structure, aero, k_ref)
    exact = continued_roots(structure, aero, k_ref, branch_points=resonance_crossings(
        aero.cascade, structure.n_blades, 0.5 * k_ref, 1.6 * k_ref), aero_many=aero.many)
    p_model = np.array([complex(m.damping, m.frequency) for m in rec.modes_eig])
    je = match_modes(p_model, rec.mode_shapes, exact.p, exact.shapes)
    jk = match_modes(p_model, rec.mode_shapes, km.p, km.shapes)
    return {m.label: {"damping_exact": float(exact.p[e].real),
                      "frequency_exact": float(exact.p[e].imag),
                      "exact_converged": bool(exact.converged[e]),
                      "exact_estimate": float(exact.estimate[e]),
                      "damping_pk": float(exact.p_pk[e].real),
                      "frequency_pk": float(exact.p_pk[e].imag),
                      "damping_k_method": float(km.p[k].real),
                      "frequency_k_method": float(km.p[k].imag)}
            for m, e, k in zip(rec.modes_eig, je, jk)}


def output_paths(prefix) -> dict:
    p = Path(prefix)
    return {ext: p.with_name(p.name + "." + ext) for ext in ("npz", "parts", "mcap", "rrd")}


FORMATS = ("npz", "mcap", "rrd")
STREAM_FORMATS = ("parts", "mcap", "rrd")


def describe_existing(path) -> str:
    """'PATH' plus what it is when it comes from a run that did not finish."""
    path = Path(path)
    note = ""
    try:
        if path.suffix == ".parts" and (path / PARTS_META).is_file():
            meta = json.loads((path / PARTS_META).read_text())
            note = _partial_note(meta)
        elif path.suffix == ".mcap" and path.is_file():
            from .telemetry.replay import replay_summary
            summ = replay_summary(path)
            if summ.problem:
                note = "partial: unfinished file, " + summ.problem
            else:
                note = _partial_note({k: _loads(v) for k, v in summ.results.items()})
    except Exception:      # noqa: BLE001 - only a description; the refusal stands anyway
        note = ""
    return f"{path} ({note})" if note else str(path)


def _loads(text):
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return text


def _partial_note(meta: dict) -> str:
    if meta.get("status") == "running":
        return "partial: unfinished run"
    if meta.get("interrupted"):
        span = meta.get("span_tau") or [0, 0]
        return (f"partial: interrupted at tau = {span[1]:.6g} of "
                f"{meta.get('duration_tau_requested', float('nan')):.6g}")
    return ""


def existing_ancestor(path) -> Path:
    """The nearest ancestor of path (or path itself) that exists."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def writable_location(path, option: str) -> Path:
    """Check that `path` (a file to create, its folders made if needed) can be written; a
    one-line ValueError naming `option` if not.  Nothing is created."""
    path = Path(path)
    if path.is_dir() and path.suffix not in (".parts",):
        raise ValueError(f"{option}: {path} is a directory, expected a file name or prefix")
    base = existing_ancestor(path.parent)
    if not base.is_dir():
        raise ValueError(f"{option}: {base} is not a directory (in {path})")
    if _read_only(base):
        raise ValueError(f"{option}: cannot write in {base} (read-only file system)")
    import tempfile
    try:                     # the only sure test (root, /proc, network file systems): try it
        fd, probe = tempfile.mkstemp(dir=base, prefix=".detune-sim-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{option}: cannot write in {base} "
                         f"({(exc.strerror or str(exc)).lower()})") from None
    return base


def _read_only(folder) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def check_outputs(prefix, overwrite=False, formats=FORMATS, option="--out") -> dict:
    """The output paths; FileExistsError if one exists and not overwrite (nothing is touched),
    ValueError naming `option` if the place cannot be written."""
    paths = output_paths(prefix)
    writable_location(paths[formats[0]], option)
    existing = [describe_existing(paths[f]) for f in formats if paths[f].exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{option}: {', '.join(existing)} already exist(s); pass "
                              f"--overwrite to replace, or choose another {option} prefix")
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
               "damping_exact": least.get("damping_exact"), "damping_pk": least.get("damping_pk"),
               "exact_converged": least.get("exact_converged")}
    return {"outputs": [str(p) for p in written], "modes": modes, "fit": rec.params.get("fit"),
            "verdict": verdict}


def verdict_line(out) -> str:
    """One line: STABLE / UNSTABLE, the least-stable mode and its d."""
    v = out["verdict"]
    exact = "" if v.get("damping_exact") is None else f", exact root {v['damping_exact']:+.3e}"
    if exact and v.get("exact_converged") is False:
        exact += ", not converged"
    return (f"{'STABLE' if v['stable'] else 'UNSTABLE'}: least-stable mode {v['least_stable']}, "
            f"d = {v['damping_eig']:+.3e} (time-domain model{exact})")


# ---------------------------------------------------------------- streaming run

BLOCK_STEPS = 5_000         # steps per simulated block: ~0.05-0.1 s, the interrupt latency
PART_SAMPLES = 25_000       # samples per .npz part of PREFIX.parts (12 blades: 7.6 MB)
ID_SPAN_TAU = 500.0         # the summary's identification: the first ID_SPAN_TAU of the run
MAX_IN_FLIGHT = 4           # track windows queued for the identification worker (bounded)
FINISH_WAIT_S = 2.0         # at the end, queued track windows are waited for up to about this
TRACK_DUTY = 0.75           # the track may keep the identification worker busy 3/4 of the time
PARTS_META = "meta.json"
MCAP_ZSTD_LEVEL = 1         # zstd level 1: the ratio of level 3 (1.93) at ~1/5 of its time
MCAP_CHUNK = 1 << 20        # 1 MB chunks (mcap's default): the open chunk is part of the peak memory
RERUN_SAMPLES_PER_PERIOD = 16   # the dashboard's blade series: >= 16 samples per shortest period
RERUN_BATCH = 5_000         # decimated samples per Rerun send (per entity): fewer, larger sends


class SignalGuard:
    """SIGINT / SIGTERM while installed: KeyboardInterrupt (set-up, analysis), or inside
    ``deferred()`` only noted (streaming, closing files): the loop stops after its block.
    ``signum`` is the first signal received."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum = None
        self._defer = False
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous = {}

    def _handle(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if not self._defer:
            raise KeyboardInterrupt

    @property
    def stopped(self) -> bool:
        return self.signum is not None

    @contextmanager
    def deferred(self):
        old, self._defer = self._defer, True
        try:
            yield
        finally:
            self._defer = old


class RunInterrupted(Exception):
    """Stopped by a signal before anything was simulated (nothing written)."""

    def __init__(self, message, signum):
        super().__init__(message)
        self.signum = signum


def _worker_signals():
    """In worker processes: Ctrl-C (sent to the whole terminal group) is the parent's to
    handle; SIGTERM ends them quietly."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


@contextmanager
def _signals_blocked():
    """Hold SIGINT / SIGTERM while worker processes are started (they inherit the mask, so a
    signal cannot hit them, or the fork, half-way); delivered when the block ends."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _kill_pool(pool):
    processes = list((getattr(pool, "_processes", None) or {}).values())   # before shutdown
    for proc in processes:
        try:
            proc.kill()                 # SIGKILL: whatever the worker's signal state
        except (OSError, AttributeError):
            pass
    # then wait for the pool's manager thread (it sees the dead workers and ends): left running,
    # it races the interpreter's exit hook (Python 3.11: 'OSError: Bad file descriptor')
    pool.shutdown(wait=True, cancel_futures=True)


def prefetch_tables(aero, ks, workers=WORKERS, progress=None):
    """Compute the missing table samples of `aero` at ks in `workers` processes that ignore
    Ctrl-C; an interrupt kills them at once and keeps (caches) the samples already done."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from multiprocessing import get_context

    from .aero.tables import _rotor_matrices

    todo = sorted({round(float(k), 12) for k in ks} - set(aero.cache))
    if not todo:
        return 0
    x0 = aero.cascade.x0
    try:
        if workers < 2 or len(todo) < 4:
            for i, k in enumerate(todo):
                aero(k)
                if progress:
                    progress(i + 1, len(todo))
            return len(todo)
        pool = None
        try:
            with _signals_blocked():
                pool = ProcessPoolExecutor(workers, mp_context=get_context("fork"),
                                           initializer=_worker_signals)
                futures = {pool.submit(_rotor_matrices, aero.cascade, aero.n_blades,
                                       aero.disc, [x0], k): k for k in todo}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
                for f in done:
                    aero.cache[futures[f]] = f.result()[x0]
                if progress and done:
                    progress(len(todo) - len(pending), len(todo))
        except BaseException:
            if pool is not None:
                _kill_pool(pool)
            raise
        pool.shutdown(wait=True)
        return len(todo)
    finally:
        aero._save_all()


@dataclass
class Setup:
    cascade: object
    structure: object
    aero: object
    sim: object
    k_ref: float
    initial: object
    kicks: tuple
    noise: float
    forcing: object


def prepare(cfg: RunConfig, progress=None) -> Setup:
    """The aerodynamic tables (computed where missing, cached), the fit and the Simulator."""
    from .timedomain import Simulator, band_for, sample_points

    cascade, structure = build(cfg.case, cfg.params)
    n = structure.n_blades
    aero = RotorAero(cascade, n, cfg.disc, cache_dir=cfg.cache)
    k_ref = cfg.params.k_scale * cfg.k
    prefetch_tables(aero, sample_points(band_for(structure.freq_ratio, k_ref)), WORKERS, progress)
    init, kicks, noise, forcing = _excite(cfg, n, k_ref)
    sim = Simulator(structure, aero, k_ref, cfg.dt, forcing=forcing, seed=cfg.seed,
                    workers=WORKERS)        # the cluster samples about resolved crossings
    return Setup(cascade, structure, aero, sim, k_ref, init, kicks, noise, forcing)


def run_params(cfg: RunConfig, setup: Setup, n_steps: int) -> dict:
    """The run's parameters as simulate() records them, plus the case and versions."""
    sim, scales = setup.sim, cfg.scales
    to_s = scales.seconds_per_tau
    return {
        "k_ref": float(setup.k_ref), "dt_tau": sim.dt_tau, "duration_tau": n_steps * sim.dt_tau,
        "duration_tau_requested": n_steps * sim.dt_tau,
        "omega_0_rad_s": float(setup.k_ref) / to_s, "period": sim.model.period,
        "fit": {**sim.fit.as_json(), "n_states": sim.model.n_states},
        "structure": {f: getattr(setup.structure, f).tolist()
                      for f in ("mass_ratio", "r_alpha", "freq_ratio", "damping")},
        "initial": None if setup.initial is None else {"angle": setup.initial.angle.tolist(),
                                                       "rate": setup.initial.rate.tolist()},
        "kicks": [asdict(k) for k in setup.kicks], "noise_intensity": float(setup.noise),
        "forcing": None if setup.forcing is None else asdict(setup.forcing), "seed": cfg.seed,
        "scales": asdict(scales), "seconds_per_tau": to_s,
        "structural_damping": "equivalent viscous 2 g kappa alpha' (exact at the blade frequency)",
        "case": cfg.case, "mach": setup.cascade.mach, "k": cfg.k,
        "spacing_detuning": setup.cascade.spacing_detuning,
        "freq_detuning": float(np.ptp(setup.structure.freq_ratio)),
        "excitation": cfg.excitation, "model": cfg.params.as_dict(),
        "disc": asdict(cfg.disc), "detune_sim_version": __version__,
    }


def estimate_size(n_samples: int, n_blades: int) -> dict:
    """Upper estimates of the output sizes in bytes (measured ratios, bench/bench_run.py)."""
    from .telemetry.mcap_writer import blade_names
    from .telemetry.ros2_schemas import JointStateEncoder
    enc = JointStateEncoder(blade_names(n_blades), "rotor")
    parts = n_samples * (2 + 3 * n_blades) * 8
    mcap = n_samples * (enc.size + 31 + 16)            # uncompressed: zstd only shrinks it
    rrd = n_samples * 2 * n_blades * 17 + 20_000_000   # time + value per scalar, frames
    return {"parts": parts, "mcap": mcap, "rrd": rrd, "total": parts + mcap + rrd}


def rerun_decimation(dt: float, k_ref: float, frequencies=()) -> int:
    """Every how many samples the blade series go to the Rerun dashboard: the largest factor
    that keeps RERUN_SAMPLES_PER_PERIOD samples per period of the highest mode (the model's
    eigenfrequencies omega/omega_0, at least 1.1), so a drawn peak is within 1 - cos(pi / 16)
    = 2 % of the sampled one and the growth or decay envelope is drawn from exact samples.
    The MCAP and the parts keep every sample (the record).  Rerun's SDK holds memory in
    proportion to what it was sent (measured: +20 MB per 2e6 rows of the 24 series, flat
    without them), so this also bounds the run's memory creep."""
    f = [x for x in frequencies if np.isfinite(x)]
    omega = k_ref * max([1.1] + [abs(x) for x in f])          # rad per tau
    return max(1, int(2 * np.pi / omega / (RERUN_SAMPLES_PER_PERIOD * dt)))


class _RerunFeed:
    """The dashboard's blade series: every `step`-th sample of the run (by its index) and
    the last one, sent to the logger in batches of about RERUN_BATCH samples."""

    def __init__(self, logger, step: int):
        self.logger, self.step = logger, step
        self.count = 0                  # samples seen
        self.buf, self.n_buf = [], 0
        self.last = None                # the latest sample (t, angle, moment) not yet sent
        self.sent_last = -1             # index of the latest sample sent

    def add(self, t, angle, moment):
        first = (-self.count) % self.step
        if first < t.size:
            sel = slice(first, None, self.step)
            self.buf.append((t[sel], angle[sel], moment[sel]))
            self.n_buf += self.buf[-1][0].size
            self.sent_last = self.count + first + ((t.size - 1 - first) // self.step) * self.step
        self.count += t.size
        self.last = (t[-1:].copy(), angle[-1:].copy(), moment[-1:].copy())
        if self.n_buf >= RERUN_BATCH:
            self.flush()

    def flush(self, final=False):
        if final and self.last is not None and self.sent_last != self.count - 1:
            self.buf.append(self.last)
            self.sent_last = self.count - 1
        if self.buf:
            t, angle, moment = (np.concatenate(c) for c in zip(*self.buf))
            self.buf, self.n_buf = [], 0
            self.logger.log_states(t, angle, moment)


# ------------------------------------------------------------ PREFIX.parts

class PartsWriter:
    """PREFIX.parts/: part-NNNNNN.npz (tau, time_s, angle, velocity, moment of consecutive
    samples, uncompressed) written atomically (temporary name, then rename) as the run goes,
    and meta.json (params, span, interrupted, summary) rewritten at the end; ``load_parts``
    reads it back."""

    def __init__(self, path, meta: dict, overwrite=False, part_samples=PART_SAMPLES):
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise FileExistsError(f"{self.path} exists")
            if self.path.is_dir() and not (self.path / PARTS_META).exists() and any(
                    self.path.iterdir()):
                raise FileExistsError(f"{self.path} is a folder that is not a run's parts; "
                                      "not replacing it")
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self.path.mkdir(parents=True)
        self.part_samples = part_samples
        self.meta = dict(meta, status="running")
        self._cols, self._count, self.parts, self.bytes, self.samples = None, 0, 0, 0, 0
        self._write_meta()

    def _write_meta(self):
        tmp = self.path / (PARTS_META + ".tmp")
        tmp.write_text(json.dumps(self.meta, default=float))
        os.replace(tmp, self.path / PARTS_META)

    def append(self, tau, time_s, angle, velocity, moment) -> bool:
        """Copy one block into the part being filled (one preallocated buffer of part_samples
        rows per column, no list of blocks and no concatenation); True when a part was
        written.  Parts hold exactly part_samples samples (the last one fewer)."""
        block = (tau, time_s, angle, velocity, moment)
        if self._cols is None:
            self._cols = [np.empty((self.part_samples,) + np.shape(c)[1:]) for c in block]
        written, i, n = False, 0, np.shape(tau)[0]
        while i < n:
            take = min(n - i, self.part_samples - self._count)
            for buf, col in zip(self._cols, block):
                buf[self._count:self._count + take] = col[i:i + take]
            self._count += take
            i += take
            if self._count == self.part_samples:
                self.flush()
                written = True
        return written

    def flush(self):
        if not self._count:
            return
        cols = [c[:self._count] for c in self._cols]
        self._count = 0
        name = self.path / f"part-{self.parts:06d}.npz"
        tmp = self.path / f".part-{self.parts:06d}.tmp"
        with open(tmp, "wb") as f:
            np.savez(f, **dict(zip(("tau", "time_s", "angle", "velocity", "moment"), cols)))
        os.replace(tmp, name)
        self.parts += 1
        self.samples += cols[0].size
        self.bytes += name.stat().st_size

    def close(self, **meta):
        self.flush()
        self.meta.update(meta, parts=self.parts, samples=self.samples)
        self.meta["status"] = "interrupted" if self.meta.get("interrupted") else "complete"
        self._write_meta()


def load_parts(path) -> dict:
    """PREFIX.parts -> {tau, time_s, angle, velocity, moment: concatenated arrays, meta}."""
    path = Path(path)
    meta = json.loads((path / PARTS_META).read_text())
    files = sorted(path.glob("part-*.npz"))
    out = {"meta": meta}
    cols = {k: [] for k in ("tau", "time_s", "angle", "velocity", "moment")}
    for f in files:
        with np.load(f) as z:
            for k in cols:
                cols[k].append(z[k])
    for k, v in cols.items():
        out[k] = np.concatenate(v) if v else np.zeros((0,) if k in ("tau", "time_s") else (0, 0))
    return out


# ------------------------------------------------------------ online identification

def _warm():
    return True


def mode_band(structure) -> tuple:
    """Frequency ratios omega / omega_0 the structural modes lie in: the blade frequency range
    widened as the fit band (timedomain.rfa.band_for); what identify_decay takes for a mode."""
    from .timedomain import band_for
    return band_for(structure.freq_ratio, 1.0)


def _identify_job(angle, dt, k_ref, period, method, expected, band=None):
    """In the identification worker: [(label, d, f, d_std, f_std)] of one window."""
    from .identify import ModalBasis, identify_decay, identify_noise
    basis = ModalBasis.travelling_waves(angle.shape[1], period)
    if method == "noise":
        modes = identify_noise(angle, dt, k_ref, basis)
    else:
        modes = identify_decay(angle, dt, k_ref, basis, expected=expected, band=band)
    return [(m.label, m.damping, m.frequency, m.damping_std, m.frequency_std) for m in modes]


def _track_job(angle, dt, k_ref, period, method, expected, band=None):
    """_identify_job and the worker's seconds for it (the cost that sets the track's stride)."""
    t0 = time.perf_counter()
    rows = _identify_job(angle, dt, k_ref, period, method, expected, band)
    return time.perf_counter() - t0, rows


class OnlineIdentification:
    """Sliding-window identification fed block by block: windows of n_win samples ending every
    stride * n_step samples (stride 1: as damping_track), and the summary's identification on
    the first id_span samples, computed in one worker process.

    The stride is set from what a window costs: after each identified window it becomes the
    smallest power of two for which the worker is busy at most TRACK_DUTY of the time at the
    simulation's rate (measured), so the windows stay on the regular grid of n_step, evenly
    spaced, and the worker does not fall behind; a window due while MAX_IN_FLIGHT (once the
    cost is known: 2) are not finished is skipped (counted).  The simulation never waits for the analysis, and at the end at most
    the queued windows remain.  Memory: the last n_win samples and the summary record."""

    def __init__(self, n_blades, dt, k_ref, period, method, window_tau, step_tau, id_samples,
                 expected, seconds_per_tau, track=True, band=None):
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context
        self.dt, self.k_ref, self.period, self.method = dt, k_ref, period, method
        self.expected, self.to_s, self.band = expected, seconds_per_tau, band
        self.n_win = int(round(window_tau / dt))
        self.n_step = max(1, int(round(step_tau / dt)))
        self.track = track
        self.next_end = self.n_win
        self.total = 0
        self.hist = np.zeros((0, n_blades))
        self.id_samples = id_samples
        self.id_parts, self.id_count, self.id_future = [], 0, None
        with _signals_blocked():
            self.pool = ProcessPoolExecutor(1, mp_context=get_context("spawn"),
                                            initializer=_worker_signals)
            self.pool.submit(_warm)          # the worker imports while the simulation runs
        self.inflight = []                   # (time_s, future)
        self.windows = self.skipped = self.identified = 0
        self.failures = {}                   # reason -> count
        self.stride = self.max_stride = 1
        self.cost = None                     # worker seconds per window (running mean)
        self._clock = None                   # (wall time, samples) at the first feed

    def _submit(self, angle):
        return self.pool.submit(_track_job, np.ascontiguousarray(angle), self.dt, self.k_ref,
                                self.period, self.method, self.expected, self.band)

    def _note_cost(self, seconds):
        """A window took `seconds` in the worker: the stride that keeps it under TRACK_DUTY."""
        self.cost = seconds if self.cost is None else 0.7 * self.cost + 0.3 * seconds
        if self._clock is None:
            return
        wall = time.perf_counter() - self._clock[0]
        fed = self.total - self._clock[1]
        if wall <= 0 or fed <= 0:
            return
        per_window = self.n_step * wall / fed            # wall seconds between windows, stride 1
        need = self.cost / (TRACK_DUTY * per_window)
        self._set_stride(1 << max(0, int(np.ceil(np.log2(max(need, 1.0))))))

    def _set_stride(self, stride):
        """Windows every stride * n_step samples (on the grid n_win + k stride n_step)."""
        if stride != self.stride:
            self.stride = stride
            self.max_stride = max(self.max_stride, stride)
            grid = self.stride * self.n_step           # the next due end: on the new grid
            self.next_end = self.n_win + -(-(self.next_end - self.n_win) // grid) * grid

    @property
    def stride_tau(self) -> float:
        return self.max_stride * self.n_step * self.dt

    def feed(self, angle):
        if self.id_count < self.id_samples:
            take = angle[:self.id_samples - self.id_count]
            self.id_parts.append(take.copy())
            self.id_count += take.shape[0]
            if self.id_count >= self.id_samples:
                self._submit_summary()
        before = self.total
        if self._clock is None:
            self._clock = (time.perf_counter(), before)
        self.total += angle.shape[0]
        if not self.track:
            return
        full = np.concatenate([self.hist, angle])
        origin = before - self.hist.shape[0]           # absolute index of full[0]
        while self.next_end <= self.total:
            start = self.next_end - self.n_win - origin
            self.windows += 1
            # until a window's cost is known MAX_IN_FLIGHT may wait (a short run's windows all
            # come in one block); then one running and one waiting: the stride does the rest
            limit = MAX_IN_FLIGHT if self.cost is None else 2
            if sum(not f.done() for _, f in self.inflight) < limit:
                t = (self.next_end - 1) * self.dt * self.to_s
                self.inflight.append((t, self._submit(full[start:start + self.n_win])))
            else:
                self.skipped += 1
                if self.cost is None:     # the worker is still starting: sparser meanwhile
                    self._set_stride(2 * self.stride)
            grid = self.stride * self.n_step           # the next end on the grid after this one
            self.next_end = self.n_win + ((self.next_end - self.n_win) // grid + 1) * grid
        self.hist = full[-self.n_win:].copy()

    def _submit_summary(self):
        if self.id_future is None and self.id_parts:
            record = np.concatenate(self.id_parts)
            self.id_parts = []
            self.id_future = self.pool.submit(_identify_job, record, self.dt, self.k_ref,
                                              self.period, self.method, self.expected, self.band)

    def poll(self):
        """Finished track windows [(time_s, labels, d, f)] in time order."""
        out, keep = [], []
        for t, f in self.inflight:
            if not f.done():
                keep.append((t, f))
                continue
            try:
                seconds, rows = f.result()
            except Exception as exc:   # noqa: BLE001 - one window's failure is reported
                reason = " ".join(str(exc).split())[:120] or type(exc).__name__
                self.failures[reason] = self.failures.get(reason, 0) + 1
                continue
            self.identified += 1
            self._note_cost(seconds)
            labels, d, fr = zip(*[(r[0], r[1], r[2]) for r in rows])
            out.append((t, list(labels), np.array(d), np.array(fr)))
        self.inflight = keep
        return sorted(out, key=lambda r: r[0])

    def finish(self):
        """Wait (interruptibly) for the queued windows (those not started are dropped, and
        counted as skipped, if they would take more than FINISH_WAIT_S at the measured cost)
        and the summary identification; the
        summary's [(label, d, f, d_std, f_std)] (raises its failure)."""
        from concurrent.futures import wait
        self._submit_summary()
        waiting = sum(not f.done() for _, f in self.inflight)
        if self.cost is not None and self.cost * waiting > FINISH_WAIT_S:
            # the worker is behind: the windows not started are dropped
            keep = []
            for t, f in self.inflight:
                if f.cancel():
                    self.skipped += 1
                else:
                    keep.append((t, f))
            self.inflight = keep
        futures = [f for _, f in self.inflight] + ([self.id_future] if self.id_future else [])
        pending = set(futures)
        while pending:
            _, pending = wait(pending, timeout=0.1)
        return None if self.id_future is None else self.id_future.result()

    def close(self, kill=False):
        if kill:
            _kill_pool(self.pool)
        else:
            self.pool.shutdown(wait=True, cancel_futures=True)


# ------------------------------------------------------------ the streaming run

def stream(cfg: RunConfig, prefix, *, overwrite=False, guard: SignalGuard | None = None,
           progress=None, setup_progress=None, block_steps=BLOCK_STEPS,
           part_samples=PART_SAMPLES, max_size=None, setup: Setup | None = None) -> dict:
    """Simulate cfg and write PREFIX.parts/, PREFIX.mcap and PREFIX.rrd block by block.

    Returns the summary (as ``summary``) plus files, span_tau, interrupted, signal, warnings,
    analysis_failed.  A signal (with ``guard`` installed) during the set-up raises
    RunInterrupted (nothing written); during the simulation it ends the run after the current
    block, and the files are finished with what was simulated; during the final analysis the
    analysis is dropped.  A failing analysis step is a warning, never a lost simulation.
    progress(tau, tau_total, bytes_written): after each block.
    """
    from .telemetry.mcap_writer import TelemetryWriter, assess_damping
    guard = guard or SignalGuard()
    paths = check_outputs(prefix, overwrite, STREAM_FORMATS)
    n_blades = build(cfg.case, cfg.params)[1].n_blades
    n_total = int(round(cfg.duration / cfg.dt))
    check_space(paths["mcap"], estimate_size(n_total + 1, n_blades)["total"], max_size)
    if setup is None:
        try:
            setup = prepare(cfg, setup_progress)     # forks table workers: before any threads
            _warm_imports()
        except KeyboardInterrupt:
            raise RunInterrupted("interrupted during the set-up (aerodynamic tables and fit; "
                                 "the table samples computed so far are cached): nothing "
                                 "simulated, no files written", guard.signum) from None
    if guard.stopped:
        raise RunInterrupted("interrupted during the set-up: nothing simulated, no files "
                             "written", guard.signum)
    sim, n = setup.sim, setup.sim.n_blades
    dt = sim.dt_tau
    n_steps = int(round(cfg.duration / dt))
    scales, to_s = cfg.scales, cfg.scales.seconds_per_tau
    factor = scales.moment_factor
    params = run_params(cfg, setup, n_steps)
    eig = sim.eigen_modes()
    eig_args = ([m.label for m in eig], [m.damping for m in eig], [m.frequency for m in eig])
    rr_step = rerun_decimation(dt, setup.k_ref, eig_args[2])
    params["records"] = {
        "mcap": "every sample (the record)", "parts": "every sample (the record)",
        "rrd": f"dashboard: blade angle and moment every {rr_step} sample(s) (>= "
               f"{RERUN_SAMPLES_PER_PERIOD} per period of the highest mode) and the last one"}
    params["rrd_decimation"] = rr_step
    eig_status = assess_damping("eigen", *eig_args)
    method = "noise" if cfg.excitation in ("noise", "eo") else "decay"
    window = cfg.window or min(cfg.duration / 2, 40 * 2 * np.pi / setup.k_ref)
    warnings, failed = [], False
    parts = writer = rec = logger = ident = feed = None
    written = []
    state = {"steps": 0}
    t_start = time.perf_counter()

    def size_so_far():
        total = parts.bytes if parts else 0
        for p in (paths["mcap"], paths["rrd"]):
            try:
                total += p.stat().st_size
            except OSError:
                pass
        return total

    def emit(tau, angle, velocity, moment):
        time_s = tau * to_s
        velocity, moment = velocity / to_s, moment * factor
        writer.write_states(time_s, angle, velocity, moment)
        feed.add(time_s, angle, moment)
        if parts.append(tau, time_s, angle, velocity, moment):
            feed.flush()
            rec.flush(timeout_sec=10.0)
        if ident is not None:
            ident.feed(angle)
            publish(ident.poll())

    def publish(results):
        for t, labels, d, f in results:
            writer.write_damping(t, labels, d, f)
            writer.write_diagnostics(t, [assess_damping("identified", labels, d, f), eig_status])
            logger.log_identified([t], labels, [d], [f])

    try:
        with guard.deferred():
            paths["mcap"].parent.mkdir(parents=True, exist_ok=True)
            parts = PartsWriter(paths["parts"], params, overwrite, part_samples)
            written.append(paths["parts"])
            writer = TelemetryWriter(paths["mcap"], n, moment_unit=scales.moment_unit,
                                     params=params, overwrite=overwrite, handle_signals=False,
                                     compression="zstd", compression_level=MCAP_ZSTD_LEVEL,
                                     chunk_size=MCAP_CHUNK)
            written.append(paths["mcap"])
            from .telemetry.rerun_log import RerunLogger, open_recording
            rec = open_recording(paths["rrd"], overwrite=overwrite, name=paths["rrd"].stem)
            written.append(paths["rrd"])
            logger = RerunLogger(rec, n, moment_unit=scales.moment_unit,
                                 span_s=n_steps * dt * to_s)
            feed = _RerunFeed(logger, rr_step)
            logger.log_params(params)
            logger.log_eig(*eig_args)
            writer.write_damping(0.0, *eig_args, eig=True)
            writer.write_diagnostics(0.0, [eig_status])
            if cfg.excitation != "eo":
                ident = OnlineIdentification(
                    n, dt, setup.k_ref, sim.model.period, method, window, window / 2,
                    min(n_steps + 1, int(round(min(ID_SPAN_TAU, cfg.duration) / dt)) + 1),
                    {m.label: complex(m.damping, m.frequency) for m in eig}, to_s,
                    track=window < cfg.duration, band=mode_band(setup.structure))
            sim.reset(setup.initial)
            for k in setup.kicks:               # run's kicks are at tau = 0
                sim.kick(k.blade, k.amplitude)
            first = sim.output()
            emit(np.zeros(1), first[None, :n], first[None, n:2 * n], first[None, 2 * n:])
            while sim.steps < n_steps and not guard.stopped:
                b = sim.step(min(block_steps, n_steps - sim.steps), setup.noise)
                emit(b.tau, b.angle, b.velocity, b.moment)
                state["steps"] = sim.steps
                if progress:
                    progress(sim.tau, n_steps * dt, size_so_far())
        interrupted = guard.stopped
        span = [0.0, sim.steps * dt]
        identified, refs, locus = [], None, None
        if interrupted:
            warnings.append(f"interrupted at tau = {span[1]:.6g} of {n_steps * dt:.6g}: the "
                            "files hold the simulation up to there; identification of the "
                            "whole run, references and root locus skipped")
        else:
            try:
                try:
                    rows = ident.finish() if ident is not None else None
                finally:
                    if ident is not None:
                        with guard.deferred():
                            publish(ident.poll())
                if rows is not None:
                    from .record import ModeEstimate
                    identified = [ModeEstimate(*r) for r in rows]
                    lost = [m.label for m in identified if not np.isfinite(m.damping)]
                    if lost:
                        warnings.append(f"identification: {len(lost)} mode(s) not visible in the "
                                        f"record (outgrown or decayed): {', '.join(lost)}")
            except KeyboardInterrupt:
                interrupted = True
                warnings.append("interrupted during the identification: skipped")
            except Exception as exc:   # noqa: BLE001 - reported, never losing the data
                failed = True
                warnings.append(f"identification failed: {' '.join(str(exc).split())}")
            rec_like = _summary_record(params, eig, sim, identified)
            if not interrupted:
                for name, job in (("references", lambda: references(
                        setup.structure, setup.aero, setup.k_ref, rec_like)),
                                  ("root locus", lambda: _locus(setup))):
                    try:
                        if name == "references":
                            refs = job()
                        else:
                            locus = job()
                    except KeyboardInterrupt:
                        interrupted = True
                        warnings.append(f"interrupted during the {name}: skipped")
                        break
                    except Exception as exc:   # noqa: BLE001
                        failed = True
                        warnings.append(f"{name} failed: {' '.join(str(exc).split())}")
        if ident is not None:
            if ident.skipped or ident.max_stride > 1:
                cost = "" if ident.cost is None else f", {ident.cost:.2g} s per window"
                warnings.append(
                    f"damping track: {ident.identified} windows of {window:.4g} tau identified, "
                    f"every {ident.stride_tau:.4g} tau at the sparsest (instead of "
                    f"{ident.n_step * dt:.4g}: the identification is slower than the "
                    f"simulation{cost}); {ident.skipped} skipped")
            for reason, count in ident.failures.items():
                warnings.append(f"damping track: {count} window(s) not identified ({reason})")
        rec_like = _summary_record(params, eig, sim, identified, refs, locus)
        out = summary(rec_like, written)
        out.update(files=[str(p) for p in written], span_tau=span,
                   duration_tau_requested=n_steps * dt, samples=sim.steps + 1,
                   interrupted=bool(interrupted),
                   signal=None if guard.signum is None else signal.Signals(guard.signum).name,
                   warnings=warnings, analysis_failed=failed,
                   elapsed_s=time.perf_counter() - t_start,
                   blade_steps_per_s=sim.steps * n / max(time.perf_counter() - t_start, 1e-9),
                   rrd_decimation=rr_step)
        if ident is not None and ident.track:
            out["damping_track"] = {
                "window_tau": ident.n_win * dt, "step_tau": ident.n_step * dt,
                "sparsest_step_tau": ident.stride_tau, "due": ident.windows,
                "identified": ident.identified, "skipped": ident.skipped,
                "seconds_per_window": ident.cost}
        final = {"span_tau": span, "duration_tau": span[1],
                 "duration_tau_requested": n_steps * dt, "interrupted": bool(interrupted),
                 "warnings": warnings}
        with guard.deferred():
            writer.write_damping(span[1] * to_s, *eig_args, eig=True)
            if locus is not None:
                logger.log_root_locus(locus)
            logger.log_summary(out)                 # the dashboard's verdict: every damping
            writer.set_results(root_locus=locus, modes_eig=[asdict(m) for m in eig],
                               modes_identified=[asdict(m) for m in identified],
                               summary={"modes": out["modes"], "verdict": out["verdict"]},
                               **final)
            parts.close(**final, summary={"modes": out["modes"], "verdict": out["verdict"]})
        return out
    finally:
        with guard.deferred():
            if ident is not None:
                ident.close(kill=True)
            if writer is not None:
                writer.close()
            if feed is not None:
                try:
                    feed.flush(final=True)      # the last sample is always on the dashboard
                except Exception:   # noqa: BLE001 - the record (MCAP, parts) is complete
                    pass
            if logger is not None:
                try:
                    logger.finish()
                except Exception:   # noqa: BLE001 - the data is flushed below regardless
                    pass
            if rec is not None:
                rec.flush(timeout_sec=30.0)
                rec.disconnect()
            if parts is not None and parts.meta.get("status") == "running":
                parts.flush()
                parts.meta["status"] = "failed"
                parts._write_meta()


def _warm_imports():
    """Import (and let rerun load lazily what it needs) now, where a signal still interrupts at
    once, not inside the deferred parts of the run."""
    import rerun as rr

    from .telemetry import mcap_writer, replay, rerun_log  # noqa: F401
    rr.LineStrips2D([[[0.0, 0.0], [1.0, 1.0]]])
    rr.Points2D([[0.0, 0.0]], labels=["x"])
    rr.Scalars.columns(scalars=np.zeros(2))
    rr.TextDocument("x", media_type="text/markdown")


def _locus(setup):
    loc = root_locus(setup.structure, setup.aero, setup.k_ref)
    return {"k": float(loc.k), "ibpa_deg": np.asarray(loc.ibpa_deg).tolist(),
            "damping": np.asarray(loc.damping).tolist(),
            "frequency": np.asarray(loc.frequency).tolist(), "labels": list(loc.labels)}


def _summary_record(params, eig, sim, identified, refs=None, locus=None):
    from .record import SimulationRecord
    n = sim.n_blades
    empty = np.zeros((0, n))
    return SimulationRecord(time_s=np.zeros(0), tau=np.zeros(0), angle=empty, velocity=empty,
                            moment=empty, moment_unit="", params=params, modes_eig=eig,
                            modes_identified=identified, root_locus=locus,
                            mode_shapes=sim.modes.shapes, references=refs)


def check_space(path, needed: int, max_size=None):
    """ValueError if `needed` bytes exceed max_size or the free space where path goes."""
    if max_size is not None and needed > max_size:
        raise ValueError(f"--max-size: the outputs would take about {needed / 1e6:.4g} MB, "
                         f"more than --max-size {max_size / 1e6:.4g} MB; shorten --duration, "
                         "raise --dt or --max-size")
    free = shutil.disk_usage(existing_ancestor(Path(path).parent)).free
    if needed > free:
        raise ValueError(f"--duration: the outputs would take about {needed / 1e6:.4g} MB, "
                         f"only {free / 1e6:.4g} MB free in {existing_ancestor(Path(path).parent)}"
                         "; shorten --duration or raise --dt")
