"""ROS without the ros2 CLI, on real nodes: `detune-sim ros param get|set`, `ros call`, and the
rotor node's Foxglove server (foxglove_port) read by a real WebSocket client.

Each test starts its own rotor node (synthetic aerodynamics) and probe on a ROS domain of its
own, from a range no other test module uses (91-98: 4 per run, from the pid), and stops them by
pid at teardown (tests/test_ros_node.py's Graph, Processes and Probe)."""
import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rclpy")

import test_ros_node as ros  # noqa: E402
from foxglove_client import collect, free_port  # noqa: E402

pytestmark = pytest.mark.ros

FIRST_DOMAIN = 91 + 4 * (os.getpid() % 2)          # 91-94 or 95-98
_domains = itertools.count(FIRST_DOMAIN)


def new_domain() -> int:
    domain = next(_domains)
    assert domain < FIRST_DOMAIN + 4, "more ROS domains than this module reserves"
    return domain


def _graph(*extra):
    """A rotor node and a probe on a domain of this module's range."""
    return ros.Graph(ros.ROTOR + extra, None, domain=new_domain())


@pytest.fixture
def graph():
    started = []

    def start(*extra):
        started.append(_graph(*extra))
        return started[-1]

    yield start
    for g in started:
        g.close()


def detune_ros(env, *args, timeout=90):
    """`detune-sim ros ARGS` as a user types it: (exit code, stdout, stderr)."""
    done = subprocess.run([sys.executable, "-m", "detune_sim.cli", "ros", *args], cwd=ros.ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)
    return done.returncode, done.stdout, done.stderr


def test_param_set_replans_the_live_node(graph):
    """`ros param set /detune_rotor k 1.1` re-plans: /rotor_config changes to k = 1.1; a value
    the node rejects prints its reason (exit 2); types follow the declaration."""
    g = graph()
    env, probe = g.processes.env, g.probe
    code, out, err = detune_ros(env, "param", "get", "/detune_rotor", "k")
    assert code == 0 and out.strip() == "k = 1.0 (double)", out + err
    n_config = len(probe.got["config"])
    code, out, err = detune_ros(env, "param", "set", "/detune_rotor", "k", "1.1")
    assert code == 0 and "k = 1.1" in out, out + err
    assert ros.wait_until(lambda: len(probe.got["config"]) > n_config, 10)
    assert probe.config()["params"]["k"] == 1.1 and probe.config()["model"]["k_ref"] == 1.1
    assert probe.get("k") == [1.1]
    code, out, err = detune_ros(env, "param", "set", "/detune_rotor", "mach", "0.9")
    assert code == 2 and err.count("\n") == 1, err
    assert "rejected mach = 0.9: mach must be > 1" in err            # the node's own reason
    code, _, err = detune_ros(env, "param", "set", "/detune_rotor", "qos", "sensor_data")
    assert code == 2 and "read-only" in err, err
    code, _, err = detune_ros(env, "param", "set", "/detune_rotor", "k", "fast")
    assert code == 2 and "k: 'fast' is not a double" in err, err
    code, _, err = detune_ros(env, "param", "get", "/detune_rotor", "nope")
    assert code == 2 and "has no parameter 'nope'" in err and "real_time_factor" in err, err
    code, out, err = detune_ros(env, "param", "set", "/detune_rotor", "real_time_factor", "25")
    assert code == 0 and "25.0" in out, out + err                    # an integer for a double
    code, _, err = detune_ros(env, "param", "get", "/no_such_node", "k", "--timeout", "2")
    assert code == 2 and "no node /no_such_node" in err and "Traceback" not in err, err


