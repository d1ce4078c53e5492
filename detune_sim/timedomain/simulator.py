"""Streaming rotor simulator (for live use) and a batch run returning a SimulationRecord.

Internally everything is nondimensional: time tau = U t / c, angles rad, rates d alpha/d tau,
moments C_M on 1/2 rho U^2 c^2.  For a chord c (m) and speed U (m/s): t = tau c / U seconds,
rates times U / c give rad/s, omega_0 = k_ref U / c rad/s, and moments times 1/2 rho U^2 c^2
give N m per metre span (with a density).  The default Scales (c = 1 m, U = 1 m/s) make seconds
equal tau units.

Bending and torsion (rotor.BendingTorsionStructure): the state holds h (on the chord) and alpha
of every blade; StateBlock and SimulationRecord carry them apart (angle / velocity / moment for
torsion as before, bending / bending_velocity / lift for h, h' and C_L on 1/2 rho U^2 c).
Kicks and the engine-order forcing act on the moment (``motion="plunge"``: a kick of lift);
white noise drives every degree of freedom, lift and moment alike.
"""
from dataclasses import asdict, dataclass

import numpy as np

from ..conventions import Scales, check_motion
from ..record import SimulationRecord
from ..rotor import RotorStructure
from ..checks import blade_index, finite, positive
from .excitation import BladeState, EngineOrderForcing, white_noise
from .integrate import BlockStepper, Stepper, check_time_step
from .plan import plan_model
from .rfa import RotorFit
from .statespace import StateSpaceModel, build_state_space


DENSE_MAX_STATES = 600


class _DenseStepper:
    """Stepper of the whole (dense) model with BlockStepper's interface."""

    def __init__(self, model: StateSpaceModel, dt_tau: float):
        self.model = model
        self.stepper = Stepper.from_matrices(model.a, model.b, model.c, model.d, dt_tau)
        self.dt = self.stepper.dt

    def initial_state(self, angle, rate):
        n = self.model.n_dofs
        x = np.zeros(self.model.n_states)
        x[:n], x[n:2 * n] = angle, rate
        return x

    def impulse(self, blade_moment):
        return self.model.b @ blade_moment

    def output(self, x):
        return self.model.c @ x

    def run(self, x0, u, n_steps):
        return self.stepper.run(x0, u, n_steps)


@dataclass(frozen=True)
class StateBlock:
    """Samples at the end of each step: tau (n,); angle rad, velocity rad per unit tau and
    aerodynamic moment C_M (n, N); for bending and torsion also bending h/c, its rate per unit
    tau and the aerodynamic lift C_L (n, N) (None for torsion)."""

    tau: np.ndarray
    angle: np.ndarray
    velocity: np.ndarray
    moment: np.ndarray
    bending: np.ndarray | None = None
    bending_velocity: np.ndarray | None = None
    lift: np.ndarray | None = None

    @property
    def positions(self) -> np.ndarray:
        """(n, N) angles, or (n, 2N) (h, alpha) for bending and torsion (what identify takes)."""
        return self.angle if self.bending is None else np.concatenate([self.bending, self.angle],
                                                                      axis=1)


def _block(tau, y, n, dofs) -> StateBlock:
    """StateBlock of outputs y (n_t, 3 n dofs): positions, rates, loads (motion-major)."""
    if dofs == 1:
        return StateBlock(tau, y[:, :n], y[:, n:2 * n], y[:, 2 * n:])
    h, a, hv, av, cl, cm = (y[:, i * n:(i + 1) * n] for i in range(6))
    return StateBlock(tau, a, av, cm, h, hv, cl)


