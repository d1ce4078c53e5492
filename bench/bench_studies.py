"""Studies on Dask: samples/s of `study mistuning` on 1 and 2 local workers against a plain serial
numpy loop over the same samples, grid points per minute of `study map`, and the per-task costs
behind an estimate for a 100-node cluster.

Run:  .venv/bin/python bench/bench_studies.py [--repeats 3]   -> bench/results/studies.json
Every measurement runs in a fresh process (``--one KIND``); the kinds are interleaved
(serial, 1 worker, 2 workers, serial, ...) so that the ratios share the machine's load; medians.
Times exclude the cluster's start (reported separately) and the aerodynamic tables of the
mistuning study (computed once beforehand into a cache of the benchmark's own, as a study does:
"computed once, kept on disk").  The map study starts from an empty cache: its time is the
aerodynamics.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import detune_sim  # noqa: F401  (one BLAS thread)

HERE = Path(__file__).resolve().parent
RESULT = HERE / "results" / "studies.json"
CASE, K = 1, "0.9:1.3:0.01"
SIGMA = (0.005, 0.01, 0.02, 0.04)
SAMPLES = 1000                   # per sigma: 4000 samples
SEED = 1
MAP_VARY = "mach=1.12:1.18:0.02,gap=0.76:0.82:0.02"       # 16 points, default discretisation


def _mistuning_setup():
    from detune_sim.cases import CALIBRATED, N_BLADES, build
    from detune_sim.studies.common import k_grid, k_values
    from detune_sim.studies.mistuning import auto_block
    cascade, structure = build(CASE, CALIBRATED)
    grid = k_grid(cascade, k_values(K), CALIBRATED.k_scale, N_BLADES)
    return cascade, structure, grid, auto_block(grid.size)


def one_serial():
    """Plain serial numpy loop over the same samples and blocks, in this process."""
    from detune_sim.aero.tables import SWEEP_DISC, RotorAero
    from detune_sim.studies.kernel import AeroTable
    from detune_sim.studies.mistuning import evaluate_block
    cascade, structure, grid, block = _mistuning_setup()
    table = AeroTable(grid, grid, RotorAero(cascade, 12, SWEEP_DISC).many(grid))
    t0 = time.perf_counter()
    times = []
    for i, s in enumerate(SIGMA):
        for start in range(0, SAMPLES, block):
            t = time.perf_counter()
            evaluate_block(table, structure.inertia, structure.damping, structure.freq_ratio, s, i, SEED,
                           start, min(SAMPLES, start + block))
            times.append(time.perf_counter() - t)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "samples": SAMPLES * len(SIGMA), "block": block, "k_points": int(grid.size),
            "task_s_median": statistics.median(times), "tasks": len(times)}


def one_dask(workers):
    from detune_sim.studies.cluster import connect
    from detune_sim.studies.mistuning import study_mistuning
    _, _, grid, block = _mistuning_setup()
    t = time.perf_counter()
    runner = connect(None, workers=workers, progress=False, quiet=True)
    runner.client.wait_for_workers(workers, timeout=120)
    runner.client.run(_warm)             # a running cluster has its modules imported already
    _warm()
    import pandas, pyarrow.parquet  # noqa: F401,E401  (the client's Parquet writes: ~0.7 s once)
    start_s = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as out, runner:
        t = time.perf_counter()
        r = study_mistuning(case=CASE, k=K, sigma=SIGMA, samples=SAMPLES, seed=SEED,
                            out=Path(out) / "m", plot=False, runner=runner)
        wall = time.perf_counter() - t
    return {"wall_s": wall, "samples": int(len(r.samples)), "block": block, "k_points": int(grid.size),
            "cluster_start_s": start_s, "workers": workers, "k_solves": r.k_solves}


def one_overhead():
    """Scheduler + client overhead per task: 2000 no-op tasks through the study's Runner on a
    2-worker LocalCluster; and the client's cost to persist one block (Parquet)."""
    import numpy as np
    from detune_sim.studies.cluster import connect
    from detune_sim.studies.mistuning import block_frame
    from detune_sim.studies.store import BlockStore
    runner = connect(None, workers=2, progress=False, quiet=True)
    runner.client.wait_for_workers(2, timeout=120)
    with runner:
        n = 2000
        runner.results([runner.submit(_noop, i, name="warm") for i in range(50)])
        t = time.perf_counter()
        for _ in runner.as_completed([runner.submit(_noop, i, name="noop") for i in range(n)]):
            pass
        per_task = (time.perf_counter() - t) / n
    _, _, _, block = _mistuning_setup()
    fake = {"sample": np.arange(block), "seed": np.arange(block), "freq": np.ones((block, 12)),
            "least_damping": np.zeros(block), "least_k": np.zeros(block), "least_mode": np.zeros(block)}
    with tempfile.TemporaryDirectory() as d:
        store = BlockStore(d)
        t = time.perf_counter()
        for b in range(50):
            store.write(0, b, block_frame(0.01, fake))
        write = (time.perf_counter() - t) / 50
    return {"per_task_s": per_task, "tasks": n, "parquet_block_write_s": write, "block": block}


