"""Tip timing through the commands a rig engineer runs: a rotor file's [tip_timing] table
(`rotor check`, round trip, one-line errors), `detune-sim run --tip-timing` (the /tip_timing
topics of its MCAP read back by mcap's reader, the identification in its JSON, the acceptance
on paper case 5), `detune-sim btt analyse` of that log, bad input refused before any work, and
the live Foxglove view (a real WebSocket client)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from detune_sim.rotor import ROTORS_DIR, Rotor
from detune_sim.telemetry.mcap_writer import TIP_TIMING_TOPICS, TOPICS
from detune_sim.telemetry.replay import read_tip_timing

ROOT = Path(__file__).resolve().parents[1]
RIG = """
[tip_timing]
probes_deg = [10, 50, 120, 200]  # replaced by --tip-timing in the run below
noise_um = 5.0                   # probe noise
noise_us = 0.01                  # arrival jitter: 3.3 um at 329 m/s tip speed
seed = 3
"""
REVOLUTIONS = 120                # d within 10 % from about here (bench/bench_tiptiming.py)
DURATION = 5520                  # tau: 120 revolutions of 45.87 tau (per_rev 7.3, k = 1)


def rig_file(tmp_path, extra=RIG, name="rig.toml") -> Path:
    """Paper case 5 with a tip-timing rig (no [scales]: a rig's 5 cm chord, 400 m/s)."""
    path = tmp_path / name
    path.write_text((ROTORS_DIR / "case5.toml").read_text() + extra)
    return path


def cli(*argv, timeout=600):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "detune_sim.cli", *map(str, argv)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def rig_run(tmp_path_factory):
    """case 5 plucked with 0.1 mrad, 4 probes at 0, 37, 95, 162 deg, 5 um + 10 ns."""
    tmp = tmp_path_factory.mktemp("rig")
    prefix = tmp / "rig"
    done = cli("run", rig_file(tmp), "--tip-timing", "0,37,95,162", "--duration", DURATION,
               "--amplitude", "1e-4", "--out", prefix, "--json")
    assert done.returncode == 0, done.stderr
    return prefix, json.loads(done.stdout)


# ---------------------------------------------------------------- the rotor file

def test_rotor_file_tip_timing_round_trip_and_check(tmp_path):
    path = rig_file(tmp_path)
    rotor = Rotor.from_toml(path)
    assert rotor.tip_timing.probes_deg == (10.0, 50.0, 120.0, 200.0)
    assert rotor.tip_timing.noise_um == 5.0 and rotor.tip_timing.per_rev == 7.3
    assert Rotor.from_text(rotor.to_toml(), str(path)) == rotor
    assert rotor.paper_case() == 5                      # the same machine
    done = cli("rotor", "check", path)
    assert done.returncode == 0, done.stderr
    line = next(x for x in done.stdout.splitlines() if "tip timing:" in x)
    assert "4 probe(s) at 10, 50, 120, 200 deg" in line and "174.4 rev/s" in line
    assert "5.733 ms = 45.87 tau" in line and "no [scales]: a rig's chord 0.05 m" in line
    info = json.loads(cli("rotor", "check", path, "--json").stdout)
    assert info["tip_timing"]["omega_0_rad_s"] == pytest.approx(8000.0)
    assert 0 < info["tip_timing"]["layout_margin"] < 1


@pytest.mark.parametrize("table, where, message", [
    ("probes_deg = [0, 90]\nstation = 1.3\n", 2, "[tip_timing] station: must be in [0, 1], got 1.3"),
    ("probes_deg = [0, 90]\nnoise = 5\n", 2, "[tip_timing] noise: unknown key (did you mean"),
    ("probes_deg = [0, 400]\n", 1, "[tip_timing] probes_deg: must be angles in [0, 360)"),
    ("probes_deg = [0, 90]\nper_rev = 7\nrev_per_s = 100\n", 3,
     "[tip_timing] rev_per_s: give per_rev (omega_0 per revolution) or rev_per_s, not both"),
    ("noise_um = 5\n", None, "missing [tip_timing] probes_deg"),
    ("probes_deg = [0, 90, 180, 270]\n", None, "[tip_timing] probes_deg: tip timing: probes at "
     "0, 90, 180, 270 deg cannot resolve the nodal diameter"),
])
def test_bad_tip_timing_tables_one_line(tmp_path, table, where, message):
    path = rig_file(tmp_path, "\n[tip_timing]\n" + table)
    first = len((ROTORS_DIR / "case5.toml").read_text().splitlines()) + 2
    done = cli("rotor", "check", path)
    err = done.stderr.strip()
    assert done.returncode == 2 and "\n" not in err and message in err, err
    if where is not None:
        assert f"{path}:{first + where}: " in err


# ---------------------------------------------------------------- run --tip-timing

def test_run_identifies_the_least_stable_mode_from_4_probes(rig_run):
    """Acceptance: from the tip-timing data alone (4 probes, 5 um + 10 ns), the least-stable
    mode's interblade phase is the model's (a pair phase beta = 2 sigma on case 5) and its d
    within max(10 %, 2e-4) of the model's eigenvalue."""
    _, out = rig_run
    tt = out["tip_timing"]
    assert tt["revolutions"] == tt["revolutions_written"] == REVOLUTIONS
    assert tt["rig"]["revolution_s"] == pytest.approx(7.3 * 2 * np.pi / 8000, rel=1e-12)
    eig = max(out["modes"], key=lambda m: m["damping_eig"])
    assert eig["label"] == "beta=-60/2"
    least = tt["verdict"]["least_stable"]
    assert tt["model_mode"]["least_stable_right"] and tt["model_mode"]["label"] == eig["label"]
    assert (2 * least["ibpa_deg"] - (-60)) % 360 == pytest.approx(0, abs=1e-9)
    assert abs(least["damping"] - eig["damping_eig"]) <= max(0.1 * abs(eig["damping_eig"]), 2e-4)
    assert least["frequency"] == pytest.approx(eig["frequency_eig"], abs=1e-3)
    assert tt["verdict"]["stable"] is False
    assert 4 < tt["noise_um"] < 8                        # 5 um and 3.3 um of jitter
    assert out["rotor"]["paper_case"] == 5 and out["verdict"]["stable"] is False


def test_run_mcap_has_the_tip_timing_topics_per_revolution(rig_run):
    """Read back by mcap's own reader: one message per revolution on each topic, stamped at
    the revolution's end, labelled dims and units; the other topics' channel ids unchanged."""
    prefix, _ = rig_run
    with open(prefix.with_suffix(".mcap"), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert [channels[t].id for t in TOPICS] == [1, 2, 3, 4]
        assert channels["/tip_timing/deflection"].metadata["unit"] == "um"
        assert channels["/tip_timing/toa"].metadata["unit"] == "s"
        counts = summary.statistics.channel_message_counts
        assert all(counts[channels[t].id] == REVOLUTIONS for t in TIP_TIMING_TOPICS)
        opr = [(m.log_time, list(d.data)) for _, _, m, d in
               reader.iter_decoded_messages(topics=["/tip_timing/once_per_rev"])]
        _, _, message, toa = next(reader.iter_decoded_messages(topics=["/tip_timing/toa"]))
    assert [int(round(o[1][2])) for o in opr] == list(range(REVOLUTIONS))
    assert all(t == round(o[1] * 1e9) for t, o in opr)             # stamped at the end
    assert all(a[1][1] == b[1][0] for a, b in zip(opr, opr[1:]))   # consecutive
    assert [d.label for d in toa.layout.dim] == [
        "probe_deg:0,37,95,162", "blade:" + ",".join(f"blade_{i:02d}" for i in range(12))]
    times = np.asarray(toa.data).reshape(4, 12)
    assert opr[0][1][0] <= np.median(times) <= opr[0][1][1]
    data = read_tip_timing(prefix.with_suffix(".mcap"))
    assert data.revolutions == REVOLUTIONS and np.array_equal(data.toa_s[0], times)


def test_btt_analyse_of_the_run_log_says_what_the_run_said(rig_run):
    prefix, out = rig_run
    done = cli("btt", "analyse", prefix.with_suffix(".mcap"), "--json")
    assert done.returncode == 0, done.stderr
    said = json.loads(done.stdout)
    assert said["modes"] == out["tip_timing"]["modes"]
    assert said["verdict"] == out["tip_timing"]["verdict"]


@pytest.mark.parametrize("argv, message", [
    (["--case", "5", "--tip-timing"], "--tip-timing: --case 5 has no [tip_timing] probes_deg"),
    (["--case", "5", "--tip-timing", "0,90,180,270"],
     "tip timing: probes at 0, 90, 180, 270 deg cannot resolve the nodal diameter"),
    (["--case", "5", "--tip-timing", "0,37,95,162", "--duration", "300"],
     "--duration 300 tau holds 6 revolution(s) of tip timing"),
    (["--case", "5", "--tip-timing", "0,37,x"], "--tip-timing: probe angles are comma-separated"),
])
def test_bad_tip_timing_runs_refused_before_work(tmp_path, argv, message):
    done = cli("run", *argv, "--out", tmp_path / "bad", timeout=120)
    err = done.stderr.strip()
    assert done.returncode == 2 and "\n" not in err and message in err, err
    assert not list(tmp_path.iterdir())                                # nothing written


# ---------------------------------------------------------------- the live view

def test_live_foxglove_view_carries_the_tip_timing_topics(tmp_path):
    """A short coarse run watched by a WebSocket client: every /tip_timing message, same bytes
    and log times as the MCAP's."""
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    from foxglove_client import free_port, watch_run
    port = free_port()
    prefix = tmp_path / "live"
    topics = list(TIP_TIMING_TOPICS) + ["/modal_damping_eig", "/blade_states"]  # the run
    # starts when a client subscribes to /blade_states
    proc = subprocess.Popen(
        [sys.executable, "-m", "detune_sim.cli", "run", "--case", "5", "--cells", "20",
         "--periods", "20", "--duration", "500", "--tip-timing", "0,37,95,162", "--out",
         str(prefix), "--foxglove", str(port), "--foxglove-wait", "300"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"))
    _, channels, live, _, err = watch_run(proc, port, topics,
                                          lambda m: len(m["/modal_damping_eig"]) >= 2)
    assert proc.returncode == 0, err
    with open(prefix.with_suffix(".mcap"), "rb") as f:
        reader = make_reader(f)
        recorded = {}
        for _, channel, message in reader.iter_messages(topics=list(TIP_TIMING_TOPICS),
                                                        log_time_order=False):
            recorded.setdefault(channel.topic, []).append((message.log_time, message.data))
        metadata = {c.topic: dict(c.metadata) for c in reader.get_summary().channels.values()}
    for topic in TIP_TIMING_TOPICS:
        assert len(live[topic]) == 10 and live[topic] == recorded[topic], topic
    advertised = {c["topic"]: c for c in channels.values()}
    assert advertised["/tip_timing/deflection"]["metadata"] == metadata["/tip_timing/deflection"]
