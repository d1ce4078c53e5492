"""detune_sim.continuation: continued (time-domain) roots against exact complex-k solutions."""
import importlib
import importlib.util
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

from detune_sim import cases
from detune_sim import stability as st
from detune_sim.continuation import continued_roots
from detune_sim.rotor import RotorStructure


def _synthetic():
    """timedomain.synthetic (loaded from its file if the timedomain package does not import)."""
    try:
        return importlib.import_module("detune_sim.timedomain.synthetic")
    except ImportError:
        path = Path(st.__file__).parent / "timedomain" / "synthetic.py"
        spec = importlib.util.spec_from_file_location("_synthetic_for_tests", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
        return mod


syn = _synthetic()
C = st.AERO_FACTOR


def newton_exact(fun, p0, tol=1e-14, h=1e-7):
    """Root of an exact scalar function (complex step derivative by central difference)."""
    p = complex(p0)
    for _ in range(100):
        f = fun(p)
        step = f / ((fun(p + h) - fun(p - h)) / (2 * h))
        p -= step
        if abs(step) < tol:
            return p
    raise RuntimeError("no convergence")


def tuned_exact_roots(aero, structure, k_ref, r):
    """All roots of the exact scalar equation of wave r, linearised by multiplying through by
    prod (s + e): I (p^2 + 2 g f p + f^2) - c C_r(s) = 0, s = k_ref p."""
    n = aero.n_blades
    i0, f0, g0 = structure.inertia[0], structure.freq_ratio[0], structure.damping[0]
    c = C / k_ref ** 2
    ph = lambda m: np.exp(2j * np.pi * r * m / n)
    poly = np.zeros(3, complex)                               # in s, highest first
    lags = {}
    for t in aero.terms:
        poly += ph(t.offset) * np.array([t.c, t.b, t.a])
        if t.d:
            lags[t.e] = lags.get(t.e, 0.0) + ph(t.offset) * t.d
    es = sorted(lags)
    struct = i0 * np.array([1.0 / k_ref ** 2, 2 * g0 * f0 / k_ref, f0 ** 2])   # in s
    total = np.polysub(struct, c * poly)
    den = np.array([1.0 + 0j])
    for e in es:
        den = np.polymul(den, [1.0, e])
    eq = np.polymul(total, den)
    for e in es:
        rest = np.array([1.0 + 0j])
        for e2 in es:
            if e2 != e:
                rest = np.polymul(rest, [1.0, e2])
        eq = np.polysub(eq, c * lags[e] * rest)
    return np.roots(eq) / k_ref


def test_tuned_synthetic_equals_exact_complex_roots():
    aero = syn.demo_aero(12, 1)
    structure = RotorStructure.tuned(12, mass_ratio=100.0)
    res = continued_roots(structure, aero, 1.0)
    assert res.period == 1 and res.all_converged and res.n_evaluations <= 40
    assert np.abs(res.damping).max() > 1e-2           # some modes well off the axis
    for m in res.modes:
        exact = tuned_exact_roots(aero, structure, 1.0, m.group)
        best = exact[np.argmin(np.abs(exact - m.p))]
        assert_allclose(m.p, best, rtol=0, atol=1e-9)  # fit error ~1e-13 at half-width 0.02
        assert abs(m.p - m.p_pk) > 1e-6                # and it is not the p-k root
    # the starting roots are stability.p_k_method's
    pk = st.p_k_method(structure, aero, 1.0)
    assert_allclose(np.sort_complex(res.p_pk), np.sort_complex(pk.p), rtol=0, atol=1e-10)


def test_alternate_synthetic_equals_exact_complex_roots():
    aero = syn.demo_aero(12, 2)
    structure = RotorStructure.alternate(12, 0.08, mass_ratio=100.0, damping=0.002)
    res = continued_roots(structure, aero, 1.0)
    assert res.period == 2 and res.all_converged
    assert np.abs(res.damping).max() > 1e-2
    i, f, g = structure.inertia, structure.freq_ratio, structure.damping
    for m in res.modes:
        def det(p, q=m.group):
            a = st.pair_phase_coefficients(aero.at_s(1.0 * p))[q]
            return np.linalg.det(np.diag(i[:2] * (p * p + 2 * g[:2] * f[:2] * p + f[:2] ** 2))
                                 - C * a)
        exact = newton_exact(det, m.p_pk)
        assert_allclose(m.p, exact, rtol=0, atol=1e-9)
        # the full 12 x 12 exact determinant vanishes there too (shape is its null vector)
        full = (np.diag(i * (m.p ** 2 + 2 * g * f * m.p + f ** 2)) - C * aero.at_s(m.p))
        assert np.linalg.norm(full @ m.shape) < 1e-9
    pk = st.p_k_method(structure, aero, 1.0)
    assert_allclose(np.sort_complex(res.p_pk), np.sort_complex(pk.p), rtol=0, atol=1e-10)
    # forcing the full N x N problem gives the same roots
    full = continued_roots(structure, aero, 1.0, period=12)
    assert_allclose(np.sort_complex(full.p), np.sort_complex(res.p), rtol=0, atol=1e-9)


def test_neutral_point_equals_p_k_and_first_order_difference():
    aero = syn.demo_aero(12, 1)
    structure = RotorStructure.tuned(12)                    # mu = 200, g = 0
    res = continued_roots(structure, aero, 1.0)
    r = res.least_stable().group

    def shifted(q):                 # every wave's C_M + i q (uniform extra aerodynamic damping)
        return lambda k: aero(k) + 1j * q * np.eye(12)

    def d_of(q):
        return next(m for m in continued_roots(structure, shifted(q), 1.0).modes
                    if m.group == r).damping

    q_star = brentq(d_of, -0.1, 0.0, xtol=1e-15)
    mode = next(m for m in continued_roots(structure, shifted(q_star), 1.0).modes if m.group == r)
    assert abs(mode.damping) < 1e-12
    assert_allclose(mode.p, mode.p_pk, rtol=0, atol=1e-11)     # identical equation at d = 0
    # off the boundary: p - p_pk = -i c k_ref d C_r'(k0) / (2 I p) to first order
    i0 = structure.inertia[0]
    for m in res.modes:
        k0 = m.p_pk.imag
        dk = 1e-6
        cr = lambda k: st.traveling_wave_coefficients(aero(k))[m.group]
        dcdk = (cr(k0 + dk) - cr(k0 - dk)) / (2 * dk)
        predicted = -1j * C * m.p_pk.real * dcdk / (2 * i0 * m.p_pk)
        # second order: relative O(|d| + c|A'|/I) ~ 2 %
        assert_allclose(m.p - m.p_pk, predicted, rtol=0.05, atol=1e-8)
        assert abs(m.p - m.p_pk) < 4 * abs(m.damping) / (np.pi * i0) * abs(dcdk) * 1.05 + 1e-8


def sqrt_aero(a, b, k_cr):
    """1-blade aero A(k) = a + b sqrt(k_cr - k), principal sqrt: continued from k < k_cr."""
    return lambda k: np.array([[a + b * np.sqrt(complex(k_cr - k))]])


def test_puiseux_near_branch_point():
    a, b, k_cr = 0.011 + 0.0154j, 0.05, 0.99      # root near nu = 0.98, d = 0.02
    aero = sqrt_aero(a, b, k_cr)
    structure = RotorStructure([3.0], [1.0 / np.sqrt(3.0)], [1.0], [0.0])      # I = 1
    exact_fun = lambda p: p * p + 1.0 - C * aero(-1j * p)[0, 0]
    auto = continued_roots(structure, aero, 1.0, branch_points=[k_cr])
    m = auto.modes[0]
    exact = newton_exact(exact_fun, m.p_pk)
    k0, delta = m.p_pk.imag, abs(m.p_pk.real)
    assert k0 < k_cr and k_cr - k0 < 2 * delta and delta > 1e-2     # a few |Im k| from k_cr
    assert m.method == "puiseux" and m.converged and m.branch_point == k_cr
    assert_allclose(m.p, exact, rtol=0, atol=1e-11)        # A is linear in t: exact fit
    taylor = continued_roots(structure, aero, 1.0, branch_points=[k_cr], method="taylor").modes[0]
    assert taylor.method == "taylor" and not taylor.converged
    assert taylor.estimate > 1e-6 and abs(taylor.p - exact) > 1e2 * abs(m.p - exact)


def pole_aero(a, b, r, gamma, k_cr):
    """1-blade aero a + b w + r / (w + gamma), w = sqrt(k_cr - k) (principal: analytic for
    Im k < 0, i.e. Re s > 0, the real samples its boundary values).  The pole w = -gamma sits
    just off w = 0 on the other sheet (like the cascade's far-field tail, whose Li_1/2 diverges
    at resonance): a polynomial in w converges slowly, a rational function in w is exact."""
    return lambda k: np.array([[a + b * np.sqrt(complex(k_cr - k))
                                + r / (np.sqrt(complex(k_cr - k)) + gamma)]])


def test_puiseux_rational_fit_pole_near_branch_point(monkeypatch):
    import detune_sim.continuation as cont
    a, b, k_cr = 0.011 - 0.0154j, 0.05, 0.99      # decaying: d ~ -0.02
    r, gamma = 2e-5 * (1 + 1j), 0.002 + 0.002j          # |r / gamma| ~ 1e-2: a sharp feature
    aero = pole_aero(a, b, r, gamma, k_cr)
    structure = RotorStructure([3.0], [1.0 / np.sqrt(3.0)], [1.0], [0.0])      # I = 1
    exact_fun = lambda p: p * p + 1.0 - C * aero(-1j * p)[0, 0]
    m = continued_roots(structure, aero, 1.0, branch_points=[k_cr]).modes[0]
    exact = newton_exact(exact_fun, m.p_pk)
    assert m.k.real < k_cr and m.k.imag > 1e-2          # decaying, continued across k < k_cr
    assert m.method == "puiseux" and m.converged
    err = abs(m.p.real - exact.real)
    assert err < 1e-9 and abs(m.p - exact) < 1e-9
    assert err <= max(m.estimate, 1e-12)                # the estimate bounds the actual error
    # a polynomial in w (no poles: the former fit) on the same samples does not converge
    monkeypatch.setattr(cont, "_POLES", 0)
    poly = continued_roots(structure, aero, 1.0, branch_points=[k_cr]).modes[0]
    assert not poly.converged and abs(poly.p - exact) > 1e3 * abs(m.p - exact)
    assert poly.estimate >= 0.2 * abs(poly.p.real - exact.real)


def test_puiseux_sheet_is_the_continuation_across_the_mode_side():
    """Above a branch point the two sheets (crossing the real axis left or right of k_cr) give
    different roots; the mode crossing at k0 < k_cr takes the left one (w = sqrt(k_cr - k)
    principal), and its real part stays on that side."""
    a, b, k_cr = 0.011 - 0.0154j, 0.05, 0.99      # decaying: d ~ -0.02
    structure = RotorStructure([3.0], [1.0 / np.sqrt(3.0)], [1.0], [0.0])
    aero = sqrt_aero(a, b, k_cr)
    m = continued_roots(structure, aero, 1.0, branch_points=[k_cr]).modes[0]
    left = newton_exact(lambda p: p * p + 1.0 - C * aero(-1j * p)[0, 0], m.p_pk)
    right = newton_exact(lambda p: p * p + 1.0 - C * (a - b * np.sqrt(complex(k_cr + 1j * p))),
                         m.p_pk)
    assert abs(left - right) > 1e-3
    assert_allclose(m.p, left, rtol=0, atol=1e-11)
    assert m.k.real < k_cr and m.window[1] == k_cr


def test_blade_phase_crossings_map_to_pair_phases():
    """resonance_crossings of a period-1 cascade give blade phases sigma; a period-2 rotor's
    pair phase is beta = 2 sigma (sigma = 90 -> beta = 180, not 120)."""
    from detune_sim.continuation import _branch_map
    blade = [(0.93, 90.0, "-"), (1.03, 60.0, "-"), (1.04, -30.0, "+"), (1.2, -120.0, "-")]
    got = _branch_map(blade, 2, 12)
    assert list(got[3]) == [0.93] and list(got[2]) == [1.03, 1.2] and list(got[5]) == [1.04]
    assert sum(v.size for v in got.values()) == 4
    pair = [(0.93, 180.0, "-"), (1.03, 120.0, "-"), (1.04, -60.0, "+")]   # already pair phases
    got = _branch_map(pair, 2, 12)
    assert list(got[3]) == [0.93] and list(got[2]) == [1.03] and list(got[5]) == [1.04]


# --------------------------------------------------------------------------- cascade solver

@lru_cache(maxsize=None)
def _cascade_aero(number):
    from detune_sim.aero.cascade import Discretisation
    from detune_sim.aero.influence import rotor_moment_matrix
    from detune_sim.aero.resonance import resonance_crossings
    cascade, structure = cases.build(number, cases.CALIBRATED)
    disc = Discretisation(cells=50, periods=40)
    memo = {}

    def aero(k):
        if k not in memo:
            memo[k] = rotor_moment_matrix(cascade, k, 12, disc)
        return memo[k]

    return structure, aero, resonance_crossings(cascade, 12, 0.5, 1.6)


@pytest.mark.parametrize("number", [1, 2, 3])
def test_cascade_continuation_converged_and_small(number):
    structure, aero, crossings = _cascade_aero(number)
    res = continued_roots(structure, aero, 1.0, branch_points=crossings)
    assert res.period == (1 if number == 1 else 2)
    diff = np.abs(res.p - res.p_pk)
    assert 1e-5 < diff.max() < 3e-3 and diff.min() > 1e-7
    least = res.least_stable()
    assert least.converged and least.estimate < 1e-6
    # flag and estimate agree; the converged ones agree across their two highest orders
    assert np.array_equal(res.converged, res.estimate <= 1e-6)
    assert res.all_converged
    for m in res.modes:                 # Puiseux next to the group's own crossing
        if m.method == "puiseux":
            assert any(abs(m.branch_point - k) < 1e-12 and
                       abs(((2 * ph if number == 2 else ph) - m.group_phase_deg + 180) % 360 - 180)
                       < 1e-6 for k, ph, _ in crossings)
    assert res.n_evaluations <= 180          # Puiseux windows: 2 n_nodes samples (rational fit)


def test_p_k_converges_where_the_plain_iteration_cycles():
    """A 1 x 1 group whose p-k map nu -> nu_new has slope -3 at its fixed point nu* = 1.01 (as a
    steep square-root cusp gives): the plain iteration oscillates outwards and relaxation 0.5
    cycles, so both fail; 0.25 lands on the fixed point (continuation.PK_RELAXATION)."""
    from detune_sim import continuation
    from detune_sim.stability import AERO_FACTOR

    nu_star = 1.01

    def g_of_k(k):
        nu_t = nu_star - 3.0 * (k - nu_star)          # k_ref = 1: k = nu
        return np.array([[(1.0 - nu_t ** 2) / AERO_FACTOR]], dtype=complex)

    def pk(relaxation):
        return continuation._pk_group(np.ones(1), np.ones(1, dtype=complex), g_of_k, 1.0,
                                      relaxation=relaxation)

    assert abs(pk(continuation.PK_RELAXATION)[0][0] - 1j * nu_star) < 1e-12
    with pytest.raises(RuntimeError, match="did not converge"):
        pk((1.0, 0.5))


def test_puiseux_window_below_a_branch_point_stays_at_positive_k():
    """A target far below its branch point (as a wild p-k root gives) would need a window
    reaching k < 0, where the cascade has no solution; the window stops at 0.2 k_cr instead
    (and the root is reported as not converged if it lies beyond)."""
    from detune_sim.continuation import _K_FLOOR, _puiseux_window

    window = _puiseux_window(0.3, 0.5, np.array([0.8]), 0.04)
    assert window.side == -1
    lo, hi = window.k_range
    assert hi == 0.8 and abs(lo - (1 - _K_FLOOR) * 0.8) < 1e-12
    assert window.sample_k(14).min() > 0
    near = _puiseux_window(0.78, 0.005, np.array([0.8]), 0.04)        # the usual case: unchanged
    assert abs(near.k_range[0] - 0.76) < 1e-12


def test_a_window_without_p_k_keeps_its_seed_and_the_roots_converge():
    """Case 5 at k_ref = 0.85: no p-k iteration converges on one mode's window (its fit meets
    NaN, aero itself does not converge); that mode keeps its global p-k seed and Newton on the
    continued aerodynamics still converges, so every mode has its root (before, the whole
    analysis failed: `detune-sim stability --case 5 --k 0.8:1.2:0.02` exited 4)."""
    from detune_sim.aero.resonance import resonance_crossings
    from detune_sim.aero.tables import SWEEP_DISC, RotorAero
    cascade, structure = cases.build(5, cases.CALIBRATED)
    aero = RotorAero(cascade, 12, SWEEP_DISC)           # (the default cache: shared with runs)
    res = continued_roots(structure, aero, 0.85, aero_many=aero.many,    # as analyses does
                          branch_points=resonance_crossings(cascade, 12, 0.5 * 0.85, 1.6 * 0.85))
    assert res.all_converged and res.least_stable().estimate < 1e-6
