"""A run's set-up: the rotor's aerodynamic tables (computed where missing, cached), the planned
fit and the Simulator, before the first step."""
from dataclasses import dataclass

from ..aero.tables import RotorAero, prefetch
from ..timedomain import Simulator, band_for, sample_points
from .config import Excitation, RunConfig

WORKERS = 2               # processes for missing table samples


@dataclass
class Setup:
    """What the simulation starts from: the rotor, its tables, the Simulator (fit, model,
    discretisation), the reference reduced frequency and the excitation."""

    rotor: object
    aero: RotorAero
    sim: Simulator
    k_ref: float
    excitation: Excitation

    @property
    def structure(self):
        return self.rotor.structure

    @property
    def cascade(self):
        return self.rotor.cascade


def prepare(cfg: RunConfig, progress=None) -> Setup:
    """The tables on the fit band (workers.process_pool; Ctrl-C keeps what is computed), the
    fit and the Simulator.  progress(done, total) per table sample."""
    rotor, k_ref = cfg.rotor, cfg.k_ref
    aero = RotorAero(rotor.cascade, rotor.n_blades, cfg.disc, cache_dir=cfg.cache,
                     dofs=rotor.dofs)
    prefetch(aero, sample_points(band_for(rotor.structure.freq_ratio, k_ref)), WORKERS, progress)
    excitation = cfg.excite()
    sim = Simulator(rotor.structure, aero, k_ref, cfg.dt, forcing=excitation.forcing,
                    seed=cfg.seed, workers=WORKERS)   # the cluster samples about the crossings
    return Setup(rotor, aero, sim, k_ref, excitation)
