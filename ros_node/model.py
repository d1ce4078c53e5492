"""The rotor node's model: the paper's case at the node's parameters, fitted and discretised live.

Geometry and structural defaults come from cases.py (its calibrated set once there is one); a
case's detunings are only defaults, the node's parameters override them.

The model is the one `detune-sim run` uses: the aerodynamic tables of detune_sim.aero.tables
(cascade solver at SWEEP_DISC, cached on disk) fitted per cell-phase group by
detune_sim.timedomain.plan.fit_aero.  Missing table samples are computed in worker processes, so
the node keeps publishing on its old model while a new one is planned; a cached case is fitted at
once.  Timing changes only re-discretise (the fit is kept).

Time step: one published message every ``real_time_factor / publish_rate_hz`` simulated seconds,
split into equal steps no coarser than STEPS_PER_PERIOD per blade period, so the messages sample
the simulation uniformly in simulated time.
"""
import math
import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import dataclass

import numpy as np

from detune_sim import cases
from detune_sim.aero.tables import SWEEP_DISC, RotorAero
from detune_sim.geometry import Cascade
from detune_sim.rotor import RotorStructure
from detune_sim.timedomain.excitation import BladeState, pluck
from detune_sim.timedomain.plan import fit_aero
from detune_sim.timedomain.rfa import RotorFit, band_for, sample_points
from detune_sim.timedomain.simulator import Scales, Simulator, StateBlock

STEPS_PER_PERIOD = 40         # at least, per period of the stiffest blade
PLUCK_RAD = 0.01              # excitation=pluck: blade 0 released from this angle
KICK_IMPULSE = 0.2            # ~/kick: moment impulse int C_M dtau on blade 0 (~0.01 rad swing)
SCALES = Scales()             # c = 1 m, U = 1 m/s: simulated seconds equal tau, as in the MCAP log
BASE = cases.CALIBRATED or cases.DEFAULTS   # geometry and structure the parameters start from
NARROW_SIGN = 1.0 if BASE.narrow == "above-even" else -1.0


def case_defaults(case: int) -> dict:
    """Detuning parameter defaults of a paper case (cases.py)."""
    c = cases.get_case(case)
    return {"freq_detuning": cases.FREQ_DETUNING if c.frequency else 0.0,
            "spacing_detuning": NARROW_SIGN * cases.SPACING_DETUNING if c.spacing else 0.0}


@dataclass(frozen=True)
class CaseSpec:
    """What the model fields of RotorParams define: geometry, structure and aerodynamics."""

    case: int
    mach: float
    k: float
    spacing_detuning: float
    freq_detuning: float
    mass_ratio: float
    r_alpha: float
    damping_g: float
    aero_model: str

    def structure(self) -> RotorStructure:
        return RotorStructure.alternate(cases.N_BLADES, self.freq_detuning,
                                        cases.get_case(self.case).high, self.mass_ratio,
                                        self.r_alpha, self.damping_g)

    def cascade(self) -> Cascade:
        """BASE geometry; spacing_detuning > 0 narrows the passages above even blades."""
        return Cascade(self.mach, BASE.stagger_deg, BASE.gap, BASE.x0, self.spacing_detuning)

    def tables(self, cache_dir="default"):
        """The aerodynamic tables (detune_sim.aero.tables.RotorAero), or the synthetic model."""
        if self.aero_model == "synthetic":
            from detune_sim.timedomain.synthetic import demo_aero
            return demo_aero(cases.N_BLADES, period=self.cascade().period)
        return RotorAero(self.cascade(), cases.N_BLADES, SWEEP_DISC, cache_dir=cache_dir)

    def sample_points(self) -> np.ndarray:
        return sample_points(band_for(self.structure().freq_ratio, self.k))


def case_spec(params) -> CaseSpec:
    return CaseSpec(**{f: getattr(params, f) for f in CaseSpec.__dataclass_fields__})


