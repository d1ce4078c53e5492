"""Cascade solver: isolated and steady limits, convergence, consistency, resonance, bad input.

Tolerances come from the convergence study in the README (cells: second order, 7.6e-4 of
max |C_M| at 50 cells; periods: 4e-5 at 40 periods with the tail)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.aero.cascade import EVEN, ODD, CascadeSolver, Discretisation
from detune_sim.aero.isolated import isolated_coefficients
from detune_sim.aero.resonance import resonance_phases, resonance_warnings
from detune_sim.geometry import Cascade
from steady_tracing import steady_moment

COARSE = Discretisation(cells=50, periods=40)
SIGMA = np.radians(np.arange(-150, 181, 30))


@pytest.fixture(scope="module")
def default_solver():
    return CascadeSolver(Cascade(), 1.0, COARSE)


@pytest.mark.parametrize("mach,k,x0", [(1.15, 1.0, 0.5), (1.5, 0.3, 0.0), (2.0, 2.0, 0.4)])
def test_self_operator_is_the_isolated_plate(mach, k, x0):
    """With the neighbours' fields switched off, the discretised equation is the single plate."""
    s = CascadeSolver(Cascade(mach=mach, stagger_deg=80.0, x0=x0), k, COARSE, interference=False)
    cl, cm = isolated_coefficients(mach, k, x0)
    r = s.tuned([0.3])
    assert_allclose(r.cm[0], cm, atol=2e-3 * abs(cl))
    assert_allclose(r.cl[0], cl, rtol=1e-3)


def test_cascade_approaches_isolated_as_gap_grows():
    """Interference from neighbours decays with the gap (cylindrical waves, ~ gap^-1/2, with
    resonance cusps sweeping through the phases): the median distance to the isolated plate over
    the phases shrinks as the gap grows (measured 0.24, 0.044, 0.011 for gaps 2, 8, 64)."""
    _, cm_iso = isolated_coefficients(1.15, 1.0, 0.5)
    dist = []
    for gap in (2.0, 8.0, 64.0):
        r = CascadeSolver(Cascade(gap=gap), 1.0, Discretisation(cells=40, periods=40)).tuned(SIGMA)
        dist.append(np.median(np.abs(r.cm - cm_iso)))
    assert dist[0] > dist[1] > dist[2]
    assert dist[2] < 0.03 * abs(cm_iso)


@pytest.mark.parametrize("sigma", [0.5, 2.0, -1.5, 3.0])
def test_steady_limit_against_wave_tracing(sigma):
    s = CascadeSolver(Cascade(), 0.0, COARSE)
    r = s.tuned([sigma])
    cm, cl = steady_moment(1.15, 59.53, 0.7889, 0.5, sigma)
    assert_allclose(r.cm[0], cm, atol=5e-4)
    assert_allclose(r.cl[0], cl, atol=2e-3)


def test_small_k_approaches_steady():
    s0 = CascadeSolver(Cascade(), 0.0, COARSE).tuned([1.0]).cm[0]
    diffs = [abs(CascadeSolver(Cascade(), k, COARSE).tuned([1.0]).cm[0] - s0) for k in (0.02, 0.01)]
    assert diffs[1] < 0.6 * diffs[0]


def test_cell_convergence_is_second_order():
    ref = CascadeSolver(Cascade(), 1.0, Discretisation(cells=200, periods=40)).tuned(SIGMA[::3]).cm
    err = [np.abs(CascadeSolver(Cascade(), 1.0, Discretisation(cells=n, periods=40)).tuned(SIGMA[::3]).cm
                  - ref).max() for n in (25, 50)]
    order = np.log2(err[0] / err[1])
    assert 1.5 < order < 3.0
    assert err[1] < 1e-3 * np.abs(ref).max()


def test_period_sum_converges_with_tail():
    """Away from resonances (> 5 deg) 40 periods are within 1e-4 of 80; nearer, the tail's
    fitted amplitude is amplified by |psi|^-1/2 (README), -30 deg is 1.2 deg from one."""
    far = SIGMA[resonance_phases(Cascade(), 1.0).distance(SIGMA) > np.radians(5.0)]
    r = [CascadeSolver(Cascade(), 1.0, Discretisation(cells=30, periods=p)).tuned(far).cm
         for p in (20, 40, 80)]
    assert np.abs(r[1] - r[2]).max() < 1e-4
    assert np.abs(r[1] - r[2]).max() < np.abs(r[0] - r[2]).max()


