"""`detune-sim run` of a bending-torsion rotor file (issue 21): the summary's modes from the 2N
motions, the parts and the MCAP (JointState blade_NN/bending and blade_NN/torsion) read back by
their own readers (numpy, mcap + mcap_ros2), the in-memory path, the replay to Rerun; and a
torsion rotor's MCAP as it was before bending came to the run (main at 18ce2d1)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from detune_sim.rotor import Rotor
from detune_sim.run import load_parts

ROOT = Path(__file__).resolve().parents[1]
COARSE = ["--cells", "20", "--periods", "20"]
BENDING = ('model = "bending-torsion"\nx_alpha = 0.1\nbending_frequencies = 0.7\n'
           'damping_g_bending = 0.001\n')
SCALES = "\n[scales]\nchord_m = 0.1\nspeed_m_s = 100.0\ndensity_kg_m3 = 1.2\n"
MAIN = "18ce2d1"          # main before bending came to the run (torsion bytes compared with it)


def bending_text(case=5, scales=False):
    text = Rotor.paper(case).to_toml().replace("[structure]\n", "[structure]\n" + BENDING)
    return text + (SCALES if scales else "")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A table cache of its own (20 cells), the bending tables filled by a short run."""
    d = tmp_path_factory.mktemp("cache")
    rotor = tmp_path_factory.mktemp("warm") / "bt.toml"
    rotor.write_text(bending_text())
    p = _run([str(rotor), "--duration", "10", "--excitation", "eo", "--out",
              str(rotor.with_suffix(""))], d)
    assert p.returncode == 0, p.stderr
    return d


def _env(cache):
    return dict(os.environ, DETUNE_SIM_CACHE=str(cache), PYTHONUNBUFFERED="1")


