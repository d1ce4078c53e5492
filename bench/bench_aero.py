"""Aerodynamics benchmark: C_M of a 12-blade rotor at M = 1.15, k = 1, per accuracy preset.

Every sample is a fresh process (``import detune_sim`` first, so one BLAS thread): it times
the first solve of the geometry ("cold": sources, cell edges, Mach-wave shifts and Galerkin
tables built) and then the median of further solves at the same geometry ("warm", as in a k
sweep); the figures are medians over the samples, wall clock and process CPU time (which a
shared machine's load disturbs less).  Errors are max |C_M - C_M(ref)| /
max |C_M| over the 12 interblade phase angles (uniform cascade) or the 6 pair-phase 2x2
matrices (alternate spacing 13.3 %), the reference being 800 cells / 160 periods with the whole
Mach-wave jump closure (below k = 0.3, 320 * 0.3 / k periods).  The "pitch + plunge" rows solve
both motions with one factorisation per phase (CascadeSolver.motions); their ratio to the
pitch rows of the same run is the cost of adding plunge.  ``--baseline REV`` also runs the package as of git revision REV
(extracted to a temporary directory with ``git archive``) in the same run, so before/after
ratios come from one run.  ``--blas-check`` adds the cause of the slow long-lived benchmark
process (issue 11): the same warm solve with two OpenBLAS threads, and 200 solves in one
process (time and memory of the first and last ones).  ``--errors-k`` adds the accuracy of
every preset at further k, pitch and plunge (no timing).

    .venv/bin/python bench/bench_aero.py [--samples 5] [--baseline REV] [--blas-check]
                                         [--errors-k 0.1,0.2,0.3,0.6,1.0,1.4,2.0]
                                         [--json bench/results/aero.json]
"""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import detune_sim  # noqa: F401  (before numpy, here too: one BLAS thread, see --blas-check)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ".venv/bin/python bench/bench_aero.py"
REFERENCE = {"cells": 800, "periods": 160, "du": 0.01, "reflections": None}
# what the rows measure: (label, case, discretisation or preset name, code: 'current'/'baseline',
# motion: 'pitch' or 'both' = pitch + plunge from one solve)
ROWS = [
    ("CLI default (100 cells, 80 periods)", "uniform", {"cells": 100, "periods": 80}, "baseline",
     "pitch"),
    ("25 cells, 30 periods (~3e-3)", "uniform", {"cells": 25, "periods": 30}, "baseline", "pitch"),
    ("preset fast", "uniform", "fast", "current", "pitch"),
    ("preset default (= CLI default)", "uniform", "default", "current", "pitch"),
    ("preset default, pitch + plunge (one solve)", "uniform", "default", "current", "both"),
    ("preset fine", "uniform", "fine", "current", "pitch"),
    ("CLI default, alternate spacing", "pair", {"cells": 100, "periods": 80}, "baseline", "pitch"),
    ("preset default, alternate spacing", "pair", "default", "current", "pitch"),
    ("preset default, alternate spacing, pitch + plunge", "pair", "default", "current", "both"),
]
# pitch + plunge row -> its pitch-only row (cost ratio of the same run)
MOTION_RATIOS = {"preset default, pitch + plunge (one solve)": "preset default (= CLI default)",
                 "preset default, alternate spacing, pitch + plunge":
                     "preset default, alternate spacing"}
WARM_REPEATS = 7


