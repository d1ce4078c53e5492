"""Plunge (bending) aerodynamics: Garrick-Rubinow closed form, the solver's isolated and steady
limits, exact linearity against pitch, both motions from one solve, influence coefficients, Cp.

Tolerances come from bench/verify_plunge.py (docs/verification.md, 'Plunge'): the isolated plate
at 50 cells is within 2.7e-4 of |C_L,h| (C_L,h) and 1.0e-4 (C_M,h), second order in the cells;
linearity holds to 1.4e-14 of max |C|; the convergence in cells and periods is that of pitch."""
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad
from scipy.special import j0

from detune_sim.aero.cascade import EVEN, ODD, CascadeSolver, Discretisation
from detune_sim.aero.influence import (influence_coefficients, rotor_moment_matrix,
                                       rotor_motion_matrix, rotor_phases)
from detune_sim.aero.isolated import isolated_coefficients
from detune_sim.conventions import MOTIONS
from detune_sim.geometry import Cascade
from steady_tracing import steady_moment

COARSE = Discretisation(cells=50, periods=40)
SIGMA = np.radians(np.arange(-180, 180, 30))
BETA = np.radians(np.arange(0, 360, 60))
LINEAR = 1e-12            # rounding level of the solve (measured <= 1.4e-14 of max |C|)


def _gr_quadrature(mach, k, x0):
    """(C_L, C_M) per unit h/c straight from the Garrick-Rubinow potential, by nested quadrature
    (no Schwarz-function algebra): phi_u(x) = -(1/beta) int_0^x V g(x - xi) d xi with V = i k,
    g(u) = exp(-i w u) J0(w u / M); dCp = 4 (i k phi_u + phi_u') = -(4 i k / beta) (i k F + g),
    F(x) = int_0^x g."""
    beta = np.sqrt(mach * mach - 1.0)
    w = k * mach * mach / beta ** 2
    g = lambda u: np.exp(-1j * w * u) * j0(w * u / mach)
    cquad = lambda f, a, b: (quad(lambda t: f(t).real, a, b, epsabs=1e-13, epsrel=1e-12)[0]
                             + 1j * quad(lambda t: f(t).imag, a, b, epsabs=1e-13,
                                         epsrel=1e-12)[0])
    dcp = lambda x: -(4j * k / beta) * (1j * k * cquad(g, 0.0, x) + g(x))
    return cquad(dcp, 0.0, 1.0), cquad(lambda x: dcp(x) * (x0 - x), 0.0, 1.0)


@pytest.mark.parametrize("mach,k,x0", [(1.15, 1.0, 0.5), (1.5, 3.0, 0.0), (2.0, 0.2, 0.35)])
def test_garrick_rubinow_plunge_against_quadrature(mach, k, x0):
    cl, cm = isolated_coefficients(mach, k, x0, "plunge")
    ref_cl, ref_cm = _gr_quadrature(mach, k, x0)
    assert_allclose(cl, ref_cl, rtol=1e-10)
    assert_allclose(cm, ref_cm, rtol=1e-10, atol=1e-12 * abs(ref_cl))


@pytest.mark.parametrize("mach", [1.15, 1.5, 2.5])
def test_plunge_low_frequency_limit(mach):
    """C_L,h = -4 i k / beta - 2 k^2 / beta^3 + O(k^3): the plunge velocity i k h is an angle of
    attack -i k h (Ackeret 4/beta), the correction from f0 = 1 - i w / 2 + ..., f1 = 1/2 + ...
    (measured remainder 3.2e-6 of the leading term at k = 1e-3, M = 1.15); the centre of
    pressure is at mid-chord to leading order."""
    beta = np.sqrt(mach * mach - 1.0)
    k = 1e-3
    cl, cm = isolated_coefficients(mach, k, 0.5, "plunge")
    lead = -4j * k / beta
    assert_allclose(cl, lead - 2 * k * k / beta ** 3, rtol=1e-5)
    assert_allclose(abs(cl / lead - 1.0), k / (2 * beta ** 2), rtol=1e-2)
    assert abs(cm) < 2 * k * abs(lead)
    cl0, cm0 = isolated_coefficients(mach, k, 0.0, "plunge")       # about the leading edge
    assert_allclose(cm0, -0.5 * lead, rtol=5 * k / beta ** 2)
    assert isolated_coefficients(mach, 0.0, 0.5, "plunge") == (0.0, 0.0)