class Simulator:
    """Rotor in the time domain, stepped in blocks.

    aero: a ready RotorFit, or what timedomain.plan.fit_aero samples (a callable k -> (N, N)
    complex moment matrix, or an aero.tables.RotorAero) on `band` (default rfa.band_for).
    forcing: optional EngineOrderForcing applied on every step; seed: for white noise.
    stepper: "block" (BlockStepper, in the cell-phase basis; needs a structure that repeats with
    the aerodynamics), "dense" (Stepper on the whole model) or "auto": dense up to
    DENSE_MAX_STATES states, where one large matrix product per block of steps beats the batched
    small ones (12 blades, 124 states: 4.6e7 vs 2.4e7 blade-steps/s, bench/bench_timedomain.py),
    block beyond.  Both are the same exact discretisation (tests/test_timedomain.py).
    """

    def __init__(self, structure: RotorStructure, aero, k_ref: float, dt_tau: float, band=None,
                 forcing: EngineOrderForcing | None = None, seed=None, workers: int = 1,
                 stepper: str = "auto"):
        kappa = (structure.freq_ratio if structure.dofs == 1 else structure.dof_freq) \
            * positive("k_ref", k_ref)
        if isinstance(aero, RotorFit):
            self.fit, model = aero, None
        else:                              # the planner's model, built (and checked) once
            self.fit, model = plan_model(aero, structure, k_ref, band, workers=workers)
        lo, hi = self.fit.band
        if kappa.min() < lo or kappa.max() > hi:
            raise ValueError(f"band must contain the blade frequencies k = {kappa.min():.4g}.."
                             f"{kappa.max():.4g}, got [{lo:.4g}, {hi:.4g}]")
        self.structure = structure
        self.model = build_state_space(structure, self.fit, k_ref) if model is None else model
        if forcing is not None:
            check_time_step(dt_tau, forcing.frequency * self.model.k_ref, "engine-order forcing")
        self.modes = self.model.modes()
        check_time_step(dt_tau, float(np.abs(self.modes.s.imag).max()))
        if stepper not in ("auto", "block", "dense"):
            raise ValueError(f"stepper must be 'auto', 'block' or 'dense', got {stepper!r}")
        if stepper == "auto":
            stepper = ("block" if self.model.basis is not None
                       and self.model.n_states > DENSE_MAX_STATES else "dense")
        if stepper == "block" and self.model.basis is None:
            raise ValueError("stepper 'block' needs a structure that repeats with the "
                             "aerodynamics (use 'dense' for a mistuned rotor)")
        self.stepper = (BlockStepper.from_model(self.model, dt_tau) if stepper == "block"
                        else _DenseStepper(self.model, dt_tau))
        self.forcing = forcing
        self.rng = np.random.default_rng(seed)
        self.reset()

    @property
    def n_blades(self) -> int:
        return self.model.n_blades

    @property
    def dofs(self) -> int:
        return self.model.dofs

    @property
    def dt_tau(self) -> float:
        return self.stepper.dt

    @property
    def tau(self) -> float:
        return self.steps * self.dt_tau

    def reset(self, initial_state: BladeState | None = None) -> None:
        """Start at tau = 0 from blade angles and rates (default rest), aerodynamic lags at rest."""
        n = self.n_blades
        angle, rate = np.zeros(n), np.zeros(n)
        if initial_state is not None:
            if initial_state.n_blades != n:
                raise ValueError(f"initial_state has {initial_state.n_blades} blades, "
                                 f"the rotor {n}")
            angle, rate = initial_state.angle, initial_state.rate
            if self.dofs == 1 and initial_state.has_bending:
                raise ValueError("initial_state has bending, the rotor is torsion-only")
        if self.dofs != 1:
            h = np.zeros(n) if initial_state is None else initial_state.bending_or_zero
            hr = np.zeros(n) if initial_state is None else initial_state.bending_rate_or_zero
            angle, rate = np.concatenate([h, angle]), np.concatenate([hr, rate])
        self.state = self.stepper.initial_state(angle, rate)
        self.steps = 0

    def kick(self, blade: int, amplitude: float, motion: str = "pitch") -> None:
        """Impulsive moment int C_M dtau = amplitude on `blade`, now (motion 'plunge': a lift
        impulse int C_L dtau on a bending-torsion rotor)."""
        impulse = np.zeros(self.n_blades * self.dofs)
        j = blade_index(blade, self.n_blades)
        if check_motion(motion) == "pitch" and self.dofs != 1:
            j += self.n_blades
        elif motion == "plunge" and self.dofs == 1:
            raise ValueError("a plunge kick needs a bending-torsion rotor")
        impulse[j] = finite("kick amplitude", amplitude)
        self.state = self.state + self.stepper.impulse(impulse)

    def _inputs(self, u_moment, noise):
        """Blade moments (n_steps, N) and white noise (n_steps, N dofs) as model inputs."""
        if self.dofs == 1:
            return u_moment if noise is None else (noise if u_moment is None else u_moment + noise)
        n_steps = (u_moment if u_moment is not None else noise).shape[0]
        u = np.zeros((n_steps, self.dofs * self.n_blades)) if noise is None else noise
        if u_moment is not None:
            u[:, self.n_blades:] += u_moment
        return u

    def step(self, n_steps: int, noise_intensity: float = 0.0,
             rng: np.random.Generator | None = None) -> StateBlock:
        """Advance n_steps; white-noise moments of intensity S (C_M^2 tau, two-sided) from rng
        (default the simulator's seeded generator), plus the engine-order forcing if set
        (sampled at mid-step)."""
        if int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps}")
        n_steps, n, dt = int(n_steps), self.n_blades, self.dt_tau
        u = w = None
        if self.forcing is not None:
            mid = (self.steps + np.arange(n_steps) + 0.5) * dt
            u = self.forcing.moment(mid, n, self.model.k_ref)
        if noise_intensity:
            w = white_noise(rng or self.rng, n_steps, n * self.dofs, noise_intensity, dt)
        if u is not None or w is not None:
            u = self._inputs(u, w)
        y, self.state = self.stepper.run(self.state, u, n_steps)
        tau = (self.steps + np.arange(1, n_steps + 1)) * dt
        self.steps += n_steps
        return _block(tau, y, n, self.dofs)

    def output(self) -> np.ndarray:
        """Angle, rate and aerodynamic moment now (3N,), without external moments (bending and
        torsion: (6N,) positions (h, alpha), rates, loads (C_L, C_M))."""
        return self.stepper.output(self.state)

    def eigen_modes(self) -> list:
        """[ModeEstimate] of the model (d + i nu = s / k_ref), sorted by travelling-wave label."""
        return self.modes.estimates()