def _run(argv, cache, cwd=ROOT, python_path=None):
    env = _env(cache)
    if python_path is not None:
        env["PYTHONPATH"] = str(python_path)
    return subprocess.run([sys.executable, "-m", "detune_sim.cli", "run"] + COARSE + argv,
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def _joint_states(path):
    """(channel metadata, [decoded JointState]) of /blade_states by mcap's reader and the
    mcap_ros2 decoder."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        channel = next(c for c in reader.get_summary().channels.values()
                       if c.topic == "/blade_states")
        msgs = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/blade_states"])]
        results = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return dict(channel.metadata), msgs, results


def _columns(msgs):
    return [np.array([getattr(m, f) for m in msgs]) for f in ("position", "velocity", "effort")]


def test_bending_rotor_file_runs_with_both_motions_in_every_file(cache, tmp_path):
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text())
    prefix = tmp_path / "bt"
    p = _run([str(rotor), "--duration", "100", "--out", str(prefix), "--json"], cache)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    modes = out["modes"]
    assert len(modes) == 24                    # 2 motions x 12 blades
    for m in modes:                            # the label carries the share as analyses does
        share = m["bending_share"]
        assert 0.0 <= share <= 1.0
        motion, pct = ("bending", share) if share >= 0.5 else ("torsion", 1.0 - share)
        assert m["label"].endswith(f" ({motion} {100 * pct:.0f} %)"), m["label"]
        # identified from the 2N motions of the 100 tau (decay): the model's d within 5e-4
        # (measured 2.1e-4, the bending pair beta=-60/1, /2 at nu 0.694 and 0.706, which a
        # record of 60 tau resolves only to 7.8e-4; the torsion modes 8e-5)
        assert abs(m["damping_identified"] - m["damping_eig"]) < 5e-4, m
        # the model against the continued root: docs/bending.md's 1e-4 (measured 3.6e-6)
        assert abs(m["damping_exact"] - m["damping_eig"]) < 1e-4, m
    assert sum("(bending" in m["label"] for m in modes) == 12   # omega_h 0.7 vs 0.96 / 1.04
    least = max(modes, key=lambda m: m["damping_eig"])
    assert out["verdict"]["least_stable"] == least["label"]
    assert out["verdict"]["stable"] is (least["damping_eig"] < 0)

    parts = load_parts(f"{prefix}.parts")
    for key in ("angle", "bending", "bending_velocity", "lift", "moment"):
        assert parts[key].shape == (2001, 12), key
    assert parts["bending"][0, 0] == pytest.approx(0.01, rel=1e-12)   # the pluck: both motions
    assert parts["angle"][0, 0] == pytest.approx(0.01, rel=1e-12)
    assert np.abs(parts["bending"][0, 1:]).max() < 1e-16   # rounding through the wave basis

    meta, msgs, results = _joint_states(f"{prefix}.mcap")
    names = list(msgs[0].name)
    assert names[:2] == ["blade_00/bending", "blade_01/bending"] and len(names) == 24
    assert names[12:14] == ["blade_00/torsion", "blade_01/torsion"]
    pos, vel, eff = _columns(msgs)
    assert len(msgs) == 2001
    # no [scales]: h/c, 1/s, C_L and C_M, the parts' values bit for bit
    np.testing.assert_array_equal(pos, np.hstack([parts["bending"], parts["angle"]]))
    np.testing.assert_array_equal(vel, np.hstack([parts["bending_velocity"], parts["velocity"]]))
    np.testing.assert_array_equal(eff, np.hstack([parts["lift"], parts["moment"]]))
    assert meta["effort_unit"] == "C_M" and meta["bending_effort_unit"] == "C_L"
    assert meta["bending_position_unit"] == "h/c" and meta["bending_velocity_unit"] == "1/s"
    assert json.loads(results["detune_sim.results"]["bending"])["position"] == "h/c"
    summary = json.loads(results["detune_sim.results"]["summary"])
    assert summary["verdict"] == out["verdict"]
    # the size estimate --max-size and the free-space check use (2N series): an upper bound,
    # not far above what was written
    from detune_sim.run.outputs import estimate_size
    written = sum(f.stat().st_size for f in Path(f"{prefix}.parts").iterdir()) + sum(
        Path(f"{prefix}.{e}").stat().st_size for e in ("mcap", "rrd"))
    estimate = estimate_size(out["samples"], 24, out["rrd_decimation"])["total"]
    assert written <= estimate <= 2.5 * written, (written, estimate)


def test_bending_run_with_scales_is_in_metres_and_newtons(cache, tmp_path):
    """[scales] c = 0.1 m, U = 100 m/s, rho = 1.2: bending h c (m) and m/s, lift in N/m (1/2
    rho U^2 c C_L = 600 C_L), the same tau samples as the nondimensional run."""
    runs = {}
    for scaled in (False, True):
        rotor = tmp_path / f"bt{int(scaled)}.toml"
        rotor.write_text(bending_text(scales=scaled))
        prefix = tmp_path / f"bt{int(scaled)}"
        p = _run([str(rotor), "--duration", "20", "--excitation", "kick", "--out", str(prefix)],
                 cache)
        assert p.returncode == 0, p.stderr
        runs[scaled] = _joint_states(f"{prefix}.mcap")
    (m0, msgs0, _), (m1, msgs1, res1) = runs[False], runs[True]
    assert (m1["bending_position_unit"], m1["bending_velocity_unit"], m1["bending_effort_unit"],
            m1["effort_unit"]) == ("m", "m/s", "N/m", "N m/m")
    (p0, v0, e0), (p1, v1, e1) = _columns(msgs0), _columns(msgs1)
    to_s = 0.1 / 100.0
    np.testing.assert_allclose(p1[:, :12], 0.1 * p0[:, :12], rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(p1[:, 12:], p0[:, 12:], rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(v1[:, :12], 0.1 * v0[:, :12] / to_s, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(e1[:, :12], 600.0 * e0[:, :12], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(e1[:, 12:], 60.0 * e0[:, 12:], rtol=1e-9, atol=1e-12)  # c^2


def test_bending_rotor_in_memory_and_saved(cache, tmp_path, monkeypatch):
    """simulate(rotor) without out: the record's 2N positions identified; save() writes the
    bending joints to the MCAP as the streaming run does."""
    monkeypatch.setenv("DETUNE_SIM_CACHE", str(cache))
    from detune_sim.aero.cascade import Discretisation
    from detune_sim.run import save, simulate
    rotor = Rotor.from_text(bending_text())
    result = simulate(rotor, duration=100.0, disc=Discretisation(cells=20, periods=20),
                      cache=str(cache))
    rec = result.record
    assert rec.positions.shape == (2001, 24) and rec.bending[0, 0] == pytest.approx(0.01)
    assert len(result.modes) == 24 and all(m.bending_share is not None for m in result.modes)
    assert max(abs(m.damping_identified - m.damping_eig) for m in result.modes) < 5e-4
    written = save(rec, tmp_path / "mem", formats=("npz", "mcap", "rrd"))
    _, msgs, _ = _joint_states(written[1])
    t, h = _rrd_series(str(written[2]), "/blades/bending/blade_00")     # every sample
    np.testing.assert_array_equal(h, rec.bending[:, 0])
    pos, _, eff = _columns(msgs)
    np.testing.assert_array_equal(pos, rec.positions)
    np.testing.assert_array_equal(eff, np.hstack([rec.lift, rec.moment]))
    with np.load(written[0]) as z:
        np.testing.assert_array_equal(z["bending"], rec.bending)


def test_bending_rotor_with_a_too_short_tip_timing_run_is_refused_before_work(cache, tmp_path):
    """A bending rotor takes [tip_timing] (tests/test_tiptiming_bending.py runs one); its
    checks still come before any work: 20 tau hold no revolution."""
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text() + "\n[tip_timing]\nprobes_deg = [0, 37, 95, 162]\n")
    p = _run([str(rotor), "--duration", "20", "--out", str(tmp_path / "x")], cache)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert "--duration 20 tau holds 0 revolution(s) of tip timing" in p.stderr
    assert not list(tmp_path.glob("x*"))


@pytest.fixture(scope="module")
def main_tree(tmp_path_factory):
    """main's sources at MAIN (git archive), to run the torsion case as it was."""
    if shutil.which("git") is None:
        pytest.skip("git not available")
    probe = subprocess.run(["git", "cat-file", "-e", f"{MAIN}^{{commit}}"], cwd=ROOT,
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"commit {MAIN} not in this clone")
    d = tmp_path_factory.mktemp("main")
    archive = subprocess.run(["git", "archive", MAIN], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(d)], input=archive.stdout, check=True)
    return d


