"""Bending-torsion rotors in the time domain: 2 x 2 (tuned) and 4 x 4 (alternate) group fits,
the state space against exact roots, the steppers, the simulator and identification of (h, alpha)
records (synthetic aerodynamics; the cascade in the verification bench and one case below)."""
import detune_sim  # noqa: F401  (first: one BLAS thread before numpy starts)
import numpy as np
import pytest
from numpy.testing import assert_allclose

from test_bending_stability import N, bt, exact_roots
from detune_sim.aero.cascade import Discretisation
from detune_sim.aero.resonance import resonance_crossings
from detune_sim.aero.tables import RotorAero
from detune_sim.continuation import continued_roots
from detune_sim.conventions import Scales
from detune_sim.identify import ModalBasis, identify_decay, match_modes
from detune_sim.rotor import Rotor, RotorStructure
from detune_sim.timedomain import (BladeState, Kick, Simulator, build_state_space, fit_rotor,
                                   pluck, simulate)
from detune_sim.timedomain.plan import fit_weights, plan_model
from detune_sim.timedomain.rfa import aero_period
from detune_sim.timedomain.synthetic import demo_motion_aero

K = np.linspace(0.2, 3.0, 57)


def structure(period, x_alpha=0.15):
    torsion = RotorStructure.tuned(N, damping=0.002) if period == 1 else \
        RotorStructure.alternate(N, 0.08)
    return bt(torsion, 0.7, x_alpha, 0.003)


def exact_fit(aero, st, period):
    """The synthetic groups are exactly D + E s + poles: a fit with as many poles is exact."""
    return fit_rotor(K, aero(K), aero_period(aero(K), dofs=2), orders=(aero.lag_roots.size,),
                     tol=0.0, dofs=2, weights=fit_weights(st, period))


@pytest.mark.parametrize("period", [1, 2])
def test_group_fit_reproduces_the_load_matrix(period):
    aero, st = demo_motion_aero(N, period), structure(period)
    fit = exact_fit(aero, st, period)
    assert fit.period == period and fit.dofs == 2 and fit.groups[0].fit.const.shape == (2 * period,) * 2
    s = np.array([0.4j, 1.1j, -0.05 + 0.9j])               # on and off the sampled axis
    assert_allclose(fit(s), aero.at_s(s), atol=1e-11 * np.abs(aero.at_s(s)).max())
    again = type(fit).from_arrays(fit.to_arrays())
    assert again.dofs == 2 and np.array_equal(again(s), fit(s))


@pytest.mark.parametrize("period", [1, 2])
def test_state_space_eigenvalues_are_the_exact_roots(period):
    aero, st = demo_motion_aero(N, period), structure(period)
    model = build_state_space(st, exact_fit(aero, st, period), 1.0)
    modes = model.modes()
    exact = exact_roots(st, aero, 1.0, period)
    assert modes.selection == "roots" and modes.s.size == 2 * N
    dist = np.abs(modes.p[:, None] - exact[None, :])
    assert np.unique(dist.argmin(axis=1)).size == 2 * N
    assert dist.min(axis=1).max() < 1e-8
    assert_allclose(np.sort_complex(model.eigenvalues()), np.sort_complex(np.linalg.eigvals(model.a)),
                    atol=1e-10)


def test_without_coupling_the_torsion_modes_are_the_torsion_models():
    aero = demo_motion_aero(N, 1).without_coupling()
    st = structure(1, x_alpha=0.0)
    model = build_state_space(st, exact_fit(aero, st, 1), 1.0)
    torsion = aero.block(1, 1)
    t_fit = fit_rotor(K, torsion(K), 1, orders=(torsion.lag_roots.size,), tol=0.0)
    t_modes = build_state_space(st.torsion, t_fit, 1.0).modes()
    m = model.modes()
    alpha = m.shapes[N:]
    keep = np.linalg.norm(alpha, axis=0) > 0.5
    j = match_modes(m.p[keep], alpha[:, keep], t_modes.p, t_modes.shapes)
    assert_allclose(m.p[keep], t_modes.p[j], rtol=1e-10)


