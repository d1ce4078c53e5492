"""ROS 2 nodes as users run them: separate processes, real publishers and subscribers.

One rotor node (synthetic aerodynamics, so it starts at once) and one monitor run for the whole
module on a ROS domain of their own (1 + pid % 200, localhost only); the tests run in file order
(the monitor check needs the undisturbed decay after start-up, the replay pauses the rotor).
"""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from detune_sim.telemetry.mcap_writer import blade_names, write_mcap  # noqa: E402
from detune_sim.telemetry.ros2_schemas import modal_labels  # noqa: E402
from ros_node.common import SENSOR_QUEUE  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = 1 + os.getpid() % 200
RATE_HZ, RTF = 100.0, 50.0           # 0.5 s simulated per message
SAMPLE_S = RTF / RATE_HZ
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ENV = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
           PYTHONUNBUFFERED="1")


def launch(module, *params, env=ENV):
    """`python -m module --ros-args -p ...`; its output (rclpy logs) goes to proc.log."""
    args = [sys.executable, "-m", module, "--ros-args"]
    for p in params:
        args += ["-p", p]
    log = tempfile.TemporaryFile("w+")
    proc = subprocess.Popen(args, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    proc.log = log
    return proc


def output(proc) -> str:
    proc.log.seek(0)
    return proc.log.read()


def stop(proc, sig=signal.SIGTERM, timeout=10.0):
    """Signal, wait; returns (exit code, output)."""
    proc.send_signal(sig)
    proc.wait(timeout=timeout)
    return proc.returncode, output(proc)


class Probe:
    """A test-side node that records what arrives on the nodes' topics."""

    def __init__(self):
        self.node = rclpy.create_node(f"probe_{os.getpid()}")
        self.got = {k: [] for k in ("states", "config", "eig", "diag", "monitor")}
        sub = self.node.create_subscription
        sub(JointState, "/blade_states", self._keep("states"), SENSOR_QUEUE)
        sub(String, "/rotor_config", self._keep("config"), LATCHED)
        sub(Float64MultiArray, "/modal_damping_eig", self._keep("eig"), LATCHED)
        sub(DiagnosticArray, "/diagnostics", self._keep("diag"), 50)
        sub(Float64MultiArray, "/detune_monitor/modal_damping", self._keep("monitor"), 10)
        self.params = AsyncParameterClient(self.node, "detune_rotor")

    def _keep(self, key):
        return lambda msg: self.got[key].append((time.monotonic(), msg))

    def spin_until(self, predicate, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return predicate()

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def wait(self, future, timeout=10.0):
        assert self.spin_until(future.done, timeout), "no answer"
        return future.result()

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"{name} not offered"
        return self.wait(client.call_async(request), timeout)

    def set(self, **values):
        return self.wait(self.params.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()])).results

    def get(self, *names):
        from rclpy.parameter import parameter_value_to_python
        values = self.wait(self.params.get_parameters(list(names))).values
        return [parameter_value_to_python(v) for v in values]

    def statuses(self, hardware_id, since=0.0):
        return [s for t, m in self.got["diag"] if t >= since for s in m.status
                if s.hardware_id == hardware_id]

    def config(self):
        return json.loads(self.got["config"][-1][1].data)


@pytest.fixture(scope="module")
def ros():
    os.environ.update(ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    rclpy.init()
    yield
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def nodes(ros):
    rotor = launch("ros_node", "aero_model:=synthetic", f"publish_rate_hz:={RATE_HZ}",
                   f"real_time_factor:={RTF}")
    monitor = launch("ros_node.monitor_node", "period:=1", "window_s:=300.0",
                     "update_period_s:=1.0")
    probe = Probe()
    assert probe.spin_until(lambda: probe.got["config"] and len(probe.got["states"]) > 20, 20), \
        output(rotor)
    yield {"rotor": rotor, "monitor": monitor, "probe": probe}
    for proc in (rotor, monitor):
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_blade_states_layout_and_config(nodes):
    probe = nodes["probe"]
    msgs = [m for _, m in probe.got["states"]]
    names = blade_names(12)
    for m in msgs[-20:]:
        assert list(m.name) == names and m.header.frame_id == "rotor"
        for field in (m.position, m.velocity, m.effort):
            assert len(field) == 12 and np.all(np.isfinite(field))
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
    steps = np.diff(stamps) / SAMPLE_S
    assert np.all(steps > 0.999) and np.allclose(steps, np.round(steps), atol=1e-6)  # losses only
    config = probe.config()
    assert config["params"]["case"] == 1 and config["params"]["aero_model"] == "synthetic"
    assert config["model"]["sample_interval_s"] == pytest.approx(SAMPLE_S)
    assert config["model"]["n_blades"] == 12 and len(config["model"]["modes_eig"]) == 12


def test_publish_rate_and_real_time_factor(nodes):
    probe = nodes["probe"]
    start = time.monotonic()
    probe.spin_for(3.0)
    window = [(t, m) for t, m in probe.got["states"] if t >= start]
    elapsed = window[-1][0] - window[0][0]
    sim = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in window]
    published = (sim[-1] - sim[0]) / SAMPLE_S        # one sample per message, lost ones too
    assert published / elapsed == pytest.approx(RATE_HZ, rel=0.15)
    assert (sim[-1] - sim[0]) / elapsed == pytest.approx(RTF, rel=0.15)
    assert len(window) - 1 >= 0.95 * published      # hardly any lost on the way
    realtime = probe.statuses("detune_sim/rotor", since=start)
    assert any(s.name.endswith("real time") and s.level == b"\x00" for s in realtime)


