"""ROS 2 nodes as users run them: separate processes, real publishers and subscribers.

Every test passes alone and in any order.  Tests that only read share one rotor node and one
monitor (synthetic aerodynamics, so they start at once) on a ROS domain of their own; a test that
changes a node (parameters, services, shutdown) starts its own nodes on a domain of its own.
Every process a test starts is stopped by its pid at teardown, whatever happened.  Each probe
(the test's own node) spins in a background thread, so nothing queues up while a test waits on
something else (an inspector subprocess, a replay).  Domains: 12 per run, from 1 + 12 (pid % 7),
all below 101 (Linux: higher ids reach the ephemeral ports); traffic stays on localhost.
"""
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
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
# 1..84 by process (test_ros_tiptiming: 85-90, test_ros_cli: 91-98); a repeated-runs loop beside
# other ROS work pins its own with DETUNE_TEST_ROS_FIRST_DOMAIN
FIRST_DOMAIN = int(os.environ.get("DETUNE_TEST_ROS_FIRST_DOMAIN", 1 + 12 * (os.getpid() % 7)))
_domains = itertools.count(FIRST_DOMAIN)
RATE_HZ, RTF = 100.0, 50.0           # 0.5 s simulated per message
SAMPLE_S = RTF / RATE_HZ
ROTOR = ("aero_model:=synthetic", f"publish_rate_hz:={RATE_HZ}", f"real_time_factor:={RTF}")
MONITOR = ("period:=1", "window_s:=300.0", "update_period_s:=1.0")
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STARTUP_S = 60.0      # a node's start (imports, plan) on a shared, loaded 2-core machine
# Probes on different contexts must not tear one down while another waits in rcl (measured: a
# segmentation fault in destroy_node, 1 run in 3): their spins and teardowns take turns
RCL_LOCK = threading.Lock()


def new_domain() -> int:
    domain = next(_domains)
    assert domain < FIRST_DOMAIN + 12, "more ROS domains than this module reserves"
    return domain


# Fast DDS over UDP on localhost only, in the nodes and in this process: its shared-memory
# transport keeps ports in /dev/shm that a node killed at teardown leaves locked, and a
# participant closing its channel to such a port crashed (segmentation fault in
# SharedMemChannelResource::release, gdb; 1 module run in 3)
TRANSPORT = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
os.environ.update(TRANSPORT)


def ros_env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1", **TRANSPORT)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def reply_time(message: str) -> float:
    """T of a service reply '... at t = T s (simulated)'."""
    assert "at t = " in message, message
    return float(message.split("at t = ")[1].split(" s")[0])


def _die_with_parent():
    """In the child before exec: SIGKILL when the test process dies, even if it crashes."""
    import ctypes
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG


