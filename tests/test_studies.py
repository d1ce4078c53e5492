"""Studies on Dask (issue 12): references, distributed == synchronous bit for bit, faults, resume,
bad input.

Coarse aerodynamics (20 cells, 20 periods) on short k ranges: the tests compare the studies with
independent computations on the *same* tables, so the discretisation error does not enter.
Real components: a LocalCluster of 2 worker processes and a separately started `dask scheduler`
+ `dask worker` pair (subprocesses on 127.0.0.1, ports of their own, stopped by their pid).
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("distributed")

from dask_cluster import external_cluster, free_port, local_runner, stop  # noqa: E402
from detune_sim import cli  # noqa: E402
from detune_sim.aero.cascade import Discretisation  # noqa: E402
from detune_sim.aero.tables import RotorAero  # noqa: E402
from detune_sim.cases import CALIBRATED, build  # noqa: E402
from detune_sim.reproduce import analyse_case  # noqa: E402
from detune_sim.rotor import RotorStructure  # noqa: E402
from detune_sim.stability import k_sweep  # noqa: E402
from detune_sim.studies.cluster import connect  # noqa: E402
from detune_sim.studies.common import k_grid, k_values  # noqa: E402
from detune_sim.studies.maps import study_map  # noqa: E402
from detune_sim.studies.mistuning import study_mistuning  # noqa: E402
from detune_sim.studies.optimise import frequencies, study_optimise  # noqa: E402

DISC = Discretisation(cells=20, periods=20)
K = "0.9:1.3:0.02"
ROOT = Path(__file__).resolve().parents[1]


def _grid(case, k=K):
    cascade, structure = build(case, CALIBRATED)
    return cascade, structure, k_grid(cascade, k_values(k), CALIBRATED.k_scale, 12)


def _reference(case, structure=None, k=K):
    """reproduce.analyse_case (stability.k_sweep, np.linalg.eig) on the study's grid."""
    cascade, st, grid = _grid(case, k)
    aero = RotorAero(cascade, 12, DISC)
    return analyse_case(case, structure or st, aero, grid, CALIBRATED.k_scale)


# ------------------------------------------------------------------ clusters

@pytest.fixture(scope="module")
def sync():
    return connect("synchronous", quiet=True)


@pytest.fixture(scope="module")
def local():
    with local_runner(2) as runner:
        yield runner


def _dask_cmd(*args):
    return [sys.executable, "-m", "distributed.cli." + args[0]] + list(args[1:])


@pytest.fixture(scope="module")
def external(tmp_path_factory):
    """`dask scheduler` + `dask worker` started like a cluster user does, on ports of their own."""
    with external_cluster(tmp_path_factory.mktemp("dask")) as cluster:
        yield cluster


def _external_runner(external):
    return connect(external["address"], progress=False, quiet=True)


# ------------------------------------------------------------------ the three studies, small

def _mistuning(runner, out, **kw):
    args = dict(case=1, k=K, sigma=(0.01, 0.02), samples=120, seed=3, block=20, disc=DISC,
                plot=False, runner=runner, cache_dir=None)
    args.update(kw)
    return study_mistuning(out=out, **args)


def _map(runner, out, **kw):
    return study_map(case=1, vary="mach=1.12:1.18:0.03,freq=0,0.04", k=K, out=out, disc=DISC,
                     plot=False, runner=runner, cache_dir=None, **kw)


def _optimise(runner, out, **kw):
    return study_optimise(case=1, pattern="abc", max_detuning=0.08, robust=0.005, robust_samples=6,
                          k="0.9:1.1:0.05", popsize=4, maxiter=4, seed=2, out=out, disc=DISC,
                          plot=False, runner=runner, cache_dir=None, **kw)


STUDIES = {"mistuning": _mistuning, "map": _map, "optimise": _optimise}


def _same(name, a, b):
    if name == "mistuning":
        pd.testing.assert_frame_equal(a.samples, b.samples, check_exact=True)
        assert [s.as_json() for s in a.summary] == [s.as_json() for s in b.summary]
    elif name == "map":
        for f in ("least_damping", "least_k", "critical_ibpa_deg", "boundary_k"):
            assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    else:
        assert np.array_equal(a.x, b.x) and a.objective == b.objective
        assert a.runs[0].history == b.runs[0].history


@pytest.fixture(scope="module")
def reference_runs(sync, tmp_path_factory):
    d = tmp_path_factory.mktemp("sync")
    return {name: fn(sync, d / name) for name, fn in STUDIES.items()}


@pytest.mark.parametrize("name", list(STUDIES))
def test_local_cluster_equals_synchronous(name, local, reference_runs, tmp_path):
    r = STUDIES[name](local, tmp_path / name)
    assert "LocalCluster" in r.cluster
    _same(name, r, reference_runs[name])