def test_isolated_plunge_is_the_difference_of_two_pitch_axes():
    """Closed form: V(pitch about xa) - V(pitch about xb) = i k (xa - xb) = (xa - xb) V(plunge)."""
    mach, k, xa, xb, xr = 1.3, 0.7, 0.1, 0.8, 0.45
    cla, cma = isolated_coefficients(mach, k, xa)
    clb, cmb = isolated_coefficients(mach, k, xb)
    clh, cmh = isolated_coefficients(mach, k, xr, "plunge")
    cma, cmb = cma + (xr - xa) * cla, cmb + (xr - xb) * clb           # both about xr
    assert_allclose((cla - clb) / (xa - xb), clh, rtol=1e-13)
    assert_allclose((cma - cmb) / (xa - xb), cmh, rtol=1e-12, atol=1e-14 * abs(clh))


@pytest.mark.parametrize("mach,k,x0", [(1.15, 1.0, 0.5), (1.5, 0.3, 0.0), (2.0, 2.0, 0.4)])
def test_solver_isolated_limit_is_garrick_rubinow(mach, k, x0):
    """Neighbours switched off: the discretised plate against the closed form (measured at 50
    cells: C_L,h 2.7e-4, C_M,h 1.0e-4 of |C_L,h|, second order)."""
    s = CascadeSolver(Cascade(mach=mach, stagger_deg=80.0, x0=x0), k, COARSE, interference=False)
    cl, cm = isolated_coefficients(mach, k, x0, "plunge")
    r = s.tuned([0.3], motion="plunge")
    assert_allclose(r.cl[0], cl, rtol=1e-3)
    assert_allclose(r.cm[0], cm, atol=5e-4 * abs(cl))


def test_cascade_plunge_approaches_isolated_as_gap_grows():
    """As for pitch (tests/test_cascade.py): the median distance over the phases to the isolated
    plate shrinks with the gap."""
    cl_iso, _ = isolated_coefficients(1.15, 1.0, 0.5, "plunge")
    dist = []
    for gap in (2.0, 8.0, 64.0):
        r = CascadeSolver(Cascade(gap=gap), 1.0, Discretisation(cells=40, periods=40)).tuned(
            SIGMA, motion="plunge")
        dist.append(np.median(np.abs(r.cl - cl_iso)))
    assert dist[0] > dist[1] > dist[2]
    assert dist[2] < 0.03 * abs(cl_iso)


@pytest.mark.parametrize("sigma", [0.5, 2.0, -1.5, 3.0])
def test_small_k_plunge_is_a_steady_angle_of_attack(sigma):
    """At k -> 0 plunge per unit h/c is pitch (V = -1 per rad) times -i k: C_h / (-i k),
    extrapolated linearly from k = 2e-3 and 1e-3, against the steady Mach-wave tracing
    (tests/steady_tracing.py) to the steady solver's own tolerance there (measured <= 4.3e-4)."""
    cm0, cl0 = steady_moment(1.15, 59.53, 0.7889, 0.5, sigma)
    a, b = (CascadeSolver(Cascade(), k, COARSE).tuned([sigma], motion="plunge")
            for k in (2e-3, 1e-3))
    cl = 2 * b.cl[0] / (-1e-3j) - a.cl[0] / (-2e-3j)
    cm = 2 * b.cm[0] / (-1e-3j) - a.cm[0] / (-2e-3j)
    assert_allclose(cm, cm0, atol=5e-4)
    assert_allclose(cl, cl0, atol=2e-3)


def test_steady_plunge_has_no_load():
    r = CascadeSolver(Cascade(), 0.0, COARSE).motions(SIGMA)
    assert not np.any(r.cl[..., 0]) and not np.any(r.cm[..., 0])


