"""The Rerun dashboard read back with Rerun's own reader (rerun.chunk.RrdReader, rerun-sdk 0.41):
the tau timeline, the verdict text, the rotor geometry, and the blueprint as a user reads it:
the timeline, titles that fit, the drawn plots' axes in tau, the blades' colours, the moment
scaled to the response, unstable modes in red, the whole rotor and root locus in view, the run
parameters beside the verdict."""
import math

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from detune_sim.record import ModeEstimate, SimulationRecord
from detune_sim.telemetry import write_rrd
from detune_sim.telemetry.rerun_log import (_WAVE_POINTS, PLOT_H, PLOT_W, TAU, TITLE_MAX,
                                            RerunLogger, open_recording, summary_modes,
                                            verdict_markdown)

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


def tau_s(batch):
    """A chunk's tau column (a duration: one timeline second per tau) in tau."""
    assert batch.schema.field(TAU).type == pa.duration("ns")
    return batch.column(TAU).cast(pa.int64()).to_numpy() * 1e-9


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
    np.testing.assert_array_equal(np.sort(tau), np.rint(record.tau * 1e9))
    assert all(b.schema.field(TAU).type == pa.duration("ns") for b in batches)
    sim = np.concatenate([b.column("sim_time").cast(pa.int64()).to_numpy() for b in batches])
    np.testing.assert_array_equal(np.sort(sim), np.rint(record.time_s * 1e9))
    identified = [e for e in chunks if e.startswith("/damping/identified/")]
    assert identified
    for entity in ["/rotor/blades", "/rotor/wave", "/root_locus/plane/identified"] + identified:
        assert all(TAU in b.schema.names for b, static in chunks[entity] if not static)
    for entity in ("/plots/angle/cursor", "/plots/moment/cursor", "/plots/damping/cursor"):
        assert all(TAU in b.schema.names for b, static in chunks[entity] if not static)
    assert time_panel_timeline(blueprint) == TAU        # no chord/speed given: tau


def test_real_seconds_default_when_scales_are_given(tmp_path):
    record = make_record(seconds_per_tau=0.002, scales={"chord_m": 0.2, "speed_m_s": 100.0,
                                                       "density_kg_m3": None})
    chunks, blueprint = read(write_rrd(record, tmp_path / "scaled.rrd"))
    assert time_panel_timeline(blueprint) == "sim_time"
    batch = [b for b, s in chunks["/blades/angle/blade_03"] if not s][0]
    tau = tau_s(batch)
    np.testing.assert_allclose(tau, record.tau[:tau.size], atol=1e-9)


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
    tau_last = tau_s(frames[-1])[-1]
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
    tau_wave = tau_s(last)[-1]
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
    tau = tau_s([b for b, s in chunks["/blades/angle/blade_00"] if not s][0])
    assert tau[-1] == pytest.approx(t[-1] / 2.0, abs=1e-9)
    eig = [b for b, s in chunks["/root_locus/plane/eig"] if s][-1]
    labels = eig.column("Points2D:labels").flatten().to_pylist()
    assert [x for x in labels if x] == ["beta=+45/1"]


# ---------------------------------------------------------------- the blueprint as a user reads it

def views(blueprint):
    """{view entity: {'name', 'class', 'origin'}} and {view entity/property: last batch}."""
    out, props = {}, {}
    for entity, batches in blueprint.items():
        b = batches[-1]
        if "ViewBlueprint:display_name" in b.schema.names:
            out[entity] = {"name": b.column("ViewBlueprint:display_name").flatten()[0].as_py(),
                           "class": b.column("ViewBlueprint:class_identifier").flatten()[0].as_py(),
                           "origin": b.column("ViewBlueprint:space_origin").flatten()[0].as_py()}
        props[entity] = b
    return out, props


def view_of(blueprint, origin, cls="2D"):
    found, props = views(blueprint)
    (entity,) = [e for e, v in found.items() if v["origin"] == origin and v["class"] == cls]
    return entity, found[entity], props


