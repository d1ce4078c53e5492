"""`detune-sim run` set-up in fresh processes: what run.prepare does before the first step (the
aerodynamic tables, the planned fit with its stability check, the model and its discretisation),
for the five cases at k = 1 with run's tables (SWEEP_DISC), from

  cold          an empty cache directory (tables computed in run's worker processes);
  tables cached the tables on disk, the fit planned again (its file removed);
  cached        tables and planned fit on disk (a repeated run, the ROS node's restart);

each a median over fresh processes, with the import of detune_sim.run beside it; writes
bench/results/setup.json.

    .venv/bin/python -m bench.bench_setup [--repeats 3]
"""
import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "setup.json"
CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
from detune_sim.rotor import Rotor
from detune_sim.run import RunConfig, prepare
t1 = time.perf_counter()
setup = prepare(RunConfig(Rotor.paper(int(sys.argv[1])), k=1.0, cache=sys.argv[2]))
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "prepare_s": t2 - t1,
                  "states": setup.sim.model.n_states}))
"""
TARGETS = {"cold": 2.0, "tables cached": None, "cached": 0.3}


def _child(case, cache):
    out = subprocess.run([sys.executable, "-c", CHILD, str(case), str(cache)], cwd=ROOT,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default="1,2,3,4,5")
    args = ap.parse_args(argv)
    rows = []
    for case in (int(c) for c in args.cases.split(",")):
        runs = {"cold": [], "tables cached": [], "cached": []}
        for _ in range(args.repeats):                   # each in an empty cache of its own
            with tempfile.TemporaryDirectory(prefix="detune_bench_setup_") as cache:
                runs["cold"].append(_child(case, cache))
        with tempfile.TemporaryDirectory(prefix="detune_bench_setup_") as cache:
            _child(case, cache)                           # fills it
            for _ in range(args.repeats):               # alternately: the same load on both
                for f in Path(cache).glob("fit-*.npz"):
                    f.unlink()
                runs["tables cached"].append(_child(case, cache))
                runs["cached"].append(_child(case, cache))
        for what, samples in runs.items():
            rows.append({"case": case, "what": what, "states": samples[0]["states"],
                         "prepare_s": statistics.median(r["prepare_s"] for r in samples),
                         "import_s": statistics.median(r["import_s"] for r in samples),
                         "samples": [r["prepare_s"] for r in samples],
                         "target_s": TARGETS[what]})
            print(f"case {case} {what:<14} prepare {rows[-1]['prepare_s']:.3f} s "
                  f"(import {rows[-1]['import_s']:.3f} s)", flush=True)
    command = f".venv/bin/python -m bench.bench_setup --repeats {args.repeats}"
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"command": command, "rows": rows, "cpus": os.cpu_count(),
                                   "loadavg": os.getloadavg()}, indent=1))


if __name__ == "__main__":
    main()