@pytest.mark.parametrize("spacing,k", [(0.0, 1.0), (0.0, 0.3), (0.133, 1.0), (0.133, 0.3)])
def test_plunge_is_the_difference_of_two_pitch_axes(spacing, k):
    """Exact for the discretised equation: plunge per unit h/c = (pitch about xa - pitch about
    xb) / (xa - xb), moments about one centre (C_M(x0) = C_M(xa) + (x0 - xa) C_L)."""
    cascade = Cascade(spacing_detuning=spacing)
    s = CascadeSolver(cascade, k, COARSE)
    xa, xb, x0 = 0.1, 0.8, cascade.x0
    get = ((lambda **kw: s.tuned(SIGMA, **kw)) if cascade.period == 1
           else (lambda **kw: s.pair(BETA, **kw)))
    loads = lambda r: (r.cl, r.cm) if cascade.period == 1 else (r.cl_matrix, r.cm_matrix)
    (cla, cma), (clb, cmb) = loads(get(x0=xa)), loads(get(x0=xb))
    clh, cmh = loads(get(motion="plunge"))
    cma, cmb = cma + (x0 - xa) * cla, cmb + (x0 - xb) * clb
    assert_allclose((cla - clb) / (xa - xb), clh, atol=LINEAR * np.abs(clh).max())
    assert_allclose((cma - cmb) / (xa - xb), cmh, atol=LINEAR * np.abs(cmh).max())


@pytest.mark.parametrize("spacing", [0.0, 0.133])
def test_both_motions_from_one_solve(spacing):
    """motions() = tuned()/pair() of each motion (one factorisation, two right-hand sides), and
    matrix() is [[C_L,h, C_L,alpha], [C_M,h, C_M,alpha]] with 2x2 pair blocks."""
    cascade = Cascade(spacing_detuning=spacing)
    s = CascadeSolver(cascade, 0.8, COARSE)
    phases = SIGMA if cascade.period == 1 else BETA
    r = s.motions(phases, x0=0.3)
    assert r.cl.shape == (phases.size, cascade.period, cascade.period, len(MOTIONS))
    mat = r.matrix()
    p = cascade.period
    for m, motion in enumerate(MOTIONS):
        one = (s.tuned(phases, x0=0.3, motion=motion) if p == 1
               else s.pair(phases, x0=0.3, motion=motion))
        cl, cm = (one.cl, one.cm) if p == 1 else (one.cl_matrix, one.cm_matrix)
        part = r.of(motion)
        assert part.motion == motion
        assert_allclose(part.cl if p == 1 else part.cl_matrix, cl, rtol=1e-12)
        assert_allclose(part.cm if p == 1 else part.cm_matrix, cm, rtol=1e-12)
        assert_allclose(mat[:, :p, m * p:(m + 1) * p].reshape(cl.shape), cl, rtol=1e-12)
        assert_allclose(mat[:, p:, m * p:(m + 1) * p].reshape(cm.shape), cm, rtol=1e-12)


def test_two_blade_formulation_reproduces_tuned_plunge():
    """d = 0 solved as pairs: eigenvalues of the 2x2 plunge matrices are C_L,h at sigma and
    sigma + pi, 2 sigma = beta (discretisation level, as for pitch in tests/test_cascade.py)."""
    tuned = CascadeSolver(Cascade(), 1.0, COARSE)
    two = CascadeSolver(Cascade(), 1.0, COARSE, period=2)
    m = two.pair(BETA, motion="plunge").cl_matrix
    for b, mat in zip(BETA, m):
        ref = tuned.tuned([b / 2, b / 2 + np.pi], motion="plunge").cl
        assert_allclose(np.sort_complex(np.linalg.eigvals(mat)), np.sort_complex(ref),
                        atol=1e-3 * np.abs(ref).max())
        v = np.array([np.exp(0.5j * b), 1.0])
        assert_allclose(mat @ v, ref[0] * v, atol=1e-3 * np.abs(ref).max())
    assert_allclose(two.pair(BETA, motion="plunge").cm_matrix,
                    tuned.pair(BETA, motion="plunge").cm_matrix, atol=1e-3)