def test_truncated_sum_without_tail_is_worse():
    """The plain truncation (no tail) leaves an N^-1/2 error, the tail removes it."""
    ref = CascadeSolver(Cascade(), 1.0, Discretisation(cells=30, periods=80)).tuned(SIGMA).cm
    plain = CascadeSolver(Cascade(), 1.0, Discretisation(cells=30, periods=40, tail=False)).tuned(SIGMA).cm
    assert np.abs(plain - ref).max() > 1e-3


def test_periodic_in_sigma(default_solver):
    a = default_solver.tuned([0.4, 1.9]).cm
    b = default_solver.tuned([0.4 + 2 * np.pi, 1.9 - 4 * np.pi]).cm
    assert_allclose(a, b, rtol=1e-10)


def test_pair_path_with_zero_detuning_reproduces_tuned(default_solver):
    two = CascadeSolver(Cascade(), 1.0, COARSE, period=2)
    beta = np.radians([0.0, 60.0, 150.0, 240.0])
    m = two.pair(beta).cm_matrix
    for b, mat in zip(beta, m):
        ev = np.linalg.eigvals(mat)
        ref = default_solver.tuned([b / 2, b / 2 + np.pi]).cm
        assert_allclose(np.sort_complex(ev), np.sort_complex(ref), atol=1e-3)
        # eigenvector of C_M(sigma): (alpha_odd, alpha_even) = (exp(i sigma), 1)
        v = np.array([np.exp(0.5j * b), 1.0])
        assert_allclose(mat @ v, ref[0] * v, atol=1e-3)
    assert_allclose(two.pair(beta).cm_matrix, default_solver.pair(beta).cm_matrix, atol=1e-3)


def test_alternate_spacing_swaps_with_sign_of_d():
    """d -> -d swaps the roles of the odd and even reference blades (up to the pair phase shift)."""
    b = np.radians(120.0)
    p = CascadeSolver(Cascade(spacing_detuning=0.133), 1.0, COARSE).pair([b]).cm_matrix[0]
    q = CascadeSolver(Cascade(spacing_detuning=-0.133), 1.0, COARSE).pair([b]).cm_matrix[0]
    # diagonal (self-set) terms of the blade above the narrow passage are exchanged
    assert_allclose(p[EVEN, EVEN], q[ODD, ODD], atol=1e-3)
    assert_allclose(p[ODD, ODD], q[EVEN, EVEN], atol=1e-3)
    assert abs(p[ODD, ODD] - p[EVEN, EVEN]) > 0.05


def test_surface_pressures_integrate_to_loads(default_solver):
    sp = default_solver.surface_pressure(np.radians(60.0))[0]
    r = default_solver.tuned([np.radians(60.0)])
    w = np.diff(sp.x)
    assert_allclose(np.sum(sp.dcp * w), r.cl[0], rtol=1e-10)
    assert_allclose(sp.dcp, sp.cp_lower - sp.cp_upper)
    assert np.all(np.isfinite(sp.cp_upper))


@pytest.mark.parametrize("spacing", [0.0, 0.133])
def test_surface_pressure_with_the_incident_tail_converges(spacing):
    """Each surface's Cp sums the blades' incident pressure: truncated after the periods it errs
    as periods^-1/2 (3.2e-2 of max |Cp_upper| at 80 periods, 7.9e-3 at 1280, k = 1, sigma = 0);
    with the far-field tail of the pressure kernels 80 periods are within 6.3e-8 of 1280 (alternate
    2.0e-9; at sigma = -30 deg, 1.2 deg from a resonance, 1.3e-6).  The jump is the same."""
    cascade = Cascade(spacing_detuning=spacing)
    sp = lambda p, tail: CascadeSolver(cascade, 1.0, Discretisation(cells=50, periods=p)) \
        .surface_pressure(0.0, incident_tail=tail)
    ref = sp(1280, True)
    plain, tailed = sp(80, False), sp(80, True)
    for r, a, b in zip(ref, plain, tailed):
        scale = np.abs(r.cp_upper).max()
        assert np.abs(a.cp_upper - r.cp_upper).max() > 1e-2 * scale
        assert_allclose(b.cp_upper, r.cp_upper, atol=1e-6 * scale)
        assert_allclose(b.cp_lower, r.cp_lower, atol=1e-6 * scale)
        assert_allclose(b.dcp, a.dcp, atol=1e-13 * np.abs(a.dcp).max())