def test_rotor_diagnostics_and_eigenvalues(nodes):
    probe = nodes["probe"]
    assert probe.spin_until(lambda: probe.got["eig"] and probe.statuses("detune_sim/rotor"), 5)
    eig = probe.got["eig"][-1][1]
    labels = modal_labels([d.label for d in eig.layout.dim])
    d = np.array(eig.data[:12])
    assert len(labels) == 12 and len(eig.data) == 24
    status = {s.name: s for s in probe.statuses("detune_sim/rotor")}
    margin = status["detune_sim/rotor: modal damping (eigen)"]
    values = {kv.key: kv.value for kv in margin.values}
    assert float(values["least_damping"]) == pytest.approx(d.max(), abs=1e-6)
    # the synthetic tuned rotor flutters slightly (d = +0.001 at sigma = +30): ERROR
    assert d.max() > 0 and margin.level == b"\x02"
    assert values["least_damped_mode"] == labels[int(np.argmax(d))]
    assert status["detune_sim/rotor: model"].level == b"\x00"


def test_monitor_damping_matches_eigenvalues(nodes):
    probe = nodes["probe"]
    assert probe.spin_until(lambda: probe.got["monitor"], 15), "monitor gave no estimate"
    est = probe.got["monitor"][-1][1]
    labels = modal_labels([d.label for d in est.layout.dim])
    ident = dict(zip(labels, zip(est.data[:12], est.data[12:])))
    eig = probe.got["eig"][-1][1]
    for label, d, f in zip(modal_labels([x.label for x in eig.layout.dim]), eig.data[:12],
                           eig.data[12:]):
        assert ident[label][0] == pytest.approx(d, abs=2e-4), label
        assert ident[label][1] == pytest.approx(f, abs=1e-3), label
    verdicts = lambda: [s for s in probe.statuses("detune_sim/monitor")  # noqa: E731
                        if s.level != b"\x03"]
    assert probe.spin_until(verdicts, 3)
    assert verdicts()[-1].level == b"\x02" and "UNSTABLE" in verdicts()[-1].message


def test_default_qos_subscriber_receives_blade_states(nodes):
    """A subscriber with the default QoS (reliable, keep last 10) gets the live blade states."""
    probe = nodes["probe"]
    got = []
    sub = probe.node.create_subscription(JointState, "/blade_states", got.append, 10)
    try:
        assert probe.spin_until(lambda: len(got) > 10, 10), "default-QoS subscriber got nothing"
        assert list(got[-1].name) == blade_names(12)
    finally:
        probe.node.destroy_subscription(sub)


