"""The rotor node's model: a rotor (file or paper case, with the node's parameters applied),
fitted and discretised live.

The model is the one `detune-sim run` uses: the aerodynamic tables of detune_sim.aero.tables
(cascade solver at SWEEP_DISC, cached on disk) fitted per cell-phase group by
detune_sim.timedomain.plan.fit_aero.  Missing table samples are computed in worker processes
(aero.tables.TableJob), so the node keeps publishing on its old model while a new one is
planned; a cached rotor is fitted at once.  Timing changes only re-discretise (the fit is kept).

Time step: one published message every ``real_time_factor / publish_rate_hz`` simulated seconds,
split into equal steps no coarser than STEPS_PER_PERIOD per blade period, so the messages sample
the simulation uniformly in simulated time.
"""
import math
from dataclasses import dataclass

import numpy as np

from detune_sim.aero.tables import SWEEP_DISC, RotorAero, TableJob
from detune_sim.conventions import Scales
from detune_sim.rotor import Rotor
from detune_sim.timedomain.excitation import BladeState, pluck
from detune_sim.timedomain.integrate import BLOCK
from detune_sim.timedomain.plan import band_frequencies, fit_aero
from detune_sim.timedomain.rfa import RotorFit, band_for, sample_points
from detune_sim.timedomain.simulator import Simulator, StateBlock

STEPS_PER_PERIOD = 40         # at least, per period of the stiffest blade
# substeps per Simulator.step call: below the stepper's block, whose path computes every
# output of whole blocks (only the sample's last step is published; measured on case 5, 304
# states: 34 substeps in one call 4.4 ms, 14 in one call 0.62 ms, the same 34 in calls of 31
# and 3 about 1.5 ms; the results are the same, calls in sequence being one call)
CHUNK = BLOCK - 1
KICK_IMPULSE = 0.2            # ~/kick: moment impulse int C_M dtau on blade 0 (~0.01 rad swing)
SCALES = Scales()             # c = 1 m, U = 1 m/s: simulated seconds equal tau, as in the MCAP log
                              # (with tip timing: the rig's, tiptiming.config.rig_scales)


@dataclass(frozen=True)
class ModelSpec:
    """What the model fields of RotorParams define: the rotor, the reference k and which
    aerodynamics (the planner's key)."""

    rotor: Rotor
    k: float
    aero_model: str

    def tables(self, cache_dir="default"):
        """The aerodynamic tables (detune_sim.aero.tables.RotorAero), or the synthetic model."""
        if self.aero_model == "synthetic":
            from detune_sim.timedomain.synthetic import demo_aero, demo_motion_aero
            demo = demo_aero if self.rotor.dofs == 1 else demo_motion_aero
            return demo(self.rotor.n_blades, period=self.rotor.cascade.period)
        return RotorAero(self.rotor.cascade, self.rotor.n_blades, SWEEP_DISC, cache_dir=cache_dir,
                         dofs=self.rotor.dofs)

    def sample_points(self) -> np.ndarray:
        """The fit band's samples (bending and torsion: both motions' frequencies)."""
        return sample_points(band_for(band_frequencies(self.rotor.structure), self.k))


def model_spec(params) -> ModelSpec:
    return ModelSpec(params.rotor(), params.k, params.aero_model)


class Planner:
    """Rational fits by ModelSpec: missing table samples computed in worker processes
    (aero.tables.TableJob: spawned, never re-running the node's main), cached in memory and in
    the on-disk tables.

    ``request`` starts a fit without blocking; ``fit`` returns it when ready (None while
    pending, raises the build's error if it failed).
    """

    def __init__(self, workers: int = 2, cache_dir="default"):
        self.workers = workers
        self.cache_dir = cache_dir
        self._jobs = {}       # spec -> TableJob while sampling
        self._fits = {}       # spec -> RotorFit

    def _fit_now(self, spec, tables):
        self._fits[spec] = fit_aero(tables, spec.rotor.structure, spec.k)

    def request(self, spec: ModelSpec) -> None:
        if spec in self._fits or spec in self._jobs:
            return
        tables = spec.tables(self.cache_dir)
        if spec.aero_model == "synthetic":            # cheap: no worker start-up
            self._fit_now(spec, tables)
            return
        job = TableJob(tables, spec.sample_points(), self.workers, method="spawn")
        if job.total == 0:                            # cached: fitted at once
            self._fit_now(spec, tables)
        else:
            self._jobs[spec] = job

    def fit(self, spec: ModelSpec, timeout: float | None = 0.0) -> RotorFit | None:
        """The fit for spec, waiting up to timeout s (None: until done) for its samples."""
        self.request(spec)
        job = self._jobs.get(spec)
        if job is not None:
            try:
                if not job.ready(timeout):
                    return None
            except BaseException:
                del self._jobs[spec]                  # a failed sample raises here, once
                job.kill()
                raise
            del self._jobs[spec]
            job.save()
            self._fit_now(spec, job.aero)
        return self._fits[spec]

    def close(self) -> None:
        for job in self._jobs.values():               # a sample in progress is not waited for
            job.kill()
        self._jobs = {}


