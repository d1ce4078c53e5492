"""Time-domain rotor on the cascade aerodynamics: fit, stepping and identification speed.

Per paper case (calibrated parameters, k_ref = 1, dt = 0.05 tau, SWEEP_DISC tables): the
per-group rational fit from cached tables, the planned model from the cache of planned fits,
the model build (state space, discretisation),
free / white-noise stepping of the default (dense) stepper, of the block stepper and of a
randomly mistuned rotor (std 0.01, dense only), and identify_decay of the free decay; plus the ROS node's model planning (what the
node does before it publishes) from a cold and a warm table cache.  Every figure is measured in
a fresh process (medians of --repeats inside it); results go to bench/results/timedomain.json.

    .venv/bin/python -m bench.bench_timedomain [--repeats 5] [--steps 100000] [--cases 1,5]
"""
import argparse
import json
import statistics
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

RESULTS = Path(__file__).parent / "results" / "timedomain.json"
TARGET_BLADE_STEPS = 1e7


def _median(fun, repeats):
    import numpy as np
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def measure_case(case, repeats, n_steps):
    """One fresh process: every figure of one case (tables from the cache, computed if absent)."""
    import detune_sim  # noqa: F401
    import numpy as np
    from detune_sim.aero.tables import RotorAero
    from detune_sim.cases import CALIBRATED, build
    from detune_sim.identify import ModalBasis, identify_decay
    from detune_sim.rotor import random_mistuning
    from detune_sim.run import mode_band
    from detune_sim.timedomain import Simulator, pluck
    from detune_sim.timedomain.plan import fit_aero

    cascade, structure = build(case, CALIBRATED)
    aero = RotorAero(cascade, 12)
    from detune_sim.timedomain import plan

    fit_aero(aero, structure, 1.0, workers=2)              # fills the caches
    out = {"case": case}
    plan.STORE_FITS = False                                # the fit itself, not its cache
    out["fit_s"] = _median(lambda: fit_aero(aero, structure, 1.0), repeats)
    plan.STORE_FITS = True
    out["plan_cached_s"] = _median(lambda: plan.plan_model(aero, structure, 1.0), repeats)
    fit = fit_aero(aero, structure, 1.0)
    out["states"] = None
    out["build_s"] = _median(lambda: Simulator(structure, fit, 1.0, 0.05), repeats)
    sim = Simulator(structure, fit, 1.0, 0.05)
    out["states"] = sim.model.n_states
    out["fit_max_error"] = fit.max_error
    out["poles_per_group"] = [g.n_poles for g in fit.groups]
    sim.reset(pluck(12, 0, 0.01))
    t = _median(lambda: sim.step(n_steps), repeats)
    out["free_blade_steps_per_s"] = 12 * n_steps / t
    block = Simulator(structure, fit, 1.0, 0.05, stepper="block")
    block.reset(pluck(12, 0, 0.01))
    t = _median(lambda: block.step(n_steps), repeats)
    out["block_blade_steps_per_s"] = 12 * n_steps / t
    t = _median(lambda: [block.step(1) for _ in range(2000)], repeats)
    out["block_step1_us"] = t / 2000 * 1e6
    t = _median(lambda: sim.step(n_steps, noise_intensity=1e-6), repeats)
    out["noise_blade_steps_per_s"] = 12 * n_steps / t
    t = _median(lambda: [sim.step(1) for _ in range(2000)], repeats)
    out["stream_step1_us"] = t / 2000 * 1e6
    mistuned = random_mistuning(12, 0.01, seed=1)
    dense = Simulator(mistuned, fit_aero(aero, mistuned, 1.0), 1.0, 0.05)
    t = _median(lambda: dense.step(n_steps // 10), repeats)
    out["dense_blade_steps_per_s"] = 12 * (n_steps // 10) / t
    out["dense_states"] = dense.model.n_states
    sim.reset(pluck(12, 0, 0.01))
    angle = sim.step(8000).angle                            # 400 tau
    basis = ModalBasis.travelling_waves(12, sim.model.period)
    band = mode_band(structure)                             # as `detune-sim run` identifies
    out["identify_8000_s"] = _median(lambda: identify_decay(angle, 0.05, 1.0, basis, band=band),
                                     repeats)
    found = {m.label: m for m in identify_decay(angle, 0.05, 1.0, basis, band=band)}
    out["identify_max_error"] = max(abs(found[m.label].damping - m.damping)
                                    for m in sim.eigen_modes())
    return out


def measure_planner(case, cache_dir):
    """One fresh process: the ROS node's Planner until its model is ready (cold or warm)."""
    os.environ["DETUNE_SIM_CACHE"] = cache_dir
    t0 = time.perf_counter()
    from ros_node.model import LiveRotor, Planner, case_spec
    from ros_node.params import RotorParams
    params = RotorParams(case=case)
    planner = Planner()
    fit = planner.fit(case_spec(params), timeout=None)
    LiveRotor(params, fit)
    planner.close()
    return {"case": case, "seconds": time.perf_counter() - t0}


def measure_node(case, cache_dir, timeout=120.0):
    """Wall time from starting `python -m ros_node` to its first /blade_states message (a
    subscriber in this process; own ROS domain, localhost only; the node is stopped by its pid)."""
    import signal
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    domain = str(100 + os.getpid() % 100)
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               DETUNE_SIM_CACHE=cache_dir)
    os.environ.update(ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    rclpy.init()
    node = rclpy.create_node("bench_startup")
    got = []
    node.create_subscription(JointState, "/blade_states", lambda m: got.append(m),
                             qos_profile_sensor_data)
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "ros_node", "--ros-args", "-p",
                             f"case:={case}"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, cwd=Path(__file__).parent.parent)
    try:
        while not got and time.perf_counter() - t0 < timeout:
            rclpy.spin_once(node, timeout_sec=0.05)
        seconds = time.perf_counter() - t0 if got else None
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        node.destroy_node()
        rclpy.shutdown()
    return {"case": case, "seconds": seconds}


def _fresh(args):
    res = subprocess.run([sys.executable, "-m", "bench.bench_timedomain", *args],
                         capture_output=True, text=True, check=True,
                         cwd=Path(__file__).parent.parent)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--cases", default="1,2,3,4,5")
    ap.add_argument("--one-case", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--planner", nargs=2, metavar=("CASE", "CACHE"), help=argparse.SUPPRESS)
    ap.add_argument("--node", nargs=2, metavar=("CASE", "CACHE"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one_case:
        print(json.dumps(measure_case(args.one_case, args.repeats, args.steps)))
        return
    if args.planner:
        print(json.dumps(measure_planner(int(args.planner[0]), args.planner[1])))
        return
    if args.node:
        print(json.dumps(measure_node(int(args.node[0]), args.node[1])))
        return
    cases = [int(c) for c in args.cases.split(",")]
    rows = [_fresh(["--one-case", str(c), "--repeats", str(args.repeats),
                    "--steps", str(args.steps)]) for c in cases]
    cold_dir = tempfile.mkdtemp(prefix="detune_bench_cache_")
    planner = {"cold": _fresh(["--planner", "1", cold_dir]),
               "warm": _fresh(["--planner", "1", cold_dir])}
    node_dir = tempfile.mkdtemp(prefix="detune_bench_cache_")
    try:
        node = {"cold": _fresh(["--node", "5", node_dir])}
        warm = [_fresh(["--node", "5", node_dir]) for _ in range(3)]   # DDS discovery varies
        node["warm"] = {"case": 5, "seconds": statistics.median(w["seconds"] for w in warm),
                        "samples": [w["seconds"] for w in warm]}
    except (subprocess.CalledProcessError, ImportError) as e:     # no rclpy: skipped
        node = {"error": str(e)}
    command = (f".venv/bin/python -m bench.bench_timedomain --repeats {args.repeats} "
               f"--steps {args.steps} --cases {args.cases}")
    print(f"{'case':>4} {'states':>6} {'fit s':>7} {'cached':>7} {'build s':>8} {'free b-steps/s':>15} "
          f"{'block':>9} {'noise':>9} {'mistuned':>9} {'step(1) us':>10} {'ident s':>8} "
          f"{'ident err':>9}")
    for r in rows:
        print(f"{r['case']:>4} {r['states']:>6} {r['fit_s']:7.3f} {r['plan_cached_s']:7.3f} "
              f"{r['build_s']:8.3f} "
              f"{r['free_blade_steps_per_s']:15.3g} {r['block_blade_steps_per_s']:9.3g} "
              f"{r['noise_blade_steps_per_s']:9.3g} "
              f"{r['dense_blade_steps_per_s']:9.3g} {r['stream_step1_us']:10.1f} "
              f"{r['identify_8000_s']:8.3f} {r['identify_max_error']:9.1e}")
    print(f"ROS node model planning, case 1: cold {planner['cold']['seconds']:.1f} s, "
          f"cached {planner['warm']['seconds']:.2f} s (fresh processes)")
    if "error" not in node:
        print(f"ROS node start to first /blade_states, case 5: cold {node['cold']['seconds']:.1f} s, "
              f"cached {node['warm']['seconds']:.2f} s")
    slowest = min(min(r["free_blade_steps_per_s"], r["block_blade_steps_per_s"]) for r in rows)
    print(f"target >= {TARGET_BLADE_STEPS:.0e} blade-steps/s free: "
          f"{'met' if slowest >= TARGET_BLADE_STEPS else 'NOT met'} (slowest {slowest:.2e})")
    print(f"reproduce: {command}")
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps({"command": command, "cases": rows, "planner": planner,
                                   "node": node,
                                   "cpu_count": os.cpu_count()}, indent=1))


if __name__ == "__main__":
    main()