def inspector(*args, env=ENV, timeout=90):
    """`python -m ros_node.inspect ARGS` (as `detune-sim ros ARGS`): (exit code, stdout,
    stderr); subprocess.run kills it (by its pid) past the timeout."""
    done = subprocess.run([sys.executable, "-m", "ros_node.inspect", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return done.returncode, done.stdout, done.stderr


def test_startup_line_and_inspector(nodes):
    line = [x for x in output(nodes["rotor"]).splitlines() if "publishing" in x]
    assert line and f"domain {DOMAIN}: /blade_states (reliable)" in line[0], line
    assert "/diagnostics" in line[0] and "100 Hz" in line[0]
    assert f"domain {DOMAIN}: " in output(nodes["monitor"])
    code, out, err = inspector("echo", "/blade_states", "--count", "2", "--timeout", "20")
    assert code == 0, err
    assert f"domain {DOMAIN}: /blade_states (sensor_msgs/msg/JointState, reliable" in out
    assert out.count("--- /blade_states #") == 2
    header = [x for x in out.splitlines() if x.startswith("joint")]
    assert header and "position [rad]" in header[0] and "effort" in header[0]
    rows = [x.split() for x in out.splitlines() if x.startswith("blade_")]
    assert len(rows) == 24 and all(len(r) == 4 for r in rows)
    assert all(np.isfinite(float(v)) for r in rows for v in r[1:])
    code, out, err = inspector("echo", "/modal_damping_eig", "--count", "1")
    assert code == 0 and "least stable first" in out and "UNSTABLE" in out, out + err
    code, out, err = inspector("list", "--timeout", "6")
    assert code == 0, err
    blades = [x for x in out.splitlines() if x.startswith("/blade_states")]
    assert blades and "sensor_msgs/msg/JointState" in blades[0] and "reliable" in blades[0]
    code, out, err = inspector("echo", "/no_such_topic", "--timeout", "1")
    assert code == 2 and "no topic /no_such_topic" in err and "Traceback" not in err


def test_bad_parameters_rejected_node_keeps_running(nodes):
    probe = nodes["probe"]
    for name, value, word in (("mach", 0.9, "mach"), ("mach", 2.5, "axial Mach"),
                              ("excitation", "wobble", "excitation"),
                              ("publish_rate_hz", -5.0, "publish_rate_hz"),
                              ("case", 7, "case"), ("freq_detuning", 2.5, "detuning")):
        (result,) = probe.set(**{name: value})
        assert not result.successful and word in result.reason, (name, result.reason)
    (result,) = probe.set(mach=1)            # integer for a double parameter
    assert not result.successful
    assert probe.get("mach", "excitation", "publish_rate_hz") == [1.15, "pluck", RATE_HZ]
    n = len(probe.got["states"])
    assert probe.spin_until(lambda: len(probe.got["states"]) > n + 50, 3)


def test_services_pause_reset_kick(nodes):
    probe = nodes["probe"]
    paused = probe.call(SetBool, "/detune_rotor/pause", SetBool.Request(data=True))
    assert paused.success and paused.message == "paused"
    probe.spin_for(0.5)
    n = len(probe.got["states"])
    probe.spin_for(1.0)
    assert len(probe.got["states"]) == n
    assert probe.call(SetBool, "/detune_rotor/pause", SetBool.Request(data=False)).success
    assert probe.spin_until(lambda: len(probe.got["states"]) > n + 20, 3)

    def positions_after(t, skip=2, count=6):
        """Angles of messages received after t, less the first `skip` (possibly sent before
        the service call: topics and service replies are not ordered)."""
        assert probe.spin_until(lambda: sum(r > t for r, _ in probe.got["states"])
                                >= skip + count, 3)
        return np.array([m.position for r, m in probe.got["states"] if r > t][skip:skip + count])

    assert probe.set(excitation="none")[0].successful
    reset = probe.call(Trigger, "/detune_rotor/reset", Trigger.Request())
    assert reset.success and "none" in reset.message
    assert np.all(positions_after(time.monotonic()) == 0.0)          # at rest
    kick = probe.call(Trigger, "/detune_rotor/kick", Trigger.Request())
    assert kick.success and "blade 0" in kick.message
    moved = positions_after(time.monotonic())
    assert np.abs(moved[:, 0]).max() > 1e-3                          # blade 0 swings

    assert probe.set(excitation="pluck")[0].successful
    reset = probe.call(Trigger, "/detune_rotor/reset", Trigger.Request())
    assert reset.success and "pluck" in reset.message
    plucked = np.abs(positions_after(time.monotonic()))
    assert 0.008 < plucked[:, 0].max() <= 0.0103 and plucked[:, 1:].max() < 0.003  # 0.01 rad


def test_replan_on_operating_point_change(nodes):
    probe = nodes["probe"]
    n_config = len(probe.got["config"])
    (result,) = probe.set(k=1.2)
    assert result.successful
    assert probe.spin_until(lambda: len(probe.got["config"]) > n_config, 5)
    assert probe.config()["params"]["k"] == 1.2
    assert probe.config()["model"]["k_ref"] == 1.2
    n_config = len(probe.got["config"])
    (result,) = probe.set(case=4)
    assert result.successful
    assert probe.get("freq_detuning", "spacing_detuning") == [0.08, 0.133]   # case defaults
    assert probe.spin_until(lambda: len(probe.got["config"]) > n_config, 5)
    model = probe.config()["model"]
    assert model["period"] == 2 and len(set(model["structure"]["freq_ratio"])) == 2
    n = len(probe.got["states"])
    assert probe.spin_until(lambda: len(probe.got["states"]) > n + 50, 3)   # still publishing

    n_config = len(probe.got["config"])
    assert probe.set(publish_rate_hz=RATE_HZ / 2)[0].successful              # timing only
    assert probe.spin_until(lambda: len(probe.got["config"]) > n_config, 5)
    assert probe.config()["model"]["sample_interval_s"] == pytest.approx(2 * SAMPLE_S)
    assert probe.config()["model"]["fit"] == model["fit"]                   # same fit


def test_clock_follows_simulated_time(nodes):
    from rosgraph_msgs.msg import Clock
    probe = nodes["probe"]
    clocks = []
    probe.node.create_subscription(Clock, "/clock", clocks.append, qos_profile_sensor_data)
    assert probe.set(publish_clock=True)[0].successful
    assert probe.spin_until(lambda: len(clocks) > 10, 5)
    stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in probe.got["states"]}
    assert (clocks[-5].clock.sec, clocks[-5].clock.nanosec) in stamps
    assert probe.set(publish_clock=False)[0].successful


def test_replay_log_to_monitor_warns_near_boundary(nodes, tmp_path):
    from detune_sim.rotor import RotorStructure
    from detune_sim.timedomain.excitation import pluck
    from detune_sim.timedomain.simulator import simulate
    from detune_sim.timedomain.synthetic import demo_aero
    from mcap.writer import Writer
    from ros_node.replay_ros import ReplayError, republish

    probe = nodes["probe"]
    assert probe.call(SetBool, "/detune_rotor/pause", SetBool.Request(data=True)).success
    # structural damping g moves the least-damped mode just inside the stable side: WARN
    record = simulate(RotorStructure.tuned(12, damping=0.003), demo_aero(12), 1.0, 0.25, 400.0,
                      initial=pluck(12, 0, 0.01))
    log = write_mcap(record, tmp_path / "near_boundary.mcap")
    d_eig = max(m.damping for m in record.modes_eig)
    assert -0.005 < d_eig < 0
    start = time.monotonic()
    stats = republish(log, rate=100.0, wait_for_subscribers=2)
    assert stats.published["/blade_states"] == record.tau.size and not stats.interrupted
    warned = lambda: [s for s in probe.statuses("detune_sim/monitor", since=start)  # noqa: E731
                      if s.level == b"\x01"]
    assert probe.spin_until(warned, 30), probe.statuses("detune_sim/monitor", since=start)  # shared CI
    values = {kv.key: kv.value for kv in warned()[-1].values}
    assert float(values["least_damping"]) == pytest.approx(d_eig, abs=2e-4)

    bad = tmp_path / "other.mcap"
    bad.write_bytes(b"not an mcap file")
    with pytest.raises(ReplayError, match="not an MCAP"):
        republish(bad)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start("ros2", "test")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/blade_states", "cdr", schema)
        writer.add_message(channel, 0, b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", 0)
        writer.finish()
    with pytest.raises(ReplayError, match="/blade_states is std_msgs/msg/String"):
        republish(foreign)


def test_clean_shutdown(nodes):
    code, err = stop(nodes["rotor"], signal.SIGTERM)
    assert code == 0 and "Traceback" not in err, err
    code, err = stop(nodes["monitor"], signal.SIGINT)
    assert code == 0 and "Traceback" not in err, err


def test_cascade_model_and_bad_start_parameters(ros):
    """The real cascade aerodynamics (own domain: nothing else on the topics)."""
    env = dict(ENV, ROS_DOMAIN_ID=str(DOMAIN + 1))
    bad = launch("ros_node", "mach:=0.8", env=env)
    bad.wait(timeout=60)
    err = output(bad)
    assert bad.returncode == 2 and "mach must be > 1" in err and "Traceback" not in err, err
    bad = launch("ros_node", "qos:=fast", env=env)
    bad.wait(timeout=60)
    err = output(bad)
    assert bad.returncode == 2 and "qos must be one of" in err and "Traceback" not in err, err
    rotor = launch("ros_node", "case:=1", f"real_time_factor:={RTF}", env=env)
    deadline = time.monotonic() + 90        # generous: CI machines are shared
    while time.monotonic() < deadline and "publishing" not in output(rotor):
        time.sleep(0.2)
    time.sleep(2.0)                          # 200 s simulated: the fitted model stays bounded
    code, err = stop(rotor, signal.SIGINT, timeout=30.0)
    assert "publishing" in err and code == 0 and "Traceback" not in err, err
    assert "beyond" not in err, err


def test_sensor_data_qos_parameter(ros):
    """qos:=sensor_data: published best effort; the inspector adopts it (own domain)."""
    env = dict(ENV, ROS_DOMAIN_ID=str(DOMAIN + 2))
    rotor = launch("ros_node", "aero_model:=synthetic", "qos:=sensor_data", env=env)
    try:
        code, out, err = inspector("echo", "/blade_states", "--count", "1", "--timeout", "30",
                                   env=env)
        assert code == 0 and "best_effort" in out and "blade_11" in out, out + err
        assert "/blade_states (sensor_data)" in output(rotor)
    finally:
        code, err = stop(rotor, signal.SIGINT, timeout=30.0)
    assert code == 0 and "Traceback" not in err, err