def _table_sample(spec: CaseSpec, k: float) -> np.ndarray:
    """One table sample, computed in a worker (picklable; no disk access there)."""
    return spec.tables(cache_dir=None)(k)


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C reaches the node, not its workers
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class Planner:
    """Rational fits by CaseSpec: missing table samples computed in worker processes, cached in
    memory and in the on-disk tables.

    ``request`` starts a fit without blocking; ``fit`` returns it when ready (None while
    pending, raises the build's error if it failed).
    """

    def __init__(self, workers: int = 2, cache_dir="default"):
        self.workers = workers
        self.cache_dir = cache_dir
        self._pool = None
        self._jobs = {}       # spec -> (tables, ks, [Future]) while sampling
        self._fits = {}       # spec -> RotorFit

    def _fit_now(self, spec, tables):
        self._fits[spec] = fit_aero(tables, spec.structure(), spec.k)

    def request(self, spec: CaseSpec) -> None:
        if spec in self._fits or spec in self._jobs:
            return
        tables = spec.tables(self.cache_dir)
        if spec.aero_model == "synthetic":            # cheap: no worker start-up
            self._fit_now(spec, tables)
            return
        missing = [k for k in spec.sample_points() if round(float(k), 12) not in tables.cache]
        if not missing:                               # cached: fitted at once
            self._fit_now(spec, tables)
            return
        # workers start with Ctrl-C blocked (the mask is inherited), so a Ctrl-C during their
        # start-up (imports, before the initializer) cannot print their tracebacks
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            if self._pool is None:
                self._pool = ProcessPoolExecutor(self.workers, multiprocessing.get_context("spawn"),
                                                 initializer=_ignore_sigint)
            self._jobs[spec] = (tables, missing,
                                [self._pool.submit(_table_sample, spec, k) for k in missing])
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def fit(self, spec: CaseSpec, timeout: float | None = 0.0) -> RotorFit | None:
        """The fit for spec, waiting up to timeout s (None: until done) for its samples."""
        self.request(spec)
        if spec in self._jobs:
            tables, ks, futures = self._jobs[spec]
            if wait(futures, timeout)[1]:
                return None
            del self._jobs[spec]                      # a failed sample raises here, once
            for k, f in zip(ks, futures):
                tables.cache[round(float(k), 12)] = f.result()
            tables._save_all()
            self._fit_now(spec, tables)
        return self._fits[spec]

    def close(self) -> None:
        if self._pool is not None:
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            for proc in processes:          # a sample in progress is not waited for
                try:
                    proc.terminate()
                except (OSError, AttributeError):
                    pass
            # then wait for the pool's manager thread: left running, it races the interpreter's
            # exit hook (Python 3.11: 'OSError: Bad file descriptor' printed at exit)
            self._pool.shutdown(wait=True, cancel_futures=True)


class LiveRotor:
    """A Simulator advanced one published sample at a time, with the node's excitation."""

    def __init__(self, params, fit: RotorFit, carry: BladeState | None = None):
        self.params = params
        self.spec = case_spec(params)
        self.fit = fit
        structure = self.spec.structure()
        self.sample_s = params.real_time_factor / params.publish_rate_hz
        self.sample_tau = self.sample_s / SCALES.seconds_per_tau
        dt_max = 2 * math.pi / (STEPS_PER_PERIOD * params.k * structure.freq_ratio.max())
        self.substeps = max(1, math.ceil(self.sample_tau / dt_max - 1e-9))
        self.sim = Simulator(structure, fit, params.k, self.sample_tau / self.substeps)
        self.modes = self.sim.eigen_modes()
        if carry is None:
            self.reset()
        else:
            self.sim.reset(carry)

    @property
    def n_blades(self) -> int:
        return self.sim.n_blades

    def reset(self) -> None:
        """Rest, or blade 0 plucked (excitation=pluck)."""
        initial = pluck(self.n_blades, 0, PLUCK_RAD) if self.params.excitation == "pluck" else None
        self.sim.reset(initial)

    def kick(self) -> None:
        self.sim.kick(0, KICK_IMPULSE)

    def blade_state(self) -> BladeState:
        n = self.n_blades
        y = self.sim.output()
        return BladeState(y[:n], y[n:2 * n])

    def advance(self) -> StateBlock:
        """One sample interval; returns the last step's sample (arrays (1, N))."""
        noise = self.params.noise_intensity if self.params.excitation == "noise" else 0.0
        b = self.sim.step(self.substeps, noise_intensity=noise)
        return StateBlock(b.tau[-1:], b.angle[-1:], b.velocity[-1:] / SCALES.seconds_per_tau,
                          b.moment[-1:] * SCALES.moment_factor)

    def describe(self) -> dict:
        """Derived run configuration for /rotor_config."""
        return {"n_blades": self.n_blades, "k_ref": self.params.k, "dt_tau": self.sim.dt_tau,
                "substeps_per_sample": self.substeps, "sample_interval_s": self.sample_s,
                "seconds_per_tau": SCALES.seconds_per_tau,
                "moment_unit": SCALES.moment_unit, "period": self.sim.model.period,
                "fit": {**self.fit.as_json(), "n_states": self.sim.model.n_states},
                "structure": {f: getattr(self.sim.structure, f).tolist()
                              for f in ("mass_ratio", "r_alpha", "freq_ratio", "damping")},
                "pluck_rad": PLUCK_RAD, "kick_impulse": KICK_IMPULSE,
                "modes_eig": [{"label": m.label, "damping": m.damping, "frequency": m.frequency}
                              for m in self.modes]}