def _records(path):
    """Every MCAP record's (topic, log time, bytes), the channels and the metadata."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        channels = sorted((c.id, c.topic, c.schema_id, tuple(sorted(c.metadata.items())))
                          for c in reader.get_summary().channels.values())
        msgs = [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return channels, msgs, meta


def test_torsion_mcap_is_what_main_wrote(cache, main_tree, tmp_path):
    """Case 5 (torsion) from the same rotor file by main and by this branch: under engine-order
    forcing (no identification, nothing timed) the files are equal byte for byte; after a
    pluck every channel, message and metadata value is, except the damping track's warning
    (it depends on the worker's speed: two runs of main differ there too)."""
    rotor = tmp_path / "case5.toml"
    rotor.write_text((ROOT / "detune_sim" / "rotors" / "case5.toml").read_text())
    for excitation in ("eo", "pluck"):
        files = []
        for who, tree in (("main", main_tree), ("branch", ROOT)):
            prefix = tmp_path / f"{who}-{excitation}"
            p = _run([str(rotor), "--duration", "40", "--excitation", excitation,
                      "--out", str(prefix)], cache, cwd=tree, python_path=tree)
            assert p.returncode == 0, p.stderr
            files.append(Path(f"{prefix}.mcap"))
        if excitation == "eo":
            assert files[0].read_bytes() == files[1].read_bytes()
            continue
        (c0, m0, meta0), (c1, m1, meta1) = (_records(f) for f in files)
        assert c0 == c1 and m0 == m1
        for name in ("detune_sim.results",):
            meta0[name].pop("warnings"), meta1[name].pop("warnings")
        assert meta0 == meta1


def _rrd_series(path, entity):
    """(sim_time ns, values) of a Scalars entity of a .rrd, by Rerun's RrdReader."""
    import pyarrow as pa
    from rerun.chunk import RrdReader
    t, v = [], []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            t.append(batch.column("sim_time").cast(pa.int64()).to_numpy())
            v.append(np.concatenate(batch.column("Scalars:scalars").to_pylist()))
    t, v = np.concatenate(t), np.concatenate(v)
    order = np.argsort(t)
    return t[order], v[order]


def _entities(path):
    from rerun.chunk import RrdReader
    return {chunk.entity_path for chunk in RrdReader(path).stream()}


def test_bending_dashboard_and_its_replay_carry_both_motions(cache, tmp_path):
    """The run's .rrd: bending and lift series per blade (every rrd_decimation-th sample and the
    last, as the angle), the drawn bending plot, the rotor's key; `detune-sim replay` of the
    MCAP to a .rrd: the same series from the joints, every sample."""
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text())
    prefix = tmp_path / "bt"
    p = _run([str(rotor), "--duration", "40", "--excitation", "kick", "--out", str(prefix)],
             cache)
    assert p.returncode == 0, p.stderr
    parts = load_parts(f"{prefix}.parts")
    step = parts["meta"]["rrd_decimation"]
    keep = np.union1d(np.arange(0, parts["tau"].size, step), [parts["tau"].size - 1])
    t_ns = np.rint(parts["time_s"] * 1e9).astype(np.int64)
    rrd = f"{prefix}.rrd"
    for j in (0, 7):
        t, h = _rrd_series(rrd, f"/blades/bending/blade_{j:02d}")
        np.testing.assert_array_equal(t, t_ns[keep])
        np.testing.assert_array_equal(h, parts["bending"][keep, j])
        t, lift = _rrd_series(rrd, f"/blades/lift/blade_{j:02d}")
        np.testing.assert_array_equal(lift, parts["lift"][keep, j])
        t, a = _rrd_series(rrd, f"/blades/angle/blade_{j:02d}")
        np.testing.assert_array_equal(a, parts["angle"][keep, j])
    ents = _entities(rrd)
    assert any(e.startswith("/plots/bending/series/blade_00") for e in ents)
    assert "/rotor/key_bending" in ents
    replayed = tmp_path / "replayed.rrd"
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "replay", f"{prefix}.mcap",
                        "--rrd", str(replayed)], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    t, h = _rrd_series(str(replayed), "/blades/bending/blade_00")
    np.testing.assert_array_equal(t, t_ns)
    np.testing.assert_array_equal(h, parts["bending"][:, 0])
    t, a = _rrd_series(str(replayed), "/blades/angle/blade_00")
    np.testing.assert_array_equal(a, parts["angle"][:, 0])
    assert "/rotor/key_bending" in _entities(str(replayed))


