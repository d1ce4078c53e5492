"""The cache of planned time-domain fits (timedomain.plan): stored beside the tables, reused
only for the same inputs, code and settings, rebuilt when unreadable, cleared by the CLI."""
import numpy as np
import pytest

from detune_sim.aero.cascade import Discretisation
from detune_sim.aero.tables import RotorAero
from detune_sim.cases import CALIBRATED, build
from detune_sim.timedomain import plan, rfa

COARSE = Discretisation(cells=20, periods=20)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """Case 1 at k_ref = 1 planned once into an empty cache directory."""
    cache = tmp_path_factory.mktemp("plan_cache")
    cascade, structure = build(1, CALIBRATED)
    fit, model = plan.plan_model(RotorAero(cascade, 12, COARSE, cache_dir=cache), structure, 1.0)
    (path,) = _fits(cache)
    return cache, cascade, structure, fit, model, path


def _fits(cache):
    return sorted(cache.glob("fit-*.npz"))


def test_a_planned_fit_is_stored_and_reused_without_fitting(planned, monkeypatch):
    cache, cascade, structure, fit, model, _ = planned
    monkeypatch.setattr(plan, "fit_rotor", lambda *a, **k: pytest.fail("fitted again"))
    again, model2 = plan.plan_model(RotorAero(cascade, 12, COARSE, cache_dir=cache), structure,
                                    1.0)
    assert again.as_json() == fit.as_json()
    for g, h in zip(fit.groups, again.groups):
        np.testing.assert_array_equal(g.fit.poles, h.fit.poles)
        np.testing.assert_array_equal(g.fit.residues, h.fit.residues)
    np.testing.assert_array_equal(model2.a, model.a)
    np.testing.assert_array_equal(model2.modes().p, model.modes().p)


def test_other_inputs_or_settings_are_planned_again(planned, monkeypatch):
    cache, cascade, structure, fit, _, _ = planned
    before = set(_fits(cache))
    damped = type(structure)(structure.mass_ratio, structure.r_alpha, structure.freq_ratio,
                             structure.damping + 1e-3)
    aero = RotorAero(cascade, 12, COARSE, cache_dir=cache)
    plan.plan_model(aero, damped, 1.0)
    monkeypatch.setattr(rfa, "TOL_TUNED", rfa.TOL_TUNED * 0.5)
    plan.plan_model(aero, structure, 1.0)
    assert len(set(_fits(cache)) - before) == 2


def test_an_unreadable_fit_is_planned_again_and_replaced(planned):
    cache, cascade, structure, fit, _, path = planned
    path.write_bytes(b"not a fit")
    again, _ = plan.plan_model(RotorAero(cascade, 12, COARSE, cache_dir=cache), structure, 1.0)
    assert again.as_json() == fit.as_json()
    assert rfa.RotorFit.from_arrays(np.load(path)).as_json() == fit.as_json()


def test_without_a_cache_directory_nothing_is_stored(tmp_path):
    cascade, structure = build(1, CALIBRATED)
    aero = RotorAero(cascade, 12, COARSE, cache_dir=None)
    assert plan._fit_path(aero, structure, 1.0, (0.8, 1.2), None, np.ones(3), np.ones(3)) is None


def test_cache_command_counts_and_clears_the_fits(planned, capsys, tmp_path):
    from detune_sim.cli import main

    cache = tmp_path / "c"
    cache.mkdir()
    for src in list(planned[0].glob("*.npz")):
        (cache / src.name).write_bytes(src.read_bytes())
    n_tables, n_fits = len(list(cache.glob("aero-*.npz"))), len(_fits(cache))
    assert n_tables >= 1 and n_fits >= 1
    assert main(["cache", "info", "--cache", str(cache)]) == 0
    assert f"{n_tables} table file(s), {n_fits} time-domain fit(s)" in capsys.readouterr().out
    assert main(["cache", "clear", "--cache", str(cache)]) == 0
    assert f"removed {n_tables} table file(s) and {n_fits} time-domain fit(s)" in \
        capsys.readouterr().out
    assert not list(cache.glob("*.npz"))
