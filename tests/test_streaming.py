"""Streaming `detune-sim run` as users run it: a subprocess, real files read back by their own
readers (mcap, Rerun's RrdReader, numpy), SIGINT / SIGTERM during the simulation and the set-up."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from detune_sim.run import load_parts

ROOT = Path(__file__).resolve().parents[1]
COARSE = ["--cells", "20", "--periods", "20"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A table cache of its own, filled once by a short run (the tables at 20 cells)."""
    d = tmp_path_factory.mktemp("cache")
    out = tmp_path_factory.mktemp("warm") / "warm"
    for case in ("1", "5"):
        p = _run(["--case", case, "--duration", "100", "--out", f"{out}{case}"], d)
        assert p.returncode == 0, p.stderr
    return d


def _env(cache):
    return dict(os.environ, DETUNE_SIM_CACHE=str(cache), PYTHONUNBUFFERED="1")


def _run(argv, cache, **kw):
    return subprocess.run([sys.executable, "-m", "detune_sim.cli", "run"] + COARSE + argv,
                          capture_output=True, text=True, cwd=ROOT, env=_env(cache), **kw)


def _start(argv, cache):
    return subprocess.Popen([sys.executable, "-m", "detune_sim.cli", "run"] + COARSE + argv,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=_env(cache))


