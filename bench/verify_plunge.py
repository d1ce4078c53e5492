"""Verification of the plunge (bending) aerodynamics: the numbers behind tests/test_plunge.py.

* Isolated plate: the cascade solver with the neighbours switched off against the
  Garrick-Rubinow closed form (aero/isolated.py) at three (M, k, x0), per cells; and the closed
  form's low-frequency limit C_L,h -> -4 i k / beta (first correction -2 k^2 / beta^3).
* Linearity: plunge = (pitch about x0a - pitch about x0b) / (x0a - x0b), moments about one
  centre (exact for the discretised equation: V_a - V_b = i k (x0a - x0b) = (x0a - x0b) V_h).
* Convergence of C_L,h, C_M,h (and of pitch, from the same solves: CascadeSolver.motions) for
  the 12 phases of a 12-blade rotor, default geometry, M = 1.15, k = 1 (uniform and alternate
  spacing 13.3 %): in cells against 800 cells (whole jump closure, du = 1/100), in periods
  against 640 periods at 100 cells; errors are max |dC| / max |C| over the phases.

Writes bench/results/plunge.json, rendered into docs/verification.md by ``python -m bench.readme``.

    .venv/bin/python -m bench.verify_plunge
"""
import argparse
import json
from pathlib import Path
import time

import detune_sim  # noqa: F401  (before numpy: one BLAS thread)
import numpy as np

from detune_sim.aero.cascade import CascadeSolver, Discretisation
from detune_sim.aero.influence import rotor_phases
from detune_sim.aero.isolated import isolated_coefficients
from detune_sim.geometry import Cascade

RESULTS = Path(__file__).parent / "results" / "plunge.json"
COMMAND = ".venv/bin/python -m bench.verify_plunge"
ISOLATED_CASES = ((1.15, 1.0, 0.5), (1.5, 0.3, 0.0), (2.0, 2.0, 0.4))
ISOLATED_CELLS = (25, 50, 100, 200)
CELLS = (25, 50, 100, 200, 400)
PERIODS = (20, 40, 80, 160)
CELL_REFERENCE = Discretisation(cells=800, periods=80, du=0.01, reflections=None)
PERIOD_REFERENCE = Discretisation(cells=100, periods=640)
GEOMETRIES = {"uniform": Cascade(), "alternate": Cascade(spacing_detuning=0.133)}


def isolated():
    rows = []
    for mach, k, x0 in ISOLATED_CASES:
        cl, cm = isolated_coefficients(mach, k, x0, "plunge")
        cascade = Cascade(mach=mach, stagger_deg=80.0, x0=x0)
        for cells in ISOLATED_CELLS:
            s = CascadeSolver(cascade, k, Discretisation(cells=cells, periods=40),
                              interference=False)
            r = s.tuned([0.3], motion="plunge")
            rows.append({"mach": mach, "k": k, "x0": x0, "cells": cells,
                         "cl_exact": [cl.real, cl.imag], "cm_exact": [cm.real, cm.imag],
                         "cl_error": float(abs(r.cl[0] - cl) / abs(cl)),
                         "cm_error": float(abs(r.cm[0] - cm) / abs(cl))})
    return rows


def low_frequency():
    rows = []
    for mach in (1.15, 1.5):
        beta = np.sqrt(mach * mach - 1.0)
        for k in (1e-2, 1e-3, 1e-4):
            cl, cm = isolated_coefficients(mach, k, 0.5, "plunge")
            lead = -4j * k / beta
            rows.append({"mach": mach, "k": k,
                         "relative_to_limit": float(abs(cl - lead) / abs(lead)),
                         "relative_to_limit_and_correction":
                             float(abs(cl - lead + 2 * k * k / beta ** 3) / abs(lead)),
                         "cm_mid_chord": float(abs(cm) / abs(lead))})
    return rows