def static_batch(chunks, entity):
    """The entity's latest static row (a later log replaces an earlier one)."""
    b = [b for b, static in chunks[entity] if static][-1]
    return b.slice(b.num_rows - 1)


def labels_of(chunks, entity):
    return static_batch(chunks, entity).column("Points2D:labels").flatten().to_pylist()


def rgb(packed):
    return ((packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255)


def colours_of(chunks, entity, component="LineStrips2D:colors"):
    return [rgb(c) for c in static_batch(chunks, entity).column(component).flatten().to_pylist()]


def test_titles_fit_and_panels(dashboard):
    """Every view's title is short enough for its panel; side panels collapsed; the run
    parameters sit beside the verdict (top row), not squeezed under the plots."""
    _, (chunks, blueprint) = dashboard
    found, props = views(blueprint)
    assert len(found) >= 9
    for v in found.values():
        assert 0 < len(v["name"]) <= TITLE_MAX, v["name"]
    assert props["/time_panel"].column("TimePanelBlueprint:state").to_pylist()[-1] == [2]
    for panel in ("/blueprint_panel", "/selection_panel"):
        assert props[panel].column("PanelBlueprint:state").to_pylist()[-1] == [2]   # collapsed
    verdict = next(e for e, v in found.items() if v["origin"] == "/verdict")
    params = next(e for e, v in found.items() if v["origin"] == "/run/params")
    rows = [b for e, b in props.items() if e.startswith("/container/")
            and "ContainerBlueprint:contents" in b.schema.names
            and {verdict.lstrip("/"), params.lstrip("/")}
            <= set(b.column("ContainerBlueprint:contents").flatten().to_pylist())]
    assert rows, "the run parameters are not in the verdict's row"
    text = static_text(chunks, "/run/params")
    assert text.count("\n|") >= 6 and max(len(line) for line in text.splitlines()) < 160


def test_drawn_plots_read_in_tau(dashboard):
    """The time plots' axis values are tau (0 .. the run's end), not thousandths; the axis says
    tau; the cursor spans the box."""
    record, (chunks, blueprint) = dashboard
    for name in ("angle", "moment", "damping"):
        labels = labels_of(chunks, f"/plots/{name}/axes/values")
        names = labels_of(chunks, f"/plots/{name}/axes/names")
        assert any(n.startswith("tau") for n in names)
        positions = static_batch(chunks, f"/plots/{name}/axes/values").column(
            "Points2D:positions").flatten().to_pylist()
        xs = [float(t) for t, (x, y) in zip(labels, positions) if y > PLOT_H]   # below the box
        assert min(xs) == 0 and 0.5 * record.tau[-1] <= max(xs) <= record.tau[-1]
        _, view, props = view_of(blueprint, f"/plots/{name}")
        bounds = props[f"{_}/VisualBounds2D"].column("VisualBounds2D:range").to_pylist()[-1][0]
        assert bounds["x_range"][0] < 0 and bounds["x_range"][1] > PLOT_W
        assert bounds["y_range"][0] < 0 and bounds["y_range"][1] > PLOT_H + 0.3
        cursor = [b for b, s in chunks[f"/plots/{name}/cursor"] if not s][-1]
        line = cursor.column("LineStrips2D:strips")[-1].as_py()[0]
        assert [p[1] for p in line] == [0.0, PLOT_H] and 0 <= line[0][0] <= PLOT_W


def test_blade_colours_tie_plots_to_rotor(dashboard):
    """One distinct colour per blade: its drawn line, its interactive series and its number in
    the rotor view; the angle plot has a legend of blade numbers in those colours."""
    _, (chunks, _) = dashboard
    rotor = colours_of(chunks, "/rotor/labels", "Points2D:colors")
    assert len(set(rotor)) == N
    for j in range(N):
        name = f"blade_{j:02d}"
        assert colours_of(chunks, f"/plots/angle/series/{name}/b0000") == [rotor[j]]
        assert colours_of(chunks, f"/plots/moment/series/{name}/b0000") == [rotor[j]]
        assert colours_of(chunks, f"/blades/angle/{name}", "SeriesLines:colors") == [rotor[j]]
    legend = dict(zip(labels_of(chunks, "/plots/angle/axes/notes"),
                      colours_of(chunks, "/plots/angle/axes/notes", "Points2D:colors")))
    assert all(legend[f"{j:02d}"] == rotor[j] for j in range(N))


def test_damping_plot_zero_line_and_unstable_red(dashboard):
    """A zero line; the unstable model mode (+1e-3) red, the stable ones not; the asinh axis
    labels 0 and +-1e-3 so d = +1e-3 reads apart from 0; the unstable mode labelled."""
    _, (chunks, blueprint) = dashboard
    assert "/plots/damping/axes/zero" in chunks
    for label, d in zip(LABELS, [-0.004, 0.001, -0.002]):
        entity = "/plots/damping/series/eig/" + label.replace("=", "\\=").replace(
            "+", "\\+").replace("/", "\\/")
        (r, g, b), = colours_of(chunks, entity)
        assert (r > 150 and r > 2 * g and r > 2 * b) == (d > 0), (label, (r, g, b))
    ticks = labels_of(chunks, "/plots/damping/axes/values")
    assert {"0", "+1e-3", "-1e-3"} <= set(ticks)
    positions = static_batch(chunks, "/plots/damping/axes/values").column(
        "Points2D:positions").flatten().to_pylist()
    y = {t: p[1] for t, p in zip(ticks, positions)}
    assert y["0"] - y["+1e-3"] > 0.1 * PLOT_H             # +1e-3 drawn well above zero
    notes = labels_of(chunks, "/plots/damping/axes/notes")
    assert any(n.startswith("beta=+45/1 +1.0e-03") for n in notes)
    assert any("red" in n and "unstable" in n for n in notes)
    _, view, props = view_of(blueprint, "/damping", "TimeSeries")     # interactive: no legend
    assert props[f"{_}/PlotLegend"].column("PlotLegend:visible").to_pylist()[-1] == [False]


def test_rotor_and_locus_wholly_in_view(dashboard):
    """Every blade number and key label lies inside the rotor view's bounds (with room for
    the label's box); the root locus has axis values and a key for every line and marker."""
    _, (chunks, blueprint) = dashboard
    entity, _, props = view_of(blueprint, "/rotor")
    bounds = props[f"{entity}/VisualBounds2D"].column("VisualBounds2D:range").to_pylist()[-1][0]
    for part in ("labels", "key"):
        pts = np.array(static_batch(chunks, f"/rotor/{part}").column(
            "Points2D:positions").flatten().to_pylist())
        assert np.all(np.abs(pts[:, 1]) + 0.2 <= bounds["y_range"][1])
        assert np.all(np.abs(pts[:, 0]) + 0.2 <= bounds["x_range"][1])
    values = labels_of(chunks, "/root_locus/axes/values")
    assert len(values) >= 5 and all(float(v) == float(v) for v in values)     # numbers
    key = " ".join(labels_of(chunks, "/root_locus/axes/notes"))
    for what in ("model modes", "identified", "design point", "red line: d = 0",
                 "orange line: warn"):
        assert what in key
    entity, _, props = view_of(blueprint, "/root_locus")
    b = props[f"{entity}/VisualBounds2D"].column("VisualBounds2D:range").to_pylist()[-1][0]
    frame = np.array(static_batch(chunks, "/root_locus/axes/frame").column(
        "LineStrips2D:strips")[0].as_py()[0])
    assert b["x_range"][0] < frame[:, 0].min() and frame[:, 0].max() < b["x_range"][1]
    assert b["y_range"][0] < frame[:, 1].min() and frame[:, 1].max() < b["y_range"][1]


def test_moment_scaled_to_the_response_spike_clipped(tmp_path):
    """A t = 0 spike 20 x the response: the interactive axis and the drawn box are scaled to the
    response, the spike's strip is clipped at the frame, and the plot says so."""
    record = make_record()
    record.moment[:3] = 20 * np.abs(record.moment).max()
    chunks, blueprint = read(write_rrd(record, tmp_path / "spike.rrd"))
    late = np.abs(record.moment[record.tau >= 1.0]).max()
    entity, view, props = view_of(blueprint, "/blades/moment", "TimeSeries")
    lo, hi = props[f"{entity}/ScalarAxis"].column("ScalarAxis:range").to_pylist()[-1][0]
    assert hi == pytest.approx(1.1 * late) and lo == -hi
    _, drawn, _ = view_of(blueprint, "/plots/moment")
    assert "spike clipped" in drawn["name"]
    strip = np.array(static_batch(chunks, "/plots/moment/series/blade_00/b0000").column(
        "LineStrips2D:strips")[0].as_py()[0])
    assert np.abs(strip[:, 1]).max() <= hi * (1 + 1e-6)
    assert any("spike" in n and "clipped" in n for n in labels_of(chunks, "/plots/moment/axes/notes"))


# ---------------------------------------------------------------- the text forms

def test_replay_summary_is_a_short_aligned_table(tmp_path):
    """`detune-sim replay --summary-only`: one line per topic and per parameter, values in one
    column, the 12-element arrays and the fit's JSON summarised, no line over 110 characters."""
    from detune_sim.telemetry import replay_summary, write_mcap
    record = make_record()
    fit = {"band": [0.78, 1.235], "tol": 0.001, "max_error": 0.00010139834274202266,
           "groups": [{"beta_deg": 0.0, "poles": 12, "needles": []}] * 4, "n_states": 304}
    record.params.update({"fit": fit, "structure": {"mass_ratio": [200.0] * N,
                                                    "freq_ratio": [1.04, 0.96] * (N // 2)},
                          "initial": {"angle": [0.01] + [0.0] * (N - 1)}})
    path = write_mcap(record, tmp_path / "run.mcap")
    text = str(replay_summary(path))
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 110
    assert "[" not in text and "{" not in text                 # no raw JSON, no raw arrays
    start = lines.index("  parameters:") + 1
    rows = [line for line in lines[start:] if line.startswith("    ")]
    assert len(rows) == len(record.params)
    assert len({len(r) - len(r[4:].split("  ", 1)[1].lstrip()) for r in rows}) == 1   # a column
    body = {r.split()[0]: r.split(None, 1)[1] for r in rows}
    assert body["case"] == "5" and list(body)[:3] == ["case", "mach", "k"]   # the key ones first
    assert "mass_ratio: 8 × 200" in body["structure"]
    assert "1.04, 0.96 alternating (8 values)" in body["structure"]
    assert "angle: 0.01, then 7 × 0" in body["initial"]
    assert "groups: 4 entries" in body["fit"] and "max_error: 0.0001014" in body["fit"]
    topics = [line for line in lines[1:start] if line.startswith("  /")]
    assert len({line.index(line.split()[1]) for line in topics}) == 1     # types aligned


def test_logs_columns_stay_aligned_for_long_names(tmp_path, capsys):
    from detune_sim.cli import main
    for name in ("a.rrd", "case5_k1.0_pluck_mach1.15_a_rather_long_name_for_a_run.mcap", "b.png"):
        (tmp_path / name).write_bytes(b"x")
    assert main(["logs", str(tmp_path)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines()
             if line.startswith(str(tmp_path))]          # (the notes on missing programs follow)
    assert len(lines) == 3
    openers = {len(line) - len(line.split("  ", 1)[1].lstrip()) for line in lines}
    assert len(openers) == 1, lines
