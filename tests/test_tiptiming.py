"""Virtual tip timing: configuration, probe geometry, arrival synthesis, MCAP topics, flutter
identification from the probes alone (analytic cases, simulated rotors), the btt command."""
import json

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from numpy.testing import assert_allclose

from detune_sim import cli
from detune_sim.errors import BadInput
from detune_sim.geometry import Cascade
from detune_sim.rotor import RotorStructure
from detune_sim.telemetry.mcap_writer import (TIP_TIMING_TOPICS, TOPIC_TT_DEFLECTION, TOPICS,
                                              write_mcap)
from detune_sim.telemetry.replay import NoTipTiming, read_tip_timing
from detune_sim.timedomain import Scales, pluck, simulate
from detune_sim.timedomain.synthetic import demo_aero
from detune_sim.tiptiming.analysis import (MIN_REVOLUTIONS, alias_coherence, analyse,
                                           check_layout)
from detune_sim.tiptiming.config import TipTimingConfig, parse_probes
from detune_sim.tiptiming.probes import (BladeMotion, RotorSpeed, TipSection, TipTimingData,
                                         hermite_error_bound, nominal_angle, synthesize)

OMEGA_0 = 8000.0            # rad/s (chord 0.05 m, 400 m/s, k = 1)
SECTION = TipSection(0.05, 0.5, 59.53)
N = 12


# ---------------------------------------------------------------- configuration

def test_config_round_trip_and_probe_parser():
    cfg = TipTimingConfig(probes_deg=(0, 37.5, 95, 162), station=0.8, rev_per_s=150.0,
                          per_rev=None, noise_um=3, seed=4)
    assert TipTimingConfig.from_dict(cfg.as_dict()) == cfg
    assert parse_probes("0, 37,95,162").probes_deg == (0.0, 37.0, 95.0, 162.0)
    assert TipTimingConfig.from_dict({"rev_per_s": 100}).per_rev is None


@pytest.mark.parametrize("table, key", [
    ({"probes": [0, 90]}, "unknown key 'probes'"),
    ({"station": 1.2}, "station must be in [0, 1]"),
    ({"station": "0.9"}, "station must be a number"),
    ({"radius_m": 0}, "radius_m must be in (0, inf]"),
    ({"probes_deg": [0, 360]}, "probes_deg must be angles in [0, 360)"),
    ({"probes_deg": [10, 10]}, "probes_deg must be distinct"),
    ({"probes_deg": "0,37"}, "probes_deg must be a list"),
    ({"per_rev": 7.3, "rev_per_s": 100}, "not both"),
    ({"ramp_per_rev": 0.5}, "ramp_per_rev must be in [-0.01, 0.01]"),
    ({"missing": 0.7}, "missing must be in [0, 0.5]"),
    ({"seed": 1.5}, "seed must be an integer"),
    ({"noise_um": True}, "noise_um must be a number"),
])
def test_config_errors_name_the_key_and_range(table, key):
    with pytest.raises(BadInput) as err:
        TipTimingConfig.from_dict(table, "rotor.toml [tip_timing]")
    text = str(err.value)
    assert key in text and text.startswith("rotor.toml [tip_timing]") and "\n" not in text


def test_probe_parser_error():
    with pytest.raises(BadInput, match="--tip-timing: probe angles are comma-separated"):
        parse_probes("0,a")


# ---------------------------------------------------------------- geometry

def test_probe_sees_the_chord_line_at_its_axial_position():
    """u from the closed form against the intersection constructed with vectors."""
    rng = np.random.default_rng(0)
    xi = np.radians(SECTION.stagger_deg)
    rot = -np.array([np.sin(xi), np.cos(xi)])           # direction of rotation, chord frame
    axial = np.array([np.cos(xi), -np.sin(xi)])
    for alpha, h in zip(rng.uniform(-0.1, 0.1, 20), rng.uniform(-0.05, 0.05, 20)):
        e_s = (0.9 - SECTION.x0) * SECTION.chord_m
        point0 = np.array([e_s, 0.0])
        d = np.array([np.cos(alpha), -np.sin(alpha)])   # the twisted chord (LE up)
        base = np.array([0.0, h * SECTION.chord_m])
        e = (axial @ point0 - axial @ base) / (axial @ d)
        u = rot @ (base + e * d) - rot @ point0
        assert_allclose(SECTION.displacement(0.9, alpha, h)[0], u, rtol=1e-12, atol=1e-15)
    # linear gains: (s - x0) c / cos(xi) per rad, -c / cos(xi) per chord of plunge
    _, du_da, du_dh = SECTION.displacement(0.9, 0.0, 0.0)
    assert_allclose(du_da, SECTION.gain(0.9), rtol=1e-14)
    assert_allclose(du_da, 0.4 * 0.05 / np.cos(xi), rtol=1e-14)
    assert_allclose(du_dh, -0.05 / np.cos(xi), rtol=1e-14)
    a = 1e-6
    assert_allclose(SECTION.displacement(0.9, a)[0], SECTION.gain(0.9) * a, rtol=2 * a * np.tan(xi))


