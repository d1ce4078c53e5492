"""End-to-end run on the real cascade aerodynamics (coarse): outputs, agreement, bad input."""
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from detune_sim import cli
from detune_sim.aero.cascade import Discretisation
from detune_sim.rotor import Rotor
from detune_sim.run import RunConfig, result_of, run, save

COARSE = Discretisation(cells=20, periods=20)


@pytest.fixture(scope="module")
def case1(tmp_path_factory):
    cfg = RunConfig(Rotor.paper(1), k=1.0, duration=300.0, dt=0.1, excitation="pluck", disc=COARSE)
    rec = run(cfg)
    out = tmp_path_factory.mktemp("run") / "case1"
    return rec, save(rec, out), out


def test_identified_damping_matches_model_eigenvalues(case1):
    rec, written, _ = case1
    s = result_of(rec, written).as_json()
    assert len(s["modes"]) == 12
    for m in s["modes"]:
        tol = max(0.02 * abs(m["damping_eig"]), 1e-4)
        assert abs(m["damping_identified"] - m["damping_eig"]) < tol, m
        assert abs(m["frequency_identified"] - m["frequency_eig"]) < 1e-3, m


def test_outputs_are_real_files(case1):
    rec, written, out = case1
    assert [p.suffix for p in written] == [".npz", ".mcap", ".rrd"]
    data = np.load(written[0])
    np.testing.assert_array_equal(data["angle"], rec.angle)
    assert json.loads(str(data["params"]))["case"] == 1
    with open(written[1], "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/blade_states", "/diagnostics", "/modal_damping"} <= topics
    assert rec.root_locus and len(rec.root_locus["damping"]) == 12


def test_existing_outputs_are_not_touched(case1, tmp_path):
    rec, written, out = case1
    before = written[1].read_bytes()
    with pytest.raises(FileExistsError):
        save(rec, out)
    assert written[1].read_bytes() == before


@pytest.mark.parametrize("argv", [["--case", "7"], ["--duration", "-1"], ["--dt", "0"],
                                  ["--k", "nan"], ["--excitation", "bogus"], ["--dt", "50"]])
def test_run_bad_input_exits_2(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) if "bogus" in argv else _nothing():
        code = cli.main(["run", "--out", str(tmp_path / "x")] + argv)
        assert code == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _model_and_exact(case, k_ref, freq_ratio=None):
    """The paper case's model (coarse) and its exact continued roots; freq_ratio: the blade
    frequencies instead of the case's."""
    from detune_sim.aero.resonance import resonance_crossings
    from detune_sim.aero.tables import RotorAero
    from detune_sim.cases import CALIBRATED, build
    from detune_sim.continuation import continued_roots
    from detune_sim.rotor import RotorStructure
    from detune_sim.timedomain import build_state_space
    from detune_sim.timedomain.plan import fit_aero

    cascade, structure = build(case, CALIBRATED)
    if freq_ratio is not None:
        structure = RotorStructure(structure.mass_ratio, structure.r_alpha, freq_ratio,
                                   structure.damping)
    aero = RotorAero(cascade, 12, COARSE)
    fit = fit_aero(aero, structure, k_ref)
    model = build_state_space(structure, fit, k_ref)
    exact = continued_roots(structure, aero, k_ref, aero_many=aero.many,
                            branch_points=resonance_crossings(cascade, 12, 0.5 * k_ref,
                                                              1.6 * k_ref))
    gaps = np.array([np.min(np.abs(model.modes().p - p)) for p in exact.p[exact.converged]])
    return fit, model, exact, gaps


@pytest.mark.parametrize("case, k_ref", [(1, 1.0), (3, 1.0), (5, 1.0), (3, 0.9), (1, 0.95)])
def test_time_domain_eigenvalues_vs_exact_continued_roots(case, k_ref):
    """The model's eigenvalues converge to the roots of the continued cascade aerodynamics
    (continuation.py, an independent use of the same tables): acceptance of the time-domain
    issue, on coarse aerodynamics: every mode within 1e-4 in d and nu, the least stable within
    max(5 % |d|, 2e-5), the verdict of p-k, no unstable aerodynamic (non-structural) eigenvalue.
    Case 3 at k_ref = 0.9 has a mode 0.005 below its group's resonance crossing, case 1 at 0.95
    one 0.006 above it."""
    _, model, exact, gaps = _model_and_exact(case, k_ref)
    modes = model.modes()
    assert modes.selection == "roots"
    assert exact.converged.sum() >= 11 and gaps.max() < 1e-4
    least = exact.least_stable()
    d_model = modes.p.real.max()
    assert abs(d_model - least.p.real) <= max(0.05 * abs(least.p.real), 2e-5)
    assert (d_model > 0) == (exact.p_pk.real.max() > 0)
    structural = {complex(round(s.real, 9), round(s.imag, 9)) for s in modes.s}
    others = [s for s in model.eigenvalues() if s.imag >= 0
              and complex(round(s.real, 9), round(s.imag, 9)) not in structural]
    assert max(s.real for s in others) < 0