def simulate(structure: RotorStructure, aero, k_ref: float, dt_tau: float, duration_tau: float,
             *, initial: BladeState | None = None, kicks=(), noise_intensity: float = 0.0,
             forcing: EngineOrderForcing | None = None, seed=None, band=None,
             scales: Scales = Scales(), workers: int = 1) -> SimulationRecord:
    """A whole run from tau = 0 to duration_tau (samples every dt_tau, the initial one included;
    its moment is the aerodynamic one of the initial state).

    kicks: Kick events, applied at the step nearest to their tau (0 <= tau < duration_tau).
    Arguments as for Simulator; modes_eig holds the model's modes (modes_identified is left to
    detune_sim.identify).
    """
    positive("duration_tau", duration_tau)
    sim = Simulator(structure, aero, k_ref, dt_tau, band, forcing, seed, workers)
    n_steps = int(round(duration_tau / sim.dt_tau))
    if n_steps < 1:
        raise ValueError(f"duration_tau = {duration_tau:g} is shorter than dt_tau = {dt_tau:g}")
    at = {}
    for k in kicks:
        if not 0 <= k.tau < duration_tau:
            raise ValueError(f"kick tau must be in [0, {duration_tau:g}), got {k.tau}")
        blade_index(k.blade, sim.n_blades)
        at.setdefault(min(int(round(k.tau / sim.dt_tau)), n_steps - 1), []).append(k)
    sim.reset(initial)
    first = sim.output()
    blocks, done = [], 0
    for stop in sorted(at) + [n_steps]:
        if stop > done:
            blocks.append(sim.step(stop - done, noise_intensity))
            done = stop
        for k in at.get(stop, ()):
            sim.kick(k.blade, k.amplitude)
    n = sim.n_blades
    tau = np.concatenate([[0.0]] + [b.tau for b in blocks])
    first = _block(np.zeros(1), first[None], n, sim.dofs)
    fields = ("angle", "velocity", "moment") + (("bending", "bending_velocity", "lift")
                                                if sim.dofs != 1 else ())
    series = {f: np.concatenate([getattr(first, f)] + [getattr(b, f) for b in blocks])
              for f in fields}
    angle, velocity, moment = series["angle"], series["velocity"], series["moment"]
    to_s = scales.seconds_per_tau
    params = {
        "k_ref": float(k_ref), "dt_tau": sim.dt_tau, "duration_tau": n_steps * sim.dt_tau,
        "omega_0_rad_s": float(k_ref) / to_s, "period": sim.model.period,
        "fit": {**sim.fit.as_json(), "n_states": sim.model.n_states},
        "structure": structure.as_dict(),
        "initial": None if initial is None else {
            "angle": initial.angle.tolist(), "rate": initial.rate.tolist(),
            **({"bending": initial.bending_or_zero.tolist(),
                "bending_rate": initial.bending_rate_or_zero.tolist()}
               if initial.has_bending else {})},
        "kicks": [asdict(k) for k in kicks], "noise_intensity": float(noise_intensity),
        "forcing": None if forcing is None else asdict(forcing), "seed": seed,
        "scales": asdict(scales), "seconds_per_tau": to_s,
        "structural_damping": "equivalent viscous 2 g kappa alpha' (exact at the blade frequency)",
    }
    extra = {}
    if sim.dofs != 1:
        extra = {"bending": series["bending"], "bending_velocity": series["bending_velocity"] / to_s,
                 "lift": series["lift"] * scales.lift_factor,        # 1/2 rho U^2 c
                 "lift_unit": scales.lift_unit}
    return SimulationRecord(time_s=tau * to_s, tau=tau, angle=angle, velocity=velocity / to_s,
                            moment=moment * scales.moment_factor, moment_unit=scales.moment_unit,
                            params=params, modes_eig=sim.eigen_modes(),
                            mode_shapes=sim.modes.shapes, **extra)
