"""The live Foxglove view as a user watches it: `detune-sim run --foxglove` in a subprocess and a
real WebSocket client speaking the Foxglove protocol (tests/foxglove_client.py, `websockets`),
against the MCAP the same run wrote; bad addresses; the shipped Foxglove layout."""
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

pytest.importorskip("foxglove")
pytest.importorskip("websockets")

from foxglove_client import collect, free_port, watch_run  # noqa: E402

from detune_sim.telemetry.foxglove_live import exposure_line, parse_address  # noqa: E402
from detune_sim.telemetry.ros2_schemas import decode_joint_states  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COARSE = ["--cells", "20", "--periods", "20"]
TOPICS = ["/blade_states", "/modal_damping", "/modal_damping_eig", "/diagnostics",
          "/rotor_config"]


def _cli(argv, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "detune_sim.cli", "run"] + COARSE + argv,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=env, **kw)


def _mcap_messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        channels = {c.topic: (c, reader.get_summary().schemas[c.schema_id])
                    for c in reader.get_summary().channels.values()}
        by_topic = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append((message.log_time, message.data))
    return channels, by_topic


def test_400_tau_run_watched_live_every_message_same_bytes(tmp_path):
    """A 400-tau run watched from its first to its last message: the client counts every
    message on every topic, each payload and log time equal to the MCAP's (8001 blade states),
    the advertised schemas are the MCAP's, and a JointState decodes to the run's angles."""
    port = free_port()
    prefix = tmp_path / "live"
    proc = _cli(["--case", "5", "--duration", "400", "--out", str(prefix), "--foxglove",
                 str(port), "--foxglove-wait", "300", "--json"])
    # the run's last message is the model's eigenvalues at its end (the second one)
    info, channels, live, out, err = watch_run(proc, port, TOPICS,
                                               lambda m: len(m["/modal_damping_eig"]) >= 2)
    assert proc.returncode == 0, err
    assert f"foxglove: ws://127.0.0.1:{port}" in err and "listening on" not in err
    assert info["name"] == "detune_sim"
    mcap_channels, recorded = _mcap_messages(prefix.with_suffix(".mcap"))
    assert sorted(recorded) == sorted(TOPICS)                  # /rotor_config is in the MCAP
    for topic in TOPICS:
        assert live[topic] == recorded[topic], topic           # every message, same bytes
    assert len(live["/blade_states"]) == 8001
    advertised = {c["topic"]: c for c in channels.values()}
    for topic, (channel, schema) in mcap_channels.items():
        a = advertised[topic]
        assert (a["encoding"], a["schemaName"], a["schemaEncoding"]) == (
            "cdr", schema.name, "ros2msg")
        assert a["schema"] == schema.data.decode() and a["metadata"] == dict(channel.metadata)
    report = json.loads(out)["foxglove"]
    assert report["total"] == sum(len(v) for v in live.values()) and report["lost_warnings"] == 0

    from mcap_ros2.decoder import DecoderFactory
    decode = DecoderFactory().decoder_for("cdr", _schema(mcap_channels["/blade_states"][1]))
    t_ns, names, angle, _, _ = decode_joint_states([d for _, d in live["/blade_states"]], decode)
    assert names[0] == "blade_00" and len(names) == 12
    assert t_ns[-1] == 400_000_000_000 and abs(angle[0, 0] - 0.01) < 1e-12   # pluck, 0.01 rad
    config = json.loads(_string(live["/rotor_config"][0][1]))
    assert config["source"] == "detune-sim run" and config["params"]["case"] == 5


def _schema(schema):
    from mcap.records import Schema
    return Schema(id=schema.id, name=schema.name, encoding=schema.encoding, data=schema.data)


def _string(cdr: bytes) -> str:
    n = int.from_bytes(cdr[4:8], "little")
    return cdr[8:8 + n - 1].decode()


