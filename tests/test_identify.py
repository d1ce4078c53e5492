"""Modal identification from blade angles against the model's eigenvalues."""
import detune_sim  # noqa: F401  (first: it sets one BLAS thread before numpy loads)
import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.identify import (ModalBasis, damping_track, identify_decay, identify_noise,
                                 label_modes)
from detune_sim.rotor import RotorStructure
from detune_sim.stability import AERO_FACTOR
from detune_sim.timedomain import Simulator, fit_rotor, pluck
from detune_sim.timedomain.rfa import aero_period
from detune_sim.timedomain.synthetic import demo_aero

N, DT = 12, 0.05
CASES = {"tuned": (RotorStructure.tuned(N), 1), "detuned": (RotorStructure.alternate(N, 0.08), 2),
         "aero-detuned": (RotorStructure.tuned(N), 2)}


def simulator(case, k_ref=1.0, damping=0.0, seed=None):
    structure, period = CASES[case]
    structure = RotorStructure(structure.mass_ratio, structure.r_alpha, structure.freq_ratio,
                               np.full(N, damping))
    aero = demo_aero(N, period)
    k = np.linspace(0.2, 3.0, 57)
    a = aero(k)
    fit = fit_rotor(k, a, 2 if period == 2 or not structure.repeats(1) else aero_period(a),
                    orders=(aero.lag_roots.size,), tol=0.0)
    return Simulator(structure, fit, k_ref, DT, seed=seed)


def by_label(modes):
    return {m.label: m for m in modes}


def assert_close_to_model(found, model, rel=0.02, floor=1e-4):
    """Acceptance: |d - d_eig| and |nu - nu_eig| <= max(rel |d_eig|, floor) (2 %, 1e-4)."""
    model = by_label(model)
    assert [m.label for m in found] == list(model)
    for m in found:
        e = model[m.label]
        tol = max(rel * abs(e.damping), floor)
        assert abs(m.damping - e.damping) <= tol and abs(m.frequency - e.frequency) <= tol, m


@pytest.mark.parametrize("case", list(CASES))
def test_clean_decay_matches_eigenvalues(case):
    sim = simulator(case, k_ref=0.8)
    sim.reset(pluck(N, 0, 0.01))
    angle = sim.step(100_000).angle
    found = identify_decay(angle, DT, 0.8, ModalBasis.travelling_waves(N, sim.model.period))
    assert_close_to_model(found, sim.eigen_modes(), rel=1e-6, floor=1e-9)
    assert all(m.damping_std < 1e-8 for m in found)


def test_modal_filter_on_model_shapes():
    sim = simulator("detuned")
    sim.reset(pluck(N, 5, 0.01))
    angle = sim.step(50_000).angle
    found = identify_decay(angle, DT, 1.0, ModalBasis.from_shapes(sim.modes.shapes,
                                                                 sim.modes.labels))
    assert_close_to_model(found, sim.eigen_modes(), rel=1e-6, floor=1e-9)


def test_growing_record_and_measurement_noise():
    """Unstable modes (d > 0) in a record with 1 % sensor noise: the error stays inside the
    reported uncertainty (4 sigma) and the paper's tolerance."""
    sim = simulator("tuned")
    sim.reset(pluck(N, 0, 0.01))
    angle = sim.step(60_000).angle
    angle += 1e-4 * np.random.default_rng(5).standard_normal(angle.shape)
    found = identify_decay(angle, DT, 1.0)
    model = by_label(sim.eigen_modes())
    assert any(model[m.label].damping > 0 for m in found)
    for m in found:
        err = abs(m.damping - model[m.label].damping)
        assert err <= 4 * m.damping_std and err <= max(0.02 * abs(model[m.label].damping), 1e-4)


@pytest.mark.parametrize("case", ["tuned", "detuned"])
def test_white_noise_within_confidence_band(case):
    """Stable rotor (g = 0.003) under white-noise moments, 1e4 tau (~1600 periods): the model
    damping lies inside the 95 % band d +- 2.36 std for most modes (coverage measured over 10
    seeds: 0.90-0.94), every error is below 0.008 (rms 2e-3) and the band half-width below 0.01."""
    sim = simulator(case, damping=0.003, seed=1)
    sim.step(20_000, noise_intensity=1e-4)
    angle = sim.step(200_000, noise_intensity=1e-4).angle
    found = identify_noise(angle, DT, 1.0, ModalBasis.travelling_waves(N, sim.model.period))
    model = by_label(sim.eigen_modes())
    z = np.array([(m.damping - model[m.label].damping) / m.damping_std for m in found])
    assert np.mean(np.abs(z) < 2.36) >= 0.75
    assert max(abs(m.damping - model[m.label].damping) for m in found) < 0.008
    assert max(2.36 * m.damping_std for m in found) < 0.01
    for m in found:
        assert abs(m.frequency - model[m.label].frequency) < 5 * m.frequency_std + 1e-4


