"""Verification of the bending-torsion frequency domain (the issue's limits and the isolated plate),
with the independent references of tests/test_bending_stability.py and tests/test_bending_flutter.py:

* omega_h -> infinity at x_alpha = 0 (and at x_alpha = 0.1): max |p - p_torsion| of the torsion
  modes against today's torsion-only rotor, per omega_h: synthetic aerodynamics (every k the
  bending modes reach) by the k-method, p-k and the continued roots; the cascade (cases 1 and 5,
  20-cell tables, one k) by the k-method;
* decoupling: the aerodynamic cross terms removed, x_alpha = 0: max relative difference of every
  mode from the torsion-only and the plunge-only problems;
* the isolated plate's flutter boundary (one-blade BendingTorsionStructure, Garrick-Rubinow
  coefficients) against the independent calculation, and against first-order piston theory.

Writes bench/results/bending_verification.json (rendered into docs/bending.md).

    .venv/bin/python -m bench.verify_bending
"""
import json
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import detune_sim  # noqa: E402,F401
import numpy as np  # noqa: E402

from test_bending_flutter import (independent_gr_boundary, independent_piston_boundary,  # noqa: E402
                                  library_aero, library_boundary, piston_matrices, plate)
from test_bending_stability import FAST, N, bt  # noqa: E402
from detune_sim.aero.tables import RotorAero  # noqa: E402
from detune_sim.continuation import continued_roots  # noqa: E402
from detune_sim.identify import match_modes  # noqa: E402
from detune_sim.rotor import Rotor, RotorStructure  # noqa: E402
from detune_sim.stability import k_method, p_k_method  # noqa: E402
from detune_sim.timedomain.synthetic import demo_motion_aero  # noqa: E402

RESULTS = ROOT / "bench" / "results" / "bending_verification.json"
F_H = (3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
MACHS = (1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 40.0)
COMMAND = ".venv/bin/python -m bench.verify_bending"


def torsion_error(result, ref, structure):
    keep = result.bending_share < 0.5
    p, shapes = result.p[keep], result.shapes[structure.n_blades:, keep]
    j = match_modes(p, shapes, ref.p, ref.shapes)
    return float(np.abs(p - ref.p[j]).max())


def limits():
    out = []
    aero = demo_motion_aero(N, 1)
    torsion = RotorStructure.tuned(N, damping=0.001)
    methods = {"k-method": k_method, "p-k": p_k_method,
               "continued root": lambda s, a, k: continued_roots(s, a, k)}
    for x_alpha in (0.0, 0.1):
        for name, method in methods.items():
            ref = method(torsion, aero.block(1, 1), 1.0)
            err = [torsion_error(method(bt(torsion, f, x_alpha), aero, 1.0), ref, torsion)
                   for f in F_H]
            out.append({"aero": "synthetic (demo_motion_aero)", "method": name,
                        "x_alpha": x_alpha, "f_h": list(F_H), "error": err})
    for case in (1, 5):
        rotor = Rotor.paper(case)
        a2 = RotorAero(rotor.cascade, N, FAST, cache_dir=None, dofs=2)(1.0)
        a1 = RotorAero(rotor.cascade, N, FAST, cache_dir=None)(1.0)
        ref = k_method(rotor.structure, a1, 1.0)
        for x_alpha in (0.0, 0.1):
            err = [torsion_error(k_method(bt(rotor.structure, f, x_alpha), a2, 1.0), ref,
                                 rotor.structure) for f in F_H]
            out.append({"aero": f"cascade, case {case} (20 cells, 20 periods, k = 1)",
                        "method": "k-method", "x_alpha": x_alpha, "f_h": list(F_H),
                        "error": err})
    return out


def decoupling():
    out = []
    for period in (1, 2):
        aero = demo_motion_aero(N, period).without_coupling()
        torsion = RotorStructure.tuned(N, damping=0.001) if period == 1 else \
            RotorStructure.alternate(N, 0.08, damping=0.001)
        st = bt(torsion, 0.7, 0.0, 0.002)
        plunge = RotorStructure(st.mass_ratio, 2.0, st.bending_freq_ratio, st.bending_damping)
        for name, method in (("k-method", k_method), ("p-k", p_k_method)):
            r = method(st, aero, 1.0)
            both = np.concatenate([method(torsion, aero.block(1, 1), 1.0).p,
                                   method(plunge, aero.block(0, 0), 1.0).p])
            j = match_modes(r.p, np.ones((1, r.p.size)), both, np.ones((1, both.size)))
            out.append({"aero": f"synthetic, period {period}", "method": name,
                        "max_relative": float(np.abs(r.p / both[j] - 1).max())})
    return out


def isolated():
    rows = []
    for mach in MACHS:
        st = plate(mach)
        k_ref, nu = library_boundary(st, library_aero(mach))
        row = {"mach": mach, "mu": float(st.mass_ratio[0]), "k_ref": k_ref, "nu": nu}
        k_ind, nu_ind = independent_gr_boundary(st, mach)
        row.update(k_ref_independent=k_ind, nu_independent=nu_ind,
                   rel_k=abs(k_ref / k_ind - 1), rel_nu=abs(nu / nu_ind - 1))
        kp_lib, nup_lib = library_boundary(st, lambda k, m=mach: sum(
            piston_matrices(m) * np.array([1.0, 1j * k])[:, None, None]))
        kp, nup = independent_piston_boundary(st, mach)
        row.update(k_ref_piston=kp, nu_piston=nup, rel_piston_library=abs(kp_lib / kp - 1),
                   gr_over_piston=k_ref / kp - 1, gr_over_piston_m2=(k_ref / kp - 1) * mach ** 2)
        rows.append(row)
    return rows


def main():
    t0 = time.perf_counter()
    out = {"command": COMMAND, "limits": limits(), "decoupling": decoupling(),
           "isolated": isolated(),
           "isolated_structure": "mu = 200 / M, r_alpha 0.5, x_alpha 0.2, omega_h / omega_alpha "
                                 "0.5, elastic axis 0.4 chord, g = 0"}
    out["seconds"] = time.perf_counter() - t0
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1))
    for r in out["limits"]:
        print(f"{r['aero']}, {r['method']}, x_alpha {r['x_alpha']}: "
              + " ".join(f"{e:.1e}" for e in r["error"]))
    for r in out["decoupling"]:
        print(f"decoupled {r['aero']} {r['method']}: {r['max_relative']:.1e}")
    for r in out["isolated"]:
        print(f"M {r['mach']:g}: k_ref {r['k_ref']:.10f} (independent "
              f"{r['k_ref_independent']:.10f}, rel {r['rel_k']:.1e}), piston {r['k_ref_piston']:.10f}, "
              f"GR/piston - 1 = {r['gr_over_piston']:.3e} (x M^2 {r['gr_over_piston_m2']:.4f})")
    print(f"written {RESULTS} ({out['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