@pytest.mark.parametrize("study, options, words", [
    ("map", ["--vary", "x_alpha=0,0.9"], ["--vary x_alpha", "|x_alpha| < r_alpha"]),
    ("mistuning", ["--perturb", "sideways"], ["--perturb", "both, torsion"])])
def test_studies_bad_input_on_a_bending_rotor_in_one_line(tmp_path, study, options, words):
    """The studies take a bending-torsion rotor (issue 21; they refused it before,
    tests/test_studies_bending.py runs them); its bad options still end in one line, exit 2,
    nothing written -- as the installed command, a process of its own."""
    pytest.importorskip("dask")
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text())
    out = tmp_path / "study"
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "study", study, "--rotor",
                        str(rotor), "--out", str(out), *options], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), lines
    assert not out.exists()


def test_bending_run_watched_live_on_foxglove_same_bytes(cache, tmp_path):
    """--foxglove: the live /blade_states are the MCAP's messages byte for byte (24 joints),
    advertised with the MCAP's channel metadata (the bending units)."""
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    from foxglove_client import collect, free_port
    rotor = tmp_path / "bt.toml"
    rotor.write_text(bending_text())
    prefix = tmp_path / "live"
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "detune_sim.cli", "run"] + COARSE + [
        str(rotor), "--duration", "40", "--out", str(prefix), "--foxglove", str(port),
        "--foxglove-wait", "300"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=ROOT, env=_env(cache))
    try:
        _, channels, live = collect(f"ws://127.0.0.1:{port}", ["/blade_states",
                                                               "/modal_damping_eig"],
                                    lambda m: len(m["/modal_damping_eig"]) >= 2)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    with open(f"{prefix}.mcap", "rb") as f:
        reader = make_reader(f)
        channel = next(c for c in reader.get_summary().channels.values()
                       if c.topic == "/blade_states")
        recorded = [(m.log_time, m.data) for _, _, m in reader.iter_messages(
            topics=["/blade_states"])]
    assert live["/blade_states"] == recorded and len(recorded) == 801
    advertised = next(c for c in channels.values() if c["topic"] == "/blade_states")
    assert advertised["metadata"] == dict(channel.metadata)
    assert advertised["metadata"]["bending_position_unit"] == "h/c"


