"""Aerodynamic tables of a study's geometries: computed once, as tasks, kept in the on-disk cache.

The client opens each geometry's ``RotorAero`` (aero/tables.py, which reads the on-disk cache),
submits tasks only for the k it lacks (chunks of k sized to ~0.5 s), stores what comes back in
that cache as each geometry completes, and hands out ``AeroTable``s (or their futures) to the
studies.  Workers compute with ``cache_dir=None``: on a remote cluster their disk is not the
client's.

A bending-torsion rotor's tables (``dofs=2``) are its (2N, 2N) load matrices (RotorAero(dofs=2),
a cache key of their own); one solve per phase gives the plunge and pitch columns, so a k costs
what a torsion k costs (measured at 50 cells, 40 periods, 12 blades, cold: uniform 0.0097 s
torsion / 0.0092 s bending-torsion, alternate spacing 0.029 / 0.026 s): the chunks are sized the same.
"""
from dataclasses import dataclass, field

import numpy as np

from ..aero.tables import RotorAero
from .kernel import AeroTable

TARGET_TASK_S = 0.5
# seconds per k of one 12-blade rotor matrix at 50 cells, cold (measured uniform / alternate:
# 0.0097 / 0.029 s quiet, 0.039 / 0.107 s beside a test suite), scaled with cells^2; only used
# to size the chunks (the alternate one had stayed at an old solver's 1.2 s: one k per task)
COST_50_CELLS = {1: 0.02, 2: 0.06}


def _solve(cascade, n_blades, disc, ks, dofs=1):
    """Task: (len(ks), N, N) rotor matrices at full-chord ks (dofs 2: (len(ks), 2N, 2N)); no
    disk cache on the worker."""
    return RotorAero(cascade, n_blades, disc, cache_dir=None, dofs=dofs).many(ks)


def _assemble(k, k_paper, chunks, index, dofs=1):
    """Task: the AeroTable of one geometry from cached matrices and computed chunks."""
    parts = {}
    for ks, mats in zip(index, chunks):
        parts.update({kk: a for kk, a in zip(ks, mats)})
    return AeroTable(k, k_paper, np.array([parts[kk] for kk in k]), dofs)


def chunk_size(cascade, disc) -> int:
    per_k = COST_50_CELLS[cascade.period] * (disc.cells / 50.0) ** 2
    return max(1, int(TARGET_TASK_S / per_k))


@dataclass
class _Pending:
    aero: RotorAero
    k: np.ndarray                 # full-chord k
    k_paper: np.ndarray
    futures: list = field(default_factory=list)
    chunks: list = field(default_factory=list)


class Tables:
    """The tables of several geometries; ``grid(cascade)`` gives each one's k grid (paper's k,
    k_full = k_scale * k_paper); dofs: 1 torsion, 2 bending-torsion."""

    def __init__(self, runner, n_blades, disc, grid, k_scale=1.0, cache_dir="default", dofs=1):
        self.runner, self.n_blades, self.disc, self.dofs = runner, n_blades, disc, int(dofs)
        self.grid, self.k_scale, self.cache_dir = grid, float(k_scale), cache_dir
        self._pending = {}
        self.computed = 0          # k solves submitted (not found in the cache)

    def request(self, cascade):
        """Submit the missing k of this geometry (idempotent)."""
        if cascade in self._pending:
            return
        aero = RotorAero(cascade, self.n_blades, self.disc, cache_dir=self.cache_dir,
                         dofs=self.dofs)
        k_paper = np.asarray(self.grid(cascade), dtype=float)
        k = np.round(self.k_scale * k_paper, 12)
        p = _Pending(aero, k, k_paper)
        missing = [float(x) for x in k if float(x) not in aero.cache]
        size = chunk_size(cascade, self.disc)
        for i in range(0, len(missing), size):
            ks = missing[i:i + size]
            p.chunks.append(ks)
            p.futures.append(self.runner.submit(_solve, cascade, self.n_blades, self.disc, ks,
                                                self.dofs, name="aero-table"))
        self.computed += len(missing)
        self._pending[cascade] = p

    def future(self, cascade):
        """A future (or lazy task) of the geometry's AeroTable, for tasks that depend on it."""
        self.request(cascade)
        p = self._pending[cascade]
        cached = [float(x) for x in p.k if float(x) in p.aero.cache]
        index = [cached] + [list(ks) for ks in p.chunks]
        mats = [np.array([p.aero.cache[x] for x in cached])] + p.futures
        return self.runner.submit(_assemble, p.k, p.k_paper, mats, index, self.dofs,
                                  name="aero-assemble")

    def chunk_futures(self, cascade):
        return list(self._pending[cascade].futures)

    def table(self, cascade) -> AeroTable:
        """The geometry's AeroTable in the client (waits for its tasks, stores them on disk)."""
        self.request(cascade)
        p = self._pending[cascade]
        if p.futures:
            self.store(cascade, self.runner.results(p.futures))
        return AeroTable(p.k, p.k_paper, p.aero.many(p.k), self.dofs)

    def store(self, cascade, results):
        """Put computed chunks in the geometry's on-disk cache."""
        p = self._pending[cascade]
        for ks, mats in zip(p.chunks, results):
            p.aero.store(ks, mats)
        p.futures, p.chunks = [], []
