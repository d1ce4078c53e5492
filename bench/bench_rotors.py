"""Any rotor, measured (issue 18): `detune-sim run`'s set-up for a geometry the cache has never
seen, uniform and alternately spaced; 24 blades against 12 (set-up and the cost of a blade-step);
the peak resident memory of a 24-blade 400-tau run.  Fresh processes, medians, the ratios from
the same run; writes bench/results/rotors.json (docs/verification.md renders it).

    .venv/bin/python -m bench.bench_rotors [--repeats 3]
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
RESULTS = ROOT / "bench" / "results" / "rotors.json"
# a geometry no shipped case or test uses: its tables are computed from scratch
GEOMETRY = dict(mach=1.2, stagger_deg=58.0, gap=0.82, x0=0.35)
CHILD = r"""
import json, sys, time
from detune_sim.geometry import Cascade
from detune_sim.rotor import Rotor, RotorStructure
from detune_sim.run import RunConfig, prepare
n, d, cache, steps = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], int(sys.argv[4])
g = json.loads(sys.argv[5])
rotor = Rotor(Cascade(g["mach"], g["stagger_deg"], g["gap"], g["x0"], d),
              RotorStructure.tuned(n, 150.0, 0.5774, 0.002))
t0 = time.perf_counter()
setup = prepare(RunConfig(rotor, k=1.0, cache=cache))
t1 = time.perf_counter()
sim = setup.sim
sim.step(100)                                   # warm
t2 = time.perf_counter()
for _ in range(steps // 5000):
    sim.step(5000)
t3 = time.perf_counter()
print(json.dumps({"prepare_s": t1 - t0, "states": sim.model.n_states,
                  "blade_steps_per_s": n * (steps // 5000) * 5000 / (t3 - t2)}))
"""
TARGETS = {"uniform cold set-up (s)": 3.0, "alternate cold set-up (s)": 8.0,
           "24/12 set-up": 2.0, "24/12 time per blade-step": 2.0, "24-blade peak RSS (MB)": 600}


def _child(n, d, cache, steps=20000):
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), str(d), str(cache), str(steps),
                          json.dumps(GEOMETRY)], cwd=ROOT, check=True, capture_output=True,
                         text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _cold(n, d, repeats):
    runs = []
    for _ in range(repeats):                             # each in an empty cache of its own
        with tempfile.TemporaryDirectory(prefix="detune_bench_rotors_") as cache:
            runs.append(_child(n, d, cache))
    return {"prepare_s": statistics.median(r["prepare_s"] for r in runs),
            "blade_steps_per_s": statistics.median(r["blade_steps_per_s"] for r in runs),
            "states": runs[0]["states"], "samples": [r["prepare_s"] for r in runs]}


def _peak_rss_24(cache) -> float:
    """MB: the largest resident set of `detune-sim run` (24 blades, 400 tau) and its workers."""
    with tempfile.TemporaryDirectory(prefix="detune_bench_rotors_") as work:
        rotor = Path(work) / "fan.toml"
        rotor.write_text((ROOT / "detune_sim" / "rotors" / "template.toml").read_text())
        wrapper = (
            "import resource, subprocess, sys\n"
            f"subprocess.run([sys.executable, '-m', 'detune_sim.cli', 'run', {str(rotor)!r}, "
            f"'--duration', '400', '--out', {str(Path(work) / 'fan')!r}, '--quiet'], "
            "check=True, capture_output=True)\n"
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n")
        out = subprocess.run([sys.executable, "-c", wrapper], cwd=ROOT, check=True,
                             capture_output=True, text=True,
                             env=dict(os.environ, DETUNE_SIM_CACHE=str(cache)))
        return float(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    load = os.getloadavg()
    uniform = _cold(12, 0.0, args.repeats)
    print(f"uniform 12 blades, cold: {uniform['prepare_s']:.2f} s", flush=True)
    alternate = _cold(12, 0.1, args.repeats)
    print(f"alternate 12 blades, cold: {alternate['prepare_s']:.2f} s", flush=True)
    wide = _cold(24, 0.0, args.repeats)
    print(f"uniform 24 blades, cold: {wide['prepare_s']:.2f} s", flush=True)
    with tempfile.TemporaryDirectory(prefix="detune_bench_rotors_") as cache:
        rss = _peak_rss_24(cache)
    print(f"24-blade 400-tau run: peak RSS {rss:.0f} MB", flush=True)
    rows = {"uniform cold set-up (s)": uniform["prepare_s"],
            "alternate cold set-up (s)": alternate["prepare_s"],
            "24/12 set-up": wide["prepare_s"] / uniform["prepare_s"],
            "24/12 time per blade-step": uniform["blade_steps_per_s"] / wide["blade_steps_per_s"],
            "24-blade peak RSS (MB)": rss}
    command = f".venv/bin/python -m bench.bench_rotors --repeats {args.repeats}"
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({
        "command": command, "geometry": GEOMETRY, "rows": rows, "targets": TARGETS,
        "details": {"uniform_12": uniform, "alternate_12": alternate, "uniform_24": wide},
        "cpus": os.cpu_count(), "loadavg_start": load, "loadavg_end": os.getloadavg()},
        indent=1))
    for name, value in rows.items():
        print(f"{name}: {value:.3g} (target {TARGETS[name]})")
    print(f"written {RESULTS}; reproduce: {command}")


if __name__ == "__main__":
    main()
