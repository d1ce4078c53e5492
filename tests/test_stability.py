"""detune_sim.stability against closed forms, hand-solved small systems and the block reductions."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import linear_sum_assignment

from detune_sim import stability as st
from detune_sim.conventions import wrap_deg
from detune_sim.rotor import RotorStructure

RNG = np.random.default_rng(7)


def matched(a, b):
    """b reordered to best match a (eigenvalue sets compared without relying on a sort order)."""
    rows, cols = linear_sum_assignment(np.abs(np.subtract.outer(a, b)))
    return np.asarray(b)[cols[np.argsort(rows)]]


def fourier_cm(sigma, c0, c1, c2):
    """C_M(sigma) = c0 + c1 exp(i sigma) + c2 exp(-i sigma)."""
    return c0 + c1 * np.exp(1j * sigma) + c2 * np.exp(-1j * sigma)


def wave_aero(n, q, c1=0.03, c2=0.01):
    """k-dependent circulant: Im C_M(sigma, k) = q(k) + (c1 - c2) sin(sigma) for real c1, c2."""
    sigma = st.ibpa_grid(n)
    return lambda k: st.circulant_aero(fourier_cm(sigma, -1.0 + 0.2 * k + 1j * q(k), c1, c2))


def block_aero(n, seed=3):
    """Period-2 influence matrix: A[j, l] depends on the parity of j and on l - j only."""
    rng = np.random.default_rng(seed)
    m = np.arange(n)
    h = (rng.normal(size=(2, n)) + 1j * rng.normal(size=(2, n))) * 0.3 ** np.minimum(m, n - m)
    return h[m[:, None] % 2, (m[None, :] - m[:, None]) % n]


def gamma_closed_form(inertia, stiffness, cm, k):
    return (inertia + 8.0 / (np.pi * k ** 2) * cm) / stiffness


# --------------------------------------------------------------------------- nondimensionalisation

def test_gamma_matches_dimensional_equation_of_motion():
    """Eq. (6) in SI units at omega = k U / c, solved for omega_0^2/omega^2 (omega_0 = omega_alpha)."""
    rho, chord, speed, k, mu, r, g, cm = 1.2, 0.12, 310.0, 0.9, 80.0, 0.6, 0.01, -0.7 + 0.2j
    b = chord / 2
    omega = k * speed / chord
    inertia_si = mu * np.pi * rho * b ** 2 * r ** 2 * b ** 2
    moment = 0.5 * rho * speed ** 2 * chord ** 2 * cm
    gamma_si = (1.0 + moment / (inertia_si * omega ** 2)) / (1.0 + 2j * g)
    result = st.k_method(RotorStructure.tuned(1, mu, r, g), np.array([[cm]]), k)
    assert_allclose(result.gamma, [gamma_si], rtol=1e-12)
    assert_allclose(result.p, [1j / np.sqrt(gamma_si)], rtol=1e-12)


def test_single_blade_closed_form():
    mu, r, g, f, k, cm = 30.0, 0.45, 0.02, 1.07, 0.8, -0.9 + 0.35j
    structure = RotorStructure.from_frequencies([f], mass_ratio=mu, r_alpha=r, damping=g)
    result = st.k_method(structure, np.array([[cm]]), k)
    inertia = mu * r ** 2
    gamma = gamma_closed_form(inertia, (1 + 2j * g) * inertia * f ** 2, cm, k)
    p = 1j / np.sqrt(gamma)
    assert_allclose(result.gamma, [gamma], rtol=1e-12)
    assert_allclose([result.damping[0], result.frequency[0]], [p.real, p.imag], rtol=1e-12)
    assert result.frequency[0] > 0
    assert_allclose(result.k_ref, [k / p.imag], rtol=1e-12)


def test_no_aero_gives_structural_damping():
    """A = 0: p = i f sqrt(1 + 2ig), so d = -f Im sqrt(1 + 2ig) (~ -f g) and nu = f Re sqrt(1 + 2ig)."""
    f = np.array([0.9, 1.0, 1.15])
    g = np.array([0.0, 0.01, 0.05])
    structure = RotorStructure.from_frequencies(f, mass_ratio=[50.0, 80.0, 120.0], damping=g)
    result = st.k_method(structure, np.zeros((3, 3)), 1.3)
    root = np.sqrt(1 + 2j * g)
    assert_allclose(matched(f * root.real, result.p.imag), f * root.real, rtol=1e-12)
    assert_allclose(np.sort(result.damping), np.sort(-f * root.imag), atol=1e-14)
    assert_allclose(np.sort(result.damping), np.sort(-f * g), rtol=5e-3, atol=1e-15)   # d ~ -f g


def test_small_aero_limit():
    """Weak aero (large mu): d = f (4 Im C_M / (pi k^2 mu r^2) - g) to first order."""
    n, mu, r, g, k = 6, 2e4, 0.5, 2e-4, 1.1
    sigma = st.ibpa_grid(n)
    cm = fourier_cm(sigma, -0.8 + 0.3j, 0.2 - 0.1j, 0.05 + 0.15j)
    result = st.solve_traveling_waves(RotorStructure.tuned(n, mu, r, g), cm, k)
    first_order = 4 * cm.imag / (np.pi * k ** 2 * mu * r ** 2) - g
    expected = first_order[np.round(result.ibpa_deg / 60).astype(int) % n]
    assert_allclose(result.damping, expected, rtol=1e-2)


@pytest.mark.parametrize("mu", [0.3, 3.0, 30.0, 3000.0])
def test_tuned_damping_sign_is_sign_of_im_cm_for_any_mass_ratio(mu):
    n, k = 12, 0.7
    sigma = st.ibpa_grid(n)
    cm = fourier_cm(sigma, -1.5 + 0.01j, 0.4 + 0.2j, -0.3 + 0.1j)
    assert np.any(cm.imag > 0) and np.any(cm.imag < 0)
    result = st.k_method(RotorStructure.tuned(n, mu, 0.5, 0.0), st.circulant_aero(cm), k)
    r_index = np.round(result.ibpa_deg / 30).astype(int) % n
    assert_allclose(result.ibpa_share, 1.0, rtol=1e-10)
    np.testing.assert_array_equal(np.sign(result.damping), np.sign(cm.imag[r_index]))
    assert np.all(result.frequency > 0)


# --------------------------------------------------------------------------- small systems by hand

def test_two_blade_general_by_hand():
    f, mu = np.array([0.95, 1.05]), np.array([40.0, 60.0])
    r, g = np.array([0.5, 0.4]), np.array([0.01, 0.0])
    a = np.array([[-0.8 + 0.1j, 0.3 - 0.2j], [0.1 + 0.25j, -0.6 - 0.05j]])
    k = 1.2
    structure = RotorStructure.from_frequencies(f, mass_ratio=mu, r_alpha=r, damping=g)
    inertia = mu * r ** 2
    s = (1 + 2j * g) * inertia * f ** 2
    kk = np.diag(inertia) + 8 / (np.pi * k ** 2) * a
    # det(K - gamma S) = 0: s0 s1 gamma^2 - (K00 s1 + K11 s0) gamma + det K = 0
    qa, qb, qc = s[0] * s[1], -(kk[0, 0] * s[1] + kk[1, 1] * s[0]), np.linalg.det(kk)
    root = np.sqrt(qb ** 2 - 4 * qa * qc)
    gamma = np.array([(-qb + root) / (2 * qa), (-qb - root) / (2 * qa)])
    result = st.k_method(structure, a, k)
    assert_allclose(matched(gamma, result.gamma), gamma, rtol=1e-12)


def test_two_blade_tuned_symmetric_coupling():
    """A = [[a, b], [b, a]]: in-phase mode sees a + b (IBPA 0), anti-phase a - b (IBPA 180)."""
    a, b, k, mu, r = -0.7 + 0.2j, 0.15 - 0.3j, 0.9, 25.0, 0.5
    result = st.k_method(RotorStructure.tuned(2, mu, r), np.array([[a, b], [b, a]]), k)
    inertia = mu * r ** 2
    assert_allclose(result.ibpa_deg, [0.0, 180.0])
    assert_allclose(result.gamma, gamma_closed_form(inertia, inertia, np.array([a + b, a - b]), k),
                    rtol=1e-12)
    assert_allclose(np.abs(result.shapes), np.sqrt(0.5), rtol=1e-12)
    assert result.directions == ("standing", "standing")


def test_diagonal_aero_with_arbitrary_mistuning_is_per_blade_closed_form():
    f = np.array([0.97, 1.0, 1.02, 1.05, 0.99])
    mu, r, g = RNG.uniform(20, 200, 5), RNG.uniform(0.3, 0.7, 5), RNG.uniform(0, 0.02, 5)
    cm = RNG.normal(size=5) + 1j * RNG.normal(size=5)
    k = 0.6
    structure = RotorStructure.from_frequencies(f, mass_ratio=mu, r_alpha=r, damping=g)
    result = st.k_method(structure, np.diag(cm), k)
    gamma = gamma_closed_form(mu * r ** 2, (1 + 2j * g) * mu * r ** 2 * f ** 2, cm, k)
    assert_allclose(matched(gamma, result.gamma), gamma, rtol=1e-12)
    # localised modes: one blade each, so no harmonic dominates (share 1/N)
    assert_allclose(result.ibpa_share, 1 / 5, rtol=1e-10)


def test_mistuned_modes_satisfy_the_eigenproblem_and_are_normalised():
    n, k = 5, 1.4
    structure = RotorStructure.from_frequencies(RNG.uniform(0.9, 1.1, n), r_alpha=0.5, damping=0.01,
                                                mass_ratio=RNG.uniform(30, 90, n))
    a = RNG.normal(size=(n, n)) + 1j * RNG.normal(size=(n, n))
    result = st.k_method(structure, a, k)
    inertia = structure.inertia
    s = (1 + 2j * structure.damping) * inertia * structure.freq_ratio ** 2
    lhs = (np.diag(inertia) + 8 / (np.pi * k ** 2) * a) @ result.shapes
    assert_allclose(lhs, s[:, None] * result.shapes * result.gamma, atol=1e-10 * np.abs(lhs).max())
    assert_allclose(np.linalg.norm(result.shapes, axis=0), 1.0, rtol=1e-12)
    big = result.shapes[np.argmax(np.abs(result.shapes), axis=0), np.arange(n)]
    assert_allclose(big.imag, 0.0, atol=1e-14)
    assert np.all(big.real > 0)
    key = list(zip(result.ibpa_deg, result.frequency))
    assert key == sorted(key)
    least = result.least_stable()
    assert least.damping == result.damping.max()
    assert least.p == complex(result.damping.max(), result.frequency[result.least_stable_index])


# --------------------------------------------------------------------------- block reductions

def test_circulant_convention():
    n = 8
    c0, c1, c2 = -0.9 + 0.1j, 0.2 - 0.05j, -0.1 + 0.3j
    sigma = st.ibpa_grid(n)
    a = st.circulant_aero(fourier_cm(sigma, c0, c1, c2))
    j = np.arange(n)
    assert_allclose(a[j, j], c0, atol=1e-15)
    assert_allclose(a[j, (j + 1) % n], c1, atol=1e-15)     # from the blade above (along the locus)
    assert_allclose(a[j, (j - 1) % n], c2, atol=1e-15)
    wave = np.exp(1j * np.outer(j, sigma))
    assert_allclose(a @ wave, wave * fourier_cm(sigma, c0, c1, c2), atol=1e-14)
    assert_allclose(st.traveling_wave_coefficients(a), fourier_cm(sigma, c0, c1, c2), atol=1e-14)
    with pytest.raises(ValueError, match="not circulant"):
        st.traveling_wave_coefficients(block_aero(n))


@pytest.mark.parametrize("n", [7, 12])
def test_tuned_rotor_equals_single_blade_traveling_wave_problems(n):
    k = 1.05
    cm = RNG.normal(size=n) * 0.5 - 1.0 + 1j * RNG.normal(size=n) * 0.3
    structure = RotorStructure.tuned(n, 60.0, 0.5, 0.005)
    full = st.k_method(structure, st.circulant_aero(cm), k)
    reduced = st.solve_traveling_waves(structure, cm, k)
    assert_allclose(full.p, reduced.p, rtol=1e-11)
    assert_allclose(full.ibpa_deg, reduced.ibpa_deg)
    assert_allclose(full.ibpa_share, 1.0, rtol=1e-10)
    assert_allclose(full.ibpa_deg, np.sort(wrap_deg(np.degrees(st.ibpa_grid(n)))))
    if n % 2:
        assert full.pair_phase_deg is None
    else:
        # a tuned wave sigma is the pair phase beta = 2 sigma with alpha_odd / alpha_even = exp(i sigma)
        twice = np.degrees(np.angle(np.exp(2j * np.radians(full.ibpa_deg))))
        assert_allclose(np.exp(1j * np.radians(full.pair_phase_deg)), np.exp(1j * np.radians(twice)))
        ratio = full.shapes[1::2] / full.shapes[0::2]
        assert_allclose(ratio, np.exp(1j * np.radians(full.ibpa_deg))[None, :] * np.ones((n // 2, 1)),
                        rtol=1e-9)


def test_block_circulant_convention():
    n = 8
    m = n // 2
    a = block_aero(n)
    g = st.pair_phase_coefficients(a)
    assert g.shape == (m, 2, 2)
    assert_allclose(st.block_circulant_aero(g), a, atol=1e-14)
    beta = st.pair_phase_grid(m)
    for q in range(m):
        amp = RNG.normal(size=2) + 1j * RNG.normal(size=2)
        alpha = (np.exp(1j * np.arange(m) * beta[q])[:, None] * amp).reshape(n)
        moment = (a @ alpha).reshape(m, 2)
        assert_allclose(moment, np.exp(1j * np.arange(m) * beta[q])[:, None] * (g[q] @ amp), atol=1e-13)
    shifted = a.copy()
    shifted[2, 5] += 0.1
    with pytest.raises(ValueError, match="block-circulant"):
        st.pair_phase_coefficients(shifted)


@pytest.mark.parametrize("detuning, aero", [(0.08, "uniform"), (0.0, "alternate"), (0.08, "alternate")])
@pytest.mark.parametrize("high", ["odd", "even"])
def test_alternate_rotor_equals_pair_phase_problems(detuning, aero, high):
    n, k = 8, 0.95
    structure = RotorStructure.alternate(n, detuning, high=high, mass_ratio=40.0, damping=0.004)
    uniform = st.circulant_aero(RNG.normal(size=n) * 0.3 - 1 + 0.2j * RNG.normal(size=n))
    a = uniform if aero == "uniform" else block_aero(n)
    full = st.k_method(structure, a, k)
    reduced = st.solve_pair_phases(structure, st.pair_phase_coefficients(a), k)
    assert_allclose(matched(reduced.p, full.p), reduced.p, rtol=1e-10)
    # the full solver's pair phase of each mode is the reduced problem's beta (eigenvalues are distinct)
    order = [int(np.argmin(np.abs(full.p - p))) for p in reduced.p]
    assert_allclose(np.exp(1j * np.radians(full.pair_phase_deg[order])),
                    np.exp(1j * np.radians(reduced.pair_phase_deg)), atol=1e-9)
    assert_allclose(full.pair_share, 1.0, rtol=1e-9)


def test_structural_detuning_couples_waves():
    """With alternate frequencies a tuned-aero mode mixes sigma and sigma + 180 (share < 1)."""
    n = 12
    a = st.circulant_aero(fourier_cm(st.ibpa_grid(n), -1 + 0.05j, 0.3 + 0.1j, 0.1))
    tuned = st.k_method(RotorStructure.tuned(n, 20.0), a, 1.0)
    detuned = st.k_method(RotorStructure.alternate(n, 0.08, mass_ratio=20.0), a, 1.0)
    assert_allclose(tuned.ibpa_share, 1.0, rtol=1e-10)
    assert detuned.ibpa_share.min() < 0.99
    assert_allclose(detuned.pair_share, 1.0, rtol=1e-9)


# --------------------------------------------------------------------------- sweeps, loci, intervals

def test_k_sweep_matches_pointwise_solutions():
    structure = RotorStructure.alternate(6, 0.1, mass_ratio=50.0)
    aero = wave_aero(6, lambda k: 0.1 * k - 0.05)
    ks = np.linspace(0.5, 1.5, 5)
    sweep = st.k_sweep(structure, aero, ks)
    assert sweep.damping.shape == (5, 6)
    for i, k in enumerate(ks):
        point = st.k_method(structure, aero(k), k)
        assert_allclose(sweep.results[i].p, point.p, rtol=1e-12)
    assert_allclose(sweep.least_stable_damping, [r.damping.max() for r in sweep.results])


def test_root_locus_labels():
    n = 6
    cm = fourier_cm(st.ibpa_grid(n), -1 + 0.02j, 0.04, 0.01)
    locus = st.root_locus(RotorStructure.tuned(n, 30.0), st.circulant_aero(cm), 1.0)
    assert_allclose(locus.ibpa_deg, [-120, -60, 0, 60, 120, 180])
    assert locus.labels[3].startswith("IBPA +60.0 deg forward")
    assert locus.labels[1].startswith("IBPA -60.0 deg backward")
    assert locus.least_stable_index == int(np.argmax(locus.damping))
    assert locus.ibpa_deg[locus.least_stable_index] in (60.0, 120.0)   # Im C = 0.02 + 0.03 sin(sigma)


def test_unstable_interval_edges_are_exact():
    """g = 0, tuned: d > 0 iff Im C_M > 0; max over sigma of Im C_M = 0.5 (k - 1)(1.3 - k)."""
    n = 12
    aero = wave_aero(n, lambda k: 0.5 * (k - 1.0) * (1.3 - k) - 0.02)
    structure = RotorStructure.tuned(n, 40.0, 0.5, 0.0)
    found = st.unstable_intervals(structure, aero, 0.6, 1.6, n_grid=9)
    assert len(found.intervals) == 1
    assert_allclose([found.intervals[0].lower, found.intervals[0].upper], [1.0, 1.3], atol=1e-10)
    assert [c.unstable_above for c in found.crossings] == [True, False]
    for c in found.crossings:
        assert c.mode.ibpa_deg == 90.0 and c.mode.direction == "forward"
        assert_allclose(c.mode.damping, 0.0, atol=1e-12)
        assert_allclose(c.k, c.k_ref * c.mode.frequency, rtol=1e-12)
    dense = st.k_sweep(structure, aero, np.linspace(0.6, 1.6, 2001)).least_stable_damping
    assert_allclose(found.max_damping, dense.max(), rtol=1e-5)
    assert found.max_damping >= dense.max()
    assert 1.0 < found.max_at < 1.3 and found.max_mode.ibpa_deg == 90.0
    assert_allclose(found.min_damping, dense.min(), rtol=1e-5)
    assert not found.stable


def test_interval_narrower_than_grid_is_found_through_the_refined_peak():
    n = 12
    aero = wave_aero(n, lambda k: 0.5 * (k - 1.0) * (1.05 - k) - 0.02)
    found = st.unstable_intervals(RotorStructure.tuned(n, 40.0, 0.5, 0.0), aero, 0.6, 1.6, n_grid=5)
    assert np.all(found.grid_damping < 0)
    assert len(found.intervals) == 1
    assert_allclose([found.intervals[0].lower, found.intervals[0].upper], [1.0, 1.05], atol=1e-10)


def test_interval_touching_the_range_ends_and_stable_rotor():
    n = 6
    structure = RotorStructure.tuned(n, 40.0, 0.5, 0.0)
    aero = wave_aero(n, lambda k: 0.3 * (k - 1.0) - 0.02)
    found = st.unstable_intervals(structure, aero, 0.5, 1.5, 7)
    # with N = 6 the largest sin(sigma_r) is sin 60 deg: max Im C_M = 0.3 (k - 1) - 0.02 (1 - sin 60)
    edge = 1.0 + (0.02 - 0.02 * np.sin(np.pi / 3)) / 0.3
    assert len(found.intervals) == 1
    assert_allclose([found.intervals[0].lower, found.intervals[0].upper], [edge, 1.5], atol=1e-10)
    stable = st.unstable_intervals(structure, wave_aero(n, lambda k: -0.1), 0.5, 1.5, 7)
    assert stable.stable and stable.crossings == () and stable.max_damping < 0


# --------------------------------------------------------------------------- p-k method

def test_pk_constant_aero_closed_form():
    mu, r, g, f, k_ref, cm = 30.0, 0.5, 0.01, 0.98, 0.7, -0.9 + 0.3j
    structure = RotorStructure.from_frequencies([f], mass_ratio=mu, r_alpha=r, damping=g)
    result = st.p_k_method(structure, np.array([[cm]]), k_ref)
    inertia = mu * r ** 2
    p = np.sqrt((8 / (np.pi * k_ref ** 2) * cm - (1 + 2j * g) * inertia * f ** 2) / inertia)
    p = p if p.imag > 0 else -p
    assert_allclose(result.p, [p], rtol=1e-12)
    assert_allclose(result.k, [k_ref * p.imag], rtol=1e-12)
    assert result.method == "p-k"


def test_pk_modes_satisfy_the_flutter_equation_at_their_own_frequency():
    n, k_ref = 6, 0.9
    structure = RotorStructure.alternate(n, 0.08, mass_ratio=15.0, damping=0.005)
    aero = wave_aero(n, lambda k: 0.3 * np.sin(2 * k) - 0.1, c1=0.2, c2=-0.05)
    result = st.p_k_method(structure, aero, k_ref)
    assert_allclose(result.k, k_ref * result.frequency, rtol=1e-9)
    assert len(set(np.round(result.p, 8))) == n            # every mode found once
    inertia = structure.inertia
    s = (1 + 2j * structure.damping) * inertia * structure.freq_ratio ** 2
    for i in range(n):
        m = (result.p[i] ** 2 * np.diag(inertia) - 8 / (np.pi * k_ref ** 2) * aero(result.k[i])
             + np.diag(s))
        assert np.linalg.svd(m, compute_uv=False)[-1] < 1e-8 * np.abs(m).max()


def _isolated_plate(n):
    from detune_sim.aero.isolated import isolated_coefficients

    return lambda k: isolated_coefficients(1.15, k, 0.5)[1] * np.eye(n)


@pytest.mark.parametrize("case", ["waves", "isolated plate"])
def test_pk_and_k_method_agree_at_the_neutral_point(case):
    """Per mode, a k-method neutral point (k, nu) is a p-k neutral point at k_ref = k/nu; with one
    clearly critical mode the flutter boundaries coincide too."""
    if case == "waves":     # N = 12: sigma = 90 deg is critical, Im C_M = q(k) + 0.1 sin(sigma)
        aero = wave_aero(12, lambda k: 2.0 * (k - 1.0) * (1.3 - k) - 0.1, c1=0.08, c2=-0.02)
        structure, k_range = RotorStructure.tuned(12, 40.0, 0.5, 0.003), (0.8, 1.5)
    else:                   # one blade on the isolated-plate C_M(k) (M = 1.15, mid-chord axis)
        aero = _isolated_plate(1)
        structure, k_range = RotorStructure.tuned(1, 100.0, 0.5, 0.002), (0.15, 0.8)
    k_found = st.unstable_intervals(structure, aero, *k_range, n_grid=15)
    assert k_found.crossings
    k_refs = [c.k_ref for c in k_found.crossings]
    for c in k_found.crossings:
        pk = st.p_k_method(structure, aero, c.k_ref)
        i = int(np.argmin(np.abs(pk.p - c.mode.p)))
        assert_allclose(pk.damping[i], 0.0, atol=1e-9)
        assert_allclose(pk.frequency[i], c.mode.frequency, rtol=1e-9)
        assert_allclose(pk.k[i], c.k, rtol=1e-9)
        assert pk.ibpa_deg[i] == c.mode.ibpa_deg
    pk_found = st.p_k_flutter_boundary(structure, aero, 0.8 * min(k_refs), 1.2 * max(k_refs), n_grid=9)
    assert_allclose([c.k_ref for c in pk_found.crossings], k_refs, rtol=1e-8)
    assert_allclose([c.k for c in pk_found.crossings], [c.k for c in k_found.crossings], rtol=1e-8)
    assert ([c.unstable_above for c in pk_found.crossings]
            == [c.unstable_above for c in k_found.crossings])
    assert_allclose(pk_found.crossings[0].reduced_velocity, 1 / k_refs[0])
    # away from the neutral point the two dampings differ
    k_off = 0.5 * (k_found.crossings[0].k + k_range[1])
    k_mode = st.k_method(structure, aero, k_off).least_stable()
    pk_mode = st.p_k_method(structure, aero, k_mode.k_ref).least_stable()
    assert abs(pk_mode.damping - k_mode.damping) > 1e-6


def test_tabulated_aero_interpolates_and_refuses_extrapolation():
    n = 4
    exact = wave_aero(n, lambda k: 0.2 * np.sin(k))
    ks = np.linspace(0.5, 1.5, 41)
    aero = st.tabulated_aero(ks, [exact(k) for k in ks])
    assert_allclose(aero(ks[7]), exact(ks[7]), atol=1e-14)
    assert_allclose(aero(1.0123), exact(1.0123), atol=1e-7)
    structure = RotorStructure.tuned(n, 40.0)
    assert_allclose(st.k_method(structure, aero, 1.0123).p, st.k_method(structure, exact, 1.0123).p,
                    rtol=1e-8)
    with pytest.raises(ValueError, match="outside the tabulated range"):
        aero(1.6)
    with pytest.raises(ValueError, match="increasing"):
        st.tabulated_aero(ks[::-1], [exact(k) for k in ks])


# --------------------------------------------------------------------------- validation

@pytest.mark.parametrize("k", [0.0, -1.0, np.nan, "x"])
def test_k_must_be_positive(k):
    with pytest.raises(ValueError, match="k must be a finite number > 0"):
        st.k_method(RotorStructure.tuned(2), np.eye(2), k)
    with pytest.raises(ValueError, match="k_ref must be a finite number > 0"):
        st.p_k_method(RotorStructure.tuned(2), np.eye(2), k)


def test_structure_parameters_are_validated():
    with pytest.raises(ValueError, match="mass_ratio must be > 0"):
        RotorStructure.tuned(4, mass_ratio=0.0)
    with pytest.raises(ValueError, match="mass_ratio must be > 0"):
        RotorStructure.from_frequencies([1.0, 1.0], mass_ratio=[10.0, -1.0])
    with pytest.raises(ValueError, match=r"freq_ratio \(omega_alpha/omega_0\) must be > 0"):
        RotorStructure.from_frequencies([1.0, 0.0])
    with pytest.raises(ValueError, match="freq_ratio must be a non-empty 1-D"):
        RotorStructure.from_frequencies([])
    with pytest.raises(ValueError, match="n_blades must be even"):
        RotorStructure.alternate(7, 0.08)


def test_aero_input_is_validated():
    structure = RotorStructure.tuned(3)
    with pytest.raises(ValueError, match=r"aero must have shape \(3, 3\)"):
        st.k_method(structure, np.eye(4), 1.0)
    with pytest.raises(ValueError, match=r"aero must have shape \(3, 3\)"):
        st.k_method(structure, lambda k: np.eye(2), 1.0)
    with pytest.raises(ValueError, match="aero must be finite"):
        st.k_method(structure, np.full((3, 3), np.nan), 1.0)
    with pytest.raises(ValueError, match=r"cm_sigma must have shape \(3,\)"):
        st.solve_traveling_waves(structure, np.ones(4), 1.0)


@pytest.mark.parametrize("ks, message", [([], "non-empty"), ([1.0, 0.5], "strictly increasing"),
                                         ([0.0, 1.0], "finite and > 0")])
def test_sweep_grid_is_validated(ks, message):
    with pytest.raises(ValueError, match=message):
        st.k_sweep(RotorStructure.tuned(2), np.eye(2), ks)
    with pytest.raises(ValueError, match=message):
        st.p_k_sweep(RotorStructure.tuned(2), np.eye(2), ks)


def test_ranges_are_validated():
    structure = RotorStructure.tuned(2)
    with pytest.raises(ValueError, match=r"k_max must be > k_min, got \[1.5, 1.0\]"):
        st.unstable_intervals(structure, np.eye(2), 1.5, 1.0)
    with pytest.raises(ValueError, match="k_max must be > k_min"):
        st.unstable_intervals(structure, np.eye(2), 1.0, 1.0)
    with pytest.raises(ValueError, match="k_min must be a finite number > 0"):
        st.unstable_intervals(structure, np.eye(2), 0.0, 1.0)
    with pytest.raises(ValueError, match="n_grid must be an integer >= 2"):
        st.unstable_intervals(structure, np.eye(2), 0.5, 1.0, n_grid=1)
    with pytest.raises(ValueError, match="k_ref_max must be > k_ref_min"):
        st.p_k_flutter_boundary(structure, np.eye(2), 2.0, 1.0)


def test_reductions_reject_inputs_without_the_symmetry():
    with pytest.raises(ValueError, match="n_blades must be even for period-2"):
        st.pair_phase_coefficients(np.eye(5))
    with pytest.raises(ValueError, match="n_blades must be even for period-2"):
        st.solve_pair_phases(RotorStructure.tuned(5), np.zeros((2, 2, 2)), 1.0)
    with pytest.raises(ValueError, match="repeat every 1 blade"):
        st.solve_traveling_waves(RotorStructure.alternate(4, 0.1), np.ones(4), 1.0)
    mistuned = RotorStructure.from_frequencies([1.0, 1.1, 1.0, 1.2])
    with pytest.raises(ValueError, match="repeat every 2 blade"):
        st.solve_pair_phases(mistuned, np.zeros((2, 2, 2)), 1.0)
    with pytest.raises(ValueError, match=r"pair_matrices must have shape \(2, 2, 2\)"):
        st.solve_pair_phases(RotorStructure.tuned(4), np.zeros((3, 2, 2)), 1.0)


def test_random_mistuning_is_seeded_and_validated():
    from detune_sim.rotor import random_mistuning
    a, b = random_mistuning(12, 0.02, seed=3), random_mistuning(12, 0.02, seed=3)
    np.testing.assert_array_equal(a.freq_ratio, b.freq_ratio)
    assert 0.005 < np.std(a.freq_ratio) < 0.04 and a.n_blades == 12
    with pytest.raises(ValueError, match="std"):
        random_mistuning(12, -0.1)
