"""Accuracy presets and the fast paths of the cascade solver (issue 11).

Errors are max |C_M - C_M(reference)| / max |C_M| for the 12 phases of a 12-blade rotor at the
default geometry, M = 1.15, k = 1; the reference is 800 cells / 160 periods with the whole
Mach-wave jump closure (the README's convergence reference)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from detune_sim.aero.cascade import (HIGH_K_CELLS, LOW_K, LOW_K_MAX_SCALE, PRESET_ERROR,
                                     PRESET_ERROR_K, PRESETS, CascadeSolver, Discretisation)
from detune_sim.aero.influence import rotor_phases
from detune_sim.aero.kernels import (UGrid, Wavenumbers, antiderivatives,
                                     hydrodynamic_antiderivatives, pressure_antiderivatives,
                                     pressure_kernel, velocity_antiderivatives, velocity_kernel)
from detune_sim.conventions import MOTIONS
from detune_sim.aero.tail import WaveTail
from detune_sim.geometry import Cascade

SIGMA = rotor_phases(12, 1)
REFERENCE = Discretisation(cells=800, periods=160, du=1.0 / 100.0, reflections=None)


def _cm(cascade, k, disc, phases=SIGMA):
    return CascadeSolver(cascade, k, disc).tuned(phases).cm


def _err(value, ref):
    return np.abs(value - ref).max() / np.abs(ref).max()


@pytest.fixture(scope="module")
def reference():
    return _cm(Cascade(), 1.0, REFERENCE)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_error_within_its_bound(reference, name):
    assert _err(_cm(Cascade(), 1.0, PRESETS[name]), reference) < PRESET_ERROR[name]


@pytest.mark.parametrize("spacing, k", [(0.0, 0.3), (0.0, 0.32), (0.0, 0.52), (0.0, 1.4),
                                        (0.133, 1.4), (0.133, 2.0)])
def test_preset_error_across_k(spacing, k):
    """Every preset within PRESET_ERROR_K at low and high k on both geometries: above k = 1 the
    cells grow as HIGH_K_CELLS k (with 100 cells the default was 5.7e-4 at k = 1.4 uniform and
    7.5e-4 at 2.0 alternate; measured now 1.3e-4 and 1.3e-4); at k = 0.32 and 0.52 the
    hydrodynamic tail holds them (with the plain tail: default 1.2e-3 at 0.32, fast 6.5e-2 at
    0.32 and 1.1e-1 at 0.52)."""
    cascade = Cascade(spacing_detuning=spacing)
    phases = rotor_phases(12, cascade.period)

    def cm(disc):
        s = CascadeSolver(cascade, k, disc)
        return s.tuned(phases).cm if cascade.period == 1 else s.pair(phases).cm_matrix

    ref = cm(REFERENCE)
    for name in PRESETS:
        assert _err(cm(Discretisation.preset(name, k)), ref) < PRESET_ERROR_K[name], name
    if k > 1:           # the fixed 100 cells would not do: the growth is what holds the bound
        assert _err(cm(PRESETS["default"]), ref) > PRESET_ERROR_K["default"]


# Below LOW_K the reference needs the periods too: 320 LOW_K / k of them (960 at k = 0.1, where
# 640 and 1280 periods agree to 1.6e-8 of max |C_M| with the plain tail, so the tail does not
# matter); 400 cells are within 6e-7 of 800 there (both geometries, both motions).
LOW_K_REFERENCE = Discretisation(cells=400, periods=960, du=1.0 / 100.0, reflections=None)


def _motions(cascade, k, disc):
    """C_M of (plunge, pitch) per phase from one solve: (n_phase, P, P, 2)."""
    return CascadeSolver(cascade, k, disc).motions(rotor_phases(12, cascade.period)).cm


@pytest.mark.parametrize("spacing", [0.0, 0.133])
def test_preset_error_at_low_k(spacing):
    """Every preset within PRESET_ERROR_K at k = 0.1, pitch and plunge: below LOW_K the periods
    and the tail window grow as LOW_K / k with the hydrodynamic tail (measured: default 2.7e-5
    uniform, 1.6e-5 alternate; with 80 periods it was 3.0e-2 uniform, worst at sigma = -30 deg,
    0.9 deg from a resonance, and 5.7e-4 alternate)."""
    cascade = Cascade(spacing_detuning=spacing)
    ref = _motions(cascade, 0.1, LOW_K_REFERENCE)
    for name in PRESETS:
        disc = Discretisation.preset(name, 0.1)
        assert disc.periods == np.ceil(PRESETS[name].periods * LOW_K / 0.1) and disc.hydrodynamic
        got = _motions(cascade, 0.1, disc)
        for m, motion in enumerate(MOTIONS):
            assert _err(got[..., m], ref[..., m]) < PRESET_ERROR_K[name], (name, motion)
    if spacing == 0.0:      # the k >= LOW_K preset would not do: the growth holds the bound
        assert _err(_motions(cascade, 0.1, PRESETS["default"])[..., 1], ref[..., 1]) > \
            PRESET_ERROR_K["default"]


@pytest.mark.parametrize("spacing, k", [(0.0, 0.3), (0.0, 1.4), (0.133, 2.0)])
def test_preset_error_in_plunge(spacing, k):
    """Plunge (C_M,h, C_L,h per unit h/c) is within the same bounds as pitch (measured default:
    1.3e-4, 8.4e-5, 7.3e-5 of max |C_M,h|)."""
    cascade = Cascade(spacing_detuning=spacing)
    ref = CascadeSolver(cascade, k, REFERENCE).motions(rotor_phases(12, cascade.period))
    for name in PRESETS:
        got = CascadeSolver(cascade, k, Discretisation.preset(name, k)).motions(
            rotor_phases(12, cascade.period))
        assert _err(got.cm[..., 0], ref.cm[..., 0]) < PRESET_ERROR_K[name], name
        assert _err(got.cl[..., 0], ref.cl[..., 0]) < PRESET_ERROR_K[name], name


def test_low_k_presets_keep_the_cost_at_and_above_low_k():
    for name in PRESETS:
        for k in (LOW_K, 0.6, 1.0):
            assert Discretisation.preset(name, k).periods == PRESETS[name].periods
            assert Discretisation.preset(name, k).hydrodynamic
        assert Discretisation.preset(name, 0.0) == PRESETS[name]      # steady: no far field
        tiny = Discretisation.preset(name, 1e-6)
        assert tiny.periods == np.ceil(PRESETS[name].periods * LOW_K_MAX_SCALE)


@pytest.mark.parametrize("k", [0.1, 0.32])
def test_hydrodynamic_tail_converges_in_periods(k):
    """The kernels' hydrodynamic part exp(-i k x - k |y|), summed exactly, instead of leaking into
    the cylindrical-wave fit: at 80 periods, against 800 periods (the explicit sum, whose tail is
    e^-32 there), the plain tail is 3.0e-2 (k = 0.1) and 1.1e-3 (k = 0.32, sigma = -90 deg, 3 deg
    from a resonance) off, the hydrodynamic one 3.5e-3 and 7.1e-5 (50 cells)."""
    ref = _cm(Cascade(), k, Discretisation(cells=50, periods=800))
    plain = _err(_cm(Cascade(), k, Discretisation(cells=50, periods=80, hydrodynamic=False)),
                 ref)
    hydro = _err(_cm(Cascade(), k, Discretisation(cells=50, periods=80, hydrodynamic=True)), ref)
    assert hydro < plain / 8, (hydro, plain)
    assert hydro < (5e-3 if k < 0.2 else 1e-4)


def test_hydrodynamic_part_of_the_kernel():
    """g_hyd = q exp(i kappa X - q |Y|), q = k / beta, from int_|Y|^inf exp(-i kappa X') J0(nu
    sqrt(X'^2 - Y^2)) dX' = exp(-q |Y|) / q (Gradshteyn & Ryzhik 6.616.1 continued to
    p = i kappa): checked with a convergence factor exp(-eps X') against scipy's quad (where the
    closed form has p = eps + i kappa), and its antiderivatives against the trapezoidal rule."""
    from scipy.integrate import quad
    from scipy.special import j0
    w = Wavenumbers.of(1.15, 0.1)
    assert_allclose(np.sqrt(w.nu ** 2 - w.kappa ** 2), 0.1 / w.beta, rtol=1e-14)
    y = 8.0
    for eps in (0.05, 0.02):
        f = lambda x, part: part(np.exp(-(1j * w.kappa + eps) * x)
                                 * j0(w.nu * np.sqrt(max(x * x - y * y, 0.0))))
        num = sum(sg * quad(f, y, 40.0 / eps, args=(part,), limit=5000)[0]
                  for sg, part in ((1, np.real), (1j, np.imag)))
        p = eps + 1j * w.kappa
        r = np.sqrt(p * p + w.nu ** 2)
        assert_allclose(num, np.exp(-y * r) / r, rtol=1e-7)
    grid = UGrid.build(1.0 / 4000.0, [])
    dx, yy = np.array([-40.0, -3.0]), np.array([9.0, 1.2])
    g1, g2 = hydrodynamic_antiderivatives(grid, dx, yy, w)
    q = 0.1 / w.beta
    g = q * np.exp(1j * w.kappa * (grid.nodes[None, :] - dx[:, None]) - q * yy[:, None])
    trap = lambda v: np.concatenate([np.zeros((2, 1)), np.cumsum(
        0.5 * (v[:, 1:] + v[:, :-1]) * np.diff(grid.nodes), axis=1)], axis=1)
    assert_allclose(g1, trap(g), atol=1e-9 * np.abs(g1).max())
    assert_allclose(g2, trap(g1), atol=1e-9 * np.abs(g2).max())
    zero = hydrodynamic_antiderivatives(grid, dx, yy, Wavenumbers.of(1.15, 0.0))
    assert not np.any(zero[0]) and not np.any(zero[1])


def test_preset_lookup():
    assert Discretisation.preset("default") == PRESETS["default"]
    assert Discretisation.preset("default", 1.0) == PRESETS["default"]
    assert Discretisation.preset("default", 1.5).cells == np.ceil(100 * HIGH_K_CELLS * 1.5)
    # the CLI's flags (100 cells, 80 periods) are the default preset
    assert PRESETS["default"] == Discretisation(cells=100, periods=80)
    with pytest.raises(ValueError, match="preset"):
        Discretisation.preset("ultra")
    with pytest.raises(ValueError, match="reflections"):
        Discretisation(reflections=0)


def test_reflection_limited_jumps_keep_second_order(reference):
    err = [_err(_cm(Cascade(), 1.0, Discretisation(cells=n, periods=80)), reference)
           for n in (25, 50, 100, 200)]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all(orders > 1.6), orders


@pytest.mark.parametrize("cascade,k", [(Cascade(), 0.6), (Cascade(), 1.4),
                                       (Cascade(stagger_deg=57.5, gap=0.72), 1.0),
                                       (Cascade(mach=1.3), 1.0)])
def test_reflection_limited_jumps_as_accurate_as_the_whole_closure(cascade, k):
    """Jump points beyond 3 reflections (176 of 179 at the default geometry) act as local
    refinement, not as jumps that must be resolved: at the same cells the whole closure is at
    most 1.7x more accurate (k = 0.6), and twice the cells with 3 reflections, still fewer
    unknowns than the whole closure, beat it."""
    ref = _cm(cascade, k, Discretisation(cells=400, periods=80, reflections=None))
    for cells in (50, 100):
        whole = CascadeSolver(cascade, k, Discretisation(cells=cells, periods=80,
                                                         reflections=None))
        limited = CascadeSolver(cascade, k, Discretisation(cells=cells, periods=80))
        doubled = CascadeSolver(cascade, k, Discretisation(cells=2 * cells, periods=80))
        e_whole, e_limited, e_doubled = (_err(s.tuned(SIGMA).cm, ref)
                                         for s in (whole, limited, doubled))
        assert e_limited < 1.8 * e_whole + 2e-5, (cells, e_limited, e_whole)
        assert e_doubled < e_whole, (cells, e_doubled, e_whole)
        if cascade == Cascade():
            assert doubled.edges.size < whole.edges.size


@pytest.mark.parametrize("mach,k", [(1.15, 1.0), (1.5, 0.3), (2.0, 2.0)])
def test_batched_kernels_equal_the_per_source_quadrature(mach, k):
    """All sources in one pass (h integrated in X with the Gauss integration matrix) against
    antiderivatives() with velocity_kernel / pressure_kernel one source at a time."""
    c = Cascade(mach=mach, stagger_deg=80.0 if mach > 1.5 else 59.53)
    s = CascadeSolver(c, k, Discretisation(cells=20, periods=12))
    w = Wavenumbers.of(c.mach, k)
    grid = UGrid.build(1.0 / 100.0, sorted({x.shift for x in s.sources}))
    shift, dx, y, ys = (np.array([getattr(x, f) for x in s.sources])
                        for f in ("shift", "dx", "y", "y_signed"))
    g1, g2 = velocity_antiderivatives(grid, shift, dx, y, w, order=6)
    p1, p2 = pressure_antiderivatives(grid, shift, dx, ys, w, order=6)
    for i, x in enumerate(s.sources):
        a1, a2 = antiderivatives(grid, x.shift, x.dx, lambda u: velocity_kernel(u, x.y, w))
        scale = np.abs(a1).max() + 1e-300
        assert_allclose(g1[i], a1, atol=1e-11 * scale)
        assert_allclose(g2[i], a2, atol=1e-11 * scale)
        if x.y > 0:
            b1, _ = antiderivatives(grid, x.shift, x.dx,
                                    lambda u: pressure_kernel(u, x.y_signed, w))
            assert_allclose(p1[i], b1, atol=1e-12 * (np.abs(b1).max() + 1e-300))
        else:
            assert not np.any(p1[i]) and not np.any(p2[i])


def test_vectorised_tail_equals_one_phase_at_a_time():
    rng = np.random.default_rng(1)
    js = np.arange(51, 81, dtype=float)
    tail = WaveTail.fit(js, rng.normal(size=(30, 7)) + 1j * rng.normal(size=(30, 7)), 1.3, 0.7,
                        0.2)
    phi = np.linspace(-3, 3, 9)
    many = tail.sum(phi, 2.1)
    for p, row in zip(phi, many):
        assert_allclose(row, tail.sum(float(p), 2.1), rtol=1e-13)


def test_batched_phases_equal_one_phase_at_a_time():
    s = CascadeSolver(Cascade(spacing_detuning=0.133), 1.0, Discretisation(cells=30, periods=20))
    beta = np.radians([0.0, 60.0, 200.0])
    many = s.pair(beta).cm_matrix
    for b, m in zip(beta, many):
        assert_allclose(s.pair([b]).cm_matrix[0], m, rtol=1e-12)


def test_cell_edges_have_no_slivers():
    """Jump points that coincide up to rounding (commensurate geometry) are one cell edge."""
    for reflections in (3, None):
        s = CascadeSolver(Cascade(stagger_deg=57.5, gap=0.72), 1.0,
                          Discretisation(cells=50, periods=20, reflections=reflections))
        assert np.diff(s.edges).min() > 1e-8