# ---------------------------------------------------------------- synthesis

def _wave_motion(samples_per_period, revolutions=30, nd=2, d=0.0, amplitude=2e-3, per_rev=7.3):
    """alpha_j = A e^{d omega_0 t} cos(omega_0 t + j sigma), sampled, with exact rates."""
    nu = 1.0
    duration = (revolutions + 1) * per_rev * 2 * np.pi / OMEGA_0
    t = np.linspace(0.0, duration, int(samples_per_period * per_rev * (revolutions + 1)))
    sigma = 2 * np.pi * nd / N

    def alpha(t, j):
        return amplitude * np.exp(d * OMEGA_0 * t) * np.cos(nu * OMEGA_0 * t + j * sigma)

    j = np.arange(N)
    angle = alpha(t[:, None], j)
    phase = nu * OMEGA_0 * t[:, None] + j * sigma
    rate = amplitude * OMEGA_0 * np.exp(d * OMEGA_0 * t)[:, None] * (
        d * np.cos(phase) - nu * np.sin(phase))
    return BladeMotion(t, angle, rate), alpha, t[1] - t[0]


@pytest.mark.parametrize("ramp", [0.0, 1e-3])
def test_arrival_solves_the_implicit_equation_to_the_interpolation_bound(ramp):
    cfg = TipTimingConfig(ramp_per_rev=ramp)
    errors = []
    for spp in (12, 24):
        motion, alpha, dt = _wave_motion(spp)
        data = synthesize(motion, SECTION, cfg, OMEGA_0)
        rotor = RotorSpeed.of(cfg, OMEGA_0, 0.0)
        blade = np.broadcast_to(np.arange(N), data.toa_s.shape)
        u_true = SECTION.displacement(cfg.station, alpha(data.toa_s, blade))[0]
        g = rotor.angle(data.toa_s) + u_true / cfg.radius_m - data.nominal_angle()
        # |delta u| <= du/dalpha (at the largest twist) x A (omega dt)^4 / 384
        slope = SECTION.displacement(cfg.station, -2e-3)[1]      # the larger of +-A
        bound = slope * 2e-3 * hermite_error_bound(OMEGA_0, dt)
        assert np.abs(g).max() * cfg.radius_m <= bound
        errors.append(np.abs(g).max())
        # the deflection the arrival implies is the probe's u there (OPR spline exact)
        assert_allclose(data.deflection_um, data.exact_um, rtol=0, atol=1e-6)
    assert errors[0] / errors[1] > 8          # fourth order: 16 for half the step


def test_noise_and_missing_pulses():
    motion, _, _ = _wave_motion(20, revolutions=60)
    clean = synthesize(motion, SECTION, TipTimingConfig(), OMEGA_0)
    cfg = TipTimingConfig(noise_um=4.0, seed=2)
    noisy = synthesize(motion, SECTION, cfg, OMEGA_0)
    assert_allclose(np.std(noisy.deflection_um - clean.deflection_um), 4.0, rtol=0.05)
    cfg = TipTimingConfig(noise_us=0.02, seed=2)
    tip_speed_um_per_us = cfg.rotor_speed_rad_s(OMEGA_0) * cfg.radius_m
    jitter = synthesize(motion, SECTION, cfg, OMEGA_0)
    assert_allclose(np.std(jitter.deflection_um - clean.deflection_um),
                    0.02 * tip_speed_um_per_us, rtol=0.05)
    gaps = synthesize(motion, SECTION, TipTimingConfig(missing=0.1, seed=2), OMEGA_0)
    assert_allclose(np.isnan(gaps.toa_s).mean(), 0.1, atol=0.02)
    assert np.array_equal(np.isnan(gaps.toa_s), np.isnan(gaps.deflection_um))