def linearity():
    rows = []
    xa, xb = 0.1, 0.8
    for name, cascade in GEOMETRIES.items():
        for k in (0.3, 1.0):
            s = CascadeSolver(cascade, k, Discretisation(cells=100, periods=80))
            phases = rotor_phases(12, cascade.period)
            x0 = cascade.x0
            if cascade.period == 1:
                pa, pb = s.tuned(phases, x0=xa), s.tuned(phases, x0=xb)
                h = s.tuned(phases, motion="plunge")
                loads = [(pa.cl, pa.cm, pb.cl, pb.cm, h.cl, h.cm)]
            else:
                pa, pb = s.pair(phases, x0=xa), s.pair(phases, x0=xb)
                h = s.pair(phases, motion="plunge")
                loads = [(pa.cl_matrix, pa.cm_matrix, pb.cl_matrix, pb.cm_matrix,
                          h.cl_matrix, h.cm_matrix)]
            for cla, cma, clb, cmb, clh, cmh in loads:
                # moments about x0: C_M(x0) = C_M(xa) + (x0 - xa) C_L
                cma, cmb = cma + (x0 - xa) * cla, cmb + (x0 - xb) * clb
                rows.append({"geometry": name, "k": k,
                             "cl": float(np.abs((cla - clb) / (xa - xb) - clh).max()
                                         / np.abs(clh).max()),
                             "cm": float(np.abs((cma - cmb) / (xa - xb) - cmh).max()
                                         / np.abs(cmh).max())})
    return rows


def _loads(cascade, disc, k=1.0):
    s = CascadeSolver(cascade, k, disc)
    r = s.motions(rotor_phases(12, cascade.period))
    return {"cl_plunge": r.cl[..., 0], "cm_plunge": r.cm[..., 0],
            "cl_pitch": r.cl[..., 1], "cm_pitch": r.cm[..., 1]}


def _errors(values, ref):
    return {key: float(np.abs(values[key] - ref[key]).max() / np.abs(ref[key]).max())
            for key in ref}


def convergence():
    out = []
    for name, cascade in GEOMETRIES.items():
        ref = _loads(cascade, CELL_REFERENCE)
        for cells in CELLS:
            out.append({"geometry": name, "study": "cells", "cells": cells, "periods": 80,
                        "errors": _errors(_loads(cascade, Discretisation(cells=cells,
                                                                         periods=80)), ref)})
        ref = _loads(cascade, PERIOD_REFERENCE)
        for periods in PERIODS:
            out.append({"geometry": name, "study": "periods", "cells": 100, "periods": periods,
                        "errors": _errors(_loads(cascade, Discretisation(cells=100,
                                                                         periods=periods)), ref)})
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = {"command": COMMAND, "isolated": isolated(), "low_frequency": low_frequency(),
              "linearity": linearity(), "convergence": convergence(),
              "cell_reference": {"cells": 800, "periods": 80, "du": 0.01, "reflections": None},
              "period_reference": {"cells": 100, "periods": 640}}
    result["seconds"] = time.perf_counter() - t0
    for r in result["isolated"]:
        print(f"isolated M {r['mach']} k {r['k']} x0 {r['x0']} cells {r['cells']:4d}: "
              f"C_L,h {r['cl_error']:.1e}, C_M,h {r['cm_error']:.1e} (of |C_L,h|)")
    for r in result["low_frequency"]:
        print(f"low frequency M {r['mach']} k {r['k']:g}: |C_L,h / (-4ik/beta) - 1| = "
              f"{r['relative_to_limit']:.2e}; with -2k^2/beta^3: "
              f"{r['relative_to_limit_and_correction']:.1e}")
    for r in result["linearity"]:
        print(f"linearity {r['geometry']} k {r['k']}: C_L {r['cl']:.1e}, C_M {r['cm']:.1e}")
    for r in result["convergence"]:
        e = r["errors"]
        print(f"{r['geometry']:9s} {r['study']:7s} {r['cells']:4d} cells {r['periods']:4d} "
              f"periods: plunge C_L {e['cl_plunge']:.1e} C_M {e['cm_plunge']:.1e}; pitch C_L "
              f"{e['cl_pitch']:.1e} C_M {e['cm_pitch']:.1e}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.json} in {result['seconds']:.0f} s; reproduce: {COMMAND}")


if __name__ == "__main__":
    main()