# ---------------------------------------------------------------- worker (fresh process)
def _worker(spec: dict) -> dict:
    import detune_sim  # noqa: F401  (before numpy: one BLAS thread unless set)
    import numpy as np

    from detune_sim.aero.cascade import CascadeSolver, Discretisation
    from detune_sim.aero.influence import rotor_phases
    from detune_sim.geometry import Cascade

    disc = spec["disc"]
    if isinstance(disc, str):
        disc = Discretisation.preset(disc)
    else:
        kw = {k: v for k, v in disc.items() if v is not None or k == "reflections"}
        if "reflections" in kw and "reflections" not in Discretisation.__dataclass_fields__:
            kw.pop("reflections")            # older code: the whole closure anyway
        disc = Discretisation(**kw)
    cascade = Cascade() if spec["case"] == "uniform" else Cascade(spacing_detuning=0.133)
    phases = rotor_phases(12, cascade.period)

    def solve():
        s = CascadeSolver(cascade, 1.0, disc)
        if spec.get("motion", "pitch") == "both":          # value: the pitch part
            r = s.motions(phases)
            return r.cm[:, 0, 0, 1] if cascade.period == 1 else r.cm[..., 1]
        return s.tuned(phases).cm if cascade.period == 1 else s.pair(phases).cm_matrix

    t, c = time.perf_counter(), time.process_time()
    value = solve()
    cold, cold_cpu = time.perf_counter() - t, time.process_time() - c
    warm, warm_cpu = [], []
    for _ in range(spec.get("warm", WARM_REPEATS)):
        t, c = time.perf_counter(), time.process_time()
        solve()
        warm.append(time.perf_counter() - t)
        warm_cpu.append(time.process_time() - c)
    out = {"cold_s": cold, "warm_s": statistics.median(warm) if warm else None,
           "cold_cpu_s": cold_cpu, "warm_cpu_s": statistics.median(warm_cpu) if warm else None,
           "module": detune_sim.__file__,
           "value": [np.real(value).ravel().tolist(), np.imag(value).ravel().tolist()]}
    if spec.get("long_run"):
        import resource
        times = []
        rss = [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]
        for _ in range(spec["long_run"]):
            t = time.perf_counter()
            solve()
            times.append(time.perf_counter() - t)
        rss.append(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        out["long_run"] = {"solves": len(times),
                           "first10_median_s": statistics.median(times[:10]),
                           "last10_median_s": statistics.median(times[-10:]),
                           "peak_rss_mb_before": rss[0], "peak_rss_mb_after": rss[1]}
    return out


def _run_worker(spec, pythonpath=None, env_extra=None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath)
    env.update(env_extra or {})
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(pythonpath or ROOT),
                          check=False)
    if done.returncode:
        raise RuntimeError(f"benchmark worker failed: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------- machine description
def machine_info() -> dict:
    import numpy as np
    import scipy
    info = {"python": platform.python_version(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "numpy": np.__version__, "scipy": scipy.__version__,
            "loadavg_start": os.getloadavg(),
            "env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                   "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}}
    try:
        with open("/proc/cpuinfo") as f:
            info["cpu"] = next(line.split(":", 1)[1].strip() for line in f
                               if line.startswith("model name"))
    except (OSError, StopIteration):
        info["cpu"] = platform.processor()
    info["blas_core"] = _blas_core()
    return info


def _blas_core():
    """OpenBLAS kernel in use (scipy-openblas wheels export *_get_corename)."""
    import ctypes
    import glob
    import numpy as np
    for lib in glob.glob(str(Path(np.__file__).parent.parent / "numpy.libs" / "*openblas*")):
        dll = ctypes.CDLL(lib)
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                     "openblas_get_corename64_", "openblas_get_corename"):
            fn = getattr(dll, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return None


def _extract(rev: str, where: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "detune_sim"],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    return where


def _error(value, ref):
    import numpy as np
    v = np.array(value[0]) + 1j * np.array(value[1])
    r = np.array(ref[0]) + 1j * np.array(ref[1])
    return float(np.abs(v - r).max() / np.abs(r).max())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5, help="fresh processes per row (>= 5)")
    parser.add_argument("--baseline", metavar="REV", help="also measure detune_sim at REV")
    parser.add_argument("--blas-check", action="store_true",
                        help="two BLAS threads and a 200-solve process (issue 11)")
    parser.add_argument("--errors-k", metavar="K,K,...", default="0.1,0.2,0.3,0.6,1.0,1.4,2.0",
                        help="also the error of every preset (and the old CLI default) at these "
                             "k ('' for none; default %(default)s)")
    parser.add_argument("--json", type=Path, default=ROOT / "bench" / "results" / "aero.json")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(json.loads(args.worker))))
        return
    command = " ".join([COMMAND] + [a for a in (argv if argv is not None else sys.argv[1:])])
    info = machine_info()
    print(__doc__.strip().splitlines()[0])
    refs = {case: _run_worker({"case": case, "disc": REFERENCE, "warm": 0})["value"]
            for case in ("uniform", "pair")}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old = _extract(args.baseline, Path(tmp)) if args.baseline else None
        jobs = [(label, case, disc, code, motion) for label, case, disc, code, motion in ROWS
                if code == "current" or old is not None]
        samples = {i: [] for i in range(len(jobs))}
        for _ in range(args.samples):               # interleaved: load changes hit every row
            for i, (label, case, disc, code, motion) in enumerate(jobs):
                samples[i].append(_run_worker({"case": case, "disc": disc, "motion": motion},
                                              old if code == "baseline" else None))
        for i, (label, case, disc, code, motion) in enumerate(jobs):
            s = samples[i]
            if code == "baseline":        # the old package, not the installed one, was timed
                assert all(x["module"].startswith(str(old)) for x in s), s[0]["module"]
            rows.append({
                "label": label, "case": case, "code": args.baseline if code == "baseline"
                else "current", "discretisation": disc, "motion": motion,
                "cold_ms": 1e3 * statistics.median(x["cold_s"] for x in s),
                "warm_ms": 1e3 * statistics.median(x["warm_s"] for x in s),
                "cold_cpu_ms": 1e3 * statistics.median(x["cold_cpu_s"] for x in s),
                "warm_cpu_ms": 1e3 * statistics.median(x["warm_cpu_s"] for x in s),
                "cold_ms_samples": [1e3 * x["cold_s"] for x in s],
                "warm_ms_samples": [1e3 * x["warm_s"] for x in s],
                "error": _error(s[0]["value"], refs[case])})
    result = {"what": "12-blade rotor C_M at M = 1.15, k = 1, default geometry",
              "reference": REFERENCE, "samples": args.samples, "command": command,
              "machine": info, "rows": rows}
    if args.blas_check:
        result["blas_check"] = _blas_check(args.samples)
    if args.errors_k:
        result["errors_by_k"] = _errors_by_k([float(k) for k in args.errors_k.split(",")])
        for e in result["errors_by_k"]:
            for motion, key in (("pitch", "errors"), ("plunge", "errors_plunge")):
                print(f"error at k = {e['k']:.2f}, {e['case']:8s} {motion:6s}: " + ", ".join(
                    f"{name} {value:.1e}" for name, value in e[key].items()))
    result["machine"]["loadavg_end"] = os.getloadavg()
    print(f"{'row':50s} {'code':>9s} {'cold ms':>8s} {'warm ms':>8s} {'error':>8s}"
          f"   (CPU ms cold / warm)")
    for r in rows:
        print(f"{r['label']:50s} {r['code']:>9s} {r['cold_ms']:8.1f} {r['warm_ms']:8.1f} "
              f"{r['error']:8.1e}   ({r['cold_cpu_ms']:.1f} / {r['warm_cpu_ms']:.1f})")
    by = {(r["label"], r["code"]): r for r in rows}
    result["motion_cost_ratios"] = []
    for both, pitch in MOTION_RATIOS.items():
        b, p = by[(both, "current")], by[(pitch, "current")]
        ratio = {"label": both, "warm": b["warm_ms"] / p["warm_ms"],
                 "cold": b["cold_ms"] / p["cold_ms"],
                 "warm_cpu": b["warm_cpu_ms"] / p["warm_cpu_ms"]}
        result["motion_cost_ratios"].append(ratio)
        print(f"{both}: {ratio['warm']:.2f}x the pitch solve warm, {ratio['cold']:.2f}x cold "
              f"(CPU warm {ratio['warm_cpu']:.2f}x; same run)")
    if args.baseline:
        old_row = by[("CLI default (100 cells, 80 periods)", args.baseline)]
        new_row = by[("preset default (= CLI default)", "current")]
        print(f"CLI default speed-up (same run): "
              f"warm {old_row['warm_ms'] / new_row['warm_ms']:.1f}x, "
              f"cold {old_row['cold_ms'] / new_row['cold_ms']:.1f}x")
    if "blas_check" in result:
        b = result["blas_check"]
        print(f"default preset warm, 1 vs 2 OpenBLAS threads: {b['one_thread_warm_ms']:.1f} vs "
              f"{b['two_threads_warm_ms']:.1f} ms (medians of {args.samples}); 200 solves in one "
              f"process: first 10 {b['long_run']['first10_median_s'] * 1e3:.1f} ms, last 10 "
              f"{b['long_run']['last10_median_s'] * 1e3:.1f} ms, peak RSS "
              f"{b['long_run']['peak_rss_mb_before']:.0f} -> "
              f"{b['long_run']['peak_rss_mb_after']:.0f} MB")
    print(f"load average {info['loadavg_start']} -> {result['machine']['loadavg_end']}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.json.relative_to(ROOT) if args.json.is_relative_to(ROOT) else args.json}")
    print(f"reproduce: {command}")


