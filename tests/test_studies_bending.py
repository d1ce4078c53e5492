"""The studies on a bending-torsion rotor (issue 21): the kernel's 2N x 2N k-method against
stability.k_method (the same equation, an independent code path), its stiff-bending limit
against the torsion kernel, and the three studies through the command line on a rotor file made
from the shipped template, on a separately started `dask scheduler` + `dask worker` pair and on
a LocalCluster (ports of their own, stopped by their pid).

Coarse aerodynamics (20 cells, 20 periods), 6 blades, short k ranges: every comparison is on the
*same* tables, so the discretisation error does not enter.
"""
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("distributed")

from dask_cluster import external_cluster, local_runner  # noqa: E402
from detune_sim import cli  # noqa: E402
from detune_sim.aero.cascade import Discretisation  # noqa: E402
from detune_sim.aero.tables import RotorAero  # noqa: E402
from detune_sim.rotor import BendingTorsionStructure, Rotor, RotorStructure  # noqa: E402
from detune_sim.stability import k_method  # noqa: E402
from detune_sim.studies.cluster import connect  # noqa: E402
from detune_sim.studies.common import k_grid, k_values  # noqa: E402
from detune_sim.studies.kernel import AeroTable, kernel_terms, least_damping  # noqa: E402

DISC = Discretisation(cells=20, periods=20)
CELLS = ["--cells", "20", "--periods", "20", "--cache", "none"]
N = 6


def _template_rotor(path: Path) -> Path:
    """`detune-sim rotor new` (the shipped template), then 6 blades, alternate torsion detuning
    and [structure] model = "bending-torsion" with its keys (docs/bending.md)."""
    assert cli.main(["rotor", "new", str(path)]) == 0
    text = path.read_text()
    edits = [("blades = 24 ", f"blades = {N} "),
             ('pattern = "tuned"   ', 'pattern = "alternate"\ndetuning = 0.04\nhigh = "odd"\n'),
             ('# model = "bending-torsion"', 'model = "bending-torsion"'),
             ("# x_alpha = 0.1 ", "x_alpha = 0.1 "),
             ("# bending_frequencies = 0.7", "bending_frequencies = 0.7"),
             ("# damping_g_bending = 0.002", "damping_g_bending = 0.002")]
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def rotor_file(tmp_path_factory):
    return _template_rotor(tmp_path_factory.mktemp("rotor") / "bt.toml")


@pytest.fixture(scope="module")
def rotor(rotor_file):
    r = Rotor.from_toml(rotor_file)
    assert r.dofs == 2 and r.n_blades == N and r.paper_case() is None
    return r


def _table(cascade, k, dofs=2):
    grid = k_grid(cascade, k_values(k), 1.0, N)
    return AeroTable(grid, grid, RotorAero(cascade, N, DISC, cache_dir=None, dofs=dofs).many(grid),
                     dofs)


def _reference(structure, table):
    """Per k the least-stable k-method damping of stability.k_method, and the critical mode."""
    res = [k_method(structure, table.a[i], k) for i, k in enumerate(table.k)]
    curve = np.array([r.damping.max() for r in res])
    return curve, res[int(np.argmax(curve))].least_stable()


# ------------------------------------------------------------------ clusters (as test_studies.py)

@pytest.fixture(scope="module")
def external(tmp_path_factory):
    """`dask scheduler` + `dask worker`, started like a cluster user does, on a port of its own."""
    with external_cluster(tmp_path_factory.mktemp("dask")) as cluster:
        yield cluster["address"]


@pytest.fixture(scope="module")
def local():
    with local_runner(2) as runner:
        yield runner


# ------------------------------------------------------------------ the kernel

