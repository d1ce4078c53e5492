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
    """1e6 samples / 1e4 map points on `nodes` x `cores` workers from the measured costs: the wall
    time is bounded below by the compute rounds, the scheduler's serial per-task cost and the one
    client's serial Parquet writes (one per block)."""
    workers = nodes * cores
    sched, write, ps = s["scheduler_overhead_per_task_s"], s["client_parquet_write_per_block_s"], s["per_sample_s"]
    mis = {}
    for block in (s["block_samples"], 2000):
        tasks = 1e6 / block
        rounds = -(-tasks // workers)
        mis[block] = {"tasks": tasks, "compute_s": rounds * block * ps, "scheduler_s": tasks * sched,
                      "client_writes_s": tasks * write}
        mis[block]["wall_s"] = max(
            mis[block]["compute_s"], mis[block]["scheduler_s"], mis[block]["client_writes_s"])
    per_k = s["map_cpu_s_per_point"] / s["k_points"]              # uniform geometry, 50 cells
    maps = {}
    for kind, cost_k, tasks_per_point in (("uniform", per_k, 5), ("alternate spacing", per_k * 1.2 / 0.022,
                                                                   s["k_points"] + 2)):
        tasks = 1e4 * tasks_per_point
        cpu = 1e4 * cost_k * s["k_points"]
        maps[kind] = {"cpu_s": cpu, "tasks": tasks, "compute_s": cpu / workers, "scheduler_s": tasks * sched}
        maps[kind]["wall_s"] = max(maps[kind]["compute_s"], maps[kind]["scheduler_s"])
    a, b = mis[s["block_samples"]], mis[2000]
    u, v = maps["uniform"], maps["alternate spacing"]
    text = (
        f"Measured on this 2-core machine: {ps * 1e3:.2f} ms per sample at {s['k_points']} k points "
        f"(blocks of {s['block_samples']} samples, {s['task_s']:.2f} s per task), {sched * 1e3:.1f} ms of "
        f"scheduler + client cost per task, {write * 1e3:.1f} ms per Parquet block written by the client, "
        f"{s['map_cpu_s_per_point']:.2f} core-s per map point of a uniform geometry (its table, "
        f"{s['k_points']} k solves at 50 cells). On {nodes} nodes x {cores} cores = {workers} workers: "
        f"a 1e6-sample mistuning study is {1e6 * ps:.0f} core-s; with the default blocks it is "
        f"{a['tasks']:.0f} tasks and bound by the single client's writes (~{a['client_writes_s']:.0f} s) and "
        f"the scheduler (~{a['scheduler_s']:.0f} s), not by the {a['compute_s']:.1f} s of compute; with "
        f"--block 2000 ({b['tasks']:.0f} tasks of {2000 * ps:.1f} s) it takes ~{b['wall_s']:.0f} s after the "
        f"cluster is up (one round of tasks; scheduler {b['scheduler_s']:.1f} s, writes "
        f"{b['client_writes_s']:.1f} s). A 1e4-point map of uniform geometries is {u['cpu_s']:.0f} core-s, "
        f"{u['compute_s']:.1f} s of compute on {workers} workers but ~{u['tasks']:.0f} tasks, so "
        f"~{u['wall_s']:.0f} s bound by the scheduler at the per-task cost measured here (a dedicated "
        f"scheduler node is faster); with alternate spacing (1.2 s instead of 0.022 s per k solve, one "
        f"task per k) it is {v['cpu_s']:.0f} core-s, ~{v['compute_s']:.0f} s of compute against "
        f"~{v['scheduler_s']:.0f} s of scheduling for {v['tasks']:.0f} tasks: ~{v['wall_s']:.0f} s.")
    return {"workers": workers, "mistuning_1e6": {str(k): v for k, v in mis.items()}, "map_1e4": maps,
            "text": text}


if __name__ == "__main__":
    main()