def _reference(k):
    """The reference discretisation at k: REFERENCE, with 320 LOW_K / k periods below LOW_K
    (the far field's scales in periods grow as 1/k; 640 and 1280 periods agree to 1.6e-8 at
    k = 0.1)."""
    from detune_sim.aero.cascade import LOW_K, Discretisation
    ref = dict(REFERENCE)
    if 0.0 < k < LOW_K:
        ref["periods"] = max(ref["periods"], int(np.ceil(2 * ref["periods"] * LOW_K / k)))
    return Discretisation(**ref)


def _errors_by_k(ks) -> list:
    """Accuracy only (no timing): every preset at k (cells growing above k = 1, periods below
    k = 0.3), the default's fixed 100 cells and 80 periods, and the old CLI discretisation (100
    cells, 80 periods, du 1/100, the whole jump closure) against the reference, per k and case,
    for pitch (C_M,alpha) and plunge (C_M,h), both from one solve (CascadeSolver.motions)."""
    from detune_sim.aero.cascade import PRESETS, CascadeSolver, Discretisation
    from detune_sim.aero.influence import rotor_phases
    from detune_sim.geometry import Cascade
    old = Discretisation(cells=100, periods=80, du=0.01, reflections=None)
    out = []
    for case, cascade in (("uniform", Cascade()), ("pair", Cascade(spacing_detuning=0.133))):
        phases = rotor_phases(12, cascade.period)

        def cm(disc, k):
            return CascadeSolver(cascade, k, disc).motions(phases).cm     # (n, P, P, 2)
        for k in ks:
            discs = {name: Discretisation.preset(name, k) for name in PRESETS}
            discs.update(default_fixed_100_cells=PRESETS["default"], old_cli_default=old)
            ref = cm(_reference(k), k)
            got = {name: cm(d, k) for name, d in discs.items()}
            err = lambda m: {name: float(np.abs(v[..., m] - ref[..., m]).max()
                                         / np.abs(ref[..., m]).max()) for name, v in got.items()}
            out.append({"case": case, "k": k, "reference_periods": _reference(k).periods,
                        "errors": err(1), "errors_plunge": err(0)})
    return out


def _blas_check(samples: int) -> dict:
    one, two = [], []
    for _ in range(samples):
        one.append(_run_worker({"case": "uniform", "disc": "default"},
                               env_extra={"OPENBLAS_NUM_THREADS": "1"})["warm_s"])
        two.append(_run_worker({"case": "uniform", "disc": "default"},
                               env_extra={"OPENBLAS_NUM_THREADS": "2"})["warm_s"])
    long_run = _run_worker({"case": "uniform", "disc": "default", "long_run": 200})["long_run"]
    return {"one_thread_warm_ms": 1e3 * statistics.median(one),
            "two_threads_warm_ms": 1e3 * statistics.median(two),
            "one_thread_samples_ms": [1e3 * x for x in one],
            "two_threads_samples_ms": [1e3 * x for x in two], "long_run": long_run}


if __name__ == "__main__":
    main()