def test_resonance_angles_formula_and_behaviour():
    c = Cascade()
    res = resonance_phases(c, 1.0)
    m, xi, s = c.mach, np.radians(c.stagger_deg), c.gap
    for sg, val in ((1, res.plus), (-1, res.minus)):
        ref = -s * m / (m * np.sin(xi) + sg * np.sqrt(1 - m * m * np.cos(xi) ** 2))
        assert_allclose(np.exp(1j * val), np.exp(1j * ref), atol=1e-12)
    solver = CascadeSolver(c, 1.0, Discretisation(cells=30, periods=80))
    r0 = res.minus
    cm = solver.tuned(r0 + np.array([-1e-3, -1e-4, 0.0, 1e-4, 1e-3])).cm
    assert np.all(np.isfinite(cm))
    # continuous through the cusp: neighbours within the sqrt-cusp scale 4 sqrt(eps)
    assert abs(cm[1] - cm[2]) < 0.06 and abs(cm[3] - cm[2]) < 0.06
    assert abs(cm[0] - cm[4]) > abs(cm[1] - cm[3])
    assert resonance_warnings(c, 1.0, [r0 + 0.01]) and not resonance_warnings(c, 1.0, [r0 + 0.2])


@pytest.mark.parametrize("kw,match", [
    (dict(mach=1.0), "mach"), (dict(mach=1.15, stagger_deg=20.0), "leading-edge locus"),
    (dict(gap=0.0), "gap"), (dict(spacing_detuning=1.0), "spacing_detuning"),
    (dict(x0=float("nan")), "x0"), (dict(mach=float("inf")), "mach")])
def test_bad_geometry(kw, match):
    with pytest.raises(ValueError, match=match):
        Cascade(**kw)


def test_bad_k_and_discretisation():
    with pytest.raises(ValueError, match="k"):
        CascadeSolver(Cascade(), -0.1)
    with pytest.raises(ValueError, match="cells"):
        Discretisation(cells=2)


def test_jump_points_are_closed_under_the_shifts():
    """Every tracked jump point maps to a jump point (or off the chord) under every shift, so the
    cell edges carry all Mach-wave discontinuities (no cap reached for the default geometry),
    when the whole closure is asked for (reflections=None)."""
    s = CascadeSolver(Cascade(), 1.0, Discretisation(cells=50, periods=40, reflections=None))
    pts = np.concatenate([[0.0, 1.0], s.jump_points])
    for src in s.sources:
        if 0 < abs(src.shift) < 1:
            moved = pts + src.shift
            moved = moved[(moved > 1e-9) & (moved < 1 - 1e-9)]
            assert np.all(np.min(np.abs(moved[:, None] - s.jump_points[None, :]), axis=1) < 1e-9)
    with pytest.warns(RuntimeWarning, match="max_jumps"):
        CascadeSolver(Cascade(), 1.0, Discretisation(cells=20, periods=10, max_jumps=20,
                                                     reflections=None))


def test_resolution_criteria():
    """Cells per wavelength 2 pi / mu of the pressure jump and the kernel node step du k/(M - 1)
    (aero.cascade: MIN_CELLS_PER_WAVELENGTH, MAX_KERNEL_STEP_RAD): the presets are resolved from
    k = 0.1 to 3.5 (fast's du = 1/20 reaches 1.2 rad at k = 3.6, default's 1/25 at 4.5); at
    k = 6 the default preset's du is 1.6 rad of the kernels' wave (its error 2.5e-3 of max
    |C_M|, 2.5e-4 with du / 2); 20 cells at k = 2 are 15 per wavelength (error 9.9e-3)."""
    for name in ("fast", "default", "fine"):
        for k in (0.1, 1.0, 2.0, 3.5):
            assert not Discretisation.preset(name, k).resolution(1.15, k).warnings(), (name, k)
    assert not Discretisation.preset("default", 4.0).resolution(1.15, 4.0).warnings()
    r = Discretisation.preset("default", 6.0).resolution(1.15, 6.0)
    assert_allclose(r.kernel_step_rad, 6.0 / 25.0 / 0.15, rtol=1e-12)
    assert len(r.warnings()) == 1 and "kernels are under-resolved" in r.warnings()[0]
    r = Discretisation(cells=20).resolution(1.15, 2.0)
    assert_allclose(r.cells_per_wavelength, 20 * 2 * np.pi * 0.3225 / (2.0 * 1.3225), rtol=1e-12)
    assert "chord is under-resolved" in r.warnings()[0]
    assert not Discretisation(cells=20).resolution(1.15, 0.0).warnings()      # steady