class LiveRotor:
    """A Simulator advanced one published sample at a time, with the node's excitation;
    scales: its seconds (SCALES, or a tip-timing rig's)."""

    def __init__(self, params, fit: RotorFit, carry: BladeState | None = None,
                 scales: Scales = SCALES):
        self.params = params
        self.spec = model_spec(params)
        self.fit = fit
        self.scales = scales
        structure = self.spec.rotor.structure
        self.sample_s = params.real_time_factor / params.publish_rate_hz
        self.sample_tau = self.sample_s / scales.seconds_per_tau
        dt_max = 2 * math.pi / (STEPS_PER_PERIOD * params.k * band_frequencies(structure).max())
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

    @property
    def bending(self) -> bool:
        """A bending-torsion rotor: /blade_states has blade_NN/bending and blade_NN/torsion."""
        return self.sim.dofs != 1

    def reset(self) -> None:
        """Rest, or blade 0 plucked (excitation=pluck; bending and torsion: both motions, h/c
        = pluck_rad, as `detune-sim run`'s pluck)."""
        initial = (pluck(self.n_blades, 0, self.params.pluck_rad,
                         self.params.pluck_rad if self.bending else None)
                   if self.params.excitation == "pluck" else None)
        self.sim.reset(initial)

    def kick(self) -> None:
        self.sim.kick(0, KICK_IMPULSE)

    def blade_state(self) -> BladeState:
        n = self.n_blades
        y = self.sim.output()
        if self.bending:                     # (h, alpha), rates, loads: motion-major
            return BladeState(y[n:2 * n], y[3 * n:4 * n], y[:n], y[2 * n:3 * n])
        return BladeState(y[:n], y[n:2 * n])

    def advance(self, every_step: bool = False) -> StateBlock:
        """One sample interval; returns the last step's sample (arrays (1, N)), or with
        every_step each step's (tau from the interval's start; velocity rad/s)."""
        noise = self.params.noise_intensity if self.params.excitation == "noise" else 0.0
        left, tau0, blocks = self.substeps, self.sim.tau, []
        while left:
            b = self.sim.step(min(left, CHUNK), noise_intensity=noise)
            left -= min(left, CHUNK)
            blocks.append(b if every_step else None)
        names = ("tau", "angle", "velocity", "moment") + (
            ("bending", "bending_velocity", "lift") if self.bending else ())
        if every_step:
            b = StateBlock(*(np.concatenate([getattr(x, f) for x in blocks]) for f in names))
        keep = slice(None) if every_step else slice(-1, None)
        spt, sc = self.scales.seconds_per_tau, self.scales
        extra = {} if not self.bending else {      # h/c, 1/s and the lift unit (the record's)
            "bending": b.bending[keep], "bending_velocity": b.bending_velocity[keep] / spt,
            "lift": b.lift[keep] * sc.lift_factor}
        return StateBlock(b.tau[keep] - tau0, b.angle[keep], b.velocity[keep] / spt,
                          b.moment[keep] * self.scales.moment_factor, **extra)

    def describe(self) -> dict:
        """Derived run configuration for /rotor_config."""
        return {"rotor": self.spec.rotor.as_dict(), "n_blades": self.n_blades,
                "k_ref": self.params.k, "dt_tau": self.sim.dt_tau,
                "substeps_per_sample": self.substeps, "sample_interval_s": self.sample_s,
                "seconds_per_tau": self.scales.seconds_per_tau,
                "moment_unit": self.scales.moment_unit, "period": self.sim.model.period,
                "fit": {**self.fit.as_json(), "n_states": self.sim.model.n_states},
                "structure": self.sim.structure.as_dict(),
                "pluck_rad": self.params.pluck_rad, "kick_impulse": KICK_IMPULSE,
                "modes_eig": [{"label": m.label, "damping": m.damping, "frequency": m.frequency}
                              for m in self.modes]}