def test_mode_beside_a_crossing_needs_the_resolved_cut(monkeypatch):
    """Case 3, k_ref = 0.9 (coarse): with the crossing resolved by a cut leaning away from the
    mode the model is within 1e-4 of every exact root (measured 7.8e-6); leaving the needle
    out instead, as for a crossing far from every mode, leaves that mode 1.1e-3 off."""
    from detune_sim.timedomain import plan, rfa

    monkeypatch.setattr(plan, "STORE_FITS", False)        # the planner's functions are replaced
    fit, _, _, gaps = _model_and_exact(3, 0.9)
    assert [g.n_branch for g in fit.groups] == [0, 0, 0, 2 * rfa.BRANCH_POLES]
    (k_cr,) = [k for k in fit.groups[3].needles if k > 0]
    cut = fit.groups[3].fit.poles[-2 * rfa.BRANCH_POLES:]
    upper = cut[cut.imag > 0]                  # the mode lies below k_cr: the cut leans up
    assert upper.size == rfa.BRANCH_POLES and np.all(upper.imag > k_cr) and np.all(cut.real < 0)
    assert gaps.max() < 1e-4
    monkeypatch.setattr(plan, "cut_leans", lambda *args: [0] * len(args[-1]))
    fit, _, _, gaps = _model_and_exact(3, 0.9)
    assert all(g.n_branch == 0 for g in fit.groups) and gaps.max() > 5e-4


def _mistuned_gaps(seed, k_ref):
    """Case-1 geometry with 12 random blade frequencies (std 0.02): the gaps of the model's
    modes to the converged exact roots, and those roots."""
    from detune_sim.rotor import random_mistuning

    _, _, exact, gaps = _model_and_exact(1, k_ref, random_mistuning(12, 0.02, seed).freq_ratio)
    return gaps, exact.p[exact.converged]


def test_a_cut_between_modes_on_both_sides_of_its_crossing(monkeypatch):
    """Random mistuning (seed 9, k_ref 1.0) puts two modes astride the -30 deg crossing at
    k = 1.0409 (2.6e-3 below, at 36 deg under the -Re s direction, and 5e-4 above, at 9 deg
    over it).  A cut leaning 45 deg away from the nearer leaves the other on the wrong sheet
    (measured 3.4e-4 off its exact root here, 2.6e-4 with the fine aerodynamics); the planner's
    cut halfway between the two rays keeps every mode within 1e-4 (7.1e-5; fine: 5.8e-5)."""
    from detune_sim.timedomain import plan

    monkeypatch.setattr(plan, "STORE_FITS", False)      # the fit cache does not key the rule
    from detune_sim.aero.resonance import resonance_crossings
    from detune_sim.cases import CALIBRATED, build

    gaps, p = _mistuned_gaps(9, 1.0)
    k_cr = [c[0] for c in resonance_crossings(build(1, CALIBRATED)[0], 12, 0.5, 1.6)
            if abs(c[1] + 30.0) < 1e-6 and abs(c[0] - 1.04) < 0.01]
    assert len(k_cr) == 1 and ((p.imag < k_cr[0]) & (p.imag > k_cr[0] - 0.005)).any() \
        and ((p.imag > k_cr[0]) & (p.imag < k_cr[0] + 0.005)).any()      # modes on both sides
    assert p.size >= 11 and gaps.max() < 1e-4
    monkeypatch.setattr(plan, "_between", lambda modes, kc, lean: float(lean))
    assert _mistuned_gaps(9, 1.0)[0].max() > 2e-4                        # the 45 deg cut


def test_cut_leans_keep_45_degrees_where_they_separate():
    """plan._between: a cut that already leaves every mode near its crossing on its own side
    keeps its lean (every rotor verified before); modes on both sides get the ray halfway."""
    from detune_sim.timedomain.plan import _between

    kc = 1.0
    below = np.array([-0.004 + 1j * (kc - 0.01)])                 # -68 deg
    assert _between(below, kc, 1) == 1.0
    astride = np.array([-0.0036 + 1j * (kc - 0.0026), -0.0035 + 1j * (kc + 0.00055)])
    angles = np.degrees(np.arctan2(astride.imag - kc, -astride.real))   # -35.8, +8.9
    lean = _between(astride, kc, -1)
    np.testing.assert_allclose(lean * 45.0, angles.mean(), rtol=1e-12)
    far = np.array([-0.004 + 1j * (kc + 0.05)])                   # beyond RESOLVE_WITHIN
    assert _between(np.concatenate([below, far]), kc, 1) == 1.0


