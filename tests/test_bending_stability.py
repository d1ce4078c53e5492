"""Bending-torsion rotors in the frequency domain: the 2N x 2N k-method, p-k and continued roots
against closed forms and exact polynomial roots, the decoupled limits, and the cascade tables."""
import detune_sim  # noqa: F401  (first: one BLAS thread before numpy starts)
import numpy as np
import pytest
from numpy.polynomial import Polynomial
from numpy.testing import assert_allclose

from detune_sim.aero.cascade import Discretisation
from detune_sim.aero.tables import RotorAero
from detune_sim.continuation import continued_roots
from detune_sim.identify import match_modes
from detune_sim.rotor import BendingTorsionStructure, Rotor, RotorStructure
from detune_sim.stability import (AERO_FACTOR, dof_group_coefficients, k_method, p_k_method,
                                  unstable_intervals)
from detune_sim.timedomain.synthetic import demo_motion_aero

N = 12
FAST = Discretisation(cells=20, periods=20)


def poly_det(z):
    """Determinant of a square list-of-lists of Polynomials (cofactor expansion)."""
    if len(z) == 1:
        return z[0][0]
    out = Polynomial([0j])
    for j in range(len(z)):
        out = out + (-1) ** j * z[0][j] * poly_det([row[:j] + row[j + 1:] for row in z[1:]])
    return out