@pytest.mark.parametrize("name", list(STUDIES))
def test_external_scheduler_equals_synchronous(name, external, reference_runs, tmp_path, monkeypatch):
    if name == "map":       # found through $DASK_SCHEDULER_ADDRESS, like a cluster user's shell
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", external["address"])
        runner = connect(None, progress=False, quiet=True)
    else:
        runner = _external_runner(external)
    with runner:
        r = STUDIES[name](runner, tmp_path / name)
    assert external["address"] in r.cluster
    _same(name, r, reference_runs[name])


# ------------------------------------------------------------------ references

@pytest.mark.parametrize("case", [2, 4])
def test_sigma_zero_reproduces_the_case(case, sync, tmp_path):
    """sigma = 0: every sample is the case itself; its least damping is reproduce's min_damping
    (k_sweep with eig instead of the studies' eigvals: equal to rounding, 1e-12 on |d| ~ 1e-3)."""
    ref = _reference(case)
    r = study_mistuning(case=case, k=K, sigma=(0.0, 1e-9), samples=3, seed=1, out=tmp_path, disc=DISC,
                        plot=False, runner=sync)
    assert abs(r.case_damping - ref.min_damping) <= 1e-12
    assert r.case_k == pytest.approx(ref.min_damping_k, abs=1e-12)
    zero = r.samples[r.samples.sigma == 0.0]
    assert np.all(np.abs(zero.least_damping - ref.min_damping) <= 1e-12)
    # continuity: p = d + i nu, |nu| ~ 1, moves by at most ~ sigma |z| per blade (|z| < 5 here)
    tiny = r.samples[r.samples.sigma == 1e-9]
    assert np.all(np.abs(tiny.least_damping - ref.min_damping) <= 5 * 1e-9)
    assert abs(r.tuned_damping - _reference(1).min_damping) <= 1e-12


def test_monte_carlo_converges_at_one_over_sqrt_n(sync, tmp_path):
    """Tuned rotor, sigma = 1e-8: first-order perturbation of a travelling-wave eigenvalue under
    f_j = 1 + sigma z_j is the uniform scaling by the mean frequency (w^H dS v / w^H S v = 2 sigma
    mean z for circulant A), so per sample d = d* (1 + sigma zbar) + O(sigma^2 / gap) and the
    Monte-Carlo mean has error d* sigma zbar_N with std |d*| sigma / sqrt(12 N): the RMS error over
    R independent seeds, normalised by that, must be ~1 at every N (chi^2_R bounds) and fall as
    N^-1/2."""
    sigma, k = 1e-8, "0.9:0.94:0.02"
    ref = _reference(1, k=k).min_damping
    assert ref > 1e-4
    sizes, repeats = (50, 200, 800), 16
    errors = np.empty((repeats, len(sizes)))
    for r in range(repeats):
        res = study_mistuning(case=1, k=k, sigma=(sigma,), samples=sizes[-1], seed=100 + r,
                              out=tmp_path / f"r{r}", disc=DISC, plot=False, runner=sync)
        d = res.samples.least_damping.to_numpy()
        freq = res.samples[[f"freq_{j:02d}" for j in range(12)]].to_numpy()
        first_order = ref * freq.mean(axis=1)           # d* (1 + sigma zbar)
        # second order ~ |p| sigma^2 / (relative eigenvalue gap ~ 4e-3): 1e-3 of |d*| sigma here
        assert np.max(np.abs(d - first_order)) <= 1e-2 * ref * sigma
        errors[r] = [d[:n].mean() - ref for n in sizes]
    scale = ref * sigma / np.sqrt(12 * np.array(sizes))
    normalised = np.sqrt(np.mean(errors ** 2, axis=0)) / scale
    # sqrt(chi^2_16 / 16) lies in [0.55, 1.45] with probability > 0.998
    assert np.all((normalised > 0.55) & (normalised < 1.45)), normalised
    slope = np.polyfit(np.log(sizes), np.log(np.sqrt(np.mean(errors ** 2, axis=0))), 1)[0]
    assert -0.8 < slope < -0.2, slope


