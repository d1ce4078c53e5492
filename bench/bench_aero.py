"""Aerodynamics benchmark: converged C_M for a 12-blade rotor at one k.

Run:  .venv/bin/python bench/bench_aero.py
Prints median wall times (set-up + solves) over repeats, the accuracy against a finer reference
and the peak memory, for the 12 interblade phase angles (uniform cascade) and the 6 pair-phase
2x2 matrices (alternate spacing 13.3 %), at the default geometry, M = 1.15, k = 1.
"""
import resource
import statistics
import time

import numpy as np

import detune_sim  # noqa: F401  (one BLAS thread)

from detune_sim.aero import cascade as cascade_module
from detune_sim.aero.cascade import CascadeSolver, Discretisation
from detune_sim.aero.influence import rotor_phases
from detune_sim.geometry import Cascade

REPEATS = 5
REFERENCE = Discretisation(cells=400, periods=160)


def timed(fn, cold):
    """Median wall time; cold: the geometry's layout (cells, shifts, Galerkin map) is rebuilt
    every time, as for the first k of a geometry; warm: it is reused, as in a k sweep."""
    fn()                     # warm-up: first-call imports are not part of the figure
    times, out = [], None
    for _ in range(REPEATS):
        if cold:
            cascade_module._LAYOUTS.clear()
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def main():
    print(__doc__.strip().splitlines()[0])
    for name, cascade, method, phases in (
            ("12 IBPAs, uniform", Cascade(), "tuned", rotor_phases(12, 1)),
            ("6 pair phases, d = 0.133", Cascade(spacing_detuning=0.133), "pair", rotor_phases(12, 2))):
        ref = getattr(CascadeSolver(cascade, 1.0, REFERENCE), method)(phases)
        ref = ref.cm if method == "tuned" else ref.cm_matrix
        for disc in (Discretisation(cells=25, periods=30), Discretisation(cells=50, periods=40),
                     Discretisation(cells=100, periods=80)):
            run = lambda: getattr(CascadeSolver(cascade, 1.0, disc), method)(phases)
            cold, r = timed(run, True)
            warm, _ = timed(run, False)
            val = r.cm if method == "tuned" else r.cm_matrix
            err = np.abs(val - ref).max() / np.abs(ref).max()
            print(f"{name:26s} cells={disc.cells:4d} periods={disc.periods:3d}: median {cold * 1e3:6.1f} ms "
                  f"cold, {warm * 1e3:6.1f} ms warm, max error {err:.1e} of max|C_M|")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory (incl. the reference runs): {peak:.0f} MB")
    print("reproduce: .venv/bin/python bench/bench_aero.py")


if __name__ == "__main__":
    main()