def test_structural_modes_are_the_continued_roots_not_the_largest_residues(monkeypatch):
    """Case 1, k_ref = 0.95 (coarse): the sigma = +90 mode lies 0.006 above its crossing and
    shares its residue with a root of the cut (d ~ -3e-2, the larger residue).  The modes are
    the model's roots continued from its p-k roots (measured within 2.3e-6 of every exact
    root); picking by residue alone, the fallback, takes the cut's root (1.5e-2 off)."""
    from detune_sim.timedomain import statespace

    _, model, _, gaps = _model_and_exact(1, 0.95)
    assert model.modes().selection == "roots" and gaps.max() < 1e-4
    monkeypatch.setattr(statespace, "structural_roots", lambda *args: None)
    _, model, _, gaps = _model_and_exact(1, 0.95)
    assert model.modes().selection == "residue" and gaps.max() > 1e-2


def test_a_fit_whose_coupled_model_is_unstable_in_an_aerodynamic_pole_is_refitted(monkeypatch):
    """Case 3, k_ref = 1.2 (coarse): the first fit of the pi pair group gives the coupled model
    an unstable eigenvalue that is no structural mode (a free pole coupling with the blades);
    plan.fit_aero fits that group again with another number of poles, and the model it returns
    has none, with every mode still within 1e-4 of the exact roots."""
    from detune_sim.timedomain import plan
    from detune_sim.timedomain.statespace import build_state_space, unstable_groups

    monkeypatch.setattr(plan, "STORE_FITS", False)        # the planner's functions are replaced
    seen = []
    check = plan.unstable_groups
    monkeypatch.setattr(plan, "unstable_groups", lambda model: seen.append(check(model))
                        or seen[-1])
    fit, model, _, gaps = _model_and_exact(3, 1.2)
    assert seen[0] == {3} and seen[-1] == set() and len(seen) == 2
    assert unstable_groups(model) == set() and gaps.max() < 1e-4
    monkeypatch.setattr(plan, "MAX_REFITS", 0)
    fit, model, _, _ = _model_and_exact(3, 1.2)
    assert unstable_groups(model) == {3}


def test_modes_where_p_k_cycles_next_to_a_cusp():
    """Case 1, k_ref = 0.85 (coarse): p-k on the fitted aerodynamics does not converge (the
    sigma = +120 mode sits 0.03 above its crossing), so the structural roots start from the
    k-method roots.  The modes are then what a pluck shows: identified from the blade angles
    alone, every mode within 1e-5 of the model, sigma = +120 unstable (d ~ +8.7e-3; the residue
    fallback took a root of the cut at d = -5.2e-2 before).  (On these coarse tables p-k has no
    fixed point at all for that mode: the frequency map jumps across the crossing.)"""
    from detune_sim import stability
    from detune_sim.aero.tables import RotorAero
    from detune_sim.cases import CALIBRATED, build
    from detune_sim.identify import ModalBasis, identify_decay
    from detune_sim.run import mode_band
    from detune_sim.timedomain import Simulator, pluck
    from detune_sim.timedomain.plan import fit_aero

    cascade, structure = build(1, CALIBRATED)
    fit = fit_aero(RotorAero(cascade, 12, COARSE), structure, 0.85)
    with pytest.raises(RuntimeError, match="did not converge"):
        stability.p_k_method(structure, lambda k: fit(1j * k), 0.85, tol=1e-10)
    sim = Simulator(structure, fit, 0.85, 0.05)
    assert sim.modes.selection == "roots"
    model = dict(zip(sim.modes.labels, sim.modes.p))
    assert model["sigma=+120"].real > 5e-3
    sim.reset(pluck(12, 0, 0.01))
    angle = np.concatenate([[sim.output()[:12]], sim.step(8000).angle])
    found = identify_decay(angle, 0.05, 0.85, ModalBasis.travelling_waves(12, 1),
                           band=mode_band(structure))
    for m in found:
        assert abs(m.damping - model[m.label].real) < 1e-5, m


def test_a_growing_aerodynamic_eigenvalue_of_the_fit_is_a_warning(tmp_path, capsys):
    """Case 5 at k_ref = 0.85 (next to the sigma crossing at k = 0.826): after the planner's
    refits its group-2 fit keeps an eigenvalue d = +2.17e-3 at omega/omega_0 = 0.972 that is no
    structural mode (the continued roots' least-stable is beta=-60/2, +1.907e-3, the model's
    +1.908e-3); the run says so (stderr and JSON warnings).  (A run without one has no
    warning: test_streaming.test_complete_run_files_and_summary.)"""
    def warned(k):
        code = cli.main(["run", "--case", "5", "--k", str(k), "--duration", "10", "--json",
                         "--out", str(tmp_path / f"k{k}"), "--quiet"])
        assert code == 0
        out = json.loads(capsys.readouterr().out)
        return [w for w in out["warnings"] if "growing eigenvalue that is no structural" in w]

    said = warned(0.85)
    assert len(said) == 1 and "d = +0.00217" in said[0] and "0.9718" in said[0], said
