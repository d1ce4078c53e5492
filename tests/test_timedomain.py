"""Time-domain model: rational fit, state space against independent frequency-domain roots,
exact discretisation, excitations, streaming simulator."""
import detune_sim  # noqa: F401  (first: it sets one BLAS thread before numpy loads)
import numpy as np
import pytest
from numpy.polynomial import Polynomial
from numpy.testing import assert_allclose
from scipy.linalg import solve_continuous_lyapunov
from scipy.optimize import brentq

from detune_sim import stability
from detune_sim.stability import AERO_FACTOR
from detune_sim.rotor import RotorStructure
from detune_sim.timedomain import (BladeState, EngineOrderForcing, Kick, Scales,
                                   Simulator, Stepper, build_state_space, fit_rotor, pluck,
                                   random_state, simulate, travelling_wave)
from detune_sim.timedomain.integrate import BlockStepper
from detune_sim.timedomain.rfa import aero_period, group_matrices
from detune_sim.timedomain.vectfit import vector_fit
from detune_sim.timedomain.synthetic import Influence, SyntheticAero, demo_aero

N = 12
TUNED = RotorStructure.tuned(N)
DAMPED = RotorStructure.tuned(N, damping=0.003)
DETUNED = RotorStructure.alternate(N, 0.08)


def exact_fit(aero, band=(0.2, 3.0), period=None):
    """Per-group fit with as many poles as the synthetic aerodynamics have lag roots."""
    k = np.linspace(*band, 57)
    a = aero(k)
    return fit_rotor(k, a, period or aero_period(a), orders=(aero.lag_roots.size,), tol=0.0)