@pytest.mark.parametrize("period", [1, 2])
def test_block_and_dense_steppers_and_identification(period):
    aero, st = demo_motion_aero(N, period), structure(period)
    fit = exact_fit(aero, st, period)
    block = Simulator(st, fit, 1.0, 0.1, stepper="block")
    dense = Simulator(st, fit, 1.0, 0.1, stepper="dense")
    start = pluck(N, 0, 0.01, bending=0.003)
    for sim in (block, dense):
        sim.reset(start)
    first = block.output()
    assert_allclose(first[:2 * N], np.r_[start.bending, start.angle], atol=1e-15)
    a, b = block.step(2000), dense.step(2000)
    assert_allclose(a.positions, b.positions, atol=1e-13 * np.abs(a.positions).max())
    assert_allclose(a.lift, b.lift, atol=1e-12 * np.abs(a.lift).max())
    record = np.concatenate([first[None, :2 * N], a.positions])
    basis = ModalBasis.travelling_waves(N, period, 2)
    found = identify_decay(record, 0.1, 1.0, basis, band=(0.5, 1.3), columns=60)
    modes = block.modes
    model = dict(zip(modes.labels, modes.p))
    assert [m.label for m in found] == basis.all_labels
    assert max(abs(complex(m.damping, m.frequency) - model[m.label]) for m in found) < 1e-8


def test_simulator_kicks_and_record():
    aero, st = demo_motion_aero(N, 1), structure(1)
    fit = exact_fit(aero, st, 1)
    sim = Simulator(st, fit, 1.0, 0.1)
    sim.kick(3, 0.02, motion="plunge")
    x = sim.output()
    impulse = np.zeros(2 * N)
    impulse[3] = 0.02
    rate = (8 / np.pi) * np.linalg.solve(st.mass_matrix(), impulse)   # M_s q' = (8/pi) int u
    assert_allclose(x[2 * N:4 * N], rate, atol=1e-15)
    sim.reset()
    sim.kick(3, 0.02)                                       # a moment impulse: alpha row
    impulse = np.zeros(2 * N)
    impulse[N + 3] = 0.02
    assert_allclose(sim.output()[2 * N:4 * N],
                    (8 / np.pi) * np.linalg.solve(st.mass_matrix(), impulse), atol=1e-15)
    scales = Scales(chord_m=0.1, speed_m_s=400.0, density_kg_m3=1.2)
    rec = simulate(st, fit, 1.0, 0.1, 20.0, kicks=[Kick(1.0, 2, 0.01)],
                   initial=pluck(N, 0, 0.0, bending=0.002), scales=scales)
    assert rec.bending.shape == rec.angle.shape == rec.lift.shape == (201, N)
    assert rec.bending[0, 0] == 0.002 and rec.lift_unit == "N/m"
    assert rec.params["initial"]["bending"][0] == 0.002
    assert rec.mode_shapes.shape == (2 * N, 2 * N)
    torsion = aero.block(1, 1)
    torsion_only = Simulator(st.torsion, fit_rotor(K, torsion(K), 1, orders=(3,), tol=0.0),
                             1.0, 0.1)
    with pytest.raises(ValueError, match="plunge kick"):
        torsion_only.kick(0, 0.01, motion="plunge")
    with pytest.raises(ValueError, match="torsion-only"):
        torsion_only.reset(BladeState(np.zeros(N), np.zeros(N), np.ones(N)))


def test_cascade_case_1_with_a_bending_mode_against_the_continued_roots():
    """Fast subset of bench.verify_timedomain --bending 0.7,0.1 (20-cell tables): every mode of
    the time-domain model of case 1 at k_ref = 0.9 within 1e-4 of the exact continued root,
    the least-stable one within 5 %, the same verdict, no unstable aerodynamic eigenvalue."""
    rotor = Rotor.paper(1)
    st = bt(rotor.structure, 0.7, 0.1)
    tables = RotorAero(rotor.cascade, N, Discretisation(cells=20, periods=20), dofs=2)
    k_ref = 0.9
    fit, model = plan_model(tables, st, k_ref, workers=2)
    modes = model.modes()
    exact = continued_roots(st, tables, k_ref, aero_many=lambda ks: tables.many(ks, 2),
                            branch_points=resonance_crossings(rotor.cascade, N, 0.5 * k_ref,
                                                              1.6 * k_ref))
    assert exact.all_converged
    j = match_modes(modes.p, modes.shapes, exact.p, exact.shapes)
    assert np.abs(modes.p - exact.p[j]).max() < 1e-4
    least, least_exact = modes.p.real.max(), exact.p.real.max()
    assert abs(least - least_exact) <= max(0.05 * abs(least_exact), 2e-5)
    assert (least > 0) == (least_exact > 0)
    structural = set(np.round(modes.s, 9))
    others = [s for s in model.eigenvalues() if s.imag >= 0 and np.round(s, 9) not in structural]
    assert max(s.real for s in others) < 0
