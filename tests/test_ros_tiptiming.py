"""Flutter from tip timing on ROS 2, with real nodes in their own processes: the rotor node's
/tip_timing topics into the monitor with source:=tip_timing (live), and a `run --tip-timing`
log replayed by `detune-sim replay --ros` into it.  Acceptance (issue 22): from the tip-timing
data alone (4 probes, 5 um + 10 ns), the least-stable mode's interblade phase is the model's and
its d within max(10 %, 2e-4) of the model's eigenvalue, on /diagnostics (ERROR: past the
boundary).

Domains 85-90 (tests/test_ros_node.py uses 1-84 by pid, tests/test_ros_cli.py 91-98); the
helpers (processes stopped by pid, a probe node spinning in a thread) are test_ros_node's.
"""
import json
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")

from std_msgs.msg import Float64MultiArray  # noqa: E402
from test_ros_node import (RCL_LOCK, ROOT, STARTUP_S, Probe, Processes, output,  # noqa: E402
                           wait_until)

from detune_sim.tiptiming.analysis import TipMode, model_mode  # noqa: E402
from test_tiptiming_run import DURATION, rig_file  # noqa: E402

pytestmark = pytest.mark.ros

DOMAINS = iter(range(85, 91))
ERROR = b"\x02"
MONITOR = ("source:=tip_timing", "update_period_s:=0.5")


def tip_statuses(probe, since=0.0):
    return [s for s in probe.statuses("detune_sim/monitor", since) if "tip timing" in s.name]


def verdict(probe, timeout, said=""):
    """The monitor's first tip-timing verdict (a status that is not STALE) and its values."""
    first = lambda: [s for s in tip_statuses(probe) if s.level != b"\x03"]  # noqa: E731
    assert wait_until(first, timeout), ([s.message for s in tip_statuses(probe)][-5:], said)
    status = first()[0]
    return status, {kv.key: kv.value for kv in status.values}


def check_against_model(values, labels, damping, frequency, period=2):
    """The least-stable term is the model's least-stable mode, d within max(10 %, 2e-4)."""
    term = TipMode(float(values["least_damped_ibpa_deg"]), 0,
                   float(values["least_damped_frequency"]), float(values["least_damping"]),
                   0, 0, 1, 1, 1, "")
    i, held = model_mode(term, labels, damping, frequency, period)
    least = max(range(len(damping)), key=lambda j: damping[j])
    assert held and i == least, (values, labels[i], labels[least])
    assert abs(term.damping - damping[least]) <= max(0.1 * abs(damping[least]), 2e-4)


@pytest.fixture
def graph():
    """Processes and a probe on a domain of the test's own, all stopped at teardown."""
    started = []

    def start():
        domain = next(DOMAINS)
        procs = Processes(domain)
        started.append(procs)
        return procs, domain
    yield start
    for procs in started:
        procs.close()
        if getattr(procs, "probe", None) is not None:
            procs.probe.close()


def test_live_rotor_node_to_the_tip_timing_monitor(graph, tmp_path):
    """case 5 with a rig on the rotor node (pluck 0.1 mrad: the flutter grows ~150 revolutions
    before the probes' 0.2 rad), the monitor on the last 120 revolutions."""
    procs, domain = graph()
    rotor = procs.launch("ros_node", f"rotor_file:={rig_file(tmp_path)}",
                         "tip_timing_probes:=0,37,95,162", "pluck_rad:=0.0001",
                         "real_time_factor:=0.05")
    monitor = procs.launch("ros_node.monitor_node", *MONITOR)
    procs.probe = probe = Probe(domain)
    toa = []
    probe.subscribe(Float64MultiArray, "/tip_timing/toa", 100, toa)
    assert wait_until(lambda: probe.got["config"] and len(toa) > 5, 3 * STARTUP_S), output(rotor)
    config = probe.config()
    assert config["tip_timing"]["probes_deg"] == [0.0, 37.0, 95.0, 162.0]
    assert config["model"]["seconds_per_tau"] == pytest.approx(0.05 / 400)
    status, values = verdict(probe, 300)
    assert status.level == ERROR, (status.message, output(monitor))
    assert values["omega_0_from"] == "/rotor_config" and int(values["revolutions"]) == 120
    modes = config["model"]["modes_eig"]
    check_against_model(values, [m["label"] for m in modes], [m["damping"] for m in modes],
                        [m["frequency"] for m in modes])
    assert "Traceback" not in output(rotor) + output(monitor)


