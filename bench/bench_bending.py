"""Cost of the bending-torsion time-domain model against torsion alone, in fresh processes.

For paper cases 1 and 5 at k_ref = 1 on the SWEEP_DISC tables (already on disk: a warm-up
process computes them), torsion-only and with a bending mode (omega_h / omega_0 = 0.7,
x_alpha = 0.1, rotor.BendingTorsionStructure), each child process measures:

  plan      the planned fit from the cached tables (timedomain.plan, fit cache off), with its
            state space and stability check;
  cached    the same with the planned fit on disk (a repeated run);
  stepper   Simulator on the planned fit (model and exact discretisation, dt = 0.05);
  steps     free response, STEPS steps after a pluck (blade-steps/s = N steps / s);
  identify  identify_decay of an 8000-sample pluck record (both motions for bending-torsion);

medians over --repeats processes, torsion and bending alternating (the same load on both), and
the ratios bending / torsion from the same run; plus the 2-DOF table cost per k (one
CascadeSolver.motions solve per phase) against the torsion table's.  Writes
bench/results/bending_cost.json.

    .venv/bin/python -m bench.bench_bending [--repeats 3]
"""
import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "bending_cost.json"
BENDING = (0.7, 0.1)
STEPS = 40000
CHILD = r"""
import json, sys, time
import numpy as np
from detune_sim.aero.tables import RotorAero
from detune_sim.identify import ModalBasis, identify_decay
from detune_sim.rotor import BendingTorsionStructure, Rotor
from detune_sim.run import mode_band
from detune_sim.timedomain import Simulator, pluck
from detune_sim.timedomain import plan
case, dofs, steps = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
f_h, x_alpha = float(sys.argv[4]), float(sys.argv[5])
rotor = Rotor.paper(case)
st = rotor.structure if dofs == 1 else BendingTorsionStructure.from_torsion(rotor.structure, f_h, x_alpha)
tables = RotorAero(rotor.cascade, 12, dofs=dofs)
out = {}
plan.STORE_FITS = False
t = time.perf_counter(); fit, model = plan.plan_model(tables, st, 1.0); out["plan_s"] = time.perf_counter() - t
plan.STORE_FITS = True
plan.plan_model(tables, st, 1.0)                     # stores the fit (if not there yet)
t = time.perf_counter(); fit, model = plan.plan_model(tables, st, 1.0); out["cached_s"] = time.perf_counter() - t
t = time.perf_counter(); sim = Simulator(st, fit, 1.0, 0.05); out["stepper_s"] = time.perf_counter() - t
out["states"] = sim.model.n_states
h0 = None if dofs == 1 else 0.01 * float(np.sqrt(st.inertia[0] / st.dof_mass[0]))
sim.reset(pluck(12, 0, 0.01, bending=h0))
sim.step(100)
t = time.perf_counter(); sim.step(steps); out["steps_s"] = time.perf_counter() - t
sim.reset(pluck(12, 0, 0.01, bending=h0))
record = np.concatenate([[sim.output()[:12 * dofs]], sim.step(8000).positions])
basis = ModalBasis.travelling_waves(12, sim.model.period, dofs)
t = time.perf_counter(); identify_decay(record, 0.05, 1.0, basis, band=mode_band(st)); out["identify_s"] = time.perf_counter() - t
print(json.dumps(out))
"""
TABLE_CHILD = r"""
import json, sys, time
from detune_sim.aero.tables import SWEEP_DISC, _rotor_matrices
from detune_sim.rotor import Rotor
rotor = Rotor.paper(int(sys.argv[1]))
_rotor_matrices(rotor.cascade, 12, SWEEP_DISC, [rotor.cascade.x0], 0.95, int(sys.argv[2]))
t = time.perf_counter()
for k in (0.9, 1.0, 1.1):
    _rotor_matrices(rotor.cascade, 12, SWEEP_DISC, [rotor.cascade.x0], k, int(sys.argv[2]))
print(json.dumps({"table_s_per_k": (time.perf_counter() - t) / 3}))
"""


def _child(script, *args):
    out = subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=ROOT, check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default="1,5")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    rows = []
    for case in (int(c) for c in args.cases.split(",")):
        for dofs in (1, 2):                                  # warm-up: tables and fits on disk
            _child(CHILD, case, dofs, 1000, *BENDING)
        runs = {1: [], 2: []}
        tables = {1: [], 2: []}
        for _ in range(args.repeats):
            for dofs in (1, 2):
                runs[dofs].append(_child(CHILD, case, dofs, STEPS, *BENDING))
                tables[dofs].append(_child(TABLE_CHILD, case, dofs))
        row = {"case": case}
        for dofs, name in ((1, "torsion"), (2, "bending")):
            med = {key: statistics.median(r[key] for r in runs[dofs])
                   for key in ("plan_s", "cached_s", "stepper_s", "steps_s", "identify_s")}
            med["states"] = runs[dofs][0]["states"]
            med["blade_steps_per_s"] = 12 * STEPS / med["steps_s"]
            med["table_s_per_k"] = statistics.median(r["table_s_per_k"] for r in tables[dofs])
            med["samples"] = runs[dofs]
            row[name] = med
        row["ratio"] = {key: row["bending"][key] / row["torsion"][key]
                        for key in ("plan_s", "cached_s", "stepper_s", "steps_s", "identify_s",
                                    "states", "table_s_per_k")}
        rows.append(row)
        r = row["ratio"]
        print(f"case {case}: states {row['torsion']['states']} -> {row['bending']['states']}; "
              f"bending / torsion: plan {r['plan_s']:.2f}x, cached {r['cached_s']:.2f}x, "
              f"stepper {r['stepper_s']:.2f}x, stepping {r['steps_s']:.2f}x, identify "
              f"{r['identify_s']:.2f}x, table per k {r['table_s_per_k']:.2f}x", flush=True)
    command = f".venv/bin/python -m bench.bench_bending --repeats {args.repeats} --cases {args.cases}"
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"command": command, "bending": {"f_h": BENDING[0],
                                                                   "x_alpha": BENDING[1]},
                                   "steps": STEPS, "rows": rows, "cpus": os.cpu_count(),
                                   "loadavg_start": load, "loadavg_end": os.getloadavg()},
                                  indent=1))
    print(f"written {RESULTS}")


if __name__ == "__main__":
    main()