def exact_roots(structure, aero, k_ref, period):
    """Independent eigenvalues s (1/tau) of the synthetic rotor: for each cell phase beta the
    P x P determinant of I (s^2 + 2 g kappa s + kappa^2) - (8/pi) A_beta(s), cleared of the lag
    denominators, is a polynomial; its roots near the blade frequencies."""
    lags = aero.lag_roots
    den = Polynomial.fromroots(-lags)
    inertia, kappa = structure.inertia, structure.freq_ratio * k_ref
    out = []
    for beta in 2 * np.pi * np.arange(N // period) / (N // period):
        z = [[Polynomial([0j]) for _ in range(period)] for _ in range(period)]
        for j in range(period):
            z[j][j] += inertia[j] * Polynomial([kappa[j] ** 2, 2 * structure.damping[j] * kappa[j],
                                                1.0]) * den
        for t in aero.terms:
            for j in range(period):
                if t.parity is not None and j % 2 != t.parity:
                    continue
                cell, local = divmod(j + t.offset, period)
                entry = Polynomial([t.a, t.b, t.c]) * den
                if t.d:
                    entry += t.d * Polynomial.fromroots(-lags[lags != t.e])
                z[j][local] -= AERO_FACTOR * np.exp(1j * beta * cell) * entry
        det = z[0][0] if period == 1 else z[0][0] * z[1][1] - z[0][1] * z[1][0]
        r = det.roots()
        out += list(r[r.imag > 0.5 * kappa.min()])
    return np.array(out)


# ------------------------------------------------------------------ rational fit

def test_vector_fit_recovers_known_poles_and_residues():
    """A 2 x 2 rational function with 3 complex poles, sampled on a two-sided band."""
    rng = np.random.default_rng(2)
    poles = np.array([-0.05 + 0.9j, -0.2 - 1.3j, -0.4 + 0.1j])
    res = rng.standard_normal((3, 2, 2)) + 1j * rng.standard_normal((3, 2, 2))
    const, lin = rng.standard_normal((2, 2)) + 0j, 0.1j * rng.standard_normal((2, 2))
    k = np.concatenate([np.linspace(-1.6, -0.6, 40), np.linspace(0.6, 1.6, 40)])
    h = const + 1j * k[:, None, None] * lin + np.einsum("kj,jab->kab",
                                                        1 / (1j * k[:, None] - poles), res)
    f = vector_fit(1j * k, h, 3, linear=True)
    order = np.argsort(f.poles.imag)
    assert_allclose(f.poles[order], poles[np.argsort(poles.imag)], rtol=1e-9)
    assert_allclose(f.residues[order], res[np.argsort(poles.imag)], rtol=1e-8)
    s = np.array([0.3 + 0.2j, -0.1 + 2.0j])                 # off the sampled axis
    assert_allclose(f(s), const + s[:, None, None] * lin
                    + np.einsum("kj,jab->kab", 1 / (s[:, None] - poles), res), rtol=1e-8)


def test_vector_fit_flips_unstable_poles():
    k = np.linspace(0.5, 1.5, 60)
    h = (1.0 / (1j * k - (0.05 + 1.0j)))[:, None, None]     # a pole in the right half-plane
    f = vector_fit(1j * k, h, 2)
    assert np.all(f.poles.real < 0)


def test_vector_fit_keeps_fixed_poles_and_recovers_the_free_ones():
    """Five poles, two of them given as fixed: the three free ones are relocated onto the true
    poles and every residue is recovered."""
    rng = np.random.default_rng(4)
    poles = np.array([-0.05 + 0.9j, -0.2 - 1.3j, -0.4 + 0.1j, -0.01 + 1.2j, -0.3 + 1.25j])
    res = rng.standard_normal((5, 2, 2)) + 1j * rng.standard_normal((5, 2, 2))
    k = np.concatenate([np.linspace(-1.6, -0.6, 50), np.linspace(0.6, 1.6, 50)])
    h = 0.5 + np.einsum("kj,jab->kab", 1 / (1j * k[:, None] - poles), res)
    f = vector_fit(1j * k, h, 3, fixed=poles[3:])
    assert f.n_poles == 5
    assert_allclose(f.poles[3:], poles[3:], rtol=0, atol=0)          # kept as given
    free = f.poles[:3][np.argsort(f.poles[:3].imag)]
    assert_allclose(free, poles[:3][np.argsort(poles[:3].imag)], rtol=1e-9)
    assert_allclose(f.residues[3:], res[3:], rtol=1e-8)
    with pytest.raises(ValueError, match="Re p < 0"):
        vector_fit(1j * k, h, 3, fixed=[0.01 + 1j])


def test_branch_cut_leaning_away_continues_the_square_root():
    """G(s) = sqrt(s - i k_cr) + a pole: the continuation from the axis below k_cr into
    Re s < 0 is the principal branch there.  Fitted on the axis (samples as plan.fit_aero takes them),
    with the fixed poles of a cut leaning away from the evaluation points (+1), the model's
    value at mode-like points (damping 0.005-0.02, 0.005-0.02 below k_cr) converges to it with
    the free poles (measured 1.6e-4, 4.8e-5, 5.9e-6 relative at 6, 10, 14); a cut leaning
    towards them leaves them on the other sheet (errors 0.06-0.12 at every order)."""
    from detune_sim.timedomain.rfa import CLUSTER, DK, NEEDLE_RESOLVED, branch_poles
    kc = 0.93

    def g(s):
        return np.sqrt(s - 1j * kc) + 0.3 / (s - (-0.05 + 0.8j))

    k = np.unique(np.round(np.concatenate([np.arange(0.74, 1.12, DK), kc - CLUSTER,
                                           kc + CLUSTER]), 12))
    k = k[np.abs(k - kc) >= NEEDLE_RESOLVED * (1 - 1e-9)]
    h = g(1j * k)[:, None, None]
    points = np.array([-0.0084 + 1j * (kc - 0.005), -0.02 + 1j * (kc - 0.01),
                       -0.005 + 1j * (kc - 0.02)])
    cut = branch_poles(kc, +1)
    assert np.all(cut.real < 0) and np.all(cut.imag > kc)            # leaning up and left
    assert_allclose(branch_poles(-kc, -1), np.conj(cut))               # the mirror side
    errors = []
    for n in (6, 10, 14):
        f = vector_fit(1j * k, h, n, linear=True, fixed=cut)
        errors.append(np.max(np.abs(f(points)[:, 0, 0] - g(points)) / np.abs(g(points))))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 3e-5
    f = vector_fit(1j * k, h, 14, linear=True, fixed=branch_poles(kc, -1))
    assert np.abs(f(1j * k)[:, 0, 0] - h[:, 0, 0]).max() < 1e-8        # as good on the axis
    assert np.min(np.abs(f(points[:2])[:, 0, 0] - g(points[:2])) / np.abs(g(points[:2]))) > 1e-2


@pytest.mark.parametrize("period", [1, 2])
def test_rotor_fit_reproduces_exactly_rational_matrix(period):
    aero = demo_aero(N, period)
    fit = exact_fit(aero)
    assert fit.period == period and fit.max_error < 1e-10
    s = np.array([-0.2 + 0.7j, 0.05 + 2.5j, 1.3j, -1.1j])    # off the fitted axis, negative k
    assert_allclose(fit(s), aero.at_s(s), rtol=0, atol=1e-10)
    for g in fit.groups:                                     # the lag roots are the poles
        assert_allclose(np.sort(g.fit.poles.real), -np.sort(aero.lag_roots)[::-1], rtol=1e-8)


def test_rotor_fit_of_period_one_aerodynamics_in_pairs():
    """A uniform cascade with an alternating structure is fitted in pair groups: same A."""
    aero = demo_aero(N, 1)
    fit = exact_fit(aero, period=2)
    assert fit.period == 2
    s = np.array([0.9j, -0.1 + 1.2j])
    assert_allclose(fit(s), aero.at_s(s), rtol=0, atol=1e-10)


def test_rotor_fit_error_of_non_rational_matrix_is_reported():
    """A pure delay exp(-0.6 i k) is not rational: the error on a fine grid lies between the
    fit's error at its samples and 1.5 x the held-out estimate (fit on half the samples, checked
    on the others; measured 1.27 x at 1 pole), and falls as poles are added."""
    def aero(k):
        k = np.atleast_1d(k)[:, None, None]
        return (-0.3 + 0.2j * k) * np.exp(-0.6j * k) * np.eye(4) + 0.1
    k = np.linspace(0.8, 1.2, 41)
    errors = []
    for n in (1, 3):
        fit = fit_rotor(k, aero(k), 1, orders=(n,), tol=0.0)
        dense = np.linspace(0.8, 1.2, 801)
        err = np.abs(fit(1j * dense) - aero(dense)).max() / np.abs(aero(k)).max()
        assert fit.max_error <= err <= 1.5 * fit.held_out_error
        errors.append(err)
    assert errors[1] < errors[0] / 10


def test_rotor_fit_rejects_bad_input():
    a = demo_aero(N)(np.linspace(0.5, 1.5, 11))
    with pytest.raises(ValueError, match="increasing"):
        fit_rotor(np.linspace(1.5, 0.5, 11), a, 1)
    with pytest.raises(ValueError, match="period"):
        fit_rotor(np.linspace(0.5, 1.5, 11), a, 3)
    with pytest.raises(ValueError, match="need k"):
        fit_rotor(np.linspace(0.5, 1.5, 11), a[:, :3], 1)


# ------------------------------------------------------------------ eigenvalues

@pytest.mark.parametrize("structure, period", [(TUNED, 1), (DAMPED, 1), (DETUNED, 2),
                                               (TUNED, 2)])
def test_state_space_eigenvalues_match_exact_frequency_domain_roots(structure, period):
    aero = demo_aero(N, period)
    k_ref = 0.9
    model = build_state_space(structure, exact_fit(aero), k_ref)
    assert model.period == period
    modes = model.modes()
    assert modes.selection == "roots"             # the continued p-k roots, all eigenvalues
    assert_allclose(np.sort_complex(model.seeds), np.sort_complex(modes.s), rtol=1e-9)
    exact = exact_roots(structure, aero, k_ref, period)
    assert exact.size == N
    gap = np.abs(modes.s[:, None] - exact[None, :]).min(axis=1)
    assert gap.max() < 1e-9 * k_ref                      # |p_state_space - p_exact|
    assert len(set(modes.labels)) == N


def test_p_k_agrees_at_the_flutter_boundary_and_nearly_elsewhere():
    """p-k (detune_sim.stability, A at real k) is exact at d = 0 only; the extra aerodynamic
    damping b = -0.05 puts the boundary of the sigma = +30 deg mode inside k_ref in (1, 2.5)."""
    aero = SyntheticAero(N, demo_aero(N).terms + (Influence(0, b=-0.05),))
    fit = exact_fit(aero)

    def d_state_space(k_ref):
        return build_state_space(TUNED, fit, k_ref).modes().p.real.max()

    def d_p_k(k_ref):
        return stability.p_k_method(TUNED, aero, k_ref).damping.max()

    k_ss = brentq(d_state_space, 1.0, 2.5, xtol=1e-12)
    k_pk = brentq(d_p_k, 1.0, 2.5, xtol=1e-12)
    assert_allclose(k_ss, k_pk, rtol=1e-7)
    modes = build_state_space(TUNED, fit, 1.0).modes()
    pk = stability.p_k_method(TUNED, aero, 1.0)
    order = np.argsort(pk.ibpa_deg)
    assert_allclose(modes.p.real, pk.damping[order], rtol=0, atol=1e-4)
    assert_allclose(modes.p.imag, pk.frequency[order], rtol=0, atol=1e-3)


def test_rejects_inconsistent_model():
    with pytest.raises(ValueError, match="blades"):
        build_state_space(RotorStructure.tuned(6), exact_fit(demo_aero(N)), 1.0)
    with pytest.raises(ValueError, match="k_ref"):
        build_state_space(TUNED, exact_fit(demo_aero(N)), 0.0)


# ------------------------------------------------------------------ discretisation

def test_block_stepper_equals_plain_recursion():
    model = build_state_space(DETUNED, exact_fit(demo_aero(N, 2)), 1.0)
    st = Stepper.from_matrices(model.a, model.b, model.c, model.d, 0.05)
    rng = np.random.default_rng(3)
    x0 = rng.standard_normal(st.phi.shape[0])
    n = 3 * st.block + 5                                  # partial last block
    u = rng.standard_normal((n, N))
    y, x_end = st.run(x0, u, n)
    x, ys = x0, []
    for k in range(n):
        x = st.phi @ x + st.gamma @ u[k]
        ys.append(st.c @ x + st.d @ u[k])
    assert_allclose(y, np.array(ys), rtol=0, atol=1e-12 * np.abs(ys).max())
    assert_allclose(x_end, x, rtol=0, atol=1e-12 * np.abs(x).max())
    y_free, _ = st.run(x0, None, n)
    assert_allclose(y_free, st.run(x0, np.zeros((n, N)), n)[0], atol=1e-15)
    y5, x5 = st.run(x0, u[:5], 5)                          # short call (live use): own path
    assert_allclose(y5, np.array(ys[:5]), rtol=0, atol=1e-12 * np.abs(ys).max())
    # the block stepper in the cell-phase basis: the same outputs from the same blade state
    blocks = BlockStepper.from_model(model, 0.05)
    angle, rate = rng.standard_normal(N), rng.standard_normal(N)
    xb = blocks.initial_state(angle, rate) + blocks.impulse(0.3 * (np.arange(N) == 5))
    xd = np.concatenate([angle, rate, np.zeros(model.n_states - 2 * N)]) + model.b[:, 5] * 0.3
    yb, xb_end = blocks.run(xb, u, n)
    yd, xd_end = st.run(xd, u, n)
    assert_allclose(yb, yd, rtol=0, atol=1e-12 * np.abs(yd).max())
    assert_allclose(blocks.output(xb_end), model.c @ xd_end, rtol=0, atol=1e-12 * np.abs(yd).max())


@pytest.mark.parametrize("structure, period", [(TUNED, 1), (DETUNED, 2)])
def test_block_form_has_the_dense_eigenvalues(structure, period):
    model = build_state_space(structure, exact_fit(demo_aero(N, period)), 1.0)
    assert model.basis is not None
    dense = np.sort_complex(np.linalg.eigvals(model.a))
    blocks = np.sort_complex(model.eigenvalues())
    assert_allclose(blocks, dense, rtol=0, atol=1e-10)


def test_mistuned_rotor_uses_the_dense_model():
    """Random mistuning breaks the period: the dense model, eigenvalues against exact roots of
    the full N x N problem (Newton on det from the model's own eigenvalues)."""
    from detune_sim.rotor import random_mistuning
    structure = random_mistuning(N, 0.02, seed=3)
    aero = demo_aero(N)
    model = build_state_space(structure, exact_fit(aero), 1.0)
    assert model.basis is None
    modes = model.modes()
    inertia, kappa = structure.inertia, structure.freq_ratio

    def det_matrix(s):
        return np.diag(inertia * (s ** 2 + kappa ** 2)) - AERO_FACTOR * aero.at_s(s)
    for s0 in modes.s:                                       # smallest singular value ~ 0
        sv = np.linalg.svd(det_matrix(s0), compute_uv=False)
        assert sv[-1] < 1e-9 * sv[0]
    assert len(set(modes.labels)) == N


def test_free_response_is_independent_of_dt():
    """Exact discretisation: samples of a free response agree for any dt to rounding."""
    fit = exact_fit(demo_aero(N))
    angles = []
    for dt in (0.1, 0.025):
        sim = Simulator(TUNED, fit, 1.0, dt)
        sim.reset(pluck(N, 3, 0.01))
        sim.kick(5, 0.2)
        angles.append(sim.step(int(round(200 / dt))).angle)
    assert_allclose(angles[1][3::4], angles[0], rtol=0, atol=1e-12)


def test_forced_response_matches_frequency_domain_and_converges_with_dt():
    """Engine-order 3 forcing of the damped tuned rotor: steady state is the backward wave
    sigma = -90 deg with amplitude [I (kappa^2 - w^2 + 2 i g kappa w) - 8/pi A(i w)]^-1 8/pi F."""
    aero = demo_aero(N)
    force = EngineOrderForcing(engine_order=3, amplitude=0.01, frequency=1.004)
    k_ref, w = 1.0, 1.004
    z = (np.diag(DAMPED.inertia * (k_ref ** 2 - w ** 2 + 2j * 0.003 * k_ref * w))
         - AERO_FACTOR * aero.at_s(1j * w))
    alpha = np.linalg.solve(z, AERO_FACTOR * 0.01 * np.exp(-0.5j * np.pi * np.arange(N)))
    amplitude = []
    for dt in (0.1, 0.05):
        sim = Simulator(DAMPED, exact_fit(aero), k_ref, dt, forcing=force)
        sim.step(int(round(1500 / dt)))                   # transients decay by exp(-26)
        block = sim.step(int(round(2 * np.pi / w / dt)) * 8)
        expected = np.real(alpha[None, :] * np.exp(1j * w * block.tau[:, None]))
        assert_allclose(block.angle, expected, rtol=0, atol=2e-3 * np.abs(alpha).max())
        amplitude.append(np.abs(block.angle).max())
    assert abs(amplitude[0] - amplitude[1]) < 1e-3 * amplitude[1]


def test_white_noise_variance_matches_lyapunov_and_not_dt():
    """Moment noise of intensity S: stationary angle variance from A P + P A^T + S B B^T = 0."""
    s_int = 1e-4
    fit = exact_fit(demo_aero(N))
    model = build_state_space(DAMPED, fit, 1.0)
    p = solve_continuous_lyapunov(model.a, -s_int * model.b @ model.b.T)
    expected = np.trace(p[:N, :N]) / N
    for dt in (0.2, 0.1):                                 # sampling scatter ~5 % (4 seeds)
        sim = Simulator(DAMPED, fit, 1.0, dt, seed=11)
        sim.step(int(2000 / dt), noise_intensity=s_int)
        measured = np.mean(sim.step(int(30000 / dt), noise_intensity=s_int).angle ** 2)
        assert abs(measured / expected - 1) < 0.15


# ------------------------------------------------------------------ growth and decay

@pytest.mark.parametrize("sigma_deg", [30.0, -90.0])
def test_travelling_wave_grows_or_decays_at_the_eigenvalue_rate(sigma_deg):
    sim = Simulator(TUNED, exact_fit(demo_aero(N)), 1.0, 0.05)
    mode = {m.label: m for m in sim.eigen_modes()}[f"sigma={sigma_deg:+.4g}"]
    wave0 = 0.01 * np.exp(1j * np.deg2rad(sigma_deg) * np.arange(N))
    s = complex(mode.damping, mode.frequency)             # k_ref = 1: s = p
    sim.reset(BladeState(wave0.real, (s * wave0).real))   # the mode's own wave, lags at rest
    block = sim.step(8000)                                # 400 tau: 0.4 .. 6 e-folds
    m = int(round(sigma_deg / 360 * N)) % N
    wave = np.abs(np.fft.fft(block.angle, axis=1)[:, m]) / N
    late = block.tau > 50                                 # after the lag-state transient
    slope = np.polyfit(block.tau[late], np.log(wave[late]), 1)[0]
    assert_allclose(slope, mode.damping, rtol=2e-3)
    assert (wave[-1] > wave[0]) == (mode.damping > 0)


# ------------------------------------------------------------------ simulator

def test_streaming_equals_batch_and_kicks_are_impulses():
    fit = exact_fit(demo_aero(N))
    sim = Simulator(TUNED, fit, 1.0, 0.05)
    sim.reset(pluck(N, 0, 0.01))
    parts = [sim.step(n) for n in (7, 100, 1000)]
    sim.kick(4, 0.3)
    parts.append(sim.step(500))
    rec = simulate(TUNED, fit, 1.0, 0.05, 1607 * 0.05, initial=pluck(N, 0, 0.01),
                   kicks=[Kick(1107 * 0.05, 4, 0.3)])
    assert_allclose(rec.angle[1:], np.concatenate([p.angle for p in parts]), atol=1e-15)
    assert_allclose(rec.tau[1:], np.concatenate([p.tau for p in parts]), rtol=1e-15)
    # a kick is the response to a moment impulse: rate jump (8/pi) M_eff^-1 e_j J
    jump = sim.model.b[N:2 * N, 4] * 0.3
    assert_allclose(jump[4], AERO_FACTOR * 0.3 / TUNED.inertia[4], rtol=0.02)


def test_record_units_and_contents():
    scales = Scales(chord_m=0.1, speed_m_s=400.0, density_kg_m3=1.2)
    fit = exact_fit(demo_aero(N))
    rec = simulate(TUNED, fit, 1.0, 0.05, 10.0, initial=pluck(N, 2, 0.01), scales=scales)
    ref = simulate(TUNED, fit, 1.0, 0.05, 10.0, initial=pluck(N, 2, 0.01))
    assert rec.angle.shape == (201, N) and rec.n_blades == N
    assert_allclose(rec.time_s, rec.tau * 0.1 / 400.0)
    assert_allclose(rec.velocity, ref.velocity * 400.0 / 0.1)
    assert_allclose(rec.moment, ref.moment * 0.5 * 1.2 * 400.0 ** 2 * 0.1 ** 2)
    assert rec.moment_unit == "N m/m" and ref.moment_unit == "C_M"
    assert rec.params["fit"]["max_error"] < 1e-10 and rec.params["period"] == 1
    assert [m.label for m in rec.modes_eig] == [m.label for m in ref.modes_eig]
    assert_allclose(rec.angle[0, 2], 0.01)


def test_moment_output_is_the_aerodynamic_moment():
    aero = demo_aero(N)
    sim = Simulator(TUNED, exact_fit(aero), 1.0, 0.05)
    sim.reset(travelling_wave(N, 60.0, 0.01, 1.0))
    sim.step(4000)                                       # lag states settled on the wave
    block = sim.step(200)
    mode = {m.label: m for m in sim.eigen_modes()}["sigma=+60"]
    s = 1.0 * complex(mode.damping, mode.frequency)
    cm = aero.at_s(s)[0] @ np.exp(1j * np.pi / 3 * np.arange(N))   # C_M(sigma, s) of the wave
    q = np.fft.fft(block.angle, axis=1)[:, 2]
    qm = np.fft.fft(block.moment, axis=1)[:, 2]
    assert_allclose(qm / q, cm, rtol=2e-3)


@pytest.mark.parametrize("kwargs, match", [
    ({"dt_tau": 2.0}, "too coarse.*dt_tau <="),
    ({"dt_tau": -0.1}, "dt_tau must be"),
    ({"duration_tau": 0.0}, "duration_tau"),
    ({"initial": BladeState(np.zeros(5), np.zeros(5))}, "initial_state has 5 blades"),
    ({"kicks": [Kick(1.0, 12, 0.1)]}, r"blade must be an integer in \[0, 11\]"),
    ({"kicks": [Kick(50.0, 1, 0.1)]}, "kick tau"),
    ({"noise_intensity": -1.0}, "noise_intensity"),
    ({"forcing": EngineOrderForcing(2, 0.1, frequency=9.0), "dt_tau": 0.1}, "engine-order"),
    ({"band": (1.2, 2.0)}, "band must contain"),
])
def test_simulate_rejects_bad_parameters(kwargs, match):
    args = {"dt_tau": 0.05, "duration_tau": 10.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(TUNED, demo_aero(N), 1.0, args.pop("dt_tau"), args.pop("duration_tau"), **args)


def test_initial_conditions():
    wave = travelling_wave(N, 30.0, 0.01, 1.2)              # alpha_n = 0.01 cos(1.2 tau + n pi/6)
    assert_allclose(wave.angle, 0.01 * np.cos(np.pi / 6 * np.arange(N)), atol=1e-15)
    assert_allclose(wave.rate, -0.012 * np.sin(np.pi / 6 * np.arange(N)), atol=1e-15)
    q = np.fft.fft(wave.angle - 1j * wave.rate / 1.2) / N   # complex amplitude: sigma = +30 deg
    assert_allclose(np.abs(q), 0.01 * (np.arange(N) == 1), atol=1e-15)
    a, b = random_state(N, 0.01, seed=4), random_state(N, 0.01, seed=4)
    assert_allclose(a.angle, b.angle) and assert_allclose(a.rate, b.rate)
    assert np.all(a.angle != random_state(N, 0.01, seed=5).angle)
    assert_allclose(pluck(N, 3, 0.02).angle, 0.02 * (np.arange(N) == 3))


def test_excitations_reject_bad_values():
    with pytest.raises(ValueError, match="angle"):
        BladeState(np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="blade must be"):
        pluck(N, 12, 0.01)
    with pytest.raises(ValueError, match="engine_order"):
        EngineOrderForcing(1.5, 0.1)
    sim = Simulator(TUNED, exact_fit(demo_aero(N)), 1.0, 0.05)
    with pytest.raises(ValueError, match="n_steps"):
        sim.step(0)