def test_blades_pass_in_order_and_revolutions_follow_the_speed():
    motion, _, _ = _wave_motion(12, revolutions=10)
    data = synthesize(motion, SECTION, TipTimingConfig(probes_deg=(0.0,)), OMEGA_0)
    order = np.argsort(data.toa_s[3, 0])
    assert list(order) == list(range(1, N)) + [0]     # blade 0 half a pitch before the pulse
    assert data.revolutions == 10
    assert_allclose(data.rev_per_s, OMEGA_0 / 7.3 / (2 * np.pi), rtol=1e-12)
    with pytest.raises(BadInput, match="shorter than one revolution"):
        synthesize(motion, SECTION, TipTimingConfig(rev_per_s=1.0), OMEGA_0)


# ---------------------------------------------------------------- MCAP

@pytest.fixture(scope="module")
def unstable_run():
    """Tuned 12-blade rotor on demo_aero, plucked: sigma = +30 deg flutters (d = +8.8e-4)."""
    record = simulate(RotorStructure.tuned(N), demo_aero(N), 1.0, 0.2, 45.9 * 120,
                      initial=pluck(N, 0, 2e-3), scales=Scales(0.05, 400.0))
    return record


def _tt(record, **kw):
    cfg = TipTimingConfig(**{"noise_um": 5.0, "noise_us": 0.01, "seed": 7, **kw})
    section = TipSection.from_cascade(Cascade(), record.params["scales"]["chord_m"])
    return synthesize(BladeMotion.from_record(record), section, cfg,
                      record.params["omega_0_rad_s"])


def test_mcap_tip_timing_topics_round_trip(tmp_path, unstable_run):
    data = _tt(unstable_run, missing=0.02)
    path = write_mcap(unstable_run, tmp_path / "tt.mcap", tip_timing=data)
    back = read_tip_timing(path)
    for name in ("once_per_rev_s", "toa_s", "deflection_um", "probes_deg"):
        assert np.array_equal(getattr(back, name), getattr(data, name), equal_nan=True), name
    assert back.omega_0_rad_s == data.omega_0_rad_s and back.n_blades == N
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert channels[TOPIC_TT_DEFLECTION].metadata["unit"] == "um"
        assert [channels[t].id for t in TOPICS] == [1, 2, 3, 4]       # unchanged ids
        _, _, message, decoded = next(reader.iter_decoded_messages(topics=[TOPIC_TT_DEFLECTION]))
    labels = [d.label for d in decoded.layout.dim]
    assert labels[0] == "probe_deg:0,37,95,162" and labels[1].startswith("blade:blade_00,")
    assert [d.size for d in decoded.layout.dim] == [4, N]
    assert_allclose(np.asarray(decoded.data).reshape(4, N), data.deflection_um[0])
    assert message.log_time == round(data.once_per_rev_s[1] * 1e9)


