"""The ROS 2 rotor node on a bending-torsion rotor file (issue 21): /blade_states with the joints
blade_NN/bending and blade_NN/torsion, the published samples those of the model (an
in-process Simulator on the same fit), a plucked blade moving in both motions.  ROS domain 99
(tests/test_ros_node.py uses 1-84, test_ros_cli 91-98)."""
import numpy as np
import pytest

pytest.importorskip("rclpy")

from std_srvs.srv import Trigger  # noqa: E402
from test_bending_run import bending_text  # noqa: E402
from test_ros_node import RATE_HZ, RTF, SAMPLE_S, Graph, reply_time, stamp_s, wait_until  # noqa: E402,E501

pytestmark = pytest.mark.ros

DOMAIN = 99


@pytest.fixture
def node(tmp_path):
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text())
    g = Graph(rotor=("aero_model:=synthetic", f"publish_rate_hz:={RATE_HZ}",
                     f"real_time_factor:={RTF}", f"rotor_file:={rotor}"), domain=DOMAIN)
    yield g, rotor
    g.close()


def _model_samples(rotor_file, config, count):
    """The first `count` samples after a pluck (both motions of blade 0, 0.01) of the node's
    model rebuilt here: (h, alpha) per sample, (count, 2N)."""
    from detune_sim.rotor import Rotor
    from detune_sim.timedomain import pluck
    from detune_sim.timedomain.plan import fit_aero
    from detune_sim.timedomain.simulator import Simulator
    from detune_sim.timedomain.synthetic import demo_motion_aero
    rotor = Rotor.from_toml(rotor_file)
    model = config["model"]
    fit = fit_aero(demo_motion_aero(12, period=rotor.cascade.period), rotor.structure,
                   config["params"]["k"])
    sim = Simulator(rotor.structure, fit, config["params"]["k"], model["dt_tau"])
    sim.reset(pluck(12, 0, 0.01, 0.01))
    out = []
    for _ in range(count):
        b = sim.step(model["substeps_per_sample"])
        out.append(b.positions[-1])
    return np.array(out)


def test_node_publishes_bending_and_torsion_joints_of_the_model(node):
    g, rotor_file = node
    probe = g.probe
    msg = probe.got["states"][-1][1]
    names = list(msg.name)
    assert len(names) == 24 and names[0] == "blade_00/bending" and names[12] == "blade_00/torsion"
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 24
    config = probe.config()
    assert config["model"]["structure"]["model"] == "bending-torsion"
    assert len(config["model"]["modes_eig"]) == 24
    assert config["model"]["sample_interval_s"] == pytest.approx(SAMPLE_S)
    reset = probe.call(Trigger, "/detune_rotor/reset", Trigger.Request())
    assert reset.success and "pluck" in reset.message
    t0 = reply_time(reset.message)
    assert wait_until(lambda: sum(stamp_s(m) > t0 + 1e-6 for _, m in list(probe.got["states"]))
                      >= 6, 10)
    after = [m for _, m in list(probe.got["states"]) if stamp_s(m) > t0 + 1e-6][:6]
    got = np.array([m.position for m in after])
    # the node's samples are its model's, from the pluck of both motions: to rounding (the
    # same fit and steps; measured 0 difference)
    np.testing.assert_allclose(got, _model_samples(rotor_file, config, 6), rtol=1e-9,
                               atol=1e-15)
    assert np.abs(got[:, 0]).max() > 1e-3 and np.abs(got[:, 12]).max() > 1e-3


def test_bending_log_replayed_onto_ros_reaches_the_monitor(tmp_path):
    """A bending-torsion run's MCAP republished (`python -m ros_node.replay_ros`): the joints as
    written, and the monitor identifies from both motions the model's least damping."""
    import subprocess
    import sys
    import time

    from detune_sim.rotor import BendingTorsionStructure, RotorStructure
    from detune_sim.telemetry.mcap_writer import write_mcap
    from detune_sim.timedomain.excitation import pluck
    from detune_sim.timedomain.simulator import simulate
    from detune_sim.timedomain.synthetic import demo_motion_aero
    from test_ros_node import MONITOR, ROOT

    structure = BendingTorsionStructure.from_torsion(RotorStructure.tuned(12, damping=0.003),
                                                     0.7, 0.1, 0.003)
    record = simulate(structure, demo_motion_aero(12), 1.0, 0.25, 400.0,
                      initial=pluck(12, 0, 0.01, 0.01))
    log = write_mcap(record, tmp_path / "bt.mcap")
    d_eig = max(m.damping for m in record.modes_eig)
    g = Graph(rotor=None, monitor=MONITOR, domain=DOMAIN + 1)
    try:
        start = time.monotonic()
        replay = subprocess.run([sys.executable, "-m", "ros_node.replay_ros", str(log),
                                 "--rate", "100", "--wait-for-subscribers", "2"], cwd=ROOT,
                                env=g.processes.env, capture_output=True, text=True, timeout=120)
        said = replay.stdout + replay.stderr
        assert replay.returncode == 0 and "replayed" in said, said
        states = [m for _, m in list(g.probe.got["states"])]
        assert states and list(states[0].name[:1]) == ["blade_00/bending"]
        got = {round(stamp_s(m) * 4): np.array(m.position) for m in states}   # tau = 0.25 i
        for i, pos in list(got.items())[:50]:
            np.testing.assert_array_equal(pos, record.positions[i])
        found = lambda: [s for s in g.probe.statuses("detune_sim/monitor", since=start)  # noqa: E731,E501
                         if any(kv.key == "least_damping" for kv in s.values)]
        assert wait_until(found, 30), g.probe.statuses("detune_sim/monitor", since=start)
        values = {kv.key: kv.value for kv in found()[-1].values}
        # the monitor's window from both motions against the model: measured -0.00200779 vs
        # -0.0020077850 (the status' 6 digits); 1e-6 is a few times the noise-free bound
        assert float(values["least_damping"]) == pytest.approx(d_eig, abs=1e-6)
    finally:
        g.close()