class Processes:
    """Node processes started by one test (or the shared fixture); close() kills each by pid,
    and each dies with the test process should that end first."""

    def __init__(self, domain: int):
        self.domain, self.env, self.procs = domain, ros_env(domain), []

    def launch(self, module, *params):
        """`python -m module --ros-args -p ...`; its output (rclpy logs) goes to proc.log."""
        args = [sys.executable, "-m", module, "--ros-args"]
        for p in params:
            args += ["-p", p]
        log = tempfile.TemporaryFile("w+")
        proc = subprocess.Popen(args, cwd=ROOT, env=self.env, stdout=log,
                                stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
        proc.log = log
        self.procs.append(proc)
        return proc

    def close(self):
        """SIGTERM each (a clean ROS shutdown), SIGKILL what is left after 10 s."""
        for proc in self.procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.log.close()


def output(proc) -> str:
    proc.log.seek(0)
    return proc.log.read()


def stop(proc, sig=signal.SIGTERM, timeout=10.0):
    """Signal, wait; returns (exit code, output)."""
    proc.send_signal(sig)
    proc.wait(timeout=timeout)
    return proc.returncode, output(proc)


def wait_until(predicate, timeout) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return bool(predicate())


class Probe:
    """A test-side node on its own context and domain that records what arrives on the nodes'
    topics; its executor spins in a thread of its own from creation to close()."""

    def __init__(self, domain: int):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        # a name of its own and no /rosout: rcl keeps one rosout publisher per logger name for
        # the whole process, which two probes of one name would share (a crash at teardown)
        self.node = rclpy.create_node(f"probe_{os.getpid()}_{domain}", context=self.context,
                                      enable_rosout=False)
        self.got = {k: [] for k in ("states", "config", "eig", "diag", "monitor")}
        self.subscribe(JointState, "/blade_states", SENSOR_QUEUE, self.got["states"])
        self.subscribe(String, "/rotor_config", LATCHED, self.got["config"])
        self.subscribe(Float64MultiArray, "/modal_damping_eig", LATCHED, self.got["eig"])
        self.subscribe(DiagnosticArray, "/diagnostics", 50, self.got["diag"])
        self.subscribe(Float64MultiArray, "/detune_monitor/modal_damping", 10,
                       self.got["monitor"])
        self.params = AsyncParameterClient(self.node, "detune_rotor")
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        """Spin until close(), one callback (or 10 ms) at a time under RCL_LOCK."""
        while not self._stop.is_set():
            try:
                with RCL_LOCK:
                    self.executor.spin_once(timeout_sec=0.01)
            except ExternalShutdownException:
                return
            time.sleep(0.0005)               # let another probe (or close) take the lock

    def subscribe(self, msg_type, topic, qos, into: list):
        """Append (receive time, message) to `into` for every message on `topic`."""
        return self.node.create_subscription(
            msg_type, topic, lambda msg: into.append((time.monotonic(), msg)), qos)

    def close(self):
        """Stop the spin thread first (joined: nothing else touches the node meanwhile), then
        tear down the executor, the node and the context in this thread."""
        self._stop.set()
        self.thread.join()
        with RCL_LOCK:
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)

    def wait(self, future, timeout=10.0):
        assert wait_until(future.done, timeout), "no answer"
        return future.result()

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"{name} not offered"
            return self.wait(client.call_async(request), timeout)
        finally:
            self.node.destroy_client(client)

    def set(self, **values):
        return self.wait(self.params.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()])).results

    def get(self, *names):
        values = self.wait(self.params.get_parameters(list(names))).values
        return [parameter_value_to_python(v) for v in values]

    def statuses(self, hardware_id, since=0.0):
        return [s for t, m in list(self.got["diag"]) if t >= since for s in m.status
                if s.hardware_id == hardware_id]

    def config(self):
        return json.loads(self.got["config"][-1][1].data)

    def states_after(self, t_sim: float, count: int, timeout=5.0) -> np.ndarray:
        """Angles (count, blades) of the first `count` /blade_states stamped after t_sim."""
        later = lambda: [m for _, m in list(self.got["states"]) if stamp_s(m) > t_sim + 1e-6]  # noqa: E731
        assert wait_until(lambda: len(later()) >= count, timeout), f"< {count} after {t_sim}"
        return np.array([m.position for m in later()[:count]])


class Graph:
    """A rotor node and / or a monitor, and a probe, on a domain of their own."""

    def __init__(self, rotor=ROTOR, monitor=None, domain=None):
        self.domain = new_domain() if domain is None else domain
        self.processes = Processes(self.domain)
        self.probe = None
        try:
            self.rotor = self.processes.launch("ros_node", *rotor) if rotor is not None else None
            self.monitor = (self.processes.launch("ros_node.monitor_node", *monitor)
                            if monitor is not None else None)
            self.probe = Probe(self.domain)
            if self.rotor is not None:
                assert wait_until(lambda: self.probe.got["config"]
                                  and len(self.probe.got["states"]) > 20, STARTUP_S), \
                    output(self.rotor)
            if self.monitor is not None:
                assert wait_until(lambda: "domain" in output(self.monitor), STARTUP_S), \
                    output(self.monitor)
        except BaseException:
            self.close()
            raise

    def close(self):
        self.processes.close()
        if self.probe is not None:
            self.probe.close()