def test_kernel_equals_k_method_at_every_k(rotor):
    """Three structures (the file's; random torsion and bending frequencies with per-blade
    x_alpha; tuned torsion with alternate bending) in one stacked solve: the least-stable d at
    every k is stability.k_method's (the same matrices, eigvals vs eig: rounding, 1e-10 relative
    on |d| ~ 1e-3 is ~1e-13 absolute against |p| ~ 1), and the critical mode's IBPA and bending
    share are k_method's least-stable mode's."""
    table = _table(rotor.cascade, "0.7:1.3:0.05")
    rng = np.random.default_rng(5)
    st = rotor.structure
    structures = [st, BendingTorsionStructure(st.mass_ratio, st.r_alpha,
                                              1 + 0.03 * rng.standard_normal(N), st.damping,
                                              rng.uniform(-0.2, 0.2, N),
                                              0.7 + 0.03 * rng.standard_normal(N), 0.004),
                  BendingTorsionStructure.from_torsion(RotorStructure.tuned(N, 150.0, 0.5774, 0.002),
                                                       np.tile([0.68, 0.72], N // 2), 0.1, 0.0)]
    terms = [kernel_terms(s) for s in structures]
    for s, (mass, freq, g) in zip(structures, terms):
        got = least_damping(table, mass, freq[None], g)
        curve, mode = _reference(s, table)
        np.testing.assert_allclose(got.curve[0], curve, rtol=1e-10, atol=1e-15)
        assert got.damping[0] == curve.max()
        assert got.mode_ibpa_deg[0] == mode.ibpa_deg
        assert got.bending_share[0] == pytest.approx(mode.bending_share, abs=1e-9)
        assert got.label(0) == f"IBPA {mode.ibpa_deg:+.1f} deg, {mode.participation}"
    # several structures stacked, sharing one mass matrix (random frequencies of the file's)
    freqs = np.stack([st.dof_freq * (1 + 0.02 * rng.standard_normal(2 * N)) for _ in range(4)])
    many = least_damping(table, st.mass_matrix(), freqs, st.dof_damping)
    for i, f in enumerate(freqs):
        one = BendingTorsionStructure(st.mass_ratio, st.r_alpha, f[N:], st.damping, st.x_alpha,
                                      f[:N], st.bending_damping)
        np.testing.assert_allclose(many.curve[i], _reference(one, table)[0], rtol=1e-10,
                                   atol=1e-15)


def test_stiff_bending_limit_is_the_torsion_kernel(rotor):
    """x_alpha = 0 and omega_h = 1e3 omega_0: the bending row decouples up to the aerodynamic
    cross terms over a stiffness 1e6 times the torsion's, so the least damping is the torsion
    kernel's on the torsion table (measured 1.2e-10 apart on |d| ~ 1e-2; bound 1e-8), the same
    critical IBPA, and the mode is torsion (bending share < 1e-10)."""
    t2 = _table(rotor.cascade, "0.9:1.3:0.05")
    t1 = _table(rotor.cascade, "0.9:1.3:0.05", dofs=1)
    np.testing.assert_array_equal(t1.k, t2.k)
    torsion = rotor.structure.torsion
    stiff = BendingTorsionStructure.from_torsion(torsion, 1e3, 0.0, 0.002)
    mass, freq, g = kernel_terms(stiff)
    b = least_damping(t2, mass, freq[None], g)
    t = least_damping(t1, torsion.inertia, torsion.freq_ratio[None], torsion.damping)
    assert t.bending_share is None and np.abs(t.curve).max() > 1e-3
    np.testing.assert_allclose(b.curve, t.curve, rtol=0, atol=1e-8)
    assert b.mode_ibpa_deg[0] == t.mode_ibpa_deg[0] and b.k[0] == t.k[0]
    assert b.bending_share[0] < 1e-10
    # the file's own bending (omega_h = 0.7, x_alpha = 0.1) is not that limit: the test can fail
    mass, freq, g = kernel_terms(rotor.structure)
    own = least_damping(t2, mass, freq[None], g)
    assert np.abs(own.curve - t.curve).max() > 1e-4


def test_torsion_terms_are_unchanged(rotor):
    """kernel_terms of a torsion structure are the arrays the studies passed before (I, f, g)."""
    st = rotor.structure.torsion
    inertia, freq, g = kernel_terms(st)
    assert np.array_equal(inertia, st.inertia) and np.array_equal(freq, st.freq_ratio) \
        and np.array_equal(g, st.damping)


# ------------------------------------------------------------------ the studies, command line

def _run(argv, capsys):
    code = cli.main(argv)
    cap = capsys.readouterr()
    assert code == 0, cap.err
    return json.loads(cap.out)


def test_mistuning_cli_on_an_external_scheduler(rotor_file, rotor, external, tmp_path, capsys):
    """`detune-sim study mistuning --rotor FILE` on the external cluster: it finishes and writes
    its files; its sigma-0 samples and the rotor's least damping are `detune-sim stability`'s
    k-method value (max over the same grid; the same equation, eigvals vs eig: 1e-12 on
    |d| ~ 1e-3); every perturbed sample keeps each blade's omega_h/omega_alpha (--perturb both,
    to rounding)."""
    out = tmp_path / "m"
    m = _run(["study", "mistuning", "--rotor", str(rotor_file), "--sigma", "0,0.01",
              "--samples", "4", "--block", "2", "--k", "0.95:1.05:0.05", "--scheduler", external,
              "--out", str(out), "--json", "--no-plot", *CELLS], capsys)
    assert external in m["cluster"] and m["blocks_computed"] == 4
    assert m["model"] == "bending-torsion" and m["perturb"] == "both"
    assert "same factor" in m["perturbed"] and m["case_least_mode"].startswith("IBPA ")
    assert {p.name for p in out.iterdir()} >= {"samples", "summary.json", "study.json"}
    assert json.loads((out / "study.json").read_text())["perturb"] == "both"
    s = _run(["stability", str(rotor_file), "--k", "0.95:1.05:0.05", "--dk-roots", "0.5",
              "--json", *CELLS], capsys)["sweep"]
    assert np.array_equal(s["k"], m_grid := k_grid(rotor.cascade, k_values("0.95:1.05:0.05"),
                                                    1.0, N)) and m["k_points"] == m_grid.size
    d_stability = max(s["damping_k_method"])
    frame = pd.read_parquet(out / "samples")
    assert list(frame.columns) == (["sigma", "sample", "seed"] + [f"freq_{j:02d}" for j in range(N)]
                                   + [f"bending_freq_{j:02d}" for j in range(N)]
                                   + ["least_damping", "least_k", "least_mode",
                                      "least_bending_share", "torsion_perturbed",
                                      "bending_perturbed"])
    zero = frame[frame.sigma == 0.0]
    assert len(zero) == 4 and abs(m["case_least_damping"] - d_stability) <= 1e-12
    assert np.all(np.abs(zero.least_damping - d_stability) <= 1e-12)
    f_a = frame[[f"freq_{j:02d}" for j in range(N)]].to_numpy()
    f_h = frame[[f"bending_freq_{j:02d}" for j in range(N)]].to_numpy()
    np.testing.assert_allclose(f_h / f_a, rotor.structure.bending_freq_ratio / rotor.structure.freq_ratio
                               * np.ones((len(frame), 1)), rtol=1e-14)
    moved = frame[frame.sigma == 0.01]
    assert np.abs(f_a[frame.sigma == 0.01] - rotor.structure.freq_ratio).min() > 0
    assert moved.torsion_perturbed.all() and moved.bending_perturbed.all()
    assert ((frame.least_bending_share >= 0) & (frame.least_bending_share <= 1)).all()


def test_mistuning_torsion_only_keeps_the_bending(rotor_file, rotor, local, tmp_path):
    """--perturb torsion: the same torsion draws (same seeds), the bending frequencies are the
    file's, and every sample's least damping is stability.k_method's on that structure."""
    from detune_sim.studies.mistuning import study_mistuning

    kw = dict(k="0.95:1.05:0.05", sigma=(0.02,), samples=3, seed=4, disc=DISC, plot=False,
              runner=local, cache_dir=None, rotor=rotor)
    both = study_mistuning(out=tmp_path / "b", **kw).samples
    tors = study_mistuning(out=tmp_path / "t", perturb="torsion", **kw).samples
    cols = [f"freq_{j:02d}" for j in range(N)]
    pd.testing.assert_frame_equal(both[["seed"] + cols], tors[["seed"] + cols], check_exact=True)
    f_h = tors[[f"bending_freq_{j:02d}" for j in range(N)]].to_numpy()
    assert np.array_equal(f_h, np.tile(rotor.structure.bending_freq_ratio, (3, 1)))
    assert not tors.bending_perturbed.any() and both.bending_perturbed.all()
    table = _table(rotor.cascade, "0.95:1.05:0.05")
    st = rotor.structure
    for (_, row), fh in zip(tors.iterrows(), f_h):
        one = BendingTorsionStructure(st.mass_ratio, st.r_alpha, row[cols].to_numpy(float),
                                      st.damping, st.x_alpha, fh, st.bending_damping)
        assert abs(row.least_damping - _reference(one, table)[0].max()) <= 1e-12


def test_map_over_bending_ratio_and_x_alpha(rotor_file, rotor, local, tmp_path):
    """--vary bending_ratio (omega_h/omega_alpha) and x_alpha: each point is the k-method's
    least damping of that structure (built here independently) on the same table, the
    Dataset has the torsion variables plus critical_bending_share."""
    import xarray as xr

    from detune_sim.studies.maps import study_map

    r = study_map(rotor=rotor, vary="bending_ratio=0.6,0.9,x_alpha=0,0.15", k="0.95:1.05:0.05",
                  out=tmp_path / "p", disc=DISC, plot=False, runner=local, cache_dir=None)
    ds = xr.open_zarr(tmp_path / "p" / "map.zarr")
    assert set(ds.data_vars) == {"least_damping", "least_k", "critical_ibpa",
                                 "flutter_boundary_k", "critical_bending_share"}
    assert ds.attrs["model"] == "bending-torsion" and ds.least_damping.shape == (2, 2)
    table = _table(rotor.cascade, "0.95:1.05:0.05")
    st = rotor.structure
    for i, ratio in enumerate((0.6, 0.9)):
        for j, xa in enumerate((0.0, 0.15)):
            s = BendingTorsionStructure.from_torsion(st.torsion, ratio * st.freq_ratio, xa,
                                                     st.bending_damping)
            curve, mode = _reference(s, table)
            assert abs(float(ds.least_damping[i, j]) - curve.max()) <= 1e-12
            assert float(ds.critical_ibpa[i, j]) == mode.ibpa_deg
            assert float(ds.critical_bending_share[i, j]) == pytest.approx(mode.bending_share,
                                                                            abs=1e-9)
    # the points differ: the map is not the file's structure four times
    assert np.ptp(ds.least_damping.values) > 1e-5


def test_optimise_detunes_the_torsion(rotor_file, rotor, local, tmp_path):
    """The alternate torsion detuning of a bending-torsion rotor: the best pattern's least damping
    is the k-method's of the file's structure with those torsion frequencies (bending as the
    file)."""
    from detune_sim.studies.optimise import study_optimise

    r = study_optimise(rotor=rotor, pattern="alternate", max_detuning=0.06, k="0.95:1.05:0.05",
                       popsize=3, maxiter=2, seed=2, out=tmp_path / "o", disc=DISC, plot=False,
                       runner=local, cache_dir=None)
    st = rotor.structure
    best = BendingTorsionStructure(st.mass_ratio, st.r_alpha, r.freq, st.damping, st.x_alpha,
                                   st.bending_freq_ratio, st.bending_damping)
    table = _table(rotor.cascade, "0.95:1.05:0.05")
    assert abs(r.least_damping - _reference(best, table)[0].max()) <= 1e-12
    assert r.objective == r.least_damping and abs(np.ptp(r.freq) - abs(r.x[0])) < 1e-12
    own = _reference(st, table)[0].max()
    assert abs(r.cases["rotor"][0] - own) <= 1e-12
    j = r.as_json()
    assert j["model"] == "bending-torsion" and j["bending_freq_ratio"] == st.bending_freq_ratio.tolist()


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("argv, words", [
    (["map", "--case", "1", "--vary", "x_alpha=0,0.1"], ["--vary x_alpha", "bending-torsion"]),
    (["map", "--case", "1", "--vary", "bending_ratio=0.5"], ["--vary bending_ratio",
                                                            "bending-torsion"]),
    (["map", "ROTOR", "--vary", "x_alpha=0,0.6"], ["--vary x_alpha", "(-0.5774, 0.5774)"]),
    (["map", "ROTOR", "--vary", "bending_ratio=0,1"], ["--vary bending_ratio", "(0, 1000]"]),
    (["mistuning", "--case", "1", "--perturb", "both"], ["--perturb both", "bending-torsion"]),
    (["mistuning", "ROTOR", "--perturb", "bending"], ["--perturb", "both, torsion"]),
])
def test_bad_input_is_one_line(argv, words, rotor_file, tmp_path, capsys):
    argv = [a for x in argv for a in (["--rotor", str(rotor_file)] if x == "ROTOR" else [x])]
    t0 = time.monotonic()
    code = cli.main(["study", *argv, "--out", str(tmp_path / "x"), "--scheduler", "synchronous",
                     *CELLS])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert all(w in err for w in words), err
    assert not (tmp_path / "x").exists() and time.monotonic() - t0 < 5