def _warm():
    import scipy.stats  # noqa: F401  (the summary's)
    import detune_sim.studies.mistuning  # noqa: F401


def _noop(i):
    return i


def one_map():
    from detune_sim.studies.cluster import connect
    from detune_sim.studies.maps import study_map
    runner = connect(None, workers=2, progress=False, quiet=True)
    runner.client.wait_for_workers(2, timeout=120)
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out, runner:
        t = time.perf_counter()
        r = study_map(case=CASE, vary=MAP_VARY, k=K, out=Path(out) / "p", plot=False, runner=runner,
                      cache_dir=cache)
        wall = time.perf_counter() - t
    points = int(r.least_damping.size)
    return {"wall_s": wall, "points": points, "k_solves": r.tables_computed, "workers": 2}


def _fresh(kind):
    env = dict(os.environ, DETUNE_SIM_CACHE=CACHE)
    out = subprocess.run([sys.executable, __file__, "--one", kind], capture_output=True, text=True,
                         env=env, cwd=HERE.parent)
    if out.returncode:
        raise RuntimeError(f"{kind}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


CACHE = os.environ.get("BENCH_STUDIES_CACHE") or tempfile.mkdtemp(prefix="bench_studies_cache_")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--summarise", action="store_true", help="recompute the summary of " + str(RESULT))
    args = ap.parse_args()
    if args.summarise:
        old = json.loads(RESULT.read_text())
        write(old["machine"], old["setup"]["repeats"], old["runs"])
        return
    if args.one:
        fn = {"serial": one_serial, "dask1": lambda: one_dask(1), "dask2": lambda: one_dask(2),
              "overhead": one_overhead, "map": one_map}[args.one]
        print(json.dumps(fn()))
        return
    load0 = os.getloadavg()
    # tables of the mistuning study once, into the benchmark's cache (as the first study run does)
    env = dict(os.environ, DETUNE_SIM_CACHE=CACHE)
    subprocess.run([sys.executable, "-c", "from detune_sim.aero.tables import RotorAero, SWEEP_DISC;"
                    "import sys; sys.path.insert(0, 'bench'); import bench_studies as b;"
                    "c, s, g, _ = b._mistuning_setup(); RotorAero(c, 12, SWEEP_DISC).many(g, 2)"],
                   check=True, env=env, cwd=HERE.parent)
    runs = {k: [] for k in ("serial", "dask1", "dask2", "map", "overhead")}
    for _ in range(args.repeats):
        for kind in ("serial", "dask1", "dask2", "map", "overhead"):
            runs[kind].append(_fresh(kind))
            print(kind, runs[kind][-1], flush=True)
    write({"cpus": os.cpu_count(), "loadavg_start": load0, "loadavg_end": os.getloadavg()},
          args.repeats, runs)


def write(machine, repeats, runs):
    med = lambda kind, key: statistics.median(r[key] for r in runs[kind])
    n = runs["serial"][0]["samples"]
    rate = {k: statistics.median(r["samples"] / r["wall_s"] for r in runs[k])
            for k in ("serial", "dask1", "dask2")}
    pts_min = statistics.median(60 * r["points"] / r["wall_s"] for r in runs["map"])
    per_sample = med("serial", "wall_s") / n
    task = med("serial", "task_s_median")
    overhead = med("overhead", "per_task_s")
    write = med("overhead", "parquet_block_write_s")
    block = runs["serial"][0]["block"]
    map_point_cpu = 2 * med("map", "wall_s") / runs["map"][0]["points"]     # 2 workers busy
    summary = {
        "samples_per_s": rate,
        "scaling_efficiency_2_workers": rate["dask2"] / (2 * rate["dask1"]),
        "dask1_over_serial": rate["dask1"] / rate["serial"],
        "map_points_per_minute_2_workers": pts_min,
        "per_sample_s": per_sample, "block_samples": block, "task_s": task,
        "scheduler_overhead_per_task_s": overhead, "client_parquet_write_per_block_s": write,
        "cluster_start_s": med("dask1", "cluster_start_s"),
        "map_cpu_s_per_point": map_point_cpu,
        "k_points": runs["serial"][0]["k_points"],
        # ratios of the runs made one after the other (same load), median over the repeats
        "paired_dask1_over_serial": statistics.median(
            s["wall_s"] / d["wall_s"] for s, d in zip(runs["serial"], runs["dask1"])),
        "paired_scaling_efficiency_2_workers": statistics.median(
            d1["wall_s"] / (2 * d2["wall_s"]) for d1, d2 in zip(runs["dask1"], runs["dask2"])),
    }
    summary["estimate_100_nodes"] = estimate(summary)
    out = {"machine": machine,
           "setup": {"case": CASE, "k": K, "sigma": SIGMA, "samples_per_sigma": SAMPLES,
                     "map_vary": MAP_VARY, "repeats": repeats,
                     "command": ".venv/bin/python bench/bench_studies.py"},
           "summary": summary, "runs": runs}
    RESULT.parent.mkdir(exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=1))
    print(json.dumps(summary, indent=1))
    print(f"written: {RESULT}")


