"""`detune-sim stability` and analyses.stability on any rotor: the command equals the API, the
three methods meet on the flutter boundary, and over a range the k-method's intervals are
reproduce's (coarse tables: the claims are about the methods, not the solver's resolution)."""
import json

import numpy as np
import pytest
from scipy.optimize import brentq

from detune_sim import cli
from detune_sim.aero.cascade import Discretisation
from detune_sim.aero.tables import RotorAero
from detune_sim.analyses import point_stability, stability, sweep_grid
from detune_sim.reproduce import analyse_case
from detune_sim.rotor import Rotor

COARSE = Discretisation(cells=20, periods=20)
TEXT = """name = "off-paper"
blades = 12
[flow]
mach = 1.25
[cascade]
stagger_deg = 55.0
gap = 0.9
elastic_axis = 0.4
[structure]
mass_ratio = 100.0
r_alpha = 0.5
pattern = "tuned"
"""


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_stability_command_equals_the_api(tmp_path, cache, capsys):
    path = tmp_path / "r.toml"
    path.write_text(TEXT)
    code = cli.main(["stability", str(path), "--k", "1.0", "--cells", "20", "--periods", "20",
                     "--cache", str(cache), "--json"])
    assert code == 0
    got = json.loads(capsys.readouterr().out)
    api = stability(Rotor.from_toml(path), 1.0, disc=COARSE, cache=cache).as_json()
    assert got["verdict"] == api["verdict"] and got["stable"] == api["stable"]
    for a, b in zip(got["points"][0]["modes"], api["points"][0]["modes"]):
        assert a == b
    assert len(got["points"][0]["modes"]) == 12
    assert got["points"][0]["modes"][0]["exact_converged"]        # the least stable


def test_three_methods_meet_on_the_flutter_boundary(cache):
    """g = 0: at the p-k neutral point the exact continued root is neutral too, and the
    k-method is neutral at k = k_ref nu (stability.py / continuation.py docstrings)."""
    rotor = Rotor.paper(1)
    aero = RotorAero(rotor.cascade, 12, COARSE, cache_dir=cache)

    def d_pk(k):
        return max(m.damping_pk for m in point_stability(rotor, aero, k).modes)

    ks = np.array([1.2, 1.3])                 # the upper edge of the unstable range
    d = np.array([d_pk(k) for k in ks])
    i = int(np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1]))[0])
    k0 = brentq(d_pk, ks[i], ks[i + 1], xtol=1e-10)
    p = point_stability(rotor, aero, k0)
    m = max(p.modes, key=lambda m: m.damping_pk)
    assert abs(m.damping_pk) < 1e-9
    assert abs(m.damping_exact) < 5e-7 and m.exact_converged      # the continuation's estimate
    from detune_sim.stability import k_method
    km = k_method(rotor.structure, aero, k0 * m.frequency_pk)
    assert np.min(np.abs(km.damping)) < 5e-7


def test_k_method_intervals_are_reproduces(cache):
    """`stability --case 3 --k 0.9:1.3:0.02` gives reproduce's unstable k range for case 3."""
    rotor = Rotor.paper(3)
    aero = RotorAero(rotor.cascade, 12, COARSE, cache_dir=cache)
    report = stability(rotor, (0.9, 1.3, 0.02), dk_roots=0.2, tables=aero)
    grid = sweep_grid(rotor.cascade, 12, (0.9, 1.3), 0.02)
    case = analyse_case(3, rotor.structure, aero, grid, 1.0)
    assert report.sweep.intervals_k_method == case.unstable_k
    assert report.sweep.intervals_k_method                     # case 3 flutters there
    np.testing.assert_array_equal(report.sweep.k, grid)
    assert report.sweep.k_ref.tolist() == [0.9, 1.1, 1.3]
    for lo, hi in report.sweep.intervals_k_method_k_ref:       # k_ref = k / nu, nu ~ 1
        assert 0.85 < lo < hi < 1.35