def test_optimiser_alternate_equals_a_direct_scan(sync, tmp_path):
    """Alternate pattern, no random part: the optimum equals the best of a direct scan of the
    detuning amount delta (stability.k_sweep per delta, independent of the studies' kernel).
    The scan's spacing h bounds the difference: |d(x_opt) - min scan| <= max |dd/ddelta| h."""
    cascade, structure, grid = _grid(1)
    aero = RotorAero(cascade, 12, DISC)
    m = 0.06
    deltas = np.linspace(-m, m, 121)
    scan = []
    for delta in deltas:
        st = RotorStructure.alternate(12, abs(delta), "odd" if delta >= 0 else "even",
                                      structure.mass_ratio[0], structure.r_alpha[0], structure.damping[0])
        scan.append(np.max(k_sweep(st, aero, CALIBRATED.k_scale * grid).least_stable_damping))
    scan = np.array(scan)
    h = deltas[1] - deltas[0]
    slope = np.max(np.abs(np.diff(scan))) / h
    r = study_optimise(case=1, pattern="alternate", max_detuning=m, k=K, popsize=8, maxiter=30,
                       out=tmp_path, disc=DISC, plot=False, runner=sync)
    assert r.objective <= scan.min() + 1e-12                    # never worse than the scan
    assert r.objective >= scan.min() - slope * h                # and within its resolution
    # uniform cascade: odd-high and even-high (+-delta) are the same rotor renumbered by one blade
    assert np.allclose(scan, scan[::-1], rtol=0, atol=1e-12)
    assert abs(abs(r.x[0]) - abs(deltas[np.argmin(scan)])) <= 2 * h
    assert np.allclose(r.freq, frequencies("alternate", r.x)[0])


def test_tables_come_from_the_disk_cache(sync, tmp_path):
    cache = tmp_path / "cache"
    first = _mistuning(sync, tmp_path / "a", cache_dir=cache)
    again = _mistuning(sync, tmp_path / "b", cache_dir=cache)
    assert first.k_solves > 0 and again.k_solves == 0
    pd.testing.assert_frame_equal(first.samples, again.samples, check_exact=True)


# ------------------------------------------------------------------ faults and resume

def test_killed_worker_study_still_finishes_identically(local, reference_runs, tmp_path):
    pids = local.client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed = []

    def kill_once(done, total):
        if not killed:
            os.kill(victim, signal.SIGKILL)          # one worker process, by its pid
            killed.append((done, total))

    r = _mistuning(local, tmp_path / "m", samples=600, block=50, on_block=kill_once)
    assert killed and killed[0][0] < killed[0][1]       # killed with work still to do
    ref = _mistuning(connect("synchronous", quiet=True), tmp_path / "s", samples=600, block=50)
    pd.testing.assert_frame_equal(r.samples, ref.samples, check_exact=True)
    local.client.wait_for_workers(2, timeout=60)         # the nanny restarted it