def test_damping_track_windows():
    sim = simulator("tuned", damping=0.003)
    sim.reset(pluck(N, 0, 0.01))
    angle = sim.step(20_000).angle
    track = damping_track(angle, DT, 1.0, window_tau=400.0, step_tau=200.0, seconds_per_tau=0.01,
                          tau0=10.0)
    assert track.damping.shape == (4, N) and track.frequency.shape == (4, N)
    assert_allclose(track.time_s, (10.0 + DT * (np.arange(4) * 4000 + 7999)) * 0.01)
    model = [m.damping for m in sim.eigen_modes()]
    assert track.labels == [m.label for m in sim.eigen_modes()]
    assert_allclose(track.damping, np.tile(model, (4, 1)), rtol=0, atol=1e-7)


def test_labels_of_model_and_basis_agree():
    for case in CASES:
        sim = simulator(case)
        basis = ModalBasis.travelling_waves(N, sim.model.period)
        assert sim.modes.labels == basis.all_labels
        labels, order = label_modes(sim.modes.shapes, sim.modes.s.imag, sim.model.period)
        assert [labels[i] for i in order] == basis.all_labels


def test_rejects_bad_input():
    angle = np.zeros((1000, N))
    with pytest.raises(ValueError, match="NaN"):
        identify_decay(np.full((1000, N), np.nan), DT, 1.0)
    with pytest.raises(ValueError, match="period must be a positive divisor"):
        ModalBasis.travelling_waves(N, 5)
    with pytest.raises(ValueError, match="basis is for 6 blades"):
        identify_decay(angle, DT, 1.0, ModalBasis.travelling_waves(6))
    with pytest.raises(ValueError, match="too short"):
        identify_decay(angle[:50], DT, 1.0)
    with pytest.raises(ValueError, match="method"):
        damping_track(angle, DT, 1.0, 10.0, method="fft")
    with pytest.raises(ValueError, match="window_tau"):
        damping_track(angle, DT, 1.0, 1e4)


def test_simulated_decay_is_the_exact_modal_solution():
    """The block-stepped free decay equals the dense model's modal solution, and identification
    recovers the model's eigenvalues from it."""
    sim = simulator("detuned")
    sim.reset(pluck(N, 0, 0.01))
    angle = np.concatenate([[sim.output()[:N]], sim.step(8000).angle])
    lam, vec = np.linalg.eig(sim.model.a)
    x0 = np.zeros(lam.size)
    x0[0] = 0.01
    exact = (np.exp(np.outer(DT * np.arange(8001), lam)) * np.linalg.solve(vec, x0)) @ vec[:N].T
    assert_allclose(angle, exact.real, rtol=0, atol=1e-12)
    found = identify_decay(angle, DT, 1.0, ModalBasis.travelling_waves(N, 2))
    assert_close_to_model(found, sim.eigen_modes(), rel=1e-6, floor=1e-9)


def test_no_overflow_or_linalg_error_on_spurious_poles():
    """Poles growing by far more than e^709 over the record (a fast non-oscillating growth, a
    lone spike) used to overflow exp(s t) and end in numpy's LinAlgError."""
    t = np.arange(3000) * 0.1
    decay = 0.01 * np.exp(-0.002 * t)[:, None] * np.cos(t[:, None] + 0.5 * np.arange(N))
    found = identify_decay(decay + 1e-3 * np.exp(3.0 * (t - t[-1]))[:, None], 0.1, 1.0)
    assert max(abs(m.damping + 0.002) for m in found) < 1e-6
    spike = np.zeros((3000, N))
    spike[0], spike[-1] = 1e-3, 1.0
    with pytest.raises(ValueError, match="oscillating modes"):
        identify_decay(spike, 0.1, 1.0)
    with pytest.raises(ValueError, match="identically zero"):
        identify_decay(np.zeros((3000, N)), 0.1, 1.0)


def test_band_keeps_a_strong_out_of_band_oscillation_from_being_taken_for_a_mode():
    """A clean record of one weakly excited mode (s = -0.001 + 1.0i, amplitude 1e-3) beside a
    strong decaying oscillation far below the blade frequencies (-0.03 + 0.7i, amplitude 1):
    by energy alone the pencil takes the strong one; with the band of the blade frequencies
    the mode comes out to rounding."""
    from detune_sim.identify import _fit_exponentials
    t = np.arange(600) * 0.7
    mode, other = -0.001 + 1.0j, -0.03 + 0.7j
    y = (1e-3 * np.exp(mode * t) + np.exp(other * t))[:, None]
    found = _fit_exponentials(y, 0.7, 1, 8, refine=True)
    assert abs(found.s[0] - other) < 1e-9
    found = _fit_exponentials(y, 0.7, 1, 8, refine=True, window=(0.82, 1.18))
    assert abs(found.s[0] - mode) < 1e-9
    with pytest.raises(ValueError, match="band"):
        identify_decay(np.ones((1000, N)), DT, 1.0, band=(1.2, 0.8))
