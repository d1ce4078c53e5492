"""Whole-process times of the commands users run (fresh processes, medians).

`detune-sim aero --k 1.0 --json` (the CLI's start-up plus one solve), measured alternately with
the floor under it in the same venv (`python -c "import numpy"`, the one import a solve cannot
do without, and `python -c pass`) and, for comparison, `python -c "import numpy, scipy.special"`
(what the solver imported before aero/special.py), and `detune-sim reproduce --json --no-plots`
from a cold and a warm aerodynamic-table cache; writes bench/results/cli.json.

    .venv/bin/python -m bench.bench_cli [--repeats 5]
"""
import argparse
import json
import os
from pathlib import Path
import statistics
import subprocess
import tempfile
import time

ROOT = Path(__file__).parent.parent
RESULTS = Path(__file__).parent / "results" / "cli.json"
EXE = str(ROOT / ".venv" / "bin" / "detune-sim")


PYTHON = str(ROOT / ".venv" / "bin" / "python")
FLOOR = "import numpy"
WITH_SCIPY = "import numpy, scipy.special"


def _time(args, env=None, exe=EXE):
    t0 = time.perf_counter()
    subprocess.run([exe, *args], check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    out = tempfile.mkdtemp(prefix="detune_bench_cli_")
    aero, floor, scipy, bare = [], [], [], []
    for _ in range(3 * args.repeats):             # alternately: the same load on all four
        aero.append(_time(["aero", "--k", "1.0", "--json"]))
        floor.append(_time(["-c", FLOOR], exe=PYTHON))
        scipy.append(_time(["-c", WITH_SCIPY], exe=PYTHON))
        bare.append(_time(["-c", "pass"], exe=PYTHON))
    cold_env = dict(os.environ, DETUNE_SIM_CACHE=tempfile.mkdtemp(prefix="detune_bench_cache_"))
    repro = ["reproduce", "--json", "--no-plots", "--out", out]
    cold = _time(repro, cold_env)
    warm = [_time(repro, cold_env) for _ in range(args.repeats)]
    command = f".venv/bin/python -m bench.bench_cli --repeats {args.repeats}"
    rows = [{"what": "detune-sim aero --k 1.0 --json (whole process)",
             "seconds": statistics.median(aero), "samples": aero, "target_s": 0.3},
            {"what": f'floor: python -c "{FLOOR}" (same venv, alternately)',
             "seconds": statistics.median(floor), "samples": floor, "target_s": None},
            {"what": f'python -c "{WITH_SCIPY}" (the floor before aero/special.py)',
             "seconds": statistics.median(scipy), "samples": scipy, "target_s": None},
            {"what": 'python -c pass (same venv: start-up and the ROS wheels\' re-exec)',
             "seconds": statistics.median(bare), "samples": bare, "target_s": None},
            {"what": "detune-sim reproduce --json --no-plots, empty table cache",
             "seconds": cold, "samples": [cold], "target_s": 10.0},
            {"what": "detune-sim reproduce --json --no-plots, cached tables",
             "seconds": statistics.median(warm), "samples": warm, "target_s": None}]
    for r in rows:
        print(f"{r['what']:<60} {r['seconds']:7.2f} s")
    print(f"reproduce: {command}")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"command": command, "rows": rows, "cpus": os.cpu_count(),
                                   "loadavg": os.getloadavg()}, indent=1))


if __name__ == "__main__":
    main()
