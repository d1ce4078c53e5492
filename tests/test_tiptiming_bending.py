"""Tip timing on bending-torsion rotors (issue 21): the probes see the plunge h with the twist.

The synthesiser against arrival times worked out by hand (a pure plunge, a pure twist), the
superposition of both, the block-by-block stream, the plunge's range; and `detune-sim run` of a
bending-torsion rotor file with [tip_timing] (paper case 5 with a bending mode at 0.9 omega_0,
whose least-stable mode is a bending mode): the /tip_timing topics of its MCAP against the
parts' h and alpha at the arrival times, and the identified d against the model's mode.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from numpy.testing import assert_allclose
from scipy.interpolate import CubicHermiteSpline

from detune_sim.cli import _tip_timing_line
from detune_sim.errors import BadInput
from detune_sim.rotor import Rotor
from detune_sim.run import load_parts
from detune_sim.run.tip_timing import tip_bending_share
from detune_sim.telemetry.mcap_writer import TIP_TIMING_TOPICS
from detune_sim.telemetry.replay import read_tip_timing
from detune_sim.tiptiming.config import TipTimingConfig
from detune_sim.tiptiming.probes import (MAX_PLUNGE, BladeMotion, MotionStream, RotorSpeed,
                                         Synthesizer, TipSection, hermite_error_bound,
                                         synthesize)
from test_tiptiming_run import RIG      # the rig of the torsion run's test

ROOT = Path(__file__).resolve().parents[1]
OMEGA_0 = 8000.0            # rad/s (chord 0.05 m, 400 m/s, k = 1)
SECTION = TipSection(0.05, 0.5, 59.53)
N = 12
CFG = TipTimingConfig()     # 4 probes at 0, 37, 95, 162 deg, station 0.9, R 0.3 m, 7.3 per rev
XI = np.radians(SECTION.stagger_deg)
TIP_SPEED = OMEGA_0 / 7.3 * 0.3                          # Omega R, m/s (328.8)
# case 5 with a bending mode below the torsion: its least-stable mode is a bending mode
BENDING = ('model = "bending-torsion"\nx_alpha = 0.1\nbending_frequencies = 0.9\n'
           'damping_g_bending = 0.001\n')


def _motion(h0=0.0, a0=0.0, revolutions=12, samples_per_period=40, nu_h=0.9, nu_a=1.07,
            plunge=True):
    """h_j = h0 sin(nu_h omega_0 t + j pi/6) (chords), alpha_j = a0 sin(nu_a omega_0 t + j pi/4)
    (rad), sampled with exact rates."""
    t = np.linspace(0.0, (revolutions + 1) * 7.3 * 2 * np.pi / OMEGA_0,
                    int(samples_per_period * 7.3 * (revolutions + 1)))
    j = np.arange(N)
    ph = nu_h * OMEGA_0 * t[:, None] + j * np.pi / 6
    pa = nu_a * OMEGA_0 * t[:, None] + j * np.pi / 4
    extra = (h0 * np.sin(ph), h0 * nu_h * OMEGA_0 * np.cos(ph)) if plunge else ()
    motion = BladeMotion(t, a0 * np.sin(pa), a0 * nu_a * OMEGA_0 * np.cos(pa), *extra)
    h = lambda t, j: h0 * np.sin(nu_h * OMEGA_0 * t + j * np.pi / 6)    # noqa: E731
    a = lambda t, j: a0 * np.sin(nu_a * OMEGA_0 * t + j * np.pi / 4)    # noqa: E731
    return motion, h, a, t[1] - t[0]


def _delay(data):
    """Arrival time minus the undeflected blade's (s), (R, P, N): constant speed, so the
    nominal arrival is the nominal rotor angle over Omega."""
    rotor = RotorSpeed.of(CFG, OMEGA_0, 0.0)
    return data.toa_s - rotor.time_at(data.nominal_angle())


# ---------------------------------------------------------------- the synthesiser by hand

def test_pure_plunge_delays_the_arrival_by_h_c_over_cos_stagger_and_tip_speed():
    """By hand: the plunged chord line is (e, h c) (chord frame, e along the chord from the
    axis); the probe is fixed at the axial position of (e_s, 0), axial = (cos xi, -sin xi), so
    e cos xi - h c sin xi = e_s cos xi: e = e_s + h c tan xi.  Along the rotation
    -(sin xi, cos xi) the point is at -(e sin xi + h c cos xi), the undeflected one at
    -e_s sin xi: u = -h c (sin xi tan xi + cos xi) = -h c / cos xi, exact for any h.  The blade
    comes u / (Omega R) early: dt = h(t_arrival) c / (cos xi Omega R), deflection u."""
    h0 = 2e-3
    motion, h, _, dt = _motion(h0=h0)
    data = synthesize(motion, SECTION, CFG, OMEGA_0)
    blade = np.broadcast_to(np.arange(N), data.toa_s.shape)
    plunge = h(data.toa_s, blade)
    expected = plunge * SECTION.chord_m / (np.cos(XI) * TIP_SPEED)
    assert np.abs(expected).max() > 0.9 * h0 * 0.05 / np.cos(XI) / TIP_SPEED   # ~6e-7 s seen
    # the sampled plunge's Hermite error, h0 (omega dt)^4 / 384 (3e-8 relative here), bounds
    # the error; timing to rounding (toa ~ 0.1 s: 1e-17 s)
    bound = h0 * hermite_error_bound(0.9 * OMEGA_0, dt) * 0.05 / np.cos(XI) / TIP_SPEED
    assert np.abs(_delay(data) - expected).max() <= bound + 1e-16
    assert_allclose(data.deflection_um, -1e6 * plunge * 0.05 / np.cos(XI), rtol=0,
                    atol=1e6 * TIP_SPEED * bound + 1e-9)


def test_pure_twist_is_unchanged_by_a_zero_plunge_and_matches_the_torsion_gain():
    """A twist with a zero plunge gives the torsion-only synthesis bit for bit, and the
    arrival delay -(s - x0) c alpha / (cos xi Omega R) (tests/test_tiptiming.py's gain) to its
    second-order term, alpha tan(xi) relative."""
    a0 = 1e-4
    twist, _, a, _ = _motion(a0=a0, plunge=False)
    zero, _, _, _ = _motion(a0=a0, h0=0.0)
    alone = synthesize(twist, SECTION, CFG, OMEGA_0)
    both = synthesize(zero, SECTION, CFG, OMEGA_0)
    for name in ("toa_s", "deflection_um", "once_per_rev_s"):
        assert np.array_equal(getattr(alone, name), getattr(both, name)), name
    blade = np.broadcast_to(np.arange(N), alone.toa_s.shape)
    expected = -(0.9 - 0.5) * 0.05 * a(alone.toa_s, blade) / (np.cos(XI) * TIP_SPEED)
    assert_allclose(_delay(alone), expected, rtol=0,
                    atol=2 * a0 * np.tan(XI) * np.abs(expected).max())


def test_plunge_and_twist_superpose():
    """Delay(h + alpha) = delay(h) + delay(alpha) to second order: the cross term h alpha
    c sin xi / cos^2 xi (alpha tan xi relative to the plunge's) and the shift of the sampling
    instant (omega |dt| relative), with a factor 2."""
    h0, a0 = 1e-4, 1e-4
    d_h = _delay(synthesize(_motion(h0=h0)[0], SECTION, CFG, OMEGA_0))
    d_a = _delay(synthesize(_motion(a0=a0)[0], SECTION, CFG, OMEGA_0))
    d_ha = _delay(synthesize(_motion(h0=h0, a0=a0)[0], SECTION, CFG, OMEGA_0))
    biggest = np.abs(d_h).max() + np.abs(d_a).max()
    second = a0 * np.tan(XI) + 1.07 * OMEGA_0 * biggest
    assert np.abs(d_ha - d_h - d_a).max() <= 2 * second * biggest
    assert np.abs(d_h).max() > 0.5 * biggest               # both motions are seen
    assert np.abs(d_a).max() > 0.2 * biggest


def test_the_stream_gives_the_whole_record_s_data_and_refuses_a_plunge_beyond_range():
    """Fed in blocks of 97 samples (a bending run's blocks), the same data as at once."""
    motion, _, _, _ = _motion(h0=2e-3, a0=1e-3, revolutions=10)
    whole = synthesize(motion, SECTION, CFG, OMEGA_0)
    stream = MotionStream(Synthesizer(SECTION, CFG, N, OMEGA_0, 0.0, plunge=True))
    got = []
    for i in range(0, motion.time_s.size, 97):
        cut = slice(i, i + 97)
        data = stream.feed(motion.time_s[cut], motion.angle[cut], motion.rate[cut],
                           motion.plunge[cut], motion.plunge_rate[cut])
        got += [] if data is None else [data]
    joined = type(whole).join(got)
    assert joined.revolutions == whole.revolutions == 10
    assert np.array_equal(joined.toa_s, whole.toa_s)
    # the deflections through the pulses around each block's revolutions: to rounding, 16 ulps
    # of the rotor angle (<= 2 pi 11 rad) times the radius (7e-8 um)
    ulps = 16 * np.finfo(float).eps * 2 * np.pi * 11
    assert_allclose(joined.deflection_um, whole.deflection_um, rtol=0,
                    atol=1e6 * CFG.radius_m * ulps)
    big, _, _, _ = _motion(h0=1.5 * MAX_PLUNGE, revolutions=3)
    with pytest.raises(BadInput, match=r"blade plunge reaches 0\.15 chords: beyond 0\.1 chords"):
        synthesize(big, SECTION, CFG, OMEGA_0)


def test_tip_bending_share_of_a_mode_shape():
    """Plunge weight c / cos xi, twist weight (s - x0) c / cos xi per blade."""
    n = 3
    h, a = np.array([1.0, 1j, -1.0]), np.zeros(n)
    assert tip_bending_share(SECTION, 0.9, np.r_[h, a]) == 1.0
    assert tip_bending_share(SECTION, 0.9, np.r_[a, h]) == 0.0
    # h = (s - x0) alpha: equal parts
    assert_allclose(tip_bending_share(SECTION, 0.9, np.r_[0.4 * h, h]), 0.5, rtol=1e-14)


def test_the_ros_node_rig_passes_the_plunge():
    """ros_node.tip_timing.NodeTipTiming (the rotor node's rig, no rclpy needed) on a
    bending-torsion rotor: its messages are those of a stream fed the same samples with the
    plunge (bytes), and differ from the twist's alone by the plunge's deflection."""
    from types import SimpleNamespace

    from ros_node.tip_timing import NodeTipTiming

    from detune_sim.telemetry.mcap_writer import blade_names, tip_timing_messages
    from detune_sim.telemetry.ros2_schemas import tip_timing_layout
    from detune_sim.tiptiming.config import rig_scales
    rotor = Rotor.from_text(Rotor.paper(5).to_toml().replace(
        "[structure]\n", "[structure]\n" + BENDING), "bt.toml")
    scales = rig_scales(rotor.scales)
    motion, _, _, _ = _motion(h0=2e-3, a0=1e-3, revolutions=6)
    node = NodeTipTiming(CFG, rotor, 1.0, scales)
    assert node.rig.omega_0_rad_s == pytest.approx(OMEGA_0, rel=1e-12)
    m = motion
    node.restart(0.0, m.angle[0], m.rate[0], m.plunge[0], m.plunge_rate[0])
    block = SimpleNamespace(tau=m.time_s[1:] / scales.seconds_per_tau, angle=m.angle[1:],
                            velocity=m.rate[1:], bending=m.plunge[1:],
                            bending_velocity=m.plunge_rate[1:])
    got = node.feed(0.0, block)
    assert node.failure is None and len(got) == 3 * 6

    def reference(*plunge):
        section = TipSection.from_cascade(rotor.cascade, scales.chord_m)
        stream = MotionStream(Synthesizer(section, CFG, N, OMEGA_0, 0.0, plunge=True))
        first = [p[:1] for p in plunge]
        stream.feed(m.time_s[:1], m.angle[:1], m.rate[:1], *first)
        data = stream.feed(m.time_s[1:], m.angle[1:], m.rate[1:], *[p[1:] for p in plunge])
        return data, tip_timing_messages(tip_timing_layout(CFG.probes_deg, blade_names(N)),
                                         data.once_per_rev_s, data.toa_s, data.deflection_um)

    with_plunge, messages = reference(m.plunge, m.plunge_rate)
    assert got == messages
    twist_only, _ = reference()
    seen = with_plunge.deflection_um - twist_only.deflection_um    # ~ -h c / cos xi
    assert np.abs(seen).max() > 0.9 * 1e6 * 2e-3 * 0.05 / np.cos(XI)


# ---------------------------------------------------------------- detune-sim run

REVOLUTIONS = 120                # 120 revolutions of 45.87 tau (per_rev 7.3, k = 1)
DURATION = 5520


@pytest.fixture(scope="module")
def bending_run(tmp_path_factory):
    """Case 5 with a bending mode (omega_h 0.9, x_alpha 0.1) and a rig; both motions of blade 0
    plucked with 1e-4 (h/c, rad); dt 0.2 tau (the probes' Hermite error (1.1 x 0.2)^4 / 384 =
    6e-6 relative)."""
    tmp = tmp_path_factory.mktemp("btrig")
    path = tmp / "bt.toml"
    path.write_text(Rotor.paper(5).to_toml().replace("[structure]\n", "[structure]\n" + BENDING)
                    + RIG)
    prefix = tmp / "bt"
    done = subprocess.run(
        [sys.executable, "-m", "detune_sim.cli", "run", str(path), "--tip-timing",
         "0,37,95,162", "--duration", str(DURATION), "--dt", "0.2", "--amplitude", "1e-4",
         "--out", str(prefix), "--json"], cwd=ROOT, capture_output=True, text=True,
        timeout=600, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert done.returncode == 0, done.stderr
    return prefix, json.loads(done.stdout)


def test_bending_run_mcap_deflections_are_what_the_probes_see_of_h_and_alpha(bending_run):
    """The MCAP's /tip_timing topics (one message per revolution each), and their deflections
    against u = ((s - x0) alpha - h) c / cos xi of the parts' motion at the arrival times
    (cubic Hermite on the parts' rates), in the revolutions whose deflections stay below
    150 um (the second order, alpha tan xi relative with |alpha| < 3e-3 there, is below 0.8 um:
    < 1 % of the noise's variance): the residual is the probe noise, sqrt(5^2 + (0.01 us x
    328.8 m/s)^2) = 5.98 um (the std of ~4600 samples to 1 %); without the plunge term it is
    more than twice that (15.6 um measured)."""
    prefix, out = bending_run
    with open(prefix.with_suffix(".mcap"), "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c.id for c in summary.channels.values()}
    counts = summary.statistics.channel_message_counts
    assert all(counts[channels[t]] == REVOLUTIONS for t in TIP_TIMING_TOPICS)
    data = read_tip_timing(prefix.with_suffix(".mcap"))
    parts = load_parts(f"{prefix}.parts")
    rotor = out["tip_timing"]["rig"]
    assert rotor["tip_speed_m_s"] == pytest.approx(TIP_SPEED, rel=1e-12)
    x0, c = 0.3275, 0.05                                  # case 5, the rig's chord
    t = parts["time_s"]
    blade = np.broadcast_to(np.arange(N), data.toa_s.shape)

    def at(y, rate):            # blade j's motion at its arrivals, (R, P, N)
        return np.stack([CubicHermiteSpline(t, y[:, j], rate[:, j])(data.toa_s[..., j])
                         for j in range(N)], axis=-1)

    alpha = at(parts["angle"], parts["velocity"])
    h = at(parts["bending"], parts["bending_velocity"])
    assert alpha.shape == blade.shape
    plunge_um = -1e6 * h * c / np.cos(XI)
    u_um = 1e6 * (0.9 - x0) * alpha * c / np.cos(XI) + plunge_um
    small = np.abs(u_um).reshape(REVOLUTIONS, -1).max(axis=1) < 150.0
    assert small.sum() >= 90 and np.abs(alpha[small]).max() < 3e-3
    resid = (data.deflection_um - u_um)[small]
    noise = np.hypot(5.0, 0.01 * TIP_SPEED)
    assert abs(resid.mean()) < 0.5                         # 3 x 6 um / sqrt(4600) = 0.27
    assert resid.std() == pytest.approx(noise, rel=0.05)
    assert (data.deflection_um - u_um + plunge_um)[small].std() > 2 * noise


def test_bending_run_identifies_the_least_stable_bending_mode(bending_run):
    """The least-stable mode is a bending mode (84 % of its energy; 58 % of its tip deflection
    at the probes, which the summary says).  Tolerance: bench/bench_tiptiming_bending.py over 8
    noise seeds at R = 120 gives |d - d_model| rms 5.0e-6 for a reported standard error of
    4.2e-6 (max 9.6e-6): the error is the probe noise's, so 5 standard errors (and the torsion
    study's acceptance max(10 %, 2e-4), of which it is a tenth)."""
    _, out = bending_run
    tt = out["tip_timing"]
    assert tt["revolutions"] == tt["revolutions_written"] == REVOLUTIONS
    eig = max(out["modes"], key=lambda m: m["damping_eig"])
    assert eig["label"] == "beta=+120/2 (bending 84 %)" and eig["bending_share"] > 0.5
    model = tt["model_mode"]
    assert model["least_stable_right"] and eig["label"].startswith(model["label"] + " ")
    assert 0.5 < model["tip_bending_share"] < 0.7
    least = tt["verdict"]["least_stable"]
    assert (2 * least["ibpa_deg"] - 120) % 360 == pytest.approx(0, abs=1e-9)
    err = abs(least["damping"] - eig["damping_eig"])
    assert err <= 5 * least["damping_std"] and least["damping_std"] < 1e-5
    assert err <= max(0.1 * abs(eig["damping_eig"]), 2e-4)
    assert least["frequency"] == pytest.approx(eig["frequency_eig"], abs=5 * least["frequency_std"])
    assert tt["verdict"]["stable"] is False and out["verdict"]["stable"] is False
    said = [w for w in out["warnings"] if "bending (plunge)" in w]
    assert said and "beta=+120/2" in said[0] and "58 % bending" in said[0]
    assert _tip_timing_line(tt).endswith("its tip deflection 58 % bending")


def test_btt_analyse_of_the_bending_run_log_says_what_the_run_said(bending_run):
    prefix, out = bending_run
    done = subprocess.run([sys.executable, "-m", "detune_sim.cli", "btt", "analyse",
                           str(prefix.with_suffix(".mcap")), "--json"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    said = json.loads(done.stdout)
    assert said["modes"] == out["tip_timing"]["modes"]
    assert said["verdict"] == out["tip_timing"]["verdict"]
