"""Telemetry: MCAP (ROS 2 profile) written, read back with mcap + mcap_ros2, Rerun .rrd read back
with rerun.chunk.RrdReader, replay of damaged files, overwrite refusal and SIGINT/SIGTERM."""
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer
from rerun.chunk import RrdReader

from detune_sim.record import DampingTrack, ModeEstimate, SimulationRecord
from detune_sim.telemetry import (TOPICS, DampingThresholds, TelemetryFileError,
                                  TelemetryFormatError, TelemetryRecoveryWarning,
                                  TelemetryWriter, assess_damping, iter_replay, mcap_to_rerun,
                                  replay_summary, write_mcap, write_rrd)
from detune_sim.telemetry.mcap_writer import blade_names
from detune_sim.telemetry.rerun_log import open_recording
from detune_sim.telemetry.ros2_schemas import (DIAGNOSTIC_ARRAY, FLOAT64_MULTI_ARRAY,
                                               JOINT_STATE, SEPARATOR, STRING, QosProfile,
                                               decode_joint_states, full_definition,
                                               modal_labels, parse_qos_yaml, qos_yaml)

ROOT = Path(__file__).resolve().parents[1]
SHARE = Path(sys.prefix) / "share"
N_BLADES = 12
LABELS = ["F+60", "B-38", "S,0"]      # a comma inside a label on purpose