def test_bending_foxglove_layout_is_a_valid_export_of_the_bending_joints():
    """docs/foxglove/detune_sim_bending.json: what foxglove_layout generates for a 12-blade
    bending-torsion rotor, every panel valid in Foxglove's layout schema (as the torsion layout,
    tests/test_foxglove.py), the torsion angles at position[12 + j], the bending at [j]."""
    pytest.importorskip("foxglove")
    pytest.importorskip("websockets")
    from test_foxglove import _config_classes, _leaves, _typed

    from detune_sim.telemetry.foxglove_layout import layout_json
    text = (ROOT / "docs" / "foxglove" / "detune_sim_bending.json").read_text()
    assert text == layout_json(12, bending=True)
    data = json.loads(text)
    assert sorted(_leaves(data["layout"])) == sorted(data["configById"])
    classes = _config_classes()
    for panel_id, config in data["configById"].items():
        cls, nested = classes[panel_id.partition("!")[0]]
        config = dict(config)
        config.pop("foxglovePanelTitle")
        _typed(cls, config, nested)
    paths = lambda panel: [p["value"] for p in data["configById"][panel]["paths"]]  # noqa: E731
    assert paths("Plot!bladeangles") == [f"/blade_states.position[{12 + j}]" for j in range(12)]
    assert paths("Plot!bladebending") == [f"/blade_states.position[{j}]" for j in range(12)]
    assert len(paths("Plot!modaldamping")) == 2 * 24 + 1


@pytest.mark.parametrize("excitation", ["wave", "random"])
def test_wave_and_random_excitations_start_both_motions(excitation):
    """A bending-torsion rotor's wave and random initial states move the bending too (they had
    left it at rest); the torsion part is the torsion-only rotor's state, value for value."""
    from detune_sim.run import RunConfig
    bt = Rotor.from_text(bending_text())
    kw = dict(excitation=excitation, amplitude=0.01, ibpa_deg=30.0, seed=5, cache=None, k=1.0)
    both = RunConfig(bt, **kw).excite().initial
    alone = RunConfig(bt.replace(structure=bt.structure.torsion), **kw).excite().initial
    np.testing.assert_array_equal(both.angle, alone.angle)
    np.testing.assert_array_equal(both.rate, alone.rate)
    assert alone.bending is None
    n = bt.n_blades
    if excitation == "wave":      # h_n / c = 0.01 cos(n 30 deg), rate -0.01 k sin(n 30 deg)
        phase = np.deg2rad(30.0) * np.arange(n)
        np.testing.assert_allclose(both.bending, 0.01 * np.cos(phase), rtol=0, atol=1e-15)
        np.testing.assert_allclose(both.bending_rate, -0.01 * np.sin(phase), rtol=0, atol=1e-15)
    else:                         # independent of the angles, with the amplitude's scatter
        assert np.all(both.bending != both.angle)
        assert 0.002 < np.std(both.bending) < 0.03 and 0.002 < np.std(both.bending_rate) < 0.03