def estimate(s, nodes=100, cores=32):
    """1e6 samples / 1e4 map points on `nodes` x `cores` workers from the measured costs."""
    workers = nodes * cores
    cpu = 1e6 * s["per_sample_s"]
    big_block = 2000                     # ~7 s tasks: ~500 tasks, Parquet writes cheap
    tasks = 1e6 / big_block
    sched = tasks * s["scheduler_overhead_per_task_s"]
    writes = tasks * s["client_parquet_write_per_block_s"]
    rounds = -(-tasks // workers)
    wall = rounds * big_block * s["per_sample_s"] + sched + writes
    map_cpu = 1e4 * s["map_cpu_s_per_point"]
    map_wall = map_cpu / workers + 1e4 * s["scheduler_overhead_per_task_s"] * 5
    return {
        "workers": workers,
        "mistuning_1e6": {"cpu_s": cpu, "tasks": tasks, "block": big_block, "scheduler_s": sched,
                          "client_writes_s": writes, "wall_s_lower_bound": wall},
        "map_1e4_uniform_geometries": {"cpu_s": map_cpu, "wall_s": map_wall},
        "text": (f"A 1e6-sample mistuning study costs {cpu:.0f} core-seconds ({s['per_sample_s'] * 1e3:.2f} ms "
                 f"per sample at {s['k_points']} k points). On {nodes} nodes x {cores} cores "
                 f"({workers} workers) it is too little work to keep them busy with the default "
                 f"~0.3 s blocks ({1e6 / s['block_samples']:.0f} tasks, {1e6 / s['block_samples'] * s['scheduler_overhead_per_task_s']:.0f} s of "
                 f"scheduler time at the measured {s['scheduler_overhead_per_task_s'] * 1e3:.2f} ms/task and "
                 f"{1e6 / s['block_samples'] * s['client_parquet_write_per_block_s']:.0f} s of client-side Parquet "
                 f"writes at {s['client_parquet_write_per_block_s'] * 1e3:.1f} ms/block, both serial): use "
                 f"--block {big_block} ({tasks:.0f} tasks of ~{big_block * s['per_sample_s']:.1f} s): about "
                 f"{wall:.0f} s wall after the cluster is up, bounded by one round of tasks plus the "
                 f"scheduler's {sched:.1f} s and the client's {writes:.1f} s of writes. "
                 f"A 1e4-point map of uniform-spacing geometries at the default discretisation costs "
                 f"{s['map_cpu_s_per_point']:.1f} core-s per point (its aerodynamics, {s['k_points']}+ k solves), "
                 f"{map_cpu:.0f} core-s in all: ~{map_wall:.0f} s on {workers} workers "
                 f"(~5 tasks per point); alternate-spacing geometries cost ~50x more per k solve "
                 f"(measured 1.2 s vs 0.022 s at 50 cells), ~{50 * map_cpu / workers:.0f} s. "
                 f"Both scale with the workers until the scheduler (~{1 / s['scheduler_overhead_per_task_s']:.0f} tasks/s here) "
                 f"or the single client's persistence becomes the limit.")}


if __name__ == "__main__":
    main()