def exact_roots(structure, aero, k_ref, period):
    """Roots p = s / k_ref of det(M_s s^2 + diag(m (2 g kappa s + kappa^2)) - (8/pi) G_beta(s)) of
    the synthetic rotor, per cell phase beta, cleared of the lag denominators: a polynomial
    built from the Influence terms themselves (not from the solver's group reduction)."""
    n, lags = structure.n_blades, aero.lag_roots
    den = Polynomial.fromroots(-lags)
    mass, m = structure.mass_matrix(), structure.dof_mass
    kappa, g = structure.dof_freq * k_ref, structure.dof_damping
    slots = [d * n + p for d in range(2) for p in range(period)]
    out = []
    for beta in 2 * np.pi * np.arange(n // period) / (n // period):
        z = [[mass[i, j] * Polynomial([0, 0, 1.0]) * den for j in slots] for i in slots]
        for a, i in enumerate(slots):
            z[a][a] += m[i] * Polynomial([kappa[i] ** 2, 2 * g[i] * kappa[i]]) * den
        for load, motion, terms in aero.blocks:
            for t in terms:
                for p in range(period):
                    if t.parity is not None and p % 2 != t.parity:
                        continue
                    cell, local = divmod(p + t.offset, period)
                    entry = Polynomial([t.a, t.b, t.c]) * den
                    if t.d:
                        entry += t.d * Polynomial.fromroots(-lags[lags != t.e])
                    z[load * period + p][motion * period + local] -= \
                        AERO_FACTOR * np.exp(1j * beta * cell) * entry
        r = poly_det(z).roots()
        out += list(r[r.imag > 0.3 * kappa.min()])
    return np.array(out) / k_ref


def bt(torsion, f_h, x_alpha=0.0, g_h=0.0):
    return BendingTorsionStructure.from_torsion(torsion, f_h, x_alpha, g_h)


def torsion_part(result, structure):
    """(p, alpha shapes) of the modes with most of their energy in torsion."""
    keep = result.bending_share < 0.5
    n = structure.n_blades
    return result.p[keep], result.shapes[n:, keep]


# ------------------------------------------------------------------ closed forms, exact roots

def test_k_method_of_one_blade_is_the_two_by_two_frequency_equation():
    """det(M_s + c A - gamma K) = 0 is a quadratic in gamma for one blade with constant A."""
    st = BendingTorsionStructure(180.0, 0.55, 1.02, 0.003, 0.2, 0.65, 0.001)
    a = np.array([[-0.3 - 2.1j, 2.9 + 0.4j], [0.15 - 0.5j, -0.25 + 0.08j]])
    k = 0.9
    c = AERO_FACTOR / k ** 2
    lhs = st.mass_matrix() + c * a
    kd = (1 + 2j * st.dof_damping) * st.dof_mass * st.dof_freq ** 2
    # (l00 - g k0)(l11 - g k1) - l01 l10 = 0
    gamma = np.roots([kd[0] * kd[1], -(lhs[0, 0] * kd[1] + lhs[1, 1] * kd[0]),
                      lhs[0, 0] * lhs[1, 1] - lhs[0, 1] * lhs[1, 0]])
    p = np.sort_complex(1j / np.sqrt(gamma))
    r = k_method(st, a, k)
    assert_allclose(np.sort_complex(r.p), p, rtol=1e-13)
    assert r.bending_share[np.argmin(r.frequency)] > 0.5 > r.bending_share[np.argmax(r.frequency)]
    assert "bending" in r.modes[int(np.argmin(r.frequency))].label


@pytest.mark.parametrize("period", [1, 2])
def test_p_k_roots_satisfy_the_flutter_equation_at_their_own_frequency(period):
    torsion = RotorStructure.tuned(N, damping=0.002) if period == 1 else \
        RotorStructure.alternate(N, 0.08)
    st, aero, k_ref = bt(torsion, 0.7, 0.15, 0.003), demo_motion_aero(N, period), 1.05
    r = p_k_method(st, aero, k_ref)
    kd = (1 + 2j * st.dof_damping) * st.dof_mass * st.dof_freq ** 2
    for p, v in zip(r.p, r.shapes.T):
        z = p * p * st.mass_matrix() - AERO_FACTOR / k_ref ** 2 * aero(k_ref * p.imag) + np.diag(kd)
        assert np.linalg.norm(z @ v) <= 1e-10 * np.linalg.norm(z)


@pytest.mark.parametrize("period", [1, 2])
def test_continued_roots_equal_the_exact_polynomial_roots(period):
    """Tuned (2 x 2 per wave) and alternate (4 x 4 per pair phase): every root to 1e-8."""
    torsion = RotorStructure.tuned(N, damping=0.002) if period == 1 else \
        RotorStructure.alternate(N, 0.08)
    st, aero = bt(torsion, 0.7, 0.15, 0.003), demo_motion_aero(N, period)
    exact = exact_roots(st, aero, 1.0, period)
    cr = continued_roots(st, aero, 1.0)
    assert cr.period == period and cr.n_modes == exact.size == 2 * N and cr.all_converged
    dist = np.abs(cr.p[:, None] - exact[None, :])
    assert np.unique(dist.argmin(axis=1)).size == 2 * N
    assert dist.min(axis=1).max() < 1e-8
    # the bending share of a group's two modes: one mostly bending, one mostly torsion
    share = cr.bending_share
    assert np.sum(share > 0.5) == N


def test_group_reduction_is_the_rotor_matrix():
    """E_q G_q = A E_q for the 2 x 2 (tuned) and 4 x 4 (alternate) groups."""
    for period in (1, 2):
        a = demo_motion_aero(N, period)(0.95)
        g = dof_group_coefficients(a, period, 2)
        m = N // period
        for q in range(m):
            e = np.zeros((2 * N, 2 * period), complex)
            for d in range(2):
                for cell in range(m):
                    for p in range(period):
                        e[d * N + period * cell + p, d * period + p] = np.exp(2j * np.pi * q * cell / m)
            assert_allclose(a @ e, e @ g[q], atol=1e-13)
    with pytest.raises(ValueError, match="does not repeat"):
        dof_group_coefficients(demo_motion_aero(N, 2)(0.95), 1, 2)


# ------------------------------------------------------------------ decoupling and limits

def _decoupled_checks(st, aero_bt, aero_t, aero_h, k_ref):
    """Torsion modes == torsion-only results, bending modes == the same equations with
    I -> 4 mu, f -> f_h, C_M,alpha -> C_L,h (a torsion structure of inertia 4 mu)."""
    plunge = RotorStructure(st.mass_ratio, 2.0, st.bending_freq_ratio, st.bending_damping)
    for method, arg in ((k_method, k_ref), (p_k_method, k_ref)):
        r = method(st, aero_bt, arg)
        t, h = method(st.torsion, aero_t, arg), method(plunge, aero_h, arg)
        both = np.concatenate([t.p, h.p])
        j = match_modes(r.p, np.ones((1, r.p.size)), both, np.ones((1, both.size)))
        assert_allclose(r.p, both[j], rtol=1e-12, atol=1e-15)
        assert np.all(np.isin(np.round(r.bending_share, 12), (0.0, 1.0)))


def test_without_aerodynamic_coupling_the_two_motions_decouple_exactly():
    aero = demo_motion_aero(N, 2)
    st = bt(RotorStructure.alternate(N, 0.08, damping=0.001), 0.7, 0.0, 0.002)
    un = aero.without_coupling()
    _decoupled_checks(st, un, un.block(1, 1), un.block(0, 0), 1.0)
    cr = continued_roots(st, un, 1.0)
    ct = continued_roots(st.torsion, un.block(1, 1), 1.0)
    torsion = cr.p[cr.bending_share < 0.5]
    assert_allclose(np.sort_complex(torsion), np.sort_complex(ct.p), rtol=1e-10)


@pytest.mark.parametrize("case", [1, 5])
def test_cascade_tables_without_coupling_decouple_exactly(case):
    rotor = Rotor.paper(case)
    tables = RotorAero(rotor.cascade, N, FAST, cache_dir=None, dofs=2)
    torsion_tables = RotorAero(rotor.cascade, N, FAST, cache_dir=None)
    st = bt(rotor.structure, 0.7)

    def uncoupled(k):
        a = tables(k).copy()
        a[:N, N:] = a[N:, :N] = 0.0
        return a
    a = tables(1.0)
    assert_allclose(a[N:, N:], torsion_tables(1.0), atol=1e-15)   # one solve, both motions
    r = k_method(st, uncoupled, 1.0)
    t = k_method(st.torsion, torsion_tables, 1.0)
    p, shapes = torsion_part(r, st)
    j = match_modes(p, shapes, t.p, t.shapes)
    assert_allclose(p, t.p[j], rtol=1e-12)


def test_torsion_modes_converge_to_torsion_only_as_the_bending_stiffness_grows():
    """x_alpha = 0, omega_h -> infinity: each method's torsion dampings approach the torsion-only
    rotor's as omega_h^-2 (synthetic aerodynamics: defined at every k the bending modes reach)."""
    aero = demo_motion_aero(N, 1)
    torsion = RotorStructure.tuned(N, damping=0.001)
    f_h = np.array([3.0, 10.0, 30.0, 100.0, 300.0, 1000.0])
    for name, method in (("k", k_method), ("p-k", p_k_method),
                         ("continued", lambda s, a, k: continued_roots(s, a, k))):
        ref = method(torsion, aero.block(1, 1), 1.0)
        err = []
        for f in f_h:
            st = bt(torsion, f)
            r = method(st, aero, 1.0)
            keep = r.bending_share < 0.5
            p, shapes = r.p[keep], r.shapes[N:, keep]
            j = match_modes(p, shapes, ref.p, ref.shapes)
            err.append(np.abs(p.real - ref.p[j].real).max())
        err = np.array(err)
        slope = np.diff(np.log(err)) / np.diff(np.log(f_h))
        assert err[-1] < 1e-8, (name, err)
        assert_allclose(slope, -2.0, atol=0.1, err_msg=f"{name}: {err}")


@pytest.mark.parametrize("case", [1, 5])
def test_cascade_torsion_modes_converge_to_todays_torsion_results(case):
    """The k-method at k = 1 on the 2-DOF cascade tables (one k: no bending-mode k needed)
    against the torsion tables: |dd| falls as omega_h^-2 to below 1e-8."""
    rotor = Rotor.paper(case)
    a2 = RotorAero(rotor.cascade, N, FAST, cache_dir=None, dofs=2)(1.0)
    a1 = RotorAero(rotor.cascade, N, FAST, cache_dir=None)(1.0)
    ref = k_method(rotor.structure, a1, 1.0)
    f_h = np.array([3.0, 10.0, 30.0, 100.0, 300.0])
    err = []
    for f in f_h:
        st = bt(rotor.structure, f)
        p, shapes = torsion_part(k_method(st, a2, 1.0), st)
        j = match_modes(p, shapes, ref.p, ref.shapes)
        err.append(np.abs(p.real - ref.p[j].real).max())
    err = np.array(err)
    assert err[-1] < 1e-8, err
    assert_allclose(np.diff(np.log(err)) / np.diff(np.log(f_h)), -2.0, atol=0.15)


def test_unstable_intervals_run_on_the_two_degree_of_freedom_problem():
    aero = demo_motion_aero(N, 1)
    st = bt(RotorStructure.tuned(N), 0.7, 0.1)
    iv = unstable_intervals(st, aero, 0.5, 1.6, n_grid=23)
    for c in iv.crossings:
        assert abs(k_method(st, aero, c.k).damping.max()) < 1e-10
    assert iv.max_mode.bending_share is not None


def test_stability_report_of_a_bending_torsion_rotor():
    """analyses.stability: the three methods on the 2N x 2N problem, modes labelled by group,
    rank and participation; a torsion rotor's JSON has no bending_share."""
    from detune_sim.analyses import stability
    rotor = Rotor.paper(1)
    bt_rotor = rotor.replace(structure=bt(rotor.structure, 0.7, 0.1))
    tables = RotorAero(rotor.cascade, N, FAST, cache_dir=None, dofs=2)
    report = stability(bt_rotor, 1.0, tables=tables, workers=1)
    point = report.points[0]
    assert len(point.modes) == 2 * N
    labels = [m.label for m in point.modes]
    assert sum("(bending" in lab for lab in labels) == N == sum("(torsion" in lab for lab in labels)
    assert all(m.exact_converged for m in point.modes)
    least = point.least_stable
    assert least.damping_exact == max(m.damping_exact for m in point.modes)
    assert abs(least.damping_exact - least.damping_pk) < 0.1 * abs(least.damping_exact) + 1e-5
    js = report.as_json()
    assert "bending_share" in js["points"][0]["modes"][0]
    torsion = stability(rotor, 1.0, tables=RotorAero(rotor.cascade, N, FAST, cache_dir=None),
                        workers=1).as_json()
    assert "bending_share" not in torsion["points"][0]["modes"][0]


def test_relaxed_p_k_reaches_the_plain_fixed_point():
    """p_k_method(relaxation < 1): the same roots where the plain iteration converges (1e-9), each
    satisfying the flutter equation at its own frequency."""
    st, aero = bt(RotorStructure.tuned(N), 0.7, 0.1), demo_motion_aero(N, 1)
    plain = p_k_method(st, aero, 1.0)
    relaxed = p_k_method(st, aero, 1.0, relaxation=0.3, max_iter=400)
    assert_allclose(relaxed.p, plain.p, rtol=1e-9)
    assert_allclose(relaxed.k, 1.0 * relaxed.frequency, rtol=1e-9)
    with pytest.raises(ValueError, match="relaxation"):
        p_k_method(st, aero, 1.0, relaxation=0.0)
