"""Independent reader check: our MCAP files opened with the pure-Python ``rosbags`` library.

rosbags (Ternaris) reimplements rosbag2's readers without ROS: ``rosbags.rosbag2.Reader`` opens
a bare ``.mcap`` (profile ros2, no metadata.yaml needed; topics, types, counts and QoS come from
the MCAP summary and the channel metadata ``offered_qos_profiles``), and a bag directory with a
rosbag2 ``metadata.yaml``.  ``rosbags.highlevel.AnyReader`` builds its typestore from the ros2msg
schemas embedded in the file and, where the bag metadata gives ``type_description_hash``,
checks their RIHS01 hashes.  Every message is decoded both with the embedded definitions and
with rosbags' bundled ROS 2 Jazzy typestore, and re-serialised byte for byte.
"""
import json

import numpy as np
import pytest

pytest.importorskip("rosbags")

from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import (MessageDefinitionFormat, Qos, QosDurability,  # noqa: E402
                                QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from detune_sim.record import DampingTrack, ModeEstimate, SimulationRecord  # noqa: E402
from detune_sim.telemetry import write_mcap  # noqa: E402
from detune_sim.telemetry.mcap_writer import FRAME_ID, blade_names, to_ns  # noqa: E402
from detune_sim.telemetry.ros2_schemas import (DIAGNOSTIC_ARRAY, ERROR,  # noqa: E402
                                               FLOAT64_MULTI_ARRAY, JOINT_STATE, modal_labels,
                                               parse_qos_yaml)

N_BLADES = 12
NT = 2000
LABELS = ["F+60", "B-38", "S,0"]
N_WINDOWS = 5
INFINITE = QosTime(9223372036, 854775807)      # RMW_DURATION_INFINITE


def _qos(depth, durability):
    """The rosbags Qos a topic must parse to: rclcpp's QoS(depth), reliable."""
    return Qos(QosHistory.KEEP_LAST, depth, QosReliability.RELIABLE, durability, INFINITE,
               INFINITE, QosLiveliness.AUTOMATIC, INFINITE, False)


STREAM = _qos(10, QosDurability.VOLATILE)
LATCHED = _qos(1, QosDurability.TRANSIENT_LOCAL)
EXPECTED = {   # topic: (msgtype, message count, offered QoS)
    "/blade_states": ("sensor_msgs/msg/JointState", NT, STREAM),
    "/modal_damping": ("std_msgs/msg/Float64MultiArray", N_WINDOWS, STREAM),
    "/modal_damping_eig": ("std_msgs/msg/Float64MultiArray", 2, LATCHED),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", 1 + N_WINDOWS, STREAM),
}


def make_record(nt=NT, nb=N_BLADES, dt=1e-4) -> SimulationRecord:
    """Decaying travelling wave, a damping track (last mode unstable) and eigenvalues."""
    t = np.arange(nt) * dt + 0.95          # 0.95 .. 1.15 s: stamps cross sec 0 -> 1
    sigma = 2 * np.pi * np.arange(nb) / nb
    envelope = np.exp(-20.0 * (t - t[0]))[:, None]
    phase = 2 * np.pi * 200.0 * t[:, None] + sigma
    angle = 0.01 * envelope * np.sin(phase)
    damping = np.array([-0.010, -0.004, 0.001]) + np.linspace(0, 1e-3, N_WINDOWS)[:, None]
    return SimulationRecord(
        time_s=t, tau=t * 150.0, angle=angle, velocity=np.gradient(angle, t, axis=0),
        moment=2.5 * envelope * np.cos(phase), moment_unit="N m/m",
        params={"case": "synthetic", "mach": 1.3},
        modes_eig=[ModeEstimate(lb, d, f) for lb, d, f in
                   zip(LABELS, [-0.012, -0.003, 0.002], [1.01, 0.99, 1.0])],
        modes_identified=[ModeEstimate("F+60", -0.011, 1.0)],
        track=DampingTrack(np.linspace(t[nt // 4], t[-1], N_WINDOWS), LABELS, damping,
                           np.ones((N_WINDOWS, 3)) + [0.01, -0.01, 0.0]))


@pytest.fixture(scope="module")
def record():
    return make_record()


@pytest.fixture(scope="module", params=["zstd", "lz4", "none"])
def mcap_path(request, record, tmp_path_factory):
    path = tmp_path_factory.mktemp(f"rosbags_{request.param}") / "run.mcap"
    # small chunks: several chunks, so rosbags merges them by time
    return write_mcap(record, path, compression=request.param, chunk_size=1 << 16)


def _channel_metadata(path) -> dict:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {c.topic: c.metadata for c in summary.channels.values()}


def _check_connections(connections):
    assert sorted(c.topic for c in connections) == sorted(EXPECTED)
    for c in connections:
        msgtype, count, qos = EXPECTED[c.topic]
        assert c.msgtype == msgtype and c.msgcount == count
        assert c.ext.serialization_format == "cdr"
        assert c.msgdef.format == MessageDefinitionFormat.MSG
        assert c.ext.offered_qos_profiles == [qos]


def _read_all(reader: AnyReader):
    """(topic, log time, raw, message) of every message, in the reader's (time) order."""
    return [(c.topic, t, bytes(raw), reader.deserialize(raw, c.msgtype))
            for c, t, raw in reader.messages()]


def _check_messages(messages, record):
    t_ns = to_ns(record.time_s)
    times = [t for _, t, _, _ in messages]
    assert times == sorted(times)
    by_topic = {}
    for topic, t, _, msg in messages:
        by_topic.setdefault(topic, []).append((t, msg))
    assert {k: len(v) for k, v in by_topic.items()} == {k: v[1] for k, v in EXPECTED.items()}

    states = by_topic["/blade_states"]
    np.testing.assert_array_equal([t for t, _ in states], t_ns)
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in states]
    np.testing.assert_array_equal(stamps, t_ns)
    assert {m.header.frame_id for _, m in states} == {FRAME_ID}
    assert all(list(m.name) == blade_names(N_BLADES) for _, m in states)
    for field, expected in (("position", record.angle), ("velocity", record.velocity),
                            ("effort", record.moment)):
        values = np.array([getattr(m, field) for _, m in states])
        assert values.dtype == np.float64
        np.testing.assert_array_equal(values, expected)

    track = record.track
    damping = by_topic["/modal_damping"]
    np.testing.assert_array_equal([t for t, _ in damping], to_ns(track.time_s))
    for i, (_, m) in enumerate(damping):
        # a comma inside a label rides as ';' (ros2_schemas.modal_layout)
        assert modal_labels([d.label for d in m.layout.dim]) == ["F+60", "B-38", "S;0"]
        assert [(d.size, d.stride) for d in m.layout.dim] == [(2, 6), (3, 3)]
        np.testing.assert_array_equal(m.data, np.r_[track.damping[i], track.frequency[i]])
    eig = by_topic["/modal_damping_eig"]
    assert [t for t, _ in eig] == [t_ns[0], t_ns[-1]]
    np.testing.assert_array_equal(eig[0][1].data, [-0.012, -0.003, 0.002, 1.01, 0.99, 1.0])

    diagnostics = by_topic["/diagnostics"]
    for t, m in diagnostics:
        assert m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == t
        assert m.header.frame_id == FRAME_ID
    assert [len(m.status) for _, m in diagnostics] == [1] + [2] * N_WINDOWS
    first_window = diagnostics[1][1].status[0]
    assert first_window.level == ERROR and "(identified)" in first_window.name
    values = {kv.key: kv.value for kv in first_window.values}
    assert values["least_damped_mode"] == "S,0" and float(values["least_damping"]) > 0


def test_bare_mcap_with_embedded_definitions(mcap_path, record):
    """Reader on the bare file (no metadata.yaml); AnyReader types from the file's schemas."""
    with Reader(mcap_path) as reader:
        _check_connections(reader.connections)
        assert reader.message_count == sum(v[1] for v in EXPECTED.values())
        t_ns = to_ns(record.time_s)
        assert (reader.start_time, reader.end_time) == (t_ns[0], t_ns[-1] + 1)

    with AnyReader([mcap_path]) as reader:      # no default_typestore: embedded defs only
        _check_connections(reader.connections)
        hashes = {topic: meta["topic_type_hash"]
                  for topic, meta in _channel_metadata(mcap_path).items()}
        for c in reader.connections:
            assert c.msgdef.data == {s.name: s for s in
                                     (JOINT_STATE, FLOAT64_MULTI_ARRAY,
                                      DIAGNOSTIC_ARRAY)}[c.msgtype].definition
            # RIHS01 of the embedded definitions == the channel's topic_type_hash
            assert reader.typestore.hash_rihs01(c.msgtype) == hashes[c.topic]
        messages = _read_all(reader)
        embedded = reader.typestore
    _check_messages(messages, record)

    jazzy = get_typestore(Stores.ROS2_JAZZY)   # rosbags' own Jazzy definitions
    for schema in (JOINT_STATE, FLOAT64_MULTI_ARRAY, DIAGNOSTIC_ARRAY):
        assert jazzy.hash_rihs01(schema.name) == schema.type_hash
    types = {topic: v[0] for topic, v in EXPECTED.items()}
    for topic, _, raw, msg in messages:
        # same padding and layout as rosbags' serialiser, with either set of definitions
        assert bytes(embedded.serialize_cdr(msg, types[topic])) == raw
        assert bytes(jazzy.serialize_cdr(jazzy.deserialize_cdr(raw, types[topic]),
                                         types[topic])) == raw
    jazzy_states = [jazzy.deserialize_cdr(raw, JOINT_STATE.name)
                    for topic, _, raw, _ in messages if topic == "/blade_states"]
    np.testing.assert_array_equal([m.effort for m in jazzy_states], record.moment)


def _bag_metadata(path) -> dict:
    """metadata.yaml (rosbag2 version 9) for ``path``, built from its MCAP summary alone,
    the way ``ros2 bag reindex`` derives it; QoS read with detune_sim's own parser."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    stats = summary.statistics
    topics = []
    for cid, channel in sorted(summary.channels.items()):
        qos = [{k: {"sec": v[0], "nsec": v[1]} if isinstance(v, tuple) else v
                for k, v in p.__dict__.items()}
               for p in parse_qos_yaml(channel.metadata["offered_qos_profiles"])]
        topics.append({"topic_metadata": {
            "name": channel.topic, "type": summary.schemas[channel.schema_id].name,
            "serialization_format": channel.message_encoding, "offered_qos_profiles": qos,
            "type_description_hash": channel.metadata["topic_type_hash"]},
            "message_count": stats.channel_message_counts[cid]})
    duration = {"nanoseconds": stats.message_end_time - stats.message_start_time}
    start = {"nanoseconds_since_epoch": stats.message_start_time}
    return {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap", "duration": duration, "starting_time": start,
        "message_count": stats.message_count, "topics_with_message_count": topics,
        "compression_format": "", "compression_mode": "", "relative_file_paths": [path.name],
        "files": [{"path": path.name, "starting_time": start, "duration": duration,
                   "message_count": stats.message_count}],
        "custom_data": {}, "ros_distro": "jazzy"}}


def test_bag_directory_checks_type_hashes(mcap_path, record):
    """As a rosbag2 bag directory: QoS from metadata.yaml must equal the channel's (rosbags
    matches connections on it) and AnyReader checks topic_type_hash against the schemas."""
    bag = mcap_path.parent
    metadata = json.dumps(_bag_metadata(mcap_path), indent=1)    # JSON is valid YAML
    (bag / "metadata.yaml").write_text(metadata)
    try:
        with AnyReader([bag]) as reader:
            assert reader.readers[0].ros_distro == "jazzy"
            _check_connections(reader.connections)
            assert {c.digest for c in reader.connections} == {
                s.type_hash for s in (JOINT_STATE, FLOAT64_MULTI_ARRAY, DIAGNOSTIC_ARRAY)}
            messages = _read_all(reader)
    finally:
        (bag / "metadata.yaml").unlink()
    _check_messages(messages, record)