def make_record(nt=3000, nb=N_BLADES, dt=1e-4) -> SimulationRecord:
    """Travelling-wave sine decays with a damping track, eigenvalues and a root locus."""
    t = np.arange(nt) * dt
    sigma = 2 * np.pi * np.arange(nb) / nb
    envelope = np.exp(-20.0 * t)[:, None]
    phase = 2 * np.pi * 200.0 * t[:, None] + sigma
    angle = 0.01 * envelope * np.sin(phase)
    track_t = np.linspace(t[nt // 4], t[-1], 6)
    damping = np.array([-0.010, -0.004, 0.001]) + np.linspace(0, 1e-3, 6)[:, None]
    return SimulationRecord(
        time_s=t, tau=t * 150.0, angle=angle, velocity=np.gradient(angle, t, axis=0),
        moment=2.5 * envelope * np.cos(phase), moment_unit="N m/m",
        params={"case": "synthetic", "mach": 1.3, "k": 0.5, "detuning": [0.0, 0.05]},
        modes_eig=[ModeEstimate(lb, d, f) for lb, d, f in
                   zip(LABELS, [-0.012, -0.003, 0.002], [1.01, 0.99, 1.0])],
        modes_identified=[ModeEstimate("F+60", -0.011, 1.0, 1e-3, 2e-3)],
        track=DampingTrack(track_t, LABELS, damping, np.ones((6, 3)) + [0.01, -0.01, 0.0]),
        root_locus={"ibpa_deg": [-60.0, 0.0, 60.0], "damping": [-0.01, -0.002, 0.002],
                    "frequency": [0.98, 1.0, 1.02]})


@pytest.fixture(scope="module")
def record():
    return make_record()


@pytest.fixture(scope="module")
def mcap_path(record, tmp_path_factory):
    return write_mcap(record, tmp_path_factory.mktemp("mcap") / "run.mcap")


def _decoded(path):
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header, summary = reader.get_header(), reader.get_summary()
        messages = [(c.topic, m, d) for _, c, m, d in reader.iter_decoded_messages(
            log_time_order=False)]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return header, summary, messages, metadata


def _load_share(name: str) -> str:
    pkg, msg = name.split("/")
    path = SHARE / pkg / "msg" / f"{msg}.msg"
    if not path.exists():
        pytest.skip(f"ROS 2 .msg files not installed ({path})")
    return path.read_text()


# ---------------------------------------------------------------- schemas and CDR

@pytest.mark.parametrize("schema", [JOINT_STATE, FLOAT64_MULTI_ARRAY, DIAGNOSTIC_ARRAY,
                                    STRING])
def test_schema_text_is_the_installed_jazzy_definition(schema):
    assert schema.definition == full_definition(schema.name, load=_load_share)
    hashes = json.loads((SHARE / f"{schema.name}.json").read_text())["type_hashes"]
    assert hashes[0]["type_name"] == schema.name and hashes[0]["hash_string"] == schema.type_hash


def test_schema_dependency_order_is_rosbag2s():
    text = DIAGNOSTIC_ARRAY.definition
    headers = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert headers == ["diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
                       "std_msgs/Header", "builtin_interfaces/Time"]
    assert text.count(SEPARATOR) == 4 and "\n\n" + SEPARATOR + "MSG: " in text
    assert not text.startswith("=")


def test_cdr_deserializes_with_rclpy(mcap_path, record):
    serialization = pytest.importorskip("rclpy.serialization")
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    types = {"/blade_states": JointState, "/modal_damping": Float64MultiArray,
             "/modal_damping_eig": Float64MultiArray, "/diagnostics": DiagnosticArray}
    with open(mcap_path, "rb") as f:
        raw = [(c.topic, m.data) for _, c, m in make_reader(f).iter_messages()]
    decoded = {}
    for topic, data in raw:
        msg = serialization.deserialize_message(data, types[topic])
        assert len(serialization.serialize_message(msg)) == len(data)   # same layout, padding
        decoded.setdefault(topic, []).append(msg)
    states = decoded["/blade_states"]
    assert list(states[0].name) == blade_names(N_BLADES) and states[0].header.frame_id == "rotor"
    np.testing.assert_array_equal([m.position for m in states], record.angle)
    np.testing.assert_array_equal([m.effort for m in states], record.moment)
    assert decoded["/diagnostics"][0].status[0].level == b"\x02"
    np.testing.assert_array_equal(decoded["/modal_damping"][0].data,
                                  np.r_[record.track.damping[0], record.track.frequency[0]])


def test_qos_yaml_is_rosbag2s_layout():
    yaml = pytest.importorskip("yaml")
    text = qos_yaml([QosProfile(), QosProfile(depth=1, durability="transient_local")])
    assert not text.endswith("\n")
    loaded = yaml.safe_load(text)
    assert list(loaded[0]) == ["history", "depth", "reliability", "durability", "deadline",
                               "lifespan", "liveliness", "liveliness_lease_duration",
                               "avoid_ros_namespace_conventions"]
    assert loaded[1]["durability"] == "transient_local" and loaded[1]["depth"] == 1
    assert loaded[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert parse_qos_yaml(text) == [QosProfile(), QosProfile(depth=1, durability="transient_local")]


def test_damping_levels():
    th = DampingThresholds(error_at=0.0, warn_margin=0.005)
    assert assess_damping("x", ["a", "b"], [-0.02, -0.01], [1, 1], th).level == 0
    warn = assess_damping("x", ["a", "b"], [-0.02, -0.001], [1, 1.1], th)
    assert warn.level == 1 and dict(warn.values)["least_damped_mode"] == "b"
    assert assess_damping("x", ["a"], [0.0], [1], th).level == 2
    assert assess_damping("x", ["a"], [np.nan], [1], th).level == 3


# ---------------------------------------------------------------- MCAP round trip

def test_mcap_roundtrip_every_field(mcap_path, record):
    header, summary, messages, metadata = _decoded(mcap_path)
    assert header.profile == "ros2"
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        topic = TOPICS[channel.topic]
        assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert schema.name == topic.schema.name
        assert schema.data.decode() == topic.schema.definition
        assert parse_qos_yaml(channel.metadata["offered_qos_profiles"]) == [topic.qos]
        assert channel.metadata["topic_type_hash"] == topic.schema.type_hash
    blades = next(c for c in summary.channels.values() if c.topic == "/blade_states")
    assert blades.metadata["effort_unit"] == "N m/m"

    log_times = [m.log_time for _, m, _ in messages]
    assert log_times == sorted(log_times)                     # file order is time order
    states = [(m, d) for topic, m, d in messages if topic == "/blade_states"]
    assert len(states) == record.time_s.size
    t_ns = np.rint(record.time_s * 1e9).astype(np.int64)
    for i, (m, d) in enumerate(states):
        assert m.log_time == m.publish_time == t_ns[i] and m.sequence == i
        assert d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec == t_ns[i]
        assert d.header.frame_id == "rotor" and list(d.name) == blade_names(N_BLADES)
    np.testing.assert_array_equal([d.position for _, d in states], record.angle)
    np.testing.assert_array_equal([d.velocity for _, d in states], record.velocity)
    np.testing.assert_array_equal([d.effort for _, d in states], record.moment)

    damping = [(m, d) for topic, m, d in messages if topic == "/modal_damping"]
    assert [m.log_time for m, _ in damping] == list(np.rint(record.track.time_s * 1e9))
    for (_, d), d_ref, f_ref in zip(damping, record.track.damping, record.track.frequency):
        assert modal_labels([dim.label for dim in d.layout.dim]) == ["F+60", "B-38", "S;0"]
        assert [dim.size for dim in d.layout.dim] == [2, 3]
        np.testing.assert_array_equal(d.data, np.r_[d_ref, f_ref])
    eig = [(m, d) for topic, m, d in messages if topic == "/modal_damping_eig"]
    assert [m.log_time for m, _ in eig] == [0, t_ns[-1]]
    np.testing.assert_array_equal(eig[0][1].data, [-0.012, -0.003, 0.002, 1.01, 0.99, 1.0])

    diagnostics = [d for topic, _, d in messages if topic == "/diagnostics"]
    assert len(diagnostics) == 1 + len(record.track.time_s)
    eigen = diagnostics[0].status[0]
    assert eigen.level == 2 and eigen.hardware_id == "detune_sim/rotor"
    assert dict((kv.key, kv.value) for kv in eigen.values)["least_damped_mode"] == "S,0"
    levels = [[s.level for s in d.status] for d in diagnostics[1:]]
    assert levels == [[2, 2]] * len(record.track.time_s)

    assert metadata["detune_sim"] == {"case": "synthetic", "mach": "1.3", "k": "0.5",
                                      "detuning": "[0.0, 0.05]"}
    results = metadata["detune_sim.results"]
    assert json.loads(results["root_locus"]) == record.root_locus
    assert json.loads(results["modes_eig"])[0]["damping_std"] is None        # NaN -> null
    assert results["moment_unit"] == "N m/m" and results["n_blades"] == "12"


def test_streaming_blocks_and_guards(tmp_path, record):
    path = tmp_path / "blocks.mcap"
    before = signal.getsignal(signal.SIGTERM)
    with TelemetryWriter(path, N_BLADES, moment_unit="C_M", params={"a": "b"}) as writer:
        assert signal.getsignal(signal.SIGTERM) != before
        for start in range(0, 3000, 7):
            sl = slice(start, start + 7)
            writer.write_states(record.time_s[sl], record.angle[sl], record.velocity[sl],
                                record.moment[sl])
        with pytest.raises(ValueError, match="must not decrease"):
            writer.write_states([0.0], record.angle[:1], record.velocity[:1], record.moment[:1])
        with pytest.raises(ValueError, match="shape"):
            writer.write_states([1.0], record.angle[:1, :3], record.velocity[:1],
                                record.moment[:1])
    with pytest.raises(RuntimeError, match="closed"):
        writer.write_diagnostics(1.0, [])
    _, summary, messages, _ = _decoded(path)
    assert summary.statistics.message_count == 3000 and summary.statistics.chunk_count >= 2
    np.testing.assert_array_equal([d.position for _, _, d in messages], record.angle)
    assert signal.getsignal(signal.SIGTERM) == before               # handlers restored


def test_record_without_track_and_bad_options(tmp_path):
    rec = make_record(nt=500)
    rec.track = None
    path = write_mcap(rec, tmp_path / "notrack.mcap", compression="lz4")
    _, _, messages, _ = _decoded(path)
    damping = [(m, d) for topic, m, d in messages if topic == "/modal_damping"]
    assert len(damping) == 1 and damping[0][0].log_time == round(rec.time_s[-1] * 1e9)
    np.testing.assert_array_equal(damping[0][1].data, [-0.011, 1.0])
    temporal, _ = _rrd_columns(write_rrd(rec, tmp_path / "notrack.rrd"))
    assert _scalars(temporal, "/damping/identified/F\\+60")[1].tolist() == [-0.011]
    with pytest.raises(ValueError, match="compression"):
        TelemetryWriter(tmp_path / "never.mcap", 3, moment_unit="", compression="gzip")
    assert not (tmp_path / "never.mcap").exists()
    with pytest.raises(ValueError, match="rrd_out"):
        open_recording()


def test_overwrite_refused(tmp_path, record):
    path = tmp_path / "exists.mcap"
    path.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_mcap(record, path)
    assert path.read_bytes() == b"keep me"
    write_mcap(record, path, overwrite=True)
    assert replay_summary(path).message_count > 3000
    rrd = tmp_path / "exists.rrd"
    rrd.write_bytes(b"keep me")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_rrd(record, rrd)
    assert rrd.read_bytes() == b"keep me"


SCRIPT = textwrap.dedent("""
    import signal, sys, time
    import numpy as np
    from detune_sim.telemetry import TelemetryWriter
    signal.signal(signal.SIGINT, signal.default_int_handler)   # even if started as a bg job
    with TelemetryWriter(sys.argv[1], 12, moment_unit="N m/m", params={"case": "signal"}) as w:
        k = 0
        while True:
            t = (k * 500 + np.arange(500)) * 1e-4
            a = np.sin(t)[:, None] * np.ones(12)
            w.write_states(t, a, a, a)
            k += 1
            if k == 3:
                print("ready", flush=True)
            time.sleep(0.002)
""")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_run_leaves_readable_file(tmp_path, signum):
    path = tmp_path / "signal.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    if signum == signal.SIGTERM:
        assert proc.returncode == 128 + signal.SIGTERM, err
    else:
        assert proc.returncode != 0 and "KeyboardInterrupt" in err
    summary = replay_summary(path, verify=True)
    assert summary.problem is None
    count = summary.topics["/blade_states"].message_count
    assert count >= 1500 and count % 500 == 0
    assert summary.params == {"case": "signal"}
    assert replay_summary(path).message_count == count       # the index agrees


# ---------------------------------------------------------------- replay

def test_replay_summary(mcap_path, record):
    summary = replay_summary(mcap_path)
    assert summary.problem is None and summary.layout_problems() == []
    assert summary.topics["/blade_states"].message_count == record.time_s.size
    assert summary.topics["/modal_damping_eig"].qos[0].durability == "transient_local"
    assert summary.start_s == 0.0 and summary.end_s == pytest.approx(record.time_s[-1])
    assert summary.params["case"] == "synthetic"
    assert "/blade_states" in str(summary)
    scanned = replay_summary(mcap_path, verify=True)
    assert scanned.message_count == summary.message_count and scanned.problem is None


def test_iter_replay_hook(mcap_path):
    messages = list(iter_replay(mcap_path))
    assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
    first = messages[0]
    assert first.topic == "/blade_states" and first.schema_name == "sensor_msgs/msg/JointState"
    assert first.qos == (QosProfile(),) and first.data[:4] == b"\x00\x01\x00\x00"
    only = list(iter_replay(mcap_path, topics=["/diagnostics"]))
    assert {m.topic for m in only} == {"/diagnostics"}


def test_truncated_file_recovers_and_says_so(tmp_path, mcap_path, record):
    data = mcap_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    summary = replay_summary(cut)
    assert "truncated" in summary.problem and "\n" not in summary.problem
    assert 0 < summary.topics["/blade_states"].message_count < record.time_s.size
    with pytest.warns(TelemetryRecoveryWarning, match="messages readable"):
        converted = mcap_to_rerun(cut, tmp_path / "cut.rrd")
    assert converted.problem
    with pytest.warns(TelemetryRecoveryWarning):
        assert len(list(iter_replay(cut))) == summary.message_count


def test_corrupted_chunk_is_skipped_and_reported(tmp_path, record):
    path = write_mcap(record, tmp_path / "small_chunks.mcap", chunk_size=64 * 1024)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(64)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    summary = replay_summary(bad, verify=True)
    assert "1 damaged chunk(s) skipped" in summary.problem and "\n" not in summary.problem
    readable = summary.topics["/blade_states"].message_count
    assert record.time_s.size // 2 < readable < record.time_s.size
    with pytest.warns(TelemetryRecoveryWarning, match="damaged chunk"):
        converted = mcap_to_rerun(bad, tmp_path / "bad.rrd")
    assert "damaged chunk" in converted.problem
    temporal, _ = _rrd_columns(tmp_path / "bad.rrd")
    assert _scalars(temporal, "/blades/angle/blade_00")[0].size == readable


@pytest.mark.parametrize("content, match", [(b"", "empty"), (b"PK\x03\x04 zip", "not an MCAP"),
                                            (None, "no such file")])
def test_unreadable_files_raise_one_line(tmp_path, content, match):
    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    for call in (replay_summary, lambda p: mcap_to_rerun(p, tmp_path / "x.rrd")):
        with pytest.raises(TelemetryFileError, match=match) as info:
            call(path)
        assert "\n" not in str(info.value)


def test_wrong_topics_and_types(tmp_path):
    path = tmp_path / "chatter.mcap"
    with open(path, "wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/String", "string data\n")
        writer.write_message("/chatter", schema, {"data": "hi"}, log_time=1)
        writer.write_message("/blade_states", schema, {"data": "no"}, log_time=2)
        writer.finish()
    summary = replay_summary(path)
    problems = summary.layout_problems()
    assert "no /diagnostics topic" in problems
    assert any(p.startswith("/blade_states is std_msgs/msg/String") for p in problems)
    with pytest.raises(TelemetryFormatError, match="expected sensor_msgs/msg/JointState"):
        mcap_to_rerun(path, tmp_path / "chatter.rrd")
    other = tmp_path / "other.mcap"
    with open(other, "wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/String", "string data\n")
        writer.write_message("/chatter", schema, {"data": "hi"}, log_time=1)
        writer.finish()
    with pytest.raises(TelemetryFormatError, match=r"no /blade_states topic; found: /chatter"):
        mcap_to_rerun(other, tmp_path / "other.rrd")


def test_decode_falls_back_for_foreign_padding(record):
    serialization = pytest.importorskip("rclpy.serialization")
    from sensor_msgs.msg import JointState
    from mcap.records import Schema
    schema = Schema(id=1, name=JOINT_STATE.name, encoding="ros2msg",
                    data=JOINT_STATE.definition.encode())
    decode = DecoderFactory().decoder_for("cdr", schema)
    datas = []
    for i in range(3):
        msg = JointState(name=["a", "bb"], position=[i, 1.0], velocity=[2.0, 3.0],
                         effort=[4.0, 5.0 + i])
        msg.header.stamp.sec, msg.header.frame_id = i, "f" * (i + 1)
        datas.append(serialization.serialize_message(msg))
    t_ns, names, pos, vel, eff = decode_joint_states(datas, decode)
    assert names == ["a", "bb"] and list(t_ns) == [0, 10**9, 2 * 10**9]
    np.testing.assert_array_equal(pos[:, 0], [0, 1, 2])
    np.testing.assert_array_equal(eff[:, 1], [5, 6, 7])


# ---------------------------------------------------------------- Rerun

def _rrd_columns(path):
    """entity -> (sim_time ns, values) concatenated over chunks, plus static components."""
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    temporal, static = {}, {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        if chunk.is_static:
            static.setdefault(chunk.entity_path, {}).update(
                {n: batch.column(n) for n in batch.schema.names[1:]})
            continue
        t = batch.column("sim_time").cast(pa.int64()).to_numpy()
        data = {n: batch.column(n) for n in batch.schema.names if ":" in n}
        temporal.setdefault(chunk.entity_path, []).append((t, data))
    return temporal, static


def _scalars(temporal, entity):
    parts = sorted(temporal[entity], key=lambda p: p[0][0])
    t = np.concatenate([p[0] for p in parts])
    v = np.concatenate([p[1]["Scalars:scalars"].flatten().to_numpy() for p in parts])
    return t, v


def _check_rrd(path, record):
    temporal, static = _rrd_columns(path)
    t_ns = np.rint(record.time_s * 1e9).astype(np.int64)
    for j in (0, 5, 11):
        t, v = _scalars(temporal, f"/blades/angle/blade_{j:02d}")
        np.testing.assert_array_equal(t, t_ns)
        np.testing.assert_array_equal(v, record.angle[:, j])
        np.testing.assert_array_equal(_scalars(temporal, f"/blades/moment/blade_{j:02d}")[1],
                                      record.moment[:, j])
    t, v = _scalars(temporal, "/damping/identified/B-38")
    np.testing.assert_array_equal(t, np.rint(record.track.time_s * 1e9))
    np.testing.assert_array_equal(v, record.track.damping[:, 1])
    assert _scalars(temporal, "/damping/eig/F\\+60")[1].tolist() == [-0.012, -0.012]
    assert _scalars(temporal, "/damping/limits/unstable")[1].tolist() == [0.0, 0.0]
    design = static["/root_locus/plane/design"]["Points2D:positions"].flatten().to_pylist()
    np.testing.assert_allclose(design, np.column_stack([record.root_locus["damping"],
                                                        record.root_locus["frequency"]]),
                               rtol=1e-6)
    scale = static["/root_locus/plane"]["Transform3D:scale"].flatten().to_pylist()[0]
    assert scale[0] > 0 and scale[1:] == [-1.0, 1.0]      # d stretched, y flipped
    identified = temporal["/root_locus/plane/identified"]
    assert sum(len(p[0]) for p in identified) == len(record.track.time_s)
    frames = temporal["/rotor/blades"]
    n_frames = sum(len(p[0]) for p in frames)
    assert 10 < n_frames < record.time_s.size
    strips = frames[0][1]["LineStrips2D:strips"][0].as_py()
    assert len(strips) == N_BLADES and all(len(s) == 2 for s in strips)
    assert "synthetic" in static["/run/params"]["TextDocument:text"].flatten()[0].as_py()


def test_rrd_readback(tmp_path, record):
    path = write_rrd(record, tmp_path / "run.rrd")
    _check_rrd(path, record)


def test_mcap_to_rerun_matches_record(tmp_path, mcap_path, record):
    summary = mcap_to_rerun(mcap_path, tmp_path / "replayed.rrd")
    assert summary.problem is None
    _check_rrd(tmp_path / "replayed.rrd", record)


def test_core_does_not_import_rclpy():
    code = ("import sys, detune_sim.telemetry.mcap_writer, detune_sim.telemetry.replay, "
            "detune_sim.telemetry.rerun_log; "
            "print(any(m.split('.')[0] == 'rclpy' for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True)
    assert out.stdout.strip() == "False"


class _McapReferenceWriter:
    """mcap's own Writer behind the interface of mcap_writer._ChunkedWriter: a block of
    records goes in message by message through Writer.add_message."""

    def __init__(self, stream, chunk_size, compression, level=3):
        from mcap.writer import Writer
        assert level == self.level, "the reference writer compresses at zstandard's level"
        self._w = Writer(stream, chunk_size=chunk_size, compression=compression)

    def __getattr__(self, name):
        return getattr(self._w, name)

    def add_fixed_messages(self, channel_id, records, reused=False):
        for r in records:
            self._w.add_message(channel_id, int(r["log_time"]), r["data"].tobytes(),
                                int(r["publish_time"]), int(r["sequence"]))


@pytest.mark.parametrize("compression,chunk_size,block,level", [
    ("zstd", 1 << 20, 10_000, 3), ("lz4", 64 * 1024, 7, 3), ("none", 5000, 333, 3),
    ("zstd", 100, 50, 3), ("none", 1 << 20, 1000, 3),
    ("zstd", 4 << 20, 10_000, 1), ("zstd", 64 * 1024, 333, 1)])    # the streaming run's level
def test_numpy_chunks_are_mcaps_bytes(tmp_path, record, monkeypatch, compression, chunk_size,
                                      block, level):
    """The numpy-built chunks (message records, indexes, chunk boundaries, summary) are byte for
    byte what mcap's Writer writes for the same messages, at any chunk size, mixed topics
    included, and with chunks that span blocks (the record buffer is reused per block).  At
    a zstd level other than mcap's (3), mcap's Writer runs with zstandard.compress at that
    level: the same compression settings on both sides."""
    import zstandard

    from detune_sim.telemetry import mcap_writer
    ours = write_mcap(record, tmp_path / "ours.mcap", compression=compression,
                      compression_level=level, chunk_size=chunk_size, block=block)
    if level != 3:     # the level is really in effect: level 3 gives other bytes
        default = write_mcap(record, tmp_path / "level3.mcap", compression=compression,
                             chunk_size=chunk_size, block=block)
        assert default.read_bytes() != ours.read_bytes()
    monkeypatch.setattr(mcap_writer, "_ChunkedWriter", _McapReferenceWriter)
    monkeypatch.setattr(_McapReferenceWriter, "level", level, raising=False)
    if level != 3:
        compress = zstandard.compress
        monkeypatch.setattr(zstandard, "compress", lambda data, level=level: compress(data, level))
    theirs = write_mcap(record, tmp_path / "mcap.mcap", compression=compression,
                        compression_level=level, chunk_size=chunk_size, block=block)
    assert ours.read_bytes() == theirs.read_bytes()


def test_numpy_chunks_take_any_array_layout(tmp_path, record):
    """Fortran-ordered, strided and float32 blocks are encoded like C-ordered float64 ones."""
    path = tmp_path / "layouts.mcap"
    n = 400
    angle = np.asfortranarray(record.angle[:n])
    velocity = record.velocity[:n].astype(np.float32)
    moment = np.repeat(record.moment[:n], 2, axis=1)[:, ::2]
    with TelemetryWriter(path, N_BLADES, moment_unit="C_M", handle_signals=False) as writer:
        writer.write_states(record.time_s[:n], angle, velocity, moment)
    _, summary, messages, _ = _decoded(path)
    assert summary.statistics.message_count == n
    np.testing.assert_array_equal([d.position for _, _, d in messages], record.angle[:n])
    np.testing.assert_array_equal([d.velocity for _, _, d in messages],
                                  velocity.astype(float))
    np.testing.assert_array_equal([d.effort for _, _, d in messages], record.moment[:n])
    assert [m.sequence for _, m, _ in messages] == list(range(n))
