"""Whole reproduction benchmark: the five cases, k step 0.01 plus resonance crossings, root loci.

Run:  .venv/bin/python bench/bench_reproduce.py
Prints the wall time of one parameter set (the documented defaults), how many distinct
aerodynamic solutions it needed and how many the cases shared.
"""
import time

import detune_sim  # noqa: F401  (one BLAS thread)
from detune_sim.cases import DEFAULTS
from detune_sim.reproduce import reproduce


def main():
    tables = {}
    t = time.perf_counter()
    reproduce(DEFAULTS, tables=tables)
    wall = time.perf_counter() - t
    solves = sum(len(a.cache) for a in tables.values())
    print(f"reproduce (defaults, 5 cases, dk = 0.01): {wall:.1f} s wall, {solves} aerodynamic "
          f"solutions for {len(tables)} geometries (cases 1-2 and 3-5 share theirs)")
    print("reproduce: .venv/bin/python bench/bench_reproduce.py")


if __name__ == "__main__":
    main()