@pytest.fixture(scope="module")
def shared():
    """Read-only tests: one rotor and one monitor, never paused, reset or re-parameterised."""
    graph = Graph(ROTOR, MONITOR)
    yield graph
    graph.close()


@pytest.fixture
def graph():
    """Start a Graph of the test's own; every one started is closed at teardown."""
    started = []

    def start(rotor=ROTOR, monitor=None):
        started.append(Graph(rotor, monitor))
        return started[-1]

    yield start
    for g in started:
        g.close()


@pytest.fixture
def processes():
    """Node processes of the test's own (its own domain), killed by pid at teardown."""
    procs = Processes(new_domain())
    yield procs
    procs.close()


def inspector(*args, env, timeout=90):
    """`python -m ros_node.inspect ARGS` (as `detune-sim ros ARGS`): (exit code, stdout,
    stderr); subprocess.run kills it (by its pid) past the timeout."""
    done = subprocess.run([sys.executable, "-m", "ros_node.inspect", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return done.returncode, done.stdout, done.stderr


# ---------------------------------------------------------------- read-only: the shared nodes


def test_blade_states_layout_and_config(shared):
    probe = shared.probe
    msgs = [m for _, m in list(probe.got["states"])]
    names = blade_names(12)
    for m in msgs[-20:]:
        assert list(m.name) == names and m.header.frame_id == "rotor"
        for field in (m.position, m.velocity, m.effort):
            assert len(field) == 12 and np.all(np.isfinite(field))
    stamps = np.array([stamp_s(m) for m in msgs])
    steps = np.diff(stamps) / SAMPLE_S
    assert np.all(steps > 0.999) and np.allclose(steps, np.round(steps), atol=1e-6)  # losses only
    config = probe.config()
    assert config["params"]["case"] == 1 and config["params"]["aero_model"] == "synthetic"
    assert config["model"]["sample_interval_s"] == pytest.approx(SAMPLE_S)
    assert config["model"]["n_blades"] == 12 and len(config["model"]["modes_eig"]) == 12


def _stamp_rate(probe, start, stop):
    """Simulated seconds per wall second of the blade states received in [start, stop)."""
    window = [(t, stamp_s(m)) for t, m in list(probe.got["states"]) if start <= t < stop]
    return (window[-1][1] - window[0][1]) / (window[-1][0] - window[0][0])


def test_publish_rate_and_real_time_factor(shared):
    """The rate over 3 s of steady state: the shared node keeps running while other tests start
    nodes of their own, and a node starved by one of those catches up afterwards (late ticks
    publish up to 10 missed samples: measured 2x the rate over the next 3 s once in 23 runs), so
    the window starts after a second in which the stamps advanced at the real-time factor."""
    probe = shared.probe
    deadline = time.monotonic() + 20.0
    while True:
        t0 = time.monotonic()
        time.sleep(1.0)
        if _stamp_rate(probe, t0, time.monotonic()) == pytest.approx(RTF, rel=0.05):
            break
        assert time.monotonic() < deadline, "the node's stamps never advanced at its rate"
    start = time.monotonic()
    time.sleep(3.0)
    window = [(t, m) for t, m in list(probe.got["states"]) if t >= start]
    elapsed = window[-1][0] - window[0][0]
    sim = [stamp_s(m) for _, m in window]
    published = (sim[-1] - sim[0]) / SAMPLE_S        # one sample per message, lost ones too
    assert published / elapsed == pytest.approx(RATE_HZ, rel=0.15)
    assert (sim[-1] - sim[0]) / elapsed == pytest.approx(RTF, rel=0.15)
    assert len(window) - 1 >= 0.95 * published      # hardly any lost on the way
    assert wait_until(lambda: probe.statuses("detune_sim/rotor", since=start), 3)
    realtime = probe.statuses("detune_sim/rotor", since=start)
    assert any(s.name.endswith("real time") and s.level == b"\x00" for s in realtime)


def test_rotor_diagnostics_and_eigenvalues(shared):
    probe = shared.probe
    assert wait_until(lambda: probe.got["eig"] and probe.statuses("detune_sim/rotor"), 5)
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


def test_monitor_damping_matches_eigenvalues(shared):
    """The monitor sees the undisturbed decay from start-up (nothing resets the shared rotor)."""
    probe = shared.probe
    assert wait_until(lambda: probe.got["monitor"], 20), "monitor gave no estimate"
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
    assert wait_until(verdicts, 3)
    assert verdicts()[-1].level == b"\x02" and "UNSTABLE" in verdicts()[-1].message


def test_default_qos_subscriber_receives_blade_states(shared):
    """A subscriber with the default QoS (reliable, keep last 10) gets the live blade states."""
    probe = shared.probe
    got = []
    sub = probe.subscribe(JointState, "/blade_states", 10, got)
    try:
        assert wait_until(lambda: len(got) > 10, 10), "default-QoS subscriber got nothing"
        assert list(got[-1][1].name) == blade_names(12)
    finally:
        probe.node.destroy_subscription(sub)


def test_startup_line_and_inspector(shared):
    env = shared.processes.env
    line = [x for x in output(shared.rotor).splitlines() if "publishing" in x]
    assert line and f"domain {shared.domain}: /blade_states (reliable)" in line[0], line
    assert "/diagnostics" in line[0] and "100 Hz" in line[0]
    assert f"domain {shared.domain}: " in output(shared.monitor)
    code, out, err = inspector("echo", "/blade_states", "--count", "2", "--timeout", "20",
                               env=env)
    assert code == 0, err
    assert f"domain {shared.domain}: /blade_states (sensor_msgs/msg/JointState, reliable" in out
    assert out.count("--- /blade_states #") == 2
    header = [x for x in out.splitlines() if x.startswith("joint")]
    assert header and "position [rad]" in header[0] and "effort" in header[0]
    rows = [x.split() for x in out.splitlines() if x.startswith("blade_")]
    assert len(rows) == 24 and all(len(r) == 4 for r in rows)
    assert all(np.isfinite(float(v)) for r in rows for v in r[1:])
    code, out, err = inspector("echo", "/modal_damping_eig", "--count", "1", env=env)
    assert code == 0 and "least stable first" in out and "UNSTABLE" in out, out + err
    code, out, err = inspector("list", "--timeout", "6", env=env)
    assert code == 0, err
    blades = [x for x in out.splitlines() if x.startswith("/blade_states")]
    assert blades and "sensor_msgs/msg/JointState" in blades[0] and "reliable" in blades[0]
    code, out, err = inspector("echo", "/no_such_topic", "--timeout", "1", env=env)
    assert code == 2 and "no topic /no_such_topic" in err and "Traceback" not in err


# ---------------------------------------------------------------- each on nodes of its own


def test_bad_parameters_rejected_node_keeps_running(graph):
    probe = graph().probe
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
    assert wait_until(lambda: len(probe.got["states"]) > n + 50, 3)


def test_pause_publishes_nothing(graph):
    """While paused no /blade_states is stamped after the pause, and the node's own count of
    published samples (its real-time diagnostics) stands still; resuming carries on."""
    probe = graph().probe
    paused = probe.call(SetBool, "/detune_rotor/pause", SetBool.Request(data=True))
    assert paused.success and paused.message.startswith("paused at t = "), paused.message
    t_pause, since = reply_time(paused.message), time.monotonic()

    def paused_counts():
        return [int({kv.key: kv.value for kv in s.values}["samples_published"])
                for s in probe.statuses("detune_sim/rotor", since=since)
                if s.name.endswith("real time") and s.message == "paused"]

    assert wait_until(lambda: len(paused_counts()) >= 2, 5), "no diagnostics while paused"
    assert set(paused_counts()) == {round(t_pause / SAMPLE_S)}         # at the source
    assert max(stamp_s(m) for _, m in list(probe.got["states"])) <= t_pause + 1e-6
    resumed = probe.call(SetBool, "/detune_rotor/pause", SetBool.Request(data=False))
    assert resumed.success and reply_time(resumed.message) == pytest.approx(t_pause, abs=1e-6)
    later = probe.states_after(t_pause, 20)
    assert np.all(np.isfinite(later))


def test_services_reset_and_kick(graph):
    probe = graph().probe
    assert probe.set(excitation="none")[0].successful
    reset = probe.call(Trigger, "/detune_rotor/reset", Trigger.Request())
    assert reset.success and "none" in reset.message
    assert np.all(probe.states_after(reply_time(reset.message), 6) == 0.0)   # at rest
    kick = probe.call(Trigger, "/detune_rotor/kick", Trigger.Request())
    assert kick.success and "blade 0" in kick.message
    moved = probe.states_after(reply_time(kick.message), 6)
    assert np.abs(moved[:, 0]).max() > 1e-3                                 # blade 0 swings

    assert probe.set(excitation="pluck")[0].successful
    reset = probe.call(Trigger, "/detune_rotor/reset", Trigger.Request())
    assert reset.success and "pluck" in reset.message
    plucked = np.abs(probe.states_after(reply_time(reset.message), 6))
    assert 0.008 < plucked[:, 0].max() <= 0.0103 and plucked[:, 1:].max() < 0.003  # 0.01 rad


def test_replan_on_operating_point_change(graph):
    probe = graph().probe
    n_config = len(probe.got["config"])
    (result,) = probe.set(k=1.2)
    assert result.successful
    assert wait_until(lambda: len(probe.got["config"]) > n_config, 5)
    assert probe.config()["params"]["k"] == 1.2
    assert probe.config()["model"]["k_ref"] == 1.2
    n_config = len(probe.got["config"])
    (result,) = probe.set(case=4)
    assert result.successful
    assert probe.get("freq_detuning", "spacing_detuning") == [0.08, 0.133]   # case defaults
    assert wait_until(lambda: len(probe.got["config"]) > n_config, 5)
    model = probe.config()["model"]
    assert model["period"] == 2 and len(set(model["structure"]["freq_ratio"])) == 2
    n = len(probe.got["states"])
    assert wait_until(lambda: len(probe.got["states"]) > n + 50, 3)         # still publishing

    n_config = len(probe.got["config"])
    assert probe.set(publish_rate_hz=RATE_HZ / 2)[0].successful              # timing only
    assert wait_until(lambda: len(probe.got["config"]) > n_config, 5)
    assert probe.config()["model"]["sample_interval_s"] == pytest.approx(2 * SAMPLE_S)
    assert probe.config()["model"]["fit"] == model["fit"]                   # same fit


def test_clock_follows_simulated_time(graph):
    from rosgraph_msgs.msg import Clock
    probe = graph().probe
    clocks = []
    probe.subscribe(Clock, "/clock", qos_profile_sensor_data, clocks)
    assert probe.set(publish_clock=True)[0].successful
    assert wait_until(lambda: len(clocks) > 10, 5)
    ticks = np.array([m.clock.sec + 1e-9 * m.clock.nanosec for _, m in list(clocks)])
    # the clock is the simulated time of the published samples: on their grid, increasing,
    # and a state stamped so arrives (best effort may lose one, never move the grid)
    assert np.allclose(ticks / SAMPLE_S, np.round(ticks / SAMPLE_S), rtol=0, atol=1e-6)
    assert np.all(np.diff(ticks) > 0)
    stamps = lambda: [stamp_s(m) for _, m in list(probe.got["states"])]  # noqa: E731
    assert wait_until(lambda: max(stamps()) >= ticks[-1], 10)
    assert min(stamps()) <= ticks[-1]
    assert probe.set(publish_clock=False)[0].successful


def test_replay_log_to_monitor_warns_near_boundary(graph, tmp_path):
    """A log replayed onto ROS 2 (`python -m ros_node.replay_ros`) reaches a monitor alone."""
    from detune_sim.rotor import RotorStructure
    from detune_sim.timedomain.excitation import pluck
    from detune_sim.timedomain.simulator import simulate
    from detune_sim.timedomain.synthetic import demo_aero
    from mcap.writer import Writer
    from ros_node.replay_ros import ReplayError, republish

    g = graph(rotor=None, monitor=MONITOR)
    # structural damping g moves the least-damped mode just inside the stable side: WARN
    record = simulate(RotorStructure.tuned(12, damping=0.003), demo_aero(12), 1.0, 0.25, 400.0,
                      initial=pluck(12, 0, 0.01))
    log = write_mcap(record, tmp_path / "near_boundary.mcap")
    d_eig = max(m.damping for m in record.modes_eig)
    assert -0.005 < d_eig < 0
    start = time.monotonic()
    replay = subprocess.run([sys.executable, "-m", "ros_node.replay_ros", str(log), "--rate",
                             "100", "--wait-for-subscribers", "2"], cwd=ROOT,
                            env=g.processes.env, capture_output=True, text=True, timeout=120)
    said = replay.stdout + replay.stderr
    assert replay.returncode == 0 and "replayed" in said and "interrupted" not in said, said
    warned = lambda: [s for s in g.probe.statuses("detune_sim/monitor", since=start)  # noqa: E731
                      if s.level == b"\x01"]
    assert wait_until(warned, 30), g.probe.statuses("detune_sim/monitor", since=start)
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


def test_clean_shutdown(graph):
    g = graph(ROTOR, MONITOR)
    code, err = stop(g.rotor, signal.SIGTERM)
    assert code == 0 and "Traceback" not in err, err
    code, err = stop(g.monitor, signal.SIGINT)
    assert code == 0 and "Traceback" not in err, err


def test_cascade_model_and_bad_start_parameters(processes):
    """The real cascade aerodynamics, and start-up parameters it refuses."""
    bad = processes.launch("ros_node", "mach:=0.8")
    bad.wait(timeout=60)
    err = output(bad)
    assert bad.returncode == 2 and "mach must be > 1" in err and "Traceback" not in err, err
    bad = processes.launch("ros_node", "qos:=fast")
    bad.wait(timeout=60)
    err = output(bad)
    assert bad.returncode == 2 and "qos must be one of" in err and "Traceback" not in err, err
    rotor = processes.launch("ros_node", "case:=1", f"real_time_factor:={RTF}")
    assert wait_until(lambda: "publishing" in output(rotor), 90)   # plans on a shared machine
    time.sleep(2.0)                          # 200 s simulated: the fitted model stays bounded
    code, err = stop(rotor, signal.SIGINT, timeout=30.0)
    assert "publishing" in err and code == 0 and "Traceback" not in err, err
    assert "beyond" not in err, err


def test_sensor_data_qos_parameter(processes):
    """qos:=sensor_data: published best effort; the inspector adopts it."""
    rotor = processes.launch("ros_node", "aero_model:=synthetic", "qos:=sensor_data")
    code, out, err = inspector("echo", "/blade_states", "--count", "1", "--timeout", "30",
                               env=processes.env)
    assert code == 0 and "best_effort" in out and "blade_11" in out, out + err
    assert wait_until(lambda: "/blade_states (sensor_data)" in output(rotor), 10)
    code, err = stop(rotor, signal.SIGINT, timeout=30.0)
    assert code == 0 and "Traceback" not in err, err


def test_rotor_file_parameter(graph, tmp_path):
    """-p rotor_file:=FILE: the node simulates the file's rotor (24 blades), its other
    parameters still override (mass_ratio)."""
    rotor = tmp_path / "fan.toml"
    rotor.write_text((ROOT / "detune_sim" / "rotors" / "template.toml").read_text())
    g = graph(rotor=ROTOR + (f"rotor_file:={rotor}", "mass_ratio:=180.0"))
    config = g.probe.config()
    assert config["model"]["n_blades"] == 24 and config["params"]["rotor_file"] == str(rotor)
    assert config["model"]["rotor"]["name"] == "fan section at 90 % span"
    assert set(config["model"]["structure"]["mass_ratio"]) == {180.0}
    assert len(g.probe.got["states"][-1][1].name) == 24
    (result,) = g.probe.set(rotor_file=str(tmp_path / "missing.toml"))
    assert not result.successful and "missing.toml: no such file" in result.reason