def test_call_pause_reset_and_errors(graph):
    """`ros call /detune_rotor/pause true` pauses (the reply 'paused at t = ...', nothing stamped
    after it), `false` resumes, a Trigger takes no argument; errors one line, exit 2."""
    g = graph()
    env, probe = g.processes.env, g.probe
    code, out, err = detune_ros(env, "call", "/detune_rotor/pause", "true")
    assert code == 0 and out.startswith("paused at t = "), out + err
    t_pause = ros.reply_time(out)
    ros.time.sleep(1.0)
    assert max(ros.stamp_s(m) for _, m in list(probe.got["states"])) <= t_pause + 1e-6
    code, out, err = detune_ros(env, "call", "/detune_rotor/pause", "false")
    assert code == 0 and out.startswith("running at t = "), out + err
    assert np.all(np.isfinite(probe.states_after(t_pause, 5)))
    code, out, err = detune_ros(env, "call", "/detune_rotor/reset")
    assert code == 0 and out.startswith("reset (pluck) at t = "), out + err
    for args, words in ((("/detune_rotor/pause",), "give true or false"),
                        (("/detune_rotor/pause", "maybe"), "must be true or false"),
                        (("/detune_rotor/kick", "true"), "takes no argument"),
                        (("/no_such_service", "--timeout", "2"), "no service /no_such_service"),
                        (("/detune_rotor/get_parameters",), "only std_srvs/srv/Trigger")):
        code, _, err = detune_ros(env, "call", *args)
        assert code == 2 and err.count("\n") == 1 and words in err, (args, err)


def test_foxglove_port_serves_the_node_topics(graph):
    """foxglove_port: the node's /blade_states, /diagnostics, /modal_damping_eig and /rotor_config
    on the Foxglove protocol, the same bytes as on ROS (a blade state with the same stamp
    deserialises to the ROS message; /rotor_config is the latched JSON)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    port = free_port()
    g = graph(f"foxglove_port:={port}")
    topics = ["/blade_states", "/diagnostics", "/modal_damping_eig", "/rotor_config"]
    info, channels, got = collect(f"ws://127.0.0.1:{port}", topics,
                                  lambda m: len(m["/blade_states"]) >= 50 and m["/diagnostics"]
                                  and m["/rotor_config"] and m["/modal_damping_eig"],
                                  connect_timeout=30, timeout=60)
    assert info["name"] == "detune_rotor"
    assert {c["topic"]: c["schemaName"] for c in channels.values()} == {
        "/blade_states": "sensor_msgs/msg/JointState", "/diagnostics":
        "diagnostic_msgs/msg/DiagnosticArray", "/modal_damping_eig":
        "std_msgs/msg/Float64MultiArray", "/rotor_config": "std_msgs/msg/String"}
    config = deserialize_message(got["/rotor_config"][-1][1], String)
    assert json.loads(config.data) == ros.json.loads(g.probe.got["config"][-1][1].data)
    ros_states = {round(ros.stamp_s(m), 6): m for _, m in list(g.probe.got["states"])}
    same = 0
    for t_ns, data in got["/blade_states"]:
        msg = deserialize_message(data, JointState)
        assert ros.stamp_s(msg) * 1e9 == pytest.approx(t_ns, abs=1)
        ref = ros_states.get(round(t_ns * 1e-9, 6))
        if ref is not None:
            same += 1
            assert list(msg.position) == list(ref.position) and list(msg.name) == list(ref.name)
    assert same >= 40
    out = ros.output(g.rotor)
    assert f"Foxglove ws://127.0.0.1:{port}" in out


def test_foxglove_port_in_use_stops_the_node(tmp_path):
    """A port already taken: exit 2 at start-up with the reason, before any planning."""
    import socket
    procs = ros.Processes(new_domain())
    try:
        with socket.socket() as taken:
            taken.bind(("127.0.0.1", 0))
            taken.listen(1)
            port = taken.getsockname()[1]
            proc = procs.launch("ros_node", *ros.ROTOR, f"foxglove_port:={port}")
            proc.wait(timeout=60)
        out = ros.output(proc)
        assert proc.returncode == 2 and f"foxglove_port: 127.0.0.1:{port} is in use" in out, out
        assert "Traceback" not in out and "planning" not in out
    finally:
        procs.close()
