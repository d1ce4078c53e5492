"""The Rerun dashboard read back with Rerun's own reader (rerun.chunk.RrdReader, rerun-sdk 0.41):
the tau timeline, the verdict text, the rotor geometry and the default timeline of the blueprint."""
import math

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from detune_sim.record import ModeEstimate, SimulationRecord
from detune_sim.telemetry import write_rrd
from detune_sim.telemetry.rerun_log import (_WAVE_POINTS, TAU, TAU_TICKS, RerunLogger,
                                            open_recording, summary_modes, verdict_markdown)

N = 8
LABELS = ["beta=+0/1", "beta=+45/1", "beta=-45/1"]


def make_record(seconds_per_tau=1.0, scales=None, nt=2000, dt_tau=0.05):
    """A travelling wave (+45 deg interblade phase) at omega_0 = 1, growing slowly."""
    tau = np.arange(nt) * dt_tau
    sigma = 2 * np.pi * np.arange(N) / N
    angle = 0.002 * np.exp(0.001 * tau)[:, None] * np.sin(tau[:, None] - sigma)
    params = {"case": 5, "mach": 1.15, "k": 1.0, "excitation": "pluck",
              "duration_tau": float(tau[-1]), "seconds_per_tau": seconds_per_tau,
              "scales": scales or {"chord_m": 1.0, "speed_m_s": 1.0, "density_kg_m3": None}}
    return SimulationRecord(
        time_s=tau * seconds_per_tau, tau=tau, angle=angle, velocity=np.gradient(angle, axis=0),
        moment=0.1 * angle, moment_unit="C_M", params=params,
        modes_eig=[ModeEstimate(lb, d, f) for lb, d, f in
                   zip(LABELS, [-0.004, 0.001, -0.002], [0.98, 1.02, 1.0])],
        modes_identified=[ModeEstimate("beta=+45/1", 0.00098, 1.02, 1e-5, 1e-5)],
        references={"beta=+45/1": {"damping_exact": 0.00105, "damping_pk": 0.00111}},
        root_locus={"ibpa_deg": [0.0, 45.0, -45.0], "damping": [-0.004, 0.001, -0.002],
                    "frequency": [0.98, 1.02, 1.0]})


def read(path):
    """(recording chunks by entity: [(record batch, is_static)], blueprint batches by entity)."""
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    chunks, blueprint = {}, {}
    for chunk in reader.stream():
        chunks.setdefault(chunk.entity_path, []).append((chunk.to_record_batch(), chunk.is_static))
    for chunk in reader.stream(store=reader.blueprints()[0]):
        blueprint.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return chunks, blueprint


def static_text(chunks, entity):
    batch = [b for b, static in chunks[entity] if static][-1]
    return batch.column("TextDocument:text").flatten()[0].as_py()


def time_panel_timeline(blueprint):
    return blueprint["/time_panel"][-1].column("TimePanelBlueprint:timeline").flatten()[0].as_py()


@pytest.fixture(scope="module")
def dashboard(tmp_path_factory):
    record = make_record()
    path = write_rrd(record, tmp_path_factory.mktemp("rrd") / "case5.rrd")
    return record, read(path)


def test_tau_timeline_and_default_view(dashboard):
    record, (chunks, blueprint) = dashboard
    batches = [b for b, static in chunks["/blades/angle/blade_00"] if not static]
    tau = np.concatenate([b.column(TAU).cast(pa.int64()).to_numpy() for b in batches])
    np.testing.assert_array_equal(np.sort(tau), np.rint(record.tau * TAU_TICKS))
    sim = np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches])
    np.testing.assert_array_equal(np.sort(sim), np.rint(record.time_s * 1e9))
    identified = [e for e in chunks if e.startswith("/damping/identified/")]
    assert identified
    for entity in ["/rotor/blades", "/rotor/wave", "/root_locus/plane/identified"] + identified:
        assert all(TAU in b.schema.names for b, static in chunks[entity] if not static)
    assert time_panel_timeline(blueprint) == TAU        # no chord/speed given: tau


def test_real_seconds_default_when_scales_are_given(tmp_path):
    record = make_record(seconds_per_tau=0.002, scales={"chord_m": 0.2, "speed_m_s": 100.0,
                                                       "density_kg_m3": None})
    chunks, blueprint = read(write_rrd(record, tmp_path / "scaled.rrd"))
    assert time_panel_timeline(blueprint) == "sim_time"
    batch = [b for b, s in chunks["/blades/angle/blade_03"] if not s][0]
    tau = batch.column(TAU).cast(pa.int64()).to_numpy()
    np.testing.assert_array_equal(tau, np.rint(record.tau[:tau.size] * TAU_TICKS))


def test_verdict_text(dashboard):
    _, (chunks, blueprint) = dashboard
    text = static_text(chunks, "/verdict")
    assert "UNSTABLE" in text and "case 5" in text and "k = 1" in text
    assert "least-stable mode **beta=+45/1**" in text
    for value in ("+1.000e-03", "+1.050e-03", "+1.110e-03", "+9.800e-04"):  # model exact pk id
        assert value in text
    origins = [str(b.to_pylist()) for bs in blueprint.values() for b in bs]
    assert any("/verdict" in o for o in origins)                      # a view shows it