def test_live_bending_rotor_node_to_the_tip_timing_monitor(graph, tmp_path):
    """A bending-torsion rotor file with a rig (case 5 with a bending mode at 0.9 omega_0,
    tests/test_tiptiming_bending.py's): the node's probes see the plunge too, and the monitor
    finds the least-stable mode, a bending one (58 % of its tip deflection), d within the
    acceptance max(10 %, 2e-4) (test_tiptiming_bending: within 1e-5 at 120 revolutions)."""
    from detune_sim.rotor import Rotor
    from test_tiptiming_bending import BENDING, RIG
    path = tmp_path / "bt.toml"
    path.write_text(Rotor.paper(5).to_toml().replace("[structure]\n", "[structure]\n" + BENDING)
                    + RIG)
    procs, domain = graph()
    rotor = procs.launch("ros_node", f"rotor_file:={path}", "tip_timing_probes:=0,37,95,162",
                         "pluck_rad:=0.0001", "real_time_factor:=0.05")
    monitor = procs.launch("ros_node.monitor_node", *MONITOR)
    procs.probe = probe = Probe(domain)
    assert wait_until(lambda: probe.got["config"], 3 * STARTUP_S), output(rotor)
    config = probe.config()
    assert config["model"]["structure"]["model"] == "bending-torsion"
    status, values = verdict(probe, 300, output(rotor))
    assert status.level == ERROR, (status.message, output(monitor))
    modes = config["model"]["modes_eig"]
    least = max(modes, key=lambda m: m["damping"])
    assert least["label"] == "beta=+120/2"
    check_against_model(values, [m["label"] for m in modes], [m["damping"] for m in modes],
                        [m["frequency"] for m in modes])
    assert "Traceback" not in output(rotor) + output(monitor)


def test_replayed_run_log_to_the_tip_timing_monitor(graph, tmp_path):
    """`detune-sim run --tip-timing` then `detune-sim replay LOG --ros`: the monitor's verdict
    from the replayed /tip_timing topics is the run's own (btt analyse's)."""
    prefix = tmp_path / "rig"
    done = subprocess.run([sys.executable, "-m", "detune_sim.cli", "run", rig_file(tmp_path),
                           "--tip-timing", "0,37,95,162", "--duration", str(DURATION),
                           "--amplitude", "1e-4", "--out", str(prefix), "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    run = json.loads(done.stdout)
    procs, domain = graph()
    monitor = procs.launch("ros_node.monitor_node", *MONITOR)
    procs.probe = probe = Probe(domain)
    with RCL_LOCK:          # the replay waits for a subscriber: the monitor's, not the probe's
        for sub in [s for s in probe.node.subscriptions if s.topic_name == "/blade_states"]:
            probe.node.destroy_subscription(sub)
    assert wait_until(lambda: "domain" in output(monitor), STARTUP_S), output(monitor)
    start = time.monotonic()
    replay = subprocess.run([sys.executable, "-m", "detune_sim.cli", "replay",
                             str(prefix.with_suffix(".mcap")), "--ros",
                             "--wait-for-subscribers", "1"],
                            cwd=ROOT, env=procs.env, capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stderr
    status, values = verdict(probe, 60, replay.stderr + output(monitor))
    assert status.level == ERROR and tip_statuses(probe, start), status.message
    least = run["tip_timing"]["verdict"]["least_stable"]
    assert float(values["least_damping"]) == pytest.approx(least["damping"], rel=1e-5)
    assert float(values["least_damped_ibpa_deg"]) == least["ibpa_deg"]
    modes = run["modes"]
    check_against_model(values, [m["label"] for m in modes], [m["damping_eig"] for m in modes],
                        [m["frequency_eig"] for m in modes])