def test_log_without_tip_timing(tmp_path, unstable_run):
    path = write_mcap(unstable_run, tmp_path / "plain.mcap")
    with open(path, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert topics == set(TOPICS) and not topics & set(TIP_TIMING_TOPICS)
    with pytest.raises(NoTipTiming, match="no tip-timing data"):
        read_tip_timing(path)
    assert cli.main(["btt", "analyse", str(path)]) == 2


# ---------------------------------------------------------------- probe layout

def test_equally_spaced_probes_really_alias():
    """4 probes 90 deg apart: a wave (m, nu) and (m - 4, nu + 4 Omega/omega_0) give the same
    samples (the condition mu(4) = 1), and check_layout refuses the layout."""
    probes = (0.0, 90.0, 180.0, 270.0)
    r, rho = 20, 1 / 7.3
    target = nominal_angle(r, probes, N, np.pi / N)
    t = target / (rho * OMEGA_0)                         # constant speed arrivals
    j = np.arange(N)

    def samples(m, nu, phase):
        return np.cos(nu * OMEGA_0 * t + 2 * np.pi * m * j / N + phase)

    # the shift k = 4 changes sample (p, j) by exp(i k (theta_p - beta_0)): a constant here
    assert_allclose(samples(1, 1.0, 0.3), samples(1 - 4, 1.0 + 4 * rho, 0.3 + 4 * np.pi / N),
                    atol=1e-9)
    assert np.abs(samples(1, 1.0, 0.3) - samples(1 - 4, 1.0 + 4 * rho, 0.3)).max() > 0.5
    assert_allclose(alias_coherence(probes, [1, 2, 3, 4]), [0, 0, 0, 1], atol=1e-15)
    with pytest.raises(BadInput, match="shift of 4 .* cannot resolve|cannot resolve the nodal"):
        check_layout(probes, 3.0, 11.0)
    with pytest.raises(BadInput, match="one probe"):
        check_layout((10.0,), 3.0, 11.0)
    with pytest.raises(BadInput, match="cannot resolve"):
        check_layout((0.0, 180.0), 3.0, 11.0)          # k = 2 is a mirror shift there
    assert check_layout((0.0, 37.0, 95.0, 162.0), 3.65, 10.95).margin > 0.1


# ---------------------------------------------------------------- analysis, analytic

def _analytic(terms, revolutions=40, ramp=0.0, probes=(0.0, 37.0, 95.0, 162.0), noise=0.0,
              seed=0):
    """Deflections x = sum Re c e^{omega_0 lambda t + i j sigma} at the arrival times of an
    undeflected rotor (exactly linear data): TipTimingData."""
    cfg = TipTimingConfig(probes_deg=probes, ramp_per_rev=ramp)
    rotor = RotorSpeed.of(cfg, OMEGA_0, 0.0)
    target = nominal_angle(revolutions, probes, N, np.pi / N)
    toa = rotor.time_at(target)
    j = np.arange(N)
    x = np.zeros(toa.shape)
    for m, lam, c in terms:
        x += (c * np.exp(OMEGA_0 * lam * toa + 2j * np.pi * m * j / N)).real
    x += noise * np.random.default_rng(seed).standard_normal(x.shape)
    x += np.linspace(-3, 3, N * len(probes)).reshape(len(probes), N)   # static offsets
    pulses = rotor.time_at(2 * np.pi * np.arange(revolutions + 1))
    return TipTimingData(np.asarray(probes, float), N, pulses, toa, x, OMEGA_0, 0.3, np.pi / N)


@pytest.mark.parametrize("ramp", [0.0, 5e-4])
def test_pure_travelling_waves_recovered_to_rounding(ramp):
    """Two waves (ND 3 growing, ND -2 decaying): their poles to 1e-9 (noise-free, linear)."""
    terms = [(3, 0.0012 + 1.013j, 40.0), (-2 % N, -0.003 + 0.987j, 25.0 * np.exp(1j))]
    result = analyse(_analytic(terms, ramp=ramp))
    modes = sorted((m for m in result.modes), key=lambda m: m.nodal_diameter)
    assert [m.nodal_diameter for m in modes] == [-2, 3]
    assert_allclose([m.damping for m in modes], [-0.003, 0.0012], rtol=0, atol=1e-9)
    assert_allclose([m.frequency for m in modes], [0.987, 1.013], rtol=0, atol=1e-9)
    assert result.stable is False and result.least_stable.nodal_diameter == 3
    assert result.least_stable.direction == "forward"


def test_noisy_wave_within_its_standard_error():
    """One decaying wave in 5 um noise: the error of d is consistent with its std."""
    errors = []
    for seed in range(4):
        r = analyse(_analytic([(5, -0.0015 + 1.004j, 30.0)], revolutions=60, noise=5.0,
                              seed=seed))
        m = r.least_stable
        assert m.nodal_diameter == 5 and r.stable is True
        errors.append((m.damping + 0.0015) / m.damping_std)
    assert np.max(np.abs(errors)) < 4.0


def test_too_few_revolutions_and_undetermined_verdict(tmp_path):
    with pytest.raises(BadInput, match=f"at least {MIN_REVOLUTIONS} needed"):
        analyse(_analytic([(1, 0.001 + 1.0j, 10.0)], revolutions=MIN_REVOLUTIONS - 1))
    # a barely growing wave in heavy noise: no verdict rather than a guess
    r = analyse(_analytic([(1, 2e-5 + 1.004j, 30.0)], revolutions=12, noise=20.0))
    assert r.stable is None and "cannot be told from 0" in r.reason


# ---------------------------------------------------------------- simulated rotors

def _least(record):
    return max(record.modes_eig, key=lambda m: m.damping)


def _check_least(result, record):
    eig = _least(record)
    got = result.least_stable
    assert f"sigma={got.ibpa_deg:+.4g}" == eig.label
    assert abs(got.damping - eig.damping) <= max(0.1 * abs(eig.damping), 2e-4), (got, eig)


def test_simulated_flutter_identified_from_4_probes(unstable_run):
    """demo_aero, 4 probes, 5 um + 10 ns of noise, 120 revolutions."""
    result = analyse(_tt(unstable_run))
    _check_least(result, unstable_run)
    assert result.stable is False


def test_a_flutter_grown_past_the_linear_view_is_analysed_where_it_was_linear(monkeypatch):
    """Plucked 5x harder (1e-2 rad) the sigma = +30 deg flutter grows to ~0.1 rad in 120
    revolutions, where the probes' view is 17 % nonlinear: only the revolutions within
    NONLINEAR_LIMIT are analysed (said in a warning), and d is the model's; over the whole record
    the same data give a d off the model's."""
    import detune_sim.tiptiming.analysis as analysis
    record = simulate(RotorStructure.tuned(N), demo_aero(N), 1.0, 0.2, 45.9 * 120,
                      initial=pluck(N, 0, 1e-2), scales=Scales(0.05, 400.0))
    data = _tt(record)
    result = analyse(data)
    _check_least(result, record)
    cut = [w for w in result.warnings if "analysed: in the others" in w]
    assert len(cut) == 1 and result.revolutions < data.revolutions, result.warnings
    monkeypatch.setattr(analysis, "NONLINEAR_LIMIT", np.inf)
    whole = analyse(data)
    eig = _least(record)
    assert whole.revolutions == data.revolutions
    assert abs(whole.least_stable.damping - eig.damping) > max(0.1 * abs(eig.damping), 2e-4) \
        or f"sigma={whole.least_stable.ibpa_deg:+.4g}" != eig.label


def test_simulated_stable_decay_identified_from_4_probes():
    record = simulate(RotorStructure.tuned(N, damping=0.003), demo_aero(N), 1.0, 0.2,
                      45.9 * 60, initial=pluck(N, 0, 0.02), scales=Scales(0.05, 400.0))
    result = analyse(_tt(record))
    _check_least(result, record)
    assert result.stable is True


# ---------------------------------------------------------------- command line

def test_btt_analyse_json(tmp_path, unstable_run, capsys):
    path = write_mcap(unstable_run, tmp_path / "run.mcap", tip_timing=_tt(unstable_run))
    assert cli.main(["btt", "analyse", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"modes", "verdict"} <= set(out)
    assert {"ibpa_deg", "frequency", "damping"} <= set(out["modes"][0])
    assert out["verdict"]["stable"] is False
    assert out["verdict"]["least_stable"]["ibpa_deg"] == 30.0


def test_btt_analyse_refuses_a_layout_that_aliases(tmp_path, unstable_run, capsys):
    data = _tt(unstable_run, probes_deg=(0.0, 90.0, 180.0, 270.0))
    path = write_mcap(unstable_run, tmp_path / "square.mcap", tip_timing=data)
    assert cli.main(["btt", "analyse", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot resolve the nodal diameter" in err and "\n" not in err


def test_btt_analyse_without_a_verdict_exits_4(tmp_path, capsys):
    """A barely growing wave in heavy noise, written by TelemetryWriter alone: the estimates
    are printed, then one line saying why there is no verdict."""
    from detune_sim.telemetry.mcap_writer import TelemetryWriter, tip_timing_metadata
    data = _analytic([(1, 2e-5 + 1.004j, 30.0)], revolutions=12, noise=20.0)
    data.config = {"probes_deg": list(data.probes_deg)}
    path = tmp_path / "noisy.mcap"
    with TelemetryWriter(path, N, moment_unit="C_M",
                         tip_timing=tip_timing_metadata(data)) as writer:
        writer.write_tip_timing(data.once_per_rev_s, data.toa_s, data.deflection_um)
    assert cli.main(["btt", "analyse", str(path), "--json"]) == 4
    captured = capsys.readouterr()
    assert json.loads(captured.out)["verdict"]["stable"] is None
    assert captured.err.strip().startswith("detune-sim btt: error: no verdict: d =")


# ---------------------------------------------------------------- streaming synthesis

def test_streamed_blocks_give_the_whole_records_data():
    """Blocks of uneven length through MotionStream: the same pulses, arrival times and
    deflections as one synthesize() of the whole record (noise, missing pulses and a speed
    ramp drawn per revolution), and the motion kept stays about a revolution plus a block."""
    from detune_sim.tiptiming.probes import MotionStream, Synthesizer, TipTimingData
    motion, _, dt = _wave_motion(20, revolutions=40)
    cfg = TipTimingConfig(noise_um=3.0, noise_us=0.01, missing=0.05, ramp_per_rev=1e-3, seed=5)
    whole = synthesize(motion, SECTION, cfg, OMEGA_0)
    stream = MotionStream(Synthesizer(SECTION, cfg, N, OMEGA_0, float(motion.time_s[0])))
    rng = np.random.default_rng(1)
    cuts = np.unique(np.r_[0, np.cumsum(rng.integers(1, 400, 200)), motion.time_s.size])
    cuts = cuts[cuts <= motion.time_s.size]
    blocks, kept = [], []
    for lo, hi in zip(cuts, cuts[1:]):
        data = stream.feed(motion.time_s[lo:hi], motion.angle[lo:hi], motion.rate[lo:hi])
        kept.append((stream.samples, hi - lo))
        if data is not None:
            blocks.append(data)
    joined = TipTimingData.join(blocks)
    assert joined.revolutions == whole.revolutions == 41          # the ramp: 41 in the 40.9 s
    assert_allclose(joined.once_per_rev_s, whole.once_per_rev_s, rtol=1e-15)
    assert np.array_equal(np.isnan(joined.toa_s), np.isnan(whole.toa_s))
    assert_allclose(joined.toa_s, whole.toa_s, rtol=1e-14)
    assert_allclose(joined.deflection_um, whole.deflection_um, rtol=0, atol=1e-6)
    per_rev = 7.3 * 2 * np.pi / OMEGA_0 / dt
    assert max(k - b for k, b in kept) < 1.1 * per_rev          # a revolution (and the margin)


def test_rig_checks_before_a_run():
    from detune_sim.tiptiming.rig import Rig
    rig = Rig.of(TipTimingConfig(), 1.0, 0.05 / 400)
    assert_allclose(rig.revolution_s, 7.3 * 2 * np.pi / 8000, rtol=1e-12)
    assert_allclose(rig.revolution_tau, 7.3 * 2 * np.pi, rtol=1e-12)
    assert rig.check(5520)["revolutions"] == 120
    with pytest.raises(BadInput, match=r"--duration 300 tau holds 6 revolution\(s\).*>= 368"):
        rig.check(300)
    square = Rig.of(TipTimingConfig(probes_deg=(0, 90, 180, 270)), 1.0, 1.0)
    with pytest.raises(BadInput, match="tip timing: probes at 0, 90, 180, 270 deg cannot resolve"):
        square.check(5520)
    # a ramp widens the engine orders the probes must resolve: 2 probes 360/23 deg apart
    # resolve 3.65-10.95 (shifts up to 21; they fail at 23), not once the speed falls by 48 %
    pair = TipTimingConfig(probes_deg=(0, 360 / 23), ramp_per_rev=-0.004)
    Rig.of(replace_config(pair, ramp_per_rev=0.0), 1.0, 1.0).check(5520)
    with pytest.raises(BadInput, match="cannot resolve"):
        Rig.of(pair, 1.0, 1.0).check(5520)


def replace_config(config, **changes):
    return TipTimingConfig.from_dict({**config.as_dict(), **changes})


def test_a_term_is_matched_to_its_model_mode():
    """Period 2 (case 5): the waves sigma and sigma + 180 deg are one pair phase beta = 2
    sigma; the frequency picks the mode of the pair group."""
    from detune_sim.tiptiming.analysis import TipMode, model_mode
    labels = ["beta=-60/1", "beta=-60/2", "beta=+0/2", "sigma=+30"]
    damping, frequency = [-6.3e-3, 1.01e-3, -1.9e-5, 0.0], [0.973, 1.0505, 1.052, 1.0]

    def term(ibpa, nu, d):
        return TipMode(ibpa, 0, nu, d, 0, 0, 1, 1, 1, "forward")
    assert model_mode(term(-30.0, 1.0506, 1.0e-3), labels, damping, frequency, 2) == (1, True)
    assert model_mode(term(150.0, 1.0506, 1.0e-3), labels, damping, frequency, 2) == (1, True)
    assert model_mode(term(-30.0, 0.9731, -6e-3), labels, damping, frequency, 2) == (0, True)
    assert model_mode(term(30.0, 1.0, 0.0), labels, damping, frequency, 1) == (3, True)
    assert model_mode(term(90.0, 1.0506, 1.0e-3), labels, damping, frequency, 2) == (1, False)