def _mcap(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        times = [m.log_time for _, c, m in reader.iter_messages(topics=["/blade_states"])]
    return summary, meta, np.array(times)


def _rrd_angle_times(path):
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    t = []
    for chunk in reader.stream():
        if chunk.entity_path == "/blades/angle/blade_00" and not chunk.is_static:
            t.append(chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_numpy())
    return np.sort(np.concatenate(t))


def _check_files(prefix, interrupted):
    """Every file read back by its own reader; spans agree with the metadata."""
    parts = load_parts(f"{prefix}.parts")
    meta = parts["meta"]
    span = meta["span_tau"]
    assert meta["interrupted"] is interrupted
    assert meta["status"] == ("interrupted" if interrupted else "complete")
    assert parts["tau"][0] == 0.0 and parts["tau"][-1] == pytest.approx(span[1])
    assert parts["angle"].shape == (parts["tau"].size, 12)
    assert np.all(np.diff(parts["tau"]) > 0)
    summary, md, t_ns = _mcap(f"{prefix}.mcap")
    results = md["detune_sim.results"]
    assert json.loads(results["interrupted"]) is interrupted
    assert json.loads(results["span_tau"]) == pytest.approx(span)
    assert t_ns.size == parts["tau"].size
    assert t_ns[-1] == round(span[1] * 1e9)
    assert summary.statistics.message_end_time >= t_ns[-1]
    # the dashboard: every rrd_decimation-th sample and the last, at the MCAP's stamps
    step = meta["rrd_decimation"]
    assert step >= 1 and json.loads(md["detune_sim"]["rrd_decimation"]) == step
    assert "every sample" in meta["records"]["mcap"] and f"every {step} " in meta["records"]["rrd"]
    rrd_t = _rrd_angle_times(f"{prefix}.rrd")
    keep = np.union1d(np.arange(0, t_ns.size, step), [t_ns.size - 1])
    np.testing.assert_array_equal(rrd_t, t_ns[keep])
    return span, meta


def test_complete_run_files_and_summary(cache, tmp_path):
    prefix = tmp_path / "c1"
    p = _run(["--case", "1", "--duration", "300", "--dt", "0.1", "--out", str(prefix), "--json"],
             cache)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["interrupted"] is False and out["warnings"] == [] and out["span_tau"] == [0, 300]
    assert {"modes", "fit", "verdict"} <= set(out)
    for m in out["modes"]:
        assert "damping_exact" in m and "damping_pk" in m and "damping_k_method" in m
        assert abs(m["damping_identified"] - m["damping_eig"]) < max(0.02 * abs(m["damping_eig"]),
                                                                    1e-4)
    span, meta = _check_files(prefix, False)
    assert meta["summary"]["verdict"] == out["verdict"]
    # the track windows are in the log
    summary, _, _ = _mcap(f"{prefix}.mcap")
    counts = {c.topic: summary.statistics.channel_message_counts[c.id]
              for c in summary.channels.values()}
    assert counts["/modal_damping"] == 3
    # the streamed chunks (zstd level 1) decode in rosbags as in mcap's reader: every sample
    rosbags = pytest.importorskip("rosbags.highlevel")
    parts = load_parts(f"{prefix}.parts")
    with rosbags.AnyReader([Path(f"{prefix}.mcap")]) as reader:
        conns = [c for c in reader.connections if c.topic == "/blade_states"]
        angle = np.array([reader.deserialize(raw, c.msgtype).position
                          for c, _, raw in reader.messages(connections=conns)])
    np.testing.assert_array_equal(angle, parts["angle"])
    # the size estimate that --max-size and the free-space check use: an upper bound, not far
    # above what was written (it was 10x for short runs: a fixed 20 MB for the .rrd)
    from detune_sim.run.outputs import estimate_size
    written = sum(f.stat().st_size for f in Path(f"{prefix}.parts").iterdir()) + sum(
        Path(f"{prefix}.{e}").stat().st_size for e in ("mcap", "rrd"))
    estimate = estimate_size(out["samples"], 12, out["rrd_decimation"])["total"]
    assert written <= estimate <= 2.5 * written, (written, estimate)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_simulation_keeps_valid_files(cache, tmp_path, sig):
    prefix = tmp_path / "long"
    proc = _start(["--case", "1", "--duration", "1e6", "--out", str(prefix), "--json"], cache)
    parts = Path(f"{prefix}.parts")
    deadline = time.monotonic() + 120
    while not list(parts.glob("part-*.npz")):          # streaming: a part is on disk
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    line = [x for x in err.splitlines() if "interrupted" in x and "files left" in x]
    assert len(line) == 1 and all(f"{prefix}.{e}" in line[0] for e in ("parts", "mcap", "rrd"))
    result = json.loads(out)
    assert result["interrupted"] is True and result["signal"] == signal.Signals(sig).name
    span, _ = _check_files(prefix, True)
    assert 0 < span[1] < 1e6 and result["span_tau"] == pytest.approx(span)
    # replay says so, and a new run names the partial files and offers --overwrite
    rp = subprocess.run([sys.executable, "-m", "detune_sim.cli", "replay", f"{prefix}.mcap",
                         "--summary-only"], capture_output=True, text=True, cwd=ROOT)
    assert rp.returncode == 0 and "interrupted: simulated tau 0 to" in rp.stdout
    before = Path(f"{prefix}.mcap").read_bytes()
    again = _run(["--case", "1", "--duration", "100", "--out", str(prefix)], cache)
    assert again.returncode == 2 and "partial: interrupted at tau" in again.stderr
    assert "--overwrite" in again.stderr and len(again.stderr.strip().splitlines()) == 1
    assert Path(f"{prefix}.mcap").read_bytes() == before


def _children(pid):
    try:
        return Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_setup_stops_and_writes_nothing(tmp_path, sig):
    """Nothing cached: the set-up computes the tables in worker processes (the default
    discretisation); the signal goes while they run, before any output exists."""
    empty = tmp_path / "cache"
    prefix = tmp_path / "setup"
    proc = subprocess.Popen([sys.executable, "-m", "detune_sim.cli", "run", "--case", "5",
                             "--duration", "1000", "--out", str(prefix)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=_env(empty))
    deadline = time.monotonic() + 60
    while not _children(proc.pid):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.01)
    assert not list(tmp_path.glob("setup*"))          # still in the set-up
    workers = _children(proc.pid)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and "set-up" in err and "nothing simulated" in err
    assert len(err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("setup*"))
    time.sleep(0.5)
    assert not [w for w in workers if Path(f"/proc/{w}").exists()
                and "Z" not in Path(f"/proc/{w}/stat").read_text().split()[2]]


def test_unstable_case_identifies_growing_and_decaying_modes(cache, tmp_path):
    prefix = tmp_path / "c5"
    p = _run(["--case", "5", "--duration", "4000", "--out", str(prefix), "--json"], cache)
    assert p.returncode == 0, p.stderr
    assert "RuntimeWarning" not in p.stderr and "Traceback" not in p.stderr
    out = json.loads(p.stdout)
    assert not out["verdict"]["stable"]
    grow = [m for m in out["modes"] if m["damping_eig"] > 0]
    assert grow and len(out["modes"]) == 12
    for m in out["modes"]:
        assert m["damping_identified"] == pytest.approx(m["damping_eig"], abs=2e-4), m
    _check_files(prefix, False)


def test_parts_are_filled_in_place_and_read_back(tmp_path):
    """Blocks of any size go into parts of exactly part_samples samples (the last fewer)."""
    from detune_sim.run import PartsWriter
    rng = np.random.default_rng(0)
    parts = PartsWriter(tmp_path / "x.parts", {"k": 1}, part_samples=7)
    blocks, start = [], 0
    for n in (3, 5, 11, 1, 7, 2):
        tau = np.arange(start, start + n) * 0.5
        block = (tau, 2 * tau, *(rng.standard_normal((n, 4)) for _ in range(3)))
        written = parts.append(*block)
        assert written == ((start + n) // 7 > start // 7)
        blocks.append(block)
        start += n
    parts.close(span_tau=[0.0, (start - 1) * 0.5])
    sizes = [np.load(f)["tau"].size for f in sorted((tmp_path / "x.parts").glob("part-*.npz"))]
    assert sizes == [7, 7, 7, 7, 1]
    back = load_parts(tmp_path / "x.parts")
    for k, col in zip(("tau", "time_s", "angle", "velocity", "moment"), zip(*blocks)):
        np.testing.assert_array_equal(back[k], np.concatenate(col))
    assert back["meta"]["samples"] == start and back["meta"]["parts"] == 5


@pytest.mark.parametrize("step", [1, 3, 7])
def test_rerun_feed_sends_every_step_th_sample_and_the_last(step):
    from detune_sim.run.sinks import _RerunFeed

    class Logger:
        t = []

        def log_states(self, t, angle, moment):
            assert angle.shape == moment.shape == (t.size, 2)
            np.testing.assert_array_equal(angle[:, 0], t)
            self.t.append(t)

    feed, start = _RerunFeed(Logger(), step), 0
    for n in (1, 4, 9, 2, 13, 5):
        t = np.arange(start, start + n, dtype=float)
        feed.add(t, np.column_stack([t, t]), np.column_stack([t, -t]))
        start += n
    feed.flush(final=True)
    sent = np.concatenate(Logger.t)
    np.testing.assert_array_equal(sent, np.union1d(np.arange(0, start, step), [start - 1]))


RANDOM_ROTOR = """name = "case-1 geometry, 2 % random frequencies"
blades = 12
[flow]
mach = 1.15
[cascade]
stagger_deg = 59.53
gap = 0.7889
elastic_axis = 0.3275
[structure]
mass_ratio = 200.0
r_alpha = 0.5773502691896258
damping_g = 0.0
pattern = "random"
std = 0.02
seed = 7
"""


def test_a_mode_the_record_cannot_separate_from_a_crossing_is_said(cache, tmp_path):
    """Seed 7's sigma=-60 mode lies 2.8e-4 below the -30 deg acoustic-resonance crossing: its
    identified d is far off the model's (measured 5e-4 to 9e-4), and the run says why; every
    other mode is identified within 1e-5 and draws no warning."""
    rotor = tmp_path / "random.toml"
    rotor.write_text(RANDOM_ROTOR)
    p = _run([str(rotor), "--k", "1.0", "--duration", "400", "--out", str(tmp_path / "r"),
              "--json"], cache)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    off = {m["label"]: abs(m["damping_identified"] - m["damping_eig"]) for m in out["modes"]}
    doubts = [w for w in out["warnings"] if w.startswith("identification:")]
    assert sorted(lab for lab, x in off.items() if x > 1e-5) == ["sigma=-60"], off
    assert off["sigma=-60"] > 1e-4
    assert len(doubts) == 1 and doubts[0].startswith("identification: sigma=-60's d"), doubts
    assert "crossing at k = 1.041 (sigma -30 deg)" in doubts[0]
