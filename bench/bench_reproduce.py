"""Whole reproduction benchmark: the five cases, k step 0.01 plus resonance crossings, root loci.

Run:  .venv/bin/python bench/bench_reproduce.py
Prints the wall time of what ``detune-sim reproduce --no-plots`` computes (the calibrated set and
the documented defaults, sharing their aerodynamic solves) and of one set alone, with the number
of distinct aerodynamic solutions.
"""
import time

import detune_sim  # noqa: F401  (one BLAS thread)
from detune_sim.cases import CALIBRATED, DEFAULTS
from detune_sim.reproduce import prepare_tables, reproduce


def timed(sets):
    tables = prepare_tables(sets)
    t = time.perf_counter()
    for p in sets:
        reproduce(p, tables=tables)
    return time.perf_counter() - t, sum(len(a.cache) for a in tables.values())


def main():
    for sets, name in (([DEFAULTS], "defaults only (--defaults)"),
                       ([CALIBRATED, DEFAULTS], "calibrated + defaults (reproduce)")):
        wall, solves = timed(sets)
        print(f"{name:36s}: {wall:5.1f} s wall, {solves} aerodynamic solutions "
              "(cases 1-2 and 3-5 share a geometry)")
    print("reproduce: .venv/bin/python bench/bench_reproduce.py")


if __name__ == "__main__":
    main()