def _bad(argv, **kw):
    proc = _cli(["--case", "1", "--duration", "10"] + argv, **kw)
    out, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_port_in_use_refused_before_work(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        code, err = _bad(["--out", str(tmp_path / "x"), "--foxglove", str(port)])
    assert code == 2 and err.count("\n") == 1, err
    assert f"--foxglove: 127.0.0.1:{port} is in use" in err
    assert not list(tmp_path.iterdir())                     # nothing written


def test_privileged_port_refused_for_a_non_root_user(tmp_path):
    """`detune-sim run --foxglove 80` as nobody (tests/as_nobody.py): one line, exit 2, nothing
    written."""
    from as_nobody import main_as_nobody, open_folder
    with open_folder() as out:
        code, err = main_as_nobody(["run", "--case", "1", "--out", out / "x", "--foxglove", "80"],
                                   tmp_path / "stderr")
        assert code == 2 and err.count("\n") == 1, err
        assert "--foxglove: port 80 is privileged (below 1024) and this process is not root" in err
        assert list(out.iterdir()) == []                                # nothing written


@pytest.mark.parametrize("value, words", [("eighty", "expected [HOST:]PORT"),
                                          ("70000", "port must be 0-65535"),
                                          ("no-such-host.invalid:8765", "unknown host")])
def test_bad_address_one_line(tmp_path, value, words):
    code, err = _bad(["--out", str(tmp_path / "x"), "--foxglove", value])
    assert code == 2 and err.count("\n") == 1 and words in err, err


def test_non_local_bind_says_who_can_see(tmp_path):
    """0.0.0.0 is announced before any work (here the output prefix then stops the run)."""
    (tmp_path / "x.mcap").write_bytes(b"")                 # an existing output: exit 2
    code, err = _bad(["--out", str(tmp_path / "x"), "--foxglove", "0.0.0.0:0"])
    assert code == 2 and "already exist" in err, err
    lines = err.splitlines()
    assert lines[0].startswith("foxglove: listening on 0.0.0.0:0, not only this machine: "
                               "anyone who can reach that port sees the run's data"), err
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    assert exposure_line("127.0.0.1", 8765) is None and exposure_line("localhost", 1) is None


def test_latched_topics_reach_a_late_client():
    """/rotor_config and /modal_damping_eig, logged before a client came, are sent again when it
    subscribes (the protocol has no latching); a volatile topic is not."""
    from detune_sim.telemetry.foxglove_live import LiveView
    from detune_sim.telemetry.mcap_writer import CONFIG_TOPIC, TOPICS, channel_metadata
    from detune_sim.telemetry.ros2_schemas import encode_string

    topics = [CONFIG_TOPIC, TOPICS["/diagnostics"]]
    live = LiveView("127.0.0.1", 0, latched=["/rotor_config"]).start(
        [(t.name, t.schema, channel_metadata(t, "C_M")) for t in topics])
    try:
        live.log("/rotor_config", encode_string('{"a": 1}'), 5)
        live.log("/diagnostics", b"\0\1\0\0", 6)
        _, _, got = collect(live.url, ["/rotor_config", "/diagnostics"],
                            lambda m: m["/rotor_config"], connect_timeout=10, timeout=30)
        assert got["/rotor_config"] == [(5, encode_string('{"a": 1}'))]
        assert got["/diagnostics"] == [] and live.resent == {"/rotor_config": 1}
        assert live.counts == {"/rotor_config": 1, "/diagnostics": 1}
    finally:
        live.stop()


# ---------------------------------------------------------------- the shipped layout

LAYOUT = ROOT / "docs" / "foxglove" / "detune_sim.json"
# the top-level keys of the layouts Foxglove's "Export layout" writes (the exports in
# foxglove-sdk's python/foxglove-sdk-examples/*/foxglove/*_layout.json), which "Import from
# file" reads
EXPORT_KEYS = {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}
SPLIT_KEYS = {"first", "second", "direction", "splitPercentage"}
TITLE = "foxglovePanelTitle"           # a panel's own title, in every panel's config


def _config_classes():
    """Exported panel type -> its config class in foxglove.layouts (Foxglove's own layout schema,
    generated and shipped with the SDK we pin), and the classes of nested lists."""
    import foxglove.layouts as fl
    return {"Plot": (fl.PlotConfig, {"paths": fl.PlotSeries}),
            "DiagnosticSummary": (fl.DiagnosticsSummaryConfig, {}),
            "DiagnosticStatusPanel": (fl.DiagnosticsDetailConfig, {}),
            "RawMessages": (fl.RawMessagesConfig, {})}


def _snake(name):
    return "".join(f"_{c.lower()}" if c.isupper() else c for c in name)


def _typed(cls, values: dict, nested: dict):
    """An instance of the schema class from camelCase values: unknown keys and values outside a
    Literal fail; its own serialisation must give the values back."""
    import dataclasses
    import typing
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in values.items():
        name = _snake(key)
        assert name in known, f"{cls.__name__} has no {key}"
        choices = [a for arg in typing.get_args(hints[name]) if typing.get_origin(arg) is
                   typing.Literal for a in typing.get_args(arg)]
        if typing.get_origin(hints[name]) is typing.Literal:
            choices = list(typing.get_args(hints[name]))
        if choices and isinstance(value, str):
            assert value in choices, f"{cls.__name__}.{key} = {value!r} not in {choices}"
        kwargs[name] = ([_typed(nested[key], v, {}) for v in value] if key in nested
                        else value)
    obj = cls(**kwargs)
    assert json.loads(obj.to_json()) == values, cls.__name__
    return obj


def _leaves(node):
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and set(node) <= SPLIT_KEYS and {"first", "second"} <= set(node)
    assert node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return _leaves(node["first"]) + _leaves(node["second"])


def test_layout_is_a_foxglove_export_of_our_topics():
    """docs/foxglove/detune_sim.json: the exported-layout format (its keys, a split tree whose
    leaves are exactly the panels of configById, ids 'Type!name'), each panel's config valid in
    Foxglove's layout schema (foxglove.layouts of the pinned SDK: keys, Literal values, a round
    trip), every message path on a topic we publish and a field of its schema; and it is what
    detune_sim.telemetry.foxglove_layout generates."""
    from detune_sim.telemetry.foxglove_layout import layout_json
    from detune_sim.telemetry.mcap_writer import CONFIG_TOPIC, TOPICS

    text = LAYOUT.read_text()
    assert text == layout_json(12)
    data = json.loads(text)
    assert set(data) == EXPORT_KEYS
    leaves = _leaves(data["layout"])
    assert sorted(leaves) == sorted(data["configById"]) and len(set(leaves)) == len(leaves)
    classes = _config_classes()
    schemas = {t.name: t.schema.definition for t in (*TOPICS.values(), CONFIG_TOPIC)}
    paths = []
    for panel_id, config in data["configById"].items():
        kind, _, name = panel_id.partition("!")
        assert kind in classes and name, panel_id
        assert isinstance(config.pop(TITLE), str)
        cls, nested = classes[kind]
        _typed(cls, config, nested)
        paths += [p["value"] for p in config.get("paths", [])]
        paths += [config[k] for k in ("topicToRender", "topicPath") if k in config]
    assert len(paths) == 12 + 25 + 3
    for path in paths:
        topic, _, fields = path.partition(".")
        assert topic in schemas, path
        for field in fields.split("."):
            assert f" {field.split('[')[0]}" in schemas[topic], path     # a field of the type
    series = data["configById"]["Plot!modaldamping"]["paths"]
    zero = [s for s in series if s["value"].endswith("layout.data_offset")]
    assert len(zero) == 1 and zero[0]["label"].startswith("d = 0")


def test_ctrl_c_while_waiting_for_a_client_keeps_valid_files(tmp_path):
    """SIGINT while the server waits for its first client: the run stops at once (exit 130)
    and the MCAP is valid, interrupted at t = 0."""
    import signal
    import time
    port = free_port()
    prefix = tmp_path / "waiting"
    proc = _cli(["--case", "1", "--duration", "400", "--out", str(prefix), "--foxglove",
                 str(port), "--foxglove-wait", "300"])
    try:
        line = ""
        deadline = time.monotonic() + 120
        while "foxglove: ws://" not in line and time.monotonic() < deadline:
            line = proc.stderr.readline()
        assert f"ws://127.0.0.1:{port}" in line, line
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    _, recorded = _mcap_messages(prefix.with_suffix(".mcap"))
    assert len(recorded["/blade_states"]) == 1 and len(recorded["/rotor_config"]) == 1