def test_verdict_from_the_run_summary_and_stable_case():
    summary = summary_modes(["a", "b"], [-0.01, -0.002], [1.0, 1.1],
                            references={"b": {"damping_exact": -0.0021}})
    assert summary["verdict"]["least_stable"] == "b" and summary["verdict"]["stable"]
    text = verdict_markdown(summary, {"case": 2, "k": 0.8})
    assert "STABLE" in text and "UNSTABLE" not in text and "-2.100e-03" in text
    assert "p-k n/a" in text       # a reference not given is said so, never invented


def test_rotor_geometry(dashboard):
    record, (chunks, _) = dashboard
    frames = [b for b, static in chunks["/rotor/blades"] if not static]
    strips = frames[0].column("LineStrips2D:strips")
    n_frames = sum(len(b) for b in frames)
    assert 16 <= n_frames < record.time_s.size
    first = strips[0].as_py()
    assert len(first) == N and all(len(s) == 2 for s in first)
    centres = np.array([np.mean(s, axis=0) for s in first])
    np.testing.assert_allclose(np.hypot(*centres.T), 1.25, rtol=1e-6)     # around the disk
    chord = np.array([np.subtract(*s) for s in first])
    assert np.all(np.hypot(*chord.T) > 0.3)                               # bold: long chords
    radii = frames[0].column("LineStrips2D:radii").flatten().to_numpy()
    assert np.all(radii >= 0.04)                                          # and thick
    # coloured by the sign of the angle: red > 0, blue < 0
    colors = frames[-1].column("LineStrips2D:colors")[-1].as_py()
    tau_last = frames[-1].column(TAU).cast(pa.int64()).to_numpy()[-1] / TAU_TICKS
    angle = record.angle[np.argmin(np.abs(record.tau - tau_last))]
    rgba = [((c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255) for c in colors]
    for a, (r, g, b) in zip(angle, rgba):
        if abs(a) > 0.3 * np.abs(angle).max():
            assert (r > b) == (a > 0)
    # deflection amplified: the largest turn of a frame is drawn as max_display_deg (30)
    stagger = [math.atan2(-c[1], c[0]) for c in chord]
    assert np.ptp(np.unwrap(np.array(stagger) - 2 * np.pi * np.arange(N) / N)) > math.radians(20)
    last = [b for b, s in chunks["/rotor/wave"] if not s][-1]
    curve = np.array(last.column("LineStrips2D:strips")[-1].as_py()[-1])
    tau_wave = last.column(TAU).cast(pa.int64()).to_numpy()[-1] / TAU_TICKS
    angle = record.angle[np.argmin(np.abs(record.tau - tau_wave))]
    assert len(curve) == _WAVE_POINTS + 1 and np.all(curve[0] == curve[-1])   # closed
    at_blades = np.hypot(*curve[:-1:_WAVE_POINTS // N].T)    # the curve through the blades:
    big = np.abs(angle) > 0.3 * np.abs(angle).max()          # outside the mean radius where
    assert np.all((at_blades[big] > 0.78) == (angle[big] > 0))   # the angle is > 0


def test_logger_public_methods_and_summary(tmp_path):
    """The callers' sequence (run.stream, replay) plus log_summary: the verdict has the run's
    references; labels on the root locus only for the least stable."""
    path = tmp_path / "stream.rrd"
    with open_recording(path) as rec:
        logger = RerunLogger(rec, N, moment_unit="C_M", span_s=10.0)
        logger.log_params({"case": 3, "k": 0.5, "seconds_per_tau": 2.0})
        logger.log_eig(LABELS, [-0.004, 0.001, -0.002], [0.98, 1.02, 1.0])
        t = np.arange(200) * 0.05
        logger.log_states(t, 1e-3 * np.sin(t[:, None] + np.arange(N)), np.zeros((200, N)))
        logger.log_identified([t[-1]], LABELS, [[-0.004, 0.0009, -0.002]], [[0.98, 1.02, 1.0]])
        logger.log_root_locus({"ibpa_deg": [0, 45, -45], "damping": [-0.004, 0.001, -0.002],
                               "frequency": [0.98, 1.02, 1.0]})
        logger.log_summary(summary_modes(LABELS, [-0.004, 0.001, -0.002], [0.98, 1.02, 1.0],
                                         references={"beta=+45/1": {"damping_pk": 0.0012}}))
        logger.finish()
    chunks, blueprint = read(path)
    assert "p-k +1.200e-03" in static_text(chunks, "/verdict")
    assert time_panel_timeline(blueprint) == "sim_time"     # seconds_per_tau != 1: seconds
    tau = [b for b, s in chunks["/blades/angle/blade_00"] if not s][0].column(TAU)
    assert tau.cast(pa.int64()).to_numpy()[-1] == round(t[-1] / 2.0 * TAU_TICKS)
    eig = [b for b, s in chunks["/root_locus/plane/eig"] if s][-1]
    labels = eig.column("Points2D:labels").flatten().to_pylist()
    assert [x for x in labels if x] == ["beta=+45/1"]