def test_plunge_influence_coefficients_match_single_blade_motion():
    """FFT of 128 plunge phases = moment on blade 0 with blade n alone plunging (non-periodic
    stack), as for pitch in tests/test_influence.py."""
    s = CascadeSolver(Cascade(), 1.0, Discretisation(cells=40, periods=40))
    ic = influence_coefficients(s, 128, motion="plunge")
    assert ic.motion == "plunge"
    table = dict(zip(ic.offsets.tolist(), ic.cm))
    for n in (1, 0, -1, -2, -6):
        assert_allclose(table[n], s.finite_stack(n, above=10, motion="plunge")[0], atol=1e-3)
    assert abs(table[2]) < 1e-3 and abs(table[3]) < 1e-3
    assert_allclose(ic.reconstruct(SIGMA[:3]), s.tuned(SIGMA[:3], motion="plunge").cm,
                    atol=5e-3)
    lift = dict(zip(ic.offsets.tolist(), ic.cl))
    sig = 2 * np.pi * np.arange(128) / 128
    assert_allclose(lift[0], np.mean(s.tuned(sig, motion="plunge").cl), rtol=1e-12)


@pytest.mark.parametrize("spacing", [0.0, 0.133])
def test_rotor_motion_matrix(spacing):
    """The 2N x 2N matrix's M_alpha block is rotor_moment_matrix; a travelling wave of plunge is
    an eigenvector of each block with the phase's coefficient."""
    cascade = Cascade(spacing_detuning=spacing)
    disc = Discretisation(cells=30, periods=30)
    n = 8
    a = rotor_motion_matrix(cascade, 1.0, n, disc)
    assert a.shape == (2 * n, 2 * n)
    assert_allclose(a[n:, n:], rotor_moment_matrix(cascade, 1.0, n, disc), rtol=1e-11,
                    atol=1e-13)
    if cascade.period == 1:
        s = CascadeSolver(cascade, 1.0, disc)
        sig = rotor_phases(n, 1)
        r = s.tuned(sig, motion="plunge")
        for phase, cl, cm in zip(sig, r.cl, r.cm):
            v = np.exp(1j * np.arange(n) * phase)
            assert_allclose(a[:n, :n] @ v, cl * v, atol=1e-11)
            assert_allclose(a[n:, :n] @ v, cm * v, atol=1e-11)


def test_plunge_surface_pressure():
    """Cp per unit h/c integrates to the loads, and is the pitch difference (linearity)."""
    s = CascadeSolver(Cascade(), 1.0, COARSE)
    phi = np.radians(60.0)
    sp = s.surface_pressure(phi, motion="plunge")[0]
    r = s.tuned([phi], motion="plunge")
    w = np.diff(sp.x)
    assert_allclose(np.sum(sp.dcp * w), r.cl[0], rtol=1e-10)
    alt = CascadeSolver(Cascade(spacing_detuning=0.133), 1.0, COARSE)
    pa, pb = (CascadeSolver(Cascade(spacing_detuning=0.133, x0=x), 1.0, COARSE)
              .surface_pressure(phi, moving="odd") for x in (0.2, 0.7))
    ph = alt.surface_pressure(phi, moving="odd", motion="plunge")
    for a, b, h in zip(pa, pb, ph):
        assert_allclose((a.cp_upper - b.cp_upper) / (0.2 - 0.7), h.cp_upper,
                        atol=LINEAR * np.abs(h.cp_upper).max())
        assert_allclose((a.cp_lower - b.cp_lower) / (0.2 - 0.7), h.cp_lower,
                        atol=LINEAR * np.abs(h.cp_lower).max())


def test_bad_motion():
    s = CascadeSolver(Cascade(), 1.0, Discretisation(cells=10, periods=10))
    for call in (lambda: s.tuned([0.0], motion="bend"), lambda: s.pair([0.0], motion="h"),
                 lambda: isolated_coefficients(1.2, 0.5, 0.5, "twist")):
        with pytest.raises(ValueError, match="plunge, pitch"):
            call()
    with pytest.raises(ValueError, match="x0"):
        s.motions([0.0], x0=float("nan"))
