"""The rotor node's sustainable real-time factor, and JointState throughput and latency between
two processes over ROS 2 (reliable QoS).

Node: a fresh `python -m ros_node` process per setting and repeat (paper case 5, the cascade
model from the on-disk cache, one subscriber: this process), its own real-time diagnostics
read for a few seconds after a warm-up: the achieved publish rate and real-time factor and the
load (the fraction of wall time its ticks take); medians over the windows, then over the
repeats.  The sustainable real-time factor is the largest requested one the node keeps to within
its own WARN threshold (90 %, rotor_node.KEEP_UP).

Transport:

A publisher (this process, a timer and the rotor node's publishing path: JointStateEncoder CDR
published as serialized bytes) sends 12-joint JointState messages at each target rate for a few
seconds to one subscriber in a child process; the subscriber counts them and measures
publish -> receive latency from the stamp.  Prints one row per rate, the highest rate with zero
loss, and the command that reproduces the figures.  Traffic stays on this machine (localhost
discovery, domain 99 unless ROS_DOMAIN_ID is set).

    .venv/bin/python -m bench.bench_ros [--rtf 10,20,50,100,200,500,1000] [--repeats 3]
        [--rates 500,1000,2000,4000] [--seconds 3]

Writes bench/results/ros.json (the README's node table, bench/readme.py).
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from ros_node.params import MAX_REAL_TIME_FACTOR

TOPIC = "/bench/joint_states"
N_JOINTS = 12
TIMER_HZ_MAX = 1000.0   # above this the timer publishes several messages per tick
TARGET = {"rate_hz": 1000.0, "p99_ms": 5.0}
NODE_CASE, NODE_RATE_HZ = 5, 100.0
WARMUP_WINDOWS, NODE_WINDOWS = 2, 5          # 1 s diagnostics windows: skipped, measured
KEEP_UP = 0.9                                # rotor_node.KEEP_UP (imported there with rclpy)
RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "ros.json")


def _real_time(msg) -> dict | None:
    for s in msg.status:
        if s.name.endswith(": real time"):
            return {kv.key: kv.value for kv in s.values} | {"message": s.message}
    return None


def node_once(rtf: float, rate_hz: float, node, timeout=120.0) -> dict:
    """One fresh rotor node at (rate_hz, rtf): medians of its real-time windows after warm-up."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    windows, states = [], [0]
    subs = [node.create_subscription(DiagnosticArray, "/diagnostics",
                                     lambda m: windows.append(_real_time(m)), 10),
            node.create_subscription(JointState, "/blade_states",
                                     lambda m: states.__setitem__(0, states[0] + 1), 100)]
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-m", "ros_node", "--ros-args", "-p",
                             f"case:={NODE_CASE}", "-p", f"publish_rate_hz:={rate_hz}", "-p",
                             f"real_time_factor:={rtf}"], cwd=root, env=os.environ.copy(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + timeout
        while (len([w for w in windows if w]) < WARMUP_WINDOWS + NODE_WINDOWS
               and time.monotonic() < deadline and proc.poll() is None):
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for sub in subs:
            node.destroy_subscription(sub)
    got = [w for w in windows if w][WARMUP_WINDOWS:]
    if len(got) < NODE_WINDOWS:
        raise SystemExit(f"rotor node at real-time factor {rtf:g}: {len(got)} diagnostics "
                         f"windows (exit {proc.returncode})")
    med = lambda key: float(np.median([float(w[key]) for w in got]))  # noqa: E731
    return {"rate_hz": med("publish_rate_hz"), "rtf": med("real_time_factor"),
            "load": med("load"), "received": states[0]}


def node_sweep(rtfs, rate_hz, repeats) -> list:
    """Rows per requested real-time factor: medians over `repeats` fresh node processes."""
    import rclpy
    rclpy.init()
    node = rclpy.create_node("bench_ros_node_probe")
    rows = []
    try:
        for rtf in rtfs:
            runs = [node_once(rtf, rate_hz, node) for _ in range(repeats)]
            row = {"requested_rtf": rtf, "requested_rate_hz": rate_hz, "repeats": repeats,
                   **{k: float(np.median([r[k] for r in runs])) for k in ("rate_hz", "rtf",
                                                                          "load")}}
            row["keeps_up"] = row["rtf"] >= KEEP_UP * rtf
            rows.append(row)
            print(f"  node: rtf {rtf:>6g} at {rate_hz:g} Hz -> {row['rtf']:8.4g} "
                  f"({row['rate_hz']:.1f} Hz), load {row['load']:.3f}"
                  f"{'' if row['keeps_up'] else '  CANNOT KEEP UP'}", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return rows


def _qos():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def subscriber() -> None:
    """Child: receive until the 'end' message, then print per-rate stats as JSON on stdout."""
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node("bench_ros_sub")
    latency_ns: dict[str, list] = {}
    done = []

    def on_msg(msg):
        now = time.time_ns()
        label = msg.header.frame_id
        if label == "end":
            done.append(True)
            return
        sent = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        latency_ns.setdefault(label, []).append(now - sent)

    node.create_subscription(JointState, TOPIC, on_msg, _qos())
    while rclpy.ok() and not done:
        rclpy.spin_once(node, timeout_sec=0.5)
    stats = {label: {"received": len(v), "median_ms": float(np.median(v)) / 1e6,
                     "p99_ms": float(np.percentile(v, 99)) / 1e6}
             for label, v in latency_ns.items() if label != "warmup"}
    print(json.dumps(stats), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _publish_phase(node, pub, label, rate_hz, seconds):
    """Publish at rate_hz for `seconds` from a timer; returns (sent, achieved rate)."""
    import rclpy
    from detune_sim.telemetry.mcap_writer import blade_names
    from detune_sim.telemetry.ros2_schemas import JointStateEncoder

    encoder = JointStateEncoder(blade_names(N_JOINTS), label)
    state = {"sent": 0, "t0": time.perf_counter()}
    n_total = int(round(rate_hz * seconds))
    values = np.zeros((1, N_JOINTS))

    def tick():
        due = min(n_total, int((time.perf_counter() - state["t0"]) * rate_hz) + 1)
        while state["sent"] < due:
            values[0, 0] = state["sent"]
            pub.publish(encoder.encode([time.time_ns()], values, values, values))
            state["sent"] += 1

    timer = node.create_timer(1.0 / min(rate_hz, TIMER_HZ_MAX), tick)
    while state["sent"] < n_total:
        rclpy.spin_once(node, timeout_sec=0.1)
    elapsed = time.perf_counter() - state["t0"]
    node.destroy_timer(timer)
    return state["sent"], state["sent"] / elapsed


def run(rates, seconds):
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    child = subprocess.Popen([sys.executable, "-m", "bench.bench_ros", "--subscriber"],
                             stdout=subprocess.PIPE, text=True, env=os.environ.copy(),
                             cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    rclpy.init()
    node = rclpy.create_node("bench_ros_pub")
    pub = node.create_publisher(JointState, TOPIC, _qos())
    t_wait = time.monotonic() + 20.0
    while pub.get_subscription_count() < 1 and time.monotonic() < t_wait:
        time.sleep(0.05)
    if pub.get_subscription_count() < 1:
        child.kill()
        raise SystemExit("subscriber never matched")
    _publish_phase(node, pub, "warmup", 200.0, 1.0)
    sent = {}
    for rate in rates:
        sent[str(rate)] = _publish_phase(node, pub, str(rate), rate, seconds)
        time.sleep(0.5)
    pub.publish(JointState(header=Header(frame_id="end")))
    out, _ = child.communicate(timeout=30)
    node.destroy_node()
    rclpy.try_shutdown()
    stats = json.loads(out.strip().splitlines()[-1])
    rows = []
    for rate in rates:
        n_sent, achieved = sent[str(rate)]
        s = stats.get(str(rate), {"received": 0, "median_ms": float("nan"), "p99_ms": float("nan")})
        rows.append({"rate_hz": rate, "achieved_hz": achieved, "sent": n_sent,
                     "lost": n_sent - s["received"], "median_ms": s["median_ms"],
                     "p99_ms": s["p99_ms"]})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtf", default="10,20,50,100,200,500,1000",
                    help="real-time factors of the rotor node (comma-separated)")
    ap.add_argument("--repeats", type=int, default=3, help="fresh node processes per setting")
    ap.add_argument("--no-node", action="store_true", help="only the transport benchmark")
    ap.add_argument("--rates", default="500,1000,2000,4000,8000,16000",
                    help="comma-separated target rates in Hz")
    ap.add_argument("--seconds", type=float, default=3.0, help="duration of each rate")
    ap.add_argument("--subscriber", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    # domains <= 100 (higher ids reach the ephemeral ports); traffic stays on this machine
    os.environ.setdefault("ROS_DOMAIN_ID", "99")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if args.subscriber:
        return subscriber()
    node_rows = []
    if not args.no_node:
        rtfs = [float(r) for r in args.rtf.split(",")]
        print(f"rotor node, paper case {NODE_CASE}, {NODE_RATE_HZ:g} Hz, {args.repeats} fresh "
              f"processes per setting, medians of {NODE_WINDOWS} 1-s windows after "
              f"{WARMUP_WINDOWS}", flush=True)
        node_rows = node_sweep(rtfs, NODE_RATE_HZ, args.repeats)
        kept = [r["requested_rtf"] for r in node_rows if r["keeps_up"]]
        print(f"sustainable real-time factor at {NODE_RATE_HZ:g} Hz: "
              f"{max(kept) if kept else 0:g} (of {max(rtfs):g} tried)")
    rates = [float(r) for r in args.rates.split(",")]
    rows = run(rates, args.seconds)
    print(f"JointState ({N_JOINTS} joints, serialized), reliable QoS depth 1000, 1 subscriber "
          f"process, {args.seconds:g} s per rate, RMW "
          f"{os.environ.get('RMW_IMPLEMENTATION', 'default (Fast DDS)')}, {os.cpu_count()} cores")
    print(f"{'target Hz':>10} {'achieved Hz':>12} {'sent':>7} {'lost':>5} "
          f"{'median ms':>10} {'p99 ms':>8}")
    for r in rows:
        print(f"{r['rate_hz']:>10.0f} {r['achieved_hz']:>12.1f} {r['sent']:>7d} {r['lost']:>5d} "
              f"{r['median_ms']:>10.3f} {r['p99_ms']:>8.3f}")
    lossless = [r["achieved_hz"] for r in rows if r["lost"] == 0]
    best = max(lossless) if lossless else 0.0
    at_target = [r for r in rows if r["rate_hz"] == TARGET["rate_hz"]]
    print(f"highest zero-loss rate: {best:.0f} Hz")
    if at_target:
        r = at_target[0]
        ok = r["lost"] == 0 and r["p99_ms"] < TARGET["p99_ms"]
        print(f"target 1 kHz zero loss, p99 < {TARGET['p99_ms']:g} ms: "
              f"{'met' if ok else 'NOT met'}")
    command = (f".venv/bin/python -m bench.bench_ros --rtf {args.rtf} --repeats {args.repeats} "
               f"--rates {args.rates} --seconds {args.seconds:g}")
    print(f"reproduce: {command}")
    if not args.no_node:
        os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
        with open(RESULTS, "w") as f:
            json.dump({"what": "rotor node sustainable real-time factor; JointState transport",
                       "command": command, "cpus": os.cpu_count(),
                       "loadavg": list(os.getloadavg()), "node_case": NODE_CASE,
                       "keep_up": KEEP_UP, "rtf_limit": MAX_REAL_TIME_FACTOR,
                       "node": node_rows, "transport": rows}, f, indent=1)
    return rows


if __name__ == "__main__":
    main()
