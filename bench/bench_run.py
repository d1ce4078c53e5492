"""Streaming `detune-sim run`: peak resident memory against the duration, and end-to-end
throughput (blade-steps/s, everything written), each in a fresh process.

    python bench/bench_run.py [--quick]      -> bench/results/run.json

Memory: peak RSS (getrusage of the finished child, ru_maxrss: the run's process; the worker
processes are listed separately as RUSAGE_CHILDREN of the child is not visible from here, so
the table-sample and identification workers are reported by their own peaks where measured).
The tables are computed once beforehand (a warm cache), so the set-up is the same for every
duration and the curve shows what the streaming costs.
"""
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "run.json"
COARSE = ["--cells", "20", "--periods", "20"]
CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from detune_sim.cli import main
code = main(sys.argv[1:])
own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print("BENCH " + json.dumps({"code": code, "wall_s": time.perf_counter() - t0,
                             "rss_kb": own, "children_max_rss_kb": kids}), file=sys.stderr)
sys.exit(code)
"""


def one(duration, workdir, env, case=1):
    prefix = Path(workdir) / f"d{duration:g}"
    p = subprocess.run([sys.executable, "-c", CHILD, "run", "--case", str(case), "--duration",
                        f"{duration:g}", "--out", str(prefix), "--json", "--overwrite"] + COARSE,
                       capture_output=True, text=True, env=env, cwd=ROOT)
    bench = json.loads(next(l for l in p.stderr.splitlines() if l.startswith("BENCH "))[6:])
    out = json.loads(p.stdout)
    size = sum(f.stat().st_size for f in Path(workdir).rglob(f"d{duration:g}*") if f.is_file())
    meta = json.loads((Path(workdir) / f"d{duration:g}.parts" / "meta.json").read_text())
    return {"duration_tau": duration, "exit": p.returncode, "samples": out["samples"],
            "rrd_decimation": meta.get("rrd_decimation"),
            "peak_rss_mb": bench["rss_kb"] / 1024,
            "workers_peak_rss_mb": bench["children_max_rss_kb"] / 1024,
            "wall_s": bench["wall_s"], "stream_s": out["elapsed_s"],
            "blade_steps_per_s": out["blade_steps_per_s"], "output_mb": size / 1e6,
            "damping_track": out.get("damping_track"), "warnings": out["warnings"]}


def main():
    quick = "--quick" in sys.argv
    durations = [4e2, 4e3, 4e4] if quick else [4e2, 4e3, 4e4, 4e5]
    with tempfile.TemporaryDirectory() as work:
        env = dict(os.environ, DETUNE_SIM_CACHE=str(Path(work) / "cache"))
        one(20.0, work, env)                               # fill the table cache
        rows = []
        for d in durations:
            rows.append(one(d, work, env))
            r = rows[-1]
            print(f"{d:8g} tau: peak RSS {r['peak_rss_mb']:6.1f} MB (workers {r['workers_peak_rss_mb']:.0f} MB), "
                  f"{r['blade_steps_per_s']:.3g} blade-steps/s, {r['output_mb']:.0f} MB, "
                  f"{r['wall_s']:.1f} s", flush=True)
            for f in Path(work).glob(f"d{d:g}*"):
                subprocess.run(["rm", "-rf", str(f)])
    rss = [r["peak_rss_mb"] for r in rows]
    from detune_sim.run import online, parts, sinks, streaming
    settings = {k: getattr(m, k) for m, names in (
        (streaming, ("BLOCK_STEPS",)), (parts, ("PART_SAMPLES",)),
        (sinks, ("MCAP_ZSTD_LEVEL", "MCAP_CHUNK", "RERUN_SAMPLES_PER_PERIOD", "RERUN_BATCH")),
        (online, ("MAX_IN_FLIGHT", "TRACK_DUTY", "FINISH_WAIT_S"))) for k in names}
    result = {"what": "detune-sim run --case 1 (12 blades, dt 0.05, pluck, tables at 20 cells), "
                      "fresh process per duration, warm table cache",
              "settings": settings,
              "rows": rows, "peak_rss_spread": max(rss) / min(rss) - 1.0,
              "throughput_target_blade_steps_per_s": 1e6,
              "largest_run_blade_steps_per_s": rows[-1]["blade_steps_per_s"],
              "python": sys.version.split()[0], "date": time.strftime("%Y-%m-%d")}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=1))
    print(f"peak RSS spread {100 * result['peak_rss_spread']:.1f} %; written {OUT}")


if __name__ == "__main__":
    main()
