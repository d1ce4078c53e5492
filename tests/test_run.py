"""End-to-end run on the real cascade aerodynamics (coarse): outputs, agreement, bad input."""
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from detune_sim import cli
from detune_sim.aero.cascade import Discretisation
from detune_sim.run import RunConfig, run, save, summary

COARSE = Discretisation(cells=20, periods=20)


@pytest.fixture(scope="module")
def case1(tmp_path_factory):
    cfg = RunConfig(case=1, k=1.0, duration=300.0, dt=0.1, excitation="pluck", disc=COARSE)
    rec = run(cfg)
    out = tmp_path_factory.mktemp("run") / "case1"
    return rec, save(rec, out), out


def test_identified_damping_matches_model_eigenvalues(case1):
    rec, written, _ = case1
    s = summary(rec, written)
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


@pytest.mark.parametrize("case", [1, 5])
def test_time_domain_eigenvalues_vs_p_k_on_cascade_aerodynamics(case):
    """Tuned and detuned rotor: state-space eigenvalues (Roger fit, 4 lags, [0.5, 1.5] k_ref) vs the
    p-k solution on the exact matrices.  The fit cannot follow the resonance cusps (README), so the
    stated tolerance is |dp| <= 6e-3 (measured 3.2e-3 and 4.7e-3)."""
    from detune_sim.cases import CALIBRATED, build
    from detune_sim.reproduce import RotorAero
    from detune_sim.stability import p_k_method
    from detune_sim.timedomain import build_state_space, fit_rational

    cascade, structure = build(case, CALIBRATED)
    aero = RotorAero(cascade, 12, COARSE)
    pk = p_k_method(structure, aero, 1.0, tol=1e-8)
    modes = build_state_space(structure, fit_rational(aero, (0.5, 1.5), 4), 1.0).modes()
    gaps = [np.min(np.abs(modes.p - p)) for p in pk.p]
    assert max(gaps) < 6e-3