def test_interrupted_client_resumes_with_identical_results(sync, tmp_path):
    """Ctrl-C once the first blocks are written (with 60 blocks and the signal sent at the third,
    a fresh clone's run once finished all of them before the signal arrived: exit 0), then
    --resume computes only the rest, bit for bit the uninterrupted study."""
    import psutil

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "detune_sim.cli", "study", "mistuning", "--case", "1", "--k", K,
           "--sigma", "0.01,0.02", "--samples", "2400", "--block", "40", "--seed", "5", "--cells", "20",
           "--periods", "20", "--workers", "2", "--out", str(out), "--no-plot", "--cache", "none"]
    # Ctrl-C as a terminal gives it: SIGINT at its default in the child, whatever pytest was
    # started with (a background job of a non-interactive shell inherits SIGINT ignored, and so
    # does the study, which then rightly runs to its end: three fresh-clone suites started so)
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    children = []
    try:
        deadline = time.monotonic() + 90
        while len(list((out / "samples").glob("part-*.parquet"))) < 1:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            if not children:
                children = psutil.Process(proc.pid).children(recursive=True)
            time.sleep(0.02)
        children = children or psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGINT)                  # Ctrl-C to the client
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    parts = len(list((out / "samples").glob("part-*.parquet")))
    assert 1 <= parts < 120                              # some, not all, of the 120 blocks
    time.sleep(1.0)
    assert not [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    kw = dict(case=1, k=K, sigma=(0.01, 0.02), samples=2400, block=40, seed=5, disc=DISC, plot=False,
              runner=sync, cache_dir=None)
    resumed = study_mistuning(out=out, resume=True, **kw)
    assert resumed.blocks_reused == parts and resumed.blocks_computed == 120 - parts
    whole = study_mistuning(out=tmp_path / "whole", **kw)
    pd.testing.assert_frame_equal(resumed.samples, whole.samples, check_exact=True)


def test_map_resume_recomputes_only_missing_points(sync, tmp_path):
    import zarr

    first = _map(sync, tmp_path / "m")
    g = zarr.open_group(str(tmp_path / "m" / "points.zarr"), mode="r+")
    g["done"][0, :] = 0                                  # as if interrupted before these points
    again = _map(sync, tmp_path / "m", resume=True)
    assert again.points_computed == 2 and again.points_reused == 4
    assert np.array_equal(again.least_damping, first.least_damping)


# ------------------------------------------------------------------ outputs and CLI

def test_cli_outputs(tmp_path, capsys):
    import json
    import xarray as xr

    base = ["--k", K, "--cells", "20", "--periods", "20", "--scheduler", "synchronous", "--json"]
    assert cli.main(["study", "mistuning", "--sigma", "0.01", "--samples", "30", "--out",
                     str(tmp_path / "m")] + base) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["summary"][0]["n"] == 30 and 0 <= summary["summary"][0]["p_flutter"] <= 1
    frame = pd.read_parquet(tmp_path / "m" / "samples")
    assert list(frame.columns) == (["sigma", "sample", "seed"] + [f"freq_{j:02d}" for j in range(12)]
                                   + ["least_damping", "least_k", "least_mode"])
    assert (tmp_path / "m" / "sensitivity.png").stat().st_size > 10000
    # a row's frequencies are rotor.random_mistuning(12, sigma, seed) of its seed
    from detune_sim.rotor import random_mistuning
    assert frame.seed.dtype == np.int64
    assert np.array_equal(random_mistuning(12, 0.01, int(frame.seed.iloc[7])).freq_ratio,
                          frame[[f"freq_{j:02d}" for j in range(12)]].iloc[7].to_numpy())
    assert cli.main(["study", "map", "--vary", "gap=0.76:0.80:0.02,mach=1.13,1.15", "--out",
                     str(tmp_path / "p")] + base) == 0
    capsys.readouterr()
    ds = xr.open_zarr(tmp_path / "p" / "map.zarr", consolidated=False)
    assert ds.least_damping.dims == ("gap", "mach") and ds.attrs["Conventions"].startswith("CF-")
    assert ds.gap.attrs["units"] == "1" and ds.critical_ibpa.attrs["units"] == "degree"
    assert (tmp_path / "p" / "map.png").exists()
    assert cli.main(["study", "optimise", "--pattern", "alternate", "--max-detuning", "0.05",
                     "--popsize", "4", "--maxiter", "3", "--out", str(tmp_path / "o")] + base) == 0
    best = json.loads(capsys.readouterr().out)["best"]
    assert best["spread"] <= 0.05 + 1e-12
    history = json.loads((tmp_path / "o" / "convergence.json").read_text())[0]["history"]
    assert history[-1]["generation"] == "polish" and (tmp_path / "o" / "best.png").exists()


BAD = [
    (["mistuning", "--case", "7"], "--case"),
    (["mistuning", "--sigma", "0.5"], "--sigma"),
    (["mistuning", "--sigma", "0.01,0.01"], "--sigma"),
    (["mistuning", "--samples", "0"], "--samples"),
    (["mistuning", "--samples", "many"], "--samples"),
    (["mistuning", "--seed", "-1"], "--seed"),
    (["mistuning", "--block", "0"], "--block"),
    (["mistuning", "--k", "1.3:0.9:0.01"], "--k"),
    (["mistuning", "--k", "1.0"], "--k"),
    (["mistuning", "--workers", "0"], "--workers"),
    (["mistuning", "--cells", "2"], "--cells"),
    (["mistuning", "--scheduler", "localhost"], "--scheduler"),
    (["map", "--vary", "speed=1:2:0.5"], "--vary"),
    (["map", "--vary", "mach=0.9:1.2:0.1"], "--vary"),
    (["map", "--vary", "mach=1.1,gap=0.8,x0=0.3"], "--vary"),
    (["map", "--vary", "gap=0.8:0.7:0.01"], "--vary gap"),
    (["optimise", "--pattern", "zigzag"], "--pattern"),
    (["optimise", "--max-detuning", "0"], "--max-detuning"),
    (["optimise", "--robust", "0.5"], "--robust"),
    (["optimise", "--spacing", "0.9"], "--spacing"),
    (["optimise", "--popsize", "1"], "--popsize"),
]


@pytest.mark.parametrize("argv,option", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line(argv, option, tmp_path, capsys):
    out = tmp_path / "never"
    assert cli.main(["study"] + argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err and "Traceback" not in err, err
    assert not out.exists()                              # checked before any work


def test_existing_output_and_unreachable_scheduler(tmp_path, capsys):
    out = tmp_path / "m"
    base = ["study", "mistuning", "--k", K, "--cells", "20", "--periods", "20", "--samples", "5",
            "--scheduler", "synchronous", "--out", str(out), "--no-plot"]
    assert cli.main(base) == 0
    capsys.readouterr()
    assert cli.main(base) == 2 and "--resume" in capsys.readouterr().err
    assert cli.main(base + ["--samples", "6", "--resume"]) == 2       # other options than the run's
    assert "--resume" in capsys.readouterr().err
    port = free_port()
    assert cli.main(["study", "map", "--scheduler", f"tcp://127.0.0.1:{port}",
                     "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--scheduler: cannot reach" in err


def test_physics_core_does_not_import_dask():
    code = ("import sys, detune_sim.cli, detune_sim.reproduce, detune_sim.stability, "
            "detune_sim.studies.kernel; print(any(m.split('.')[0] in ('dask', 'distributed') "
            "for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT).stdout.strip() == "False"
