"""Faults injected through the commands users run (``python -m detune_sim.cli ...`` in a
subprocess): corrupt cache files, a --scheduler that is no Dask scheduler, a scheduler killed
mid-study, killed workers, study output places that cannot be written, a computation or a write
that fails.  Each test asserts the one-line message, the exit status (errors.EXIT_STATUSES) and
that the files left are valid and hold everything written.

Dask: `dask scheduler` / `dask worker --no-nanny` subprocesses on 127.0.0.1, ports of their own,
every process started stopped by its pid at teardown.  Coarse aerodynamics (20 cells, 20
periods): the tests compare runs with runs, so the discretisation error does not enter.
"""
import http.server
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from dask_cluster import free_port, stop
from detune_sim import errors
from detune_sim.aero.tables import read_npz

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
BIN = Path(sys.executable).parent
ENV1 = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
COARSE = ["--cells", "20", "--periods", "20"]
RUN = ["run", "--duration", "50", "--quiet"] + COARSE
K = "0.9:1.3:0.02"


def _cli(*argv, env=None, timeout=300, **kw):
    t = time.monotonic()
    r = subprocess.run([PY, "-m", "detune_sim.cli", *map(str, argv)], cwd=ROOT, env=env or ENV1,
                       capture_output=True, text=True, timeout=timeout, **kw)
    r.elapsed = time.monotonic() - t
    return r


def _popen(*argv, env=None):
    return subprocess.Popen([PY, "-m", "detune_sim.cli", *map(str, argv)], cwd=ROOT,
                            env=env or ENV1, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _error_lines(stderr):
    """stderr without the studies' '# ...' information lines."""
    return [line for line in stderr.splitlines() if not line.startswith("# ")]


# ================================================================== 2. corrupt cache files

def _truncated(data):
    return data[:len(data) // 2]


def _garbled(data):
    rng = np.random.default_rng(7)
    b = np.frombuffer(data, np.uint8).copy()
    where = rng.choice(b.size, size=max(8, b.size // 500), replace=False)
    b[where] ^= rng.integers(1, 256, where.size, dtype=np.uint8)
    return b.tobytes()


CORRUPTIONS = {"truncated": _truncated, "garbled": _garbled, "empty": lambda data: b""}


def _arrays(path):
    """The arrays of an .npz cache file, None if unreadable (read_npz's warning silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_npz(path, lambda f: {k: np.asarray(f[k]) for k in f.files})


def _same_content(which, new, good):
    """A rewritten cache file holds what the good one held: the fit exactly; the tables the
    same matrix at every k they hold (a run whose fit is cached samples only the fit's lattice,
    not the cluster samples the planner added about the resonance crossings)."""
    assert new.keys() == good.keys()
    if which == "fit":
        return all(np.array_equal(new[k], good[k]) for k in good)
    assert str(new["key"]) == str(good["key"])
    where = {float(k): i for i, k in enumerate(good["k"])}
    return new["k"].size >= 2 and all(np.array_equal(a, good["a"][where[float(k)]])
                                      for k, a in zip(new["k"], new["a"]))


@pytest.fixture(scope="module")
def good_run_cache(tmp_path_factory):
    """A cache directory holding the tables and the planned fit of the `run` below."""
    d = tmp_path_factory.mktemp("cache_good")
    r = _cli(*RUN, "--out", d / "out" / "r", env=dict(ENV1, DETUNE_SIM_CACHE=str(d / "cache")))
    assert r.returncode == 0, r.stderr
    cache = d / "cache"
    assert len(list(cache.glob("aero-*.npz"))) == 1 and len(list(cache.glob("fit-*.npz"))) == 1
    from detune_sim.run import load_parts
    return cache, load_parts(d / "out" / "r.parts")


@pytest.mark.parametrize("which", ["aero", "fit"])
@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_corrupt_cache_file_is_recomputed_and_replaced(kind, which, good_run_cache, tmp_path):
    """`run` with a truncated / garbled / empty tables or fit file: one warning naming the file,
    exit 0, the file replaced by a valid one holding what the good one held, the run whole."""
    good_cache, good_parts = good_run_cache
    cache = tmp_path / "cache"
    shutil.copytree(good_cache, cache)
    (victim,) = cache.glob(f"{which}-*.npz")
    good = _arrays(victim)
    victim.write_bytes(CORRUPTIONS[kind](victim.read_bytes()))
    assert _arrays(victim) is None                       # it is unreadable now
    r = _cli(*RUN, "--out", tmp_path / "r", env=dict(ENV1, DETUNE_SIM_CACHE=str(cache)))
    assert r.returncode == 0, r.stderr
    mentions = [line for line in r.stderr.splitlines() if str(victim) in line]
    assert len(mentions) == 1 and mentions[0].startswith("warning: ") \
        and "unreadable" in mentions[0] and "recomputing" in mentions[0], r.stderr
    assert "Traceback" not in r.stderr
    again = _arrays(victim)                              # replaced: valid, the same content
    assert again is not None and _same_content(which, again, good)
    from detune_sim.run import load_parts
    parts = load_parts(tmp_path / "r.parts")
    assert parts["tau"].size == 1001 and parts["meta"].get("status") != "running"
    for k in ("tau", "angle", "velocity", "moment"):     # the same run as with the good cache
        assert np.array_equal(parts[k], good_parts[k]), k
    if kind == "truncated":                              # the next run reads it without a word
        r = _cli(*RUN, "--out", tmp_path / "r2", env=dict(ENV1, DETUNE_SIM_CACHE=str(cache)))
        assert r.returncode == 0 and str(victim) not in r.stderr, r.stderr


def test_cache_readers_survive_fuzzing(good_run_cache, good_study_cache, tmp_path):
    """Truncations, byte flips (dense over the zip headers and the central directory) and
    random garbles of a tables file and a fit file: the readers (RotorAero._read, plan._load_fit)
    never raise, and give either nothing or exactly the stored content."""
    from detune_sim.aero.cascade import Discretisation
    from detune_sim.aero.tables import RotorAero
    from detune_sim.cases import CALIBRATED, build
    from detune_sim.timedomain import plan

    cascade, structure = build(1, CALIBRATED)
    (table,) = good_study_cache[0].glob("aero-*.npz")
    (fit,) = good_run_cache[0].glob("fit-*.npz")
    aero = RotorAero(cascade, 12, Discretisation(cells=20, periods=20), cache_dir=tmp_path)
    assert aero.path.name == table.name                   # the study's own table
    good_table = RotorAero(cascade, 12, aero.disc, cache_dir=table.parent)._read()
    good_fit = plan._load_fit(fit, structure).as_json()
    rng = np.random.default_rng(11)
    for src, dst, read, good in (
            (table, aero.path, aero._read, good_table),
            (fit, tmp_path / fit.name, lambda: plan._load_fit(tmp_path / fit.name, structure),
             good_fit)):
        data = src.read_bytes()
        n = len(data)
        variants = [data[:m] for m in {0, 1, 4, 30, 100, n - 1, n - 22, *rng.integers(0, n, 40)}]
        for pos in [*range(0, 300, 3), *range(n - 600, n, 3), *rng.integers(0, n, 60)]:
            b = bytearray(data)
            b[pos] ^= 0xFF
            variants.append(bytes(b))
        for _ in range(40):
            b = np.frombuffer(data, np.uint8).copy()
            where = rng.integers(0, n, rng.choice([1, 10, 100]))
            b[where] = rng.integers(0, 256, where.size)
            variants.append(b.tobytes())
        for v in variants:
            dst.write_bytes(v)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                got = read()                              # never raises
            if got is None or got == {}:
                continue
            if dst == aero.path:
                assert got.keys() == good.keys() and all(np.array_equal(got[k], good[k])
                                                         for k in good)
            else:
                assert got.as_json() == good


STUDY_SMALL = ["study", "mistuning", "--case", "1", "--k", K, "--sigma", "0.01", "--samples",
               "40", "--block", "20", "--seed", "3", "--scheduler", "synchronous", "--no-plot",
               "--json"] + COARSE


@pytest.fixture(scope="module")
def good_study_cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("study_cache_good")
    r = _cli(*STUDY_SMALL, "--out", d / "m", "--cache", d / "cache")
    assert r.returncode == 0, r.stderr
    return d / "cache", json.loads(r.stdout)


@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_corrupt_table_in_a_study(kind, good_study_cache, tmp_path):
    good_cache, good_summary = good_study_cache
    cache = tmp_path / "cache"
    shutil.copytree(good_cache, cache)
    (victim,) = cache.glob("aero-*.npz")
    good = _arrays(victim)
    victim.write_bytes(CORRUPTIONS[kind](victim.read_bytes()))
    r = _cli(*STUDY_SMALL, "--out", tmp_path / "m", "--cache", cache)
    assert r.returncode == 0, r.stderr
    mentions = [line for line in r.stderr.splitlines() if str(victim) in line]
    assert len(mentions) == 1 and mentions[0].startswith("warning: ") and "unreadable" in mentions[0]
    summary = json.loads(r.stdout)
    assert summary["summary"] == good_summary["summary"] and summary["k_solves"] > 0
    again = _arrays(victim)
    assert again is not None and _same_content("aero", again, good)


# ================================================================== Dask clusters

class Cluster:
    """`dask scheduler` (with its dashboard port) and `dask worker --no-nanny` processes."""

    def __init__(self, logs: Path, workers=1, dashboard=True):
        self.port, self.dash = free_port(), free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.logs, self.procs, self.workers = logs, [], []
        args = ["--dashboard-address", f"127.0.0.1:{self.dash}"] if dashboard else ["--no-dashboard"]
        self.scheduler = self._start("scheduler", "--host", "127.0.0.1", "--port",
                                     str(self.port), *args)
        self._wait(lambda c: True)
        for _ in range(workers):
            self.add_worker()

    def _start(self, *args):
        log = open(self.logs / f"{args[0]}-{len(self.procs)}.log", "w")
        p = subprocess.Popen([str(BIN / "dask"), *args], stdout=log, stderr=subprocess.STDOUT,
                             env=ENV1)
        self.procs.append(p)
        return p

    def add_worker(self, wait=True):
        w = self._start("worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                        "--no-nanny", "--no-dashboard")
        self.workers.append(w)
        if wait:
            n = sum(p.poll() is None for p in self.workers)
            self._wait(lambda c: c.wait_for_workers(n, timeout=60))
        return w

    def _wait(self, check, timeout=60):
        from distributed import Client
        deadline = time.monotonic() + timeout
        while True:
            try:
                with Client(self.address, timeout="2s", set_as_default=False) as c:
                    check(c)
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)

    def worker_address(self):
        from distributed import Client
        with Client(self.address, timeout="5s", set_as_default=False) as c:
            return sorted(c.scheduler_info(n_workers=-1)["workers"])[0]

    def stop(self):
        for p in reversed(self.procs):
            stop(p)


@pytest.fixture
def cluster(tmp_path):
    clusters = []

    def make(**kw):
        c = Cluster(tmp_path, **kw)
        clusters.append(c)
        return c
    yield make
    for c in clusters:
        c.stop()


# ================================================================== 3. not a scheduler

class _Silent:
    """A TCP server that accepts connections and never says a word."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.conns, self.stopped = [], False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stopped:
            try:
                self.conns.append(self.sock.accept()[0])
            except OSError:
                return

    def close(self):
        self.stopped = True
        self.sock.close()
        for c in self.conns:
            c.close()


class _Blackhole:
    """A port whose connects time out, like an address nothing routes to (10.255.255.1): a
    listener that never accepts, its accept queue full, so the kernel drops further SYNs."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0), backlog=0)
        self.port = self.sock.getsockname()[1]
        self.held = []
        for _ in range(3):
            c = socket.socket()
            c.settimeout(0.5)
            try:
                c.connect(("127.0.0.1", self.port))
                self.held.append(c)
            except OSError:
                c.close()

    def close(self):
        for c in self.held:
            c.close()
        self.sock.close()


@pytest.fixture
def not_schedulers(cluster, tmp_path):
    """Addresses with something else than a Dask scheduler behind them."""
    c = cluster()
    (tmp_path / "www").mkdir()
    web = subprocess.Popen([PY, "-m", "http.server", str(free_port()), "--bind", "127.0.0.1",
                            "--directory", str(tmp_path / "www")], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    silent, hole = _Silent(), _Blackhole()
    try:
        web_port = int(web.stdout.readline().split(" port ")[1].split()[0])
        yield {
            "dashboard": (f"tcp://127.0.0.1:{c.dash}", "is an HTTP server (TornadoServer",
                          f"it is the dashboard of the Dask scheduler at {c.address}; use "
                          f"--scheduler {c.address}"),
            "http.server": (f"tcp://127.0.0.1:{web_port}", "is an HTTP server (SimpleHTTP",
                            "not a Dask scheduler"),
            "silent": (f"tcp://127.0.0.1:{silent.port}", "accepts connections but says nothing",
                       "not a Dask scheduler"),
            "closed port": (f"tcp://127.0.0.1:{free_port()}", "cannot reach the Dask scheduler",
                            "connection refused: nothing listens there"),
            "worker": (c.worker_address(), "is a Dask worker, not a scheduler",
                       f"its scheduler is {c.address}"),
            "no answer": (f"tcp://127.0.0.1:{hole.port}", "cannot reach the Dask scheduler",
                          "no answer within 5 s"),
            "unknown host": ("tcp://no-such-host.invalid:8786", "cannot reach the Dask scheduler",
                             ("unknown host no-such-host.invalid", "no answer within 5 s")),
        }
    finally:
        hole.close()
        silent.close()
        stop(web)


NOT_SCHEDULERS = ["dashboard", "http.server", "silent", "closed port", "no answer", "worker",
                  "unknown host"]


@pytest.mark.parametrize("what", NOT_SCHEDULERS)
def test_scheduler_that_is_not_one(what, not_schedulers, tmp_path):
    """study --scheduler ADDRESS where no Dask scheduler is: exit 2 within the connect bound,
    one line saying what is there, no traceback (also none from the half-built client's
    __del__), nothing written."""
    from detune_sim.studies.cluster import CONNECT_TIMEOUT_S, connect

    address, said, also = not_schedulers[what]
    also = (also,) if isinstance(also, str) else also      # any of these (DNS may be slow)
    t = time.monotonic()
    with pytest.raises(errors.BadInput) as info:
        connect(address, quiet=True)
    in_process = time.monotonic() - t
    assert in_process < CONNECT_TIMEOUT_S + 1.0, in_process
    assert said in str(info.value) and any(a in str(info.value) for a in also)
    out = tmp_path / "never"
    r = _cli("study", "map", "--vary", "mach=1.12,1.15", "--k", "0.9:1.0:0.05", *COARSE,
             "--no-plot", "--scheduler", address, "--out", out, timeout=120)
    assert r.returncode == errors.EXIT_BAD_INPUT == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("detune-sim study: error: --scheduler: "), r.stderr
    assert said in lines[0] and any(a in lines[0] for a in also)
    assert not out.exists()
    print(f"{what}: connect() {in_process:.2f} s, command {r.elapsed:.2f} s: {lines[0]}")


def test_client_connect_is_bounded_even_past_the_probe(not_schedulers, tmp_path):
    """With the probe (cluster.identify) out of the way, distributed's Client meets the HTTP
    server itself: its handshake read has no timeout, yet the connect ends within the bound,
    exit 2, one line, and the half-built client leaves no traceback behind."""
    address = not_schedulers["http.server"][0]
    patch = "import detune_sim.studies.cluster as c\nc.identify = lambda *a: None"
    t = time.monotonic()
    r = _cli_patched(patch, "study", "map", "--vary", "mach=1.12,1.15", "--k", "0.9:1.0:0.05",
                     *COARSE, "--no-plot", "--scheduler", address, "--out", tmp_path / "x")
    elapsed = time.monotonic() - t
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"detune-sim study: error: --scheduler: cannot reach the Dask scheduler at {address} "
        "(no answer to the Dask handshake within 5 s)"], r.stderr
    assert elapsed < 30, elapsed


# ================================================================== 4. scheduler / workers lost

MISTUNING = ["study", "mistuning", "--case", "1", "--k", K, "--sigma", "0.01,0.02", "--seed", "5",
             "--no-plot", "--cache", "none"] + COARSE


def _parts(out):
    return sorted((out / "samples").glob("part-*.parquet"))


def _wait_for(cond, proc, timeout=120, what=""):
    deadline = time.monotonic() + timeout
    while not cond():
        assert proc.poll() is None, f"ended before {what}: {proc.communicate()}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _whole_mistuning(tmp_path, samples, block):
    r = _cli(*MISTUNING, "--samples", samples, "--block", block, "--scheduler", "synchronous",
             "--out", tmp_path / "whole")
    assert r.returncode == 0, r.stderr
    return _frame(tmp_path / "whole")


def _frame(out):
    import pandas as pd
    return pd.read_parquet(out / "samples").sort_values(["sigma", "sample"]).reset_index(drop=True)


def test_scheduler_killed_mid_mistuning_then_resume(cluster, tmp_path):
    """kill -9 of the scheduler: exit 6 in one line (lost, how many blocks kept, --resume), no
    Dask log, every block file whole; --resume (on a new cluster) completes, bit-identical."""
    import pyarrow.parquet as pq

    c = cluster(workers=2)
    out = tmp_path / "m"
    args = [*MISTUNING, "--samples", "1200", "--block", "40", "--out", out]
    proc = _popen(*args, "--scheduler", c.address)
    try:
        _wait_for(lambda: len(_parts(out)) >= 3, proc, what="3 blocks")
        t = time.monotonic()
        c.scheduler.send_signal(signal.SIGKILL)              # by its pid
        _, err = proc.communicate(timeout=60)
        to_exit = time.monotonic() - t
    finally:
        stop(proc)
    assert proc.returncode == errors.EXIT_CLUSTER_LOST == 6, err
    lines = _error_lines(err)
    assert len(lines) == 1 and "Traceback" not in err and "distributed" not in err, err
    kept = len(_parts(out))
    assert f"lost the connection to the Dask scheduler at {c.address}" in lines[0]
    assert f"{kept} of 60 blocks are kept in {out}" in lines[0] and "--resume" in lines[0]
    assert 3 <= kept < 60 and to_exit < 15, to_exit
    for p in _parts(out):
        assert pq.read_table(p).num_rows == 40
    assert not list((out / "samples").glob(".*.tmp"))
    c2 = cluster(workers=1)
    r = _cli(*args, "--scheduler", c2.address, "--resume", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["blocks_reused"] == kept and summary["blocks_computed"] == 60 - kept
    import pandas as pd
    pd.testing.assert_frame_equal(_frame(out), _whole_mistuning(tmp_path, "1200", "40"),
                                  check_exact=True)
    print(f"scheduler killed: exit {proc.returncode} {to_exit:.2f} s later: {lines[0]}")


MAP = ["study", "map", "--case", "1", "--vary", "mach=1.1:1.3:0.02,freq=0,0.04", "--k", K,
       "--no-plot", "--cache", "none"] + COARSE


def _map_done(out):
    import zarr
    try:
        return int(np.sum(zarr.open_group(str(out / "points.zarr"), mode="r")["done"][...]))
    except Exception:                # not there yet, or being written: look again
        return 0


def test_scheduler_killed_mid_map_then_resume(cluster, tmp_path):
    import xarray as xr

    c = cluster(workers=2)
    out = tmp_path / "p"
    proc = _popen(*MAP, "--out", out, "--scheduler", c.address)
    try:
        _wait_for(lambda: _map_done(out) >= 3, proc, what="3 points")
        c.scheduler.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 6, err
    lines = _error_lines(err)
    kept = _map_done(out)
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"{kept} of 22 points are kept" in lines[0] and "--resume" in lines[0] and kept >= 3
    r = _cli(*MAP, "--out", out, "--scheduler", "synchronous", "--resume", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["points_reused"] == kept
    r = _cli(*MAP, "--out", tmp_path / "whole", "--scheduler", "synchronous")
    assert r.returncode == 0, r.stderr
    a, b = xr.open_zarr(out / "map.zarr"), xr.open_zarr(tmp_path / "whole" / "map.zarr")
    for name in ("least_damping", "least_k", "critical_ibpa", "flutter_boundary_k"):
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_scheduler_killed_mid_optimise(cluster, tmp_path):
    """optimise keeps a spacing level once its search is done: a lost scheduler mid-search says
    that none is kept yet, exit 6, one line."""
    c = cluster(workers=1)
    out = tmp_path / "o"
    proc = _popen("study", "optimise", "--pattern", "free", "--popsize", "10", "--maxiter",
                  "5000", "--k", "0.9:1.1:0.05", *COARSE, "--no-plot", "--cache", "none",
                  "--out", out, "--scheduler", c.address)
    try:
        first = proc.stderr.readline()
        time.sleep(3.0)                                    # the search under way
        assert proc.poll() is None, proc.communicate()
        c.scheduler.send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert first.startswith(f"# Dask scheduler {c.address}")
    assert proc.returncode == 6, err
    assert _error_lines(err) == [
        f"detune-sim study: error: lost the connection to the Dask scheduler at {c.address}; "
        f"0 of 1 spacing levels are kept in {out}; run the same command with --resume to "
        "continue"], err


def _study_args(out):
    """A 40-block mistuning study (2 sigmas x 20 blocks of 40 samples) into out."""
    return [*MISTUNING, "--samples", "800", "--block", "40", "--out", out]


def _kill_first_worker_mid_study(c, out, blocks, timeout):
    """_study_args(out) on cluster c, kill -9 of its first worker once `blocks` are written;
    (the finished client process, its stderr)."""
    proc = _popen(*_study_args(out), "--scheduler", c.address)
    try:
        _wait_for(lambda: len(_parts(out)) >= blocks, proc, what=f"{blocks} blocks")
        c.workers[0].send_signal(signal.SIGKILL)
        _, err = proc.communicate(timeout=timeout)
    finally:
        stop(proc)
    return proc, err


def test_killed_worker_study_finishes_on_the_others(cluster, tmp_path):
    """kill -9 of one of two workers mid-study: its tasks run again on the other; exit 0, no
    noise, the same samples as an uninterrupted run."""
    c = cluster(workers=2)
    out = tmp_path / "m"
    proc, err = _kill_first_worker_mid_study(c, out, blocks=3, timeout=300)
    assert proc.returncode == 0, err
    assert not _error_lines(err), err
    import pandas as pd
    pd.testing.assert_frame_equal(_frame(out), _whole_mistuning(tmp_path, "800", "40"),
                                  check_exact=True)


def test_every_worker_killed_exits_6_then_resume(cluster, tmp_path):
    """The only worker killed (the table scattered to it goes with it): exit 6, one line; the
    blocks are kept; --resume on a new worker completes, identical."""
    c = cluster(workers=1)
    out = tmp_path / "m"
    proc, err = _kill_first_worker_mid_study(c, out, blocks=2, timeout=60)
    assert proc.returncode == 6, err
    lines = _error_lines(err)
    kept = len(_parts(out))
    assert len(lines) == 1 and f"every Dask worker of the scheduler at {c.address} went away" \
        in lines[0] and f"{kept} of 40 blocks are kept" in lines[0], err
    c.add_worker()
    r = _cli(*_study_args(out), "--scheduler", c.address, "--resume")
    assert r.returncode == 0, r.stderr
    import pandas as pd
    pd.testing.assert_frame_equal(_frame(out), _whole_mistuning(tmp_path, "800", "40"),
                                  check_exact=True)


def test_no_worker_yet_says_so_and_waits(cluster, tmp_path):
    """A scheduler without workers: the study says once that none is connected and waits; a
    worker started then finishes it."""
    c = cluster(workers=0)
    out = tmp_path / "m"
    proc = _popen(*MISTUNING, "--samples", "80", "--block", "40", "--out", out, "--scheduler",
                  c.address)
    try:
        line = proc.stderr.readline()
        while line.startswith("# Dask scheduler"):
            line = proc.stderr.readline()
        c.add_worker(wait=False)
        _, err = proc.communicate(timeout=300)
    finally:
        stop(proc)
    assert line.startswith(f"# no Dask worker is connected to the scheduler at {c.address}: "
                           "waiting"), line
    assert proc.returncode == 0 and not _error_lines(err), err
    assert len(_parts(out)) == 4


def test_sigterm_stops_a_study_like_ctrl_c(tmp_path):
    """SIGTERM to a study on a local cluster: exit 143, one line (what is kept, --resume), the
    worker processes gone, no Dask log; --resume reuses exactly the blocks kept."""
    import psutil

    out = tmp_path / "m"
    args = [*MISTUNING, "--samples", "1200", "--block", "40", "--out", out]
    proc = _popen(*args, "--workers", "2")
    try:
        _wait_for(lambda: len(_parts(out)) >= 3, proc, what="3 blocks")
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 128 + signal.SIGTERM == 143, err
    lines = _error_lines(err)
    kept = len(_parts(out))
    assert lines == [f"detune-sim study: interrupted (SIGTERM); {kept} of 60 blocks are kept in "
                     f"{out}; run the same command with --resume to continue"], err
    time.sleep(1.0)
    assert not [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]
    r = _cli(*args, "--scheduler", "synchronous", "--resume", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["blocks_reused"] == kept


# ================================================================== 8. output places

def _study_argv(name, out):
    base = ["--k", K, *COARSE, "--scheduler", "synchronous", "--no-plot", "--out", out]
    extra = {"mistuning": ["--samples", "20", "--sigma", "0.01"],
             "map": ["--vary", "mach=1.12,1.15"],
             "optimise": ["--popsize", "2", "--maxiter", "1"]}[name]
    return ["study", name, *extra, *base]


@pytest.fixture
def places(tmp_path):
    (tmp_path / "a_file").write_text("keep me")
    return {
        "a file": (tmp_path / "a_file", "is a file, not a folder"),
        "under a file": (tmp_path / "a_file" / "sub", "is a file, so"),
        "read-only": (Path("/proc/detune-sim-study/out"), "cannot write in /proc"),
    }


@pytest.mark.parametrize("study", ["mistuning", "map", "optimise"])
@pytest.mark.parametrize("place", ["a file", "under a file", "read-only"])
def test_study_output_place(study, place, places, tmp_path):
    """--out that is a file, lies under one, or cannot be written: exit 2 before any work, one
    line naming --out, nothing changed."""
    out, said = places[place]
    r = _cli(*_study_argv(study, out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--out" in lines[0] and said in lines[0], r.stderr
    assert (tmp_path / "a_file").read_text() == "keep me"
    assert not list(tmp_path.glob(".detune-sim-probe-*"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in a read-only folder")
def test_study_output_place_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = _cli(*_study_argv("mistuning", ro / "out"))
    finally:
        ro.chmod(0o755)
    assert r.returncode == 2 and "--out: cannot write in" in r.stderr, r.stderr


# ================================================================== 10. map outputs, no noise

def test_map_outputs_exact_consolidated_json_and_quiet(tmp_path):
    """A map on a LocalCluster: no dashboard / bokeh noise; map.zarr consolidated (no warning
    on open), coordinates the user's own values (ds.sel(mach=1.14)), attributes JSON."""
    import xarray as xr

    out = tmp_path / "p"
    r = _cli("study", "map", "--vary", "mach=1.1:1.2:0.02,gap=0.76:0.8:0.02", "--k",
             "0.9:1.1:0.05", *COARSE, "--workers", "2", "--no-plot", "--out", out,
             "--cache", "none")
    assert r.returncode == 0, r.stderr
    assert "bokeh" not in r.stderr and "dashboard" not in r.stderr, r.stderr
    assert [line for line in r.stderr.splitlines()] == [
        line for line in r.stderr.splitlines() if line.startswith("# Dask LocalCluster")]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_zarr(out / "map.zarr")                # consolidated: no RuntimeWarning
    assert ds.mach.values.tolist() == [1.1, 1.12, 1.14, 1.16, 1.18, 1.2]
    assert ds.gap.values.tolist() == [0.76, 0.78, 0.8]
    assert np.isfinite(float(ds.least_damping.sel(mach=1.14, gap=0.78)))
    from detune_sim.cases import CALIBRATED
    design = json.loads(ds.attrs["design_point"])
    assert design == {"mach": CALIBRATED.mach, "gap": CALIBRATED.gap}
    fixed = json.loads(ds.attrs["parameters_fixed"])
    assert fixed["mach"] == CALIBRATED.mach and fixed["gap"] == CALIBRATED.gap
    assert json.loads(ds.attrs["discretisation"])["cells"] == 20


# ================================================================== 11. exit statuses

_INJECT = """
import sys
import numpy as np
{patch}
from detune_sim import cli
sys.exit(cli.main(sys.argv[1:]))
"""


def _cli_patched(patch, *argv, env=None):
    return subprocess.run([PY, "-c", _INJECT.format(patch=patch), *map(str, argv)], cwd=ROOT,
                          env=env or ENV1, capture_output=True, text=True, timeout=300)


def test_non_finite_aerodynamics_is_a_computation_failure(tmp_path):
    """The tables turn to NaN (injected): exit 4 'a computation failed', not 2 'bad input'."""
    patch = ("import detune_sim.aero.tables as t\n"
             "_orig = t._rotor_matrices\n"
             "def nan_matrices(*a, **kw):\n"          # a def: the set-up's forked pool pickles it
             "    return {x0: m * np.nan for x0, m in _orig(*a, **kw).items()}\n"
             "t._rotor_matrices = nan_matrices")
    r = _cli_patched(patch, *RUN, "--cache", "none", "--out", tmp_path / "r")
    assert r.returncode == errors.EXIT_COMPUTATION == 4, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "non-finite" in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_linear_algebra_failure_is_a_computation_failure(tmp_path):
    patch = ("import detune_sim.studies.kernel as k\n"
             "def fail(*a, **kw):\n"
             "    raise np.linalg.LinAlgError('Eigenvalues did not converge')\n"
             "k.least_damping = fail\n"
             "import detune_sim.studies.mistuning as m\n"
             "m.least_damping = fail")
    r = _cli_patched(patch, *MISTUNING, "--samples", "20", "--scheduler", "synchronous",
                     "--out", tmp_path / "m")
    assert r.returncode == 4, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "linear algebra failed" in lines[0], r.stderr


def test_disk_full_mid_study_is_an_io_fault_and_resumes(tmp_path):
    """ENOSPC (injected) on the 4th block: exit 5, one line saying what is kept and that
    --resume continues; the 3 blocks are whole, no temporary file is left; --resume completes,
    bit-identical."""
    import pyarrow.parquet as pq

    patch = ("import errno, pyarrow.parquet as pq\n"
             "_write, _n = pq.write_table, [0]\n"
             "def write(*a, **kw):\n"
             "    _n[0] += 1\n"
             "    if _n[0] == 4:\n"
             "        with open(a[1], 'wb') as f: f.write(b'PAR1 half')\n"
             "        raise OSError(errno.ENOSPC, 'No space left on device')\n"
             "    return _write(*a, **kw)\n"
             "pq.write_table = write")
    out = tmp_path / "m"
    args = [*MISTUNING, "--samples", "400", "--block", "40", "--scheduler", "synchronous",
            "--out", out]
    r = _cli_patched(patch, *args)
    assert r.returncode == errors.EXIT_IO == 5, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0] and "--resume" in lines[0]
    assert len(_parts(out)) == 3 and all(pq.read_table(p).num_rows == 40 for p in _parts(out))
    assert not [p for p in (out / "samples").iterdir() if not p.name.startswith("part-")]
    r = _cli(*args, "--resume")
    assert r.returncode == 0, r.stderr
    import pandas as pd
    pd.testing.assert_frame_equal(_frame(out), _whole_mistuning(tmp_path, "400", "40"),
                                  check_exact=True)


def test_every_error_class_has_a_documented_status():
    classes = [errors.BadInput, errors.ComputationFailed, errors.NotConverged, errors.BadNumbers,
               errors.IOFault, errors.ClusterLost]
    for cls in classes:
        assert cls.exit_status in errors.EXIT_STATUSES, cls
    assert len({errors.BadInput.exit_status, errors.ComputationFailed.exit_status,
                errors.IOFault.exit_status, errors.ClusterLost.exit_status}) == 4
    assert issubclass(errors.NotConverged, RuntimeError) and issubclass(errors.BadNumbers, ValueError)


def test_exit_status_table_covers_every_command_and_status():
    table = errors.markdown_table()
    for status, meaning in errors.EXIT_STATUSES.items():
        assert f"| {status} | {meaning} |" in table
    from detune_sim import cli
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    commands = [f"`detune-sim {c}" for c in sub.choices]          # every subcommand has a row
    for command in commands + ["detune-rotor-node", "detune-monitor-node", "replay_ros"]:
        assert command in table, command
    for have in errors.COMMAND_STATUSES.values():
        assert set(have) <= set(errors.EXIT_STATUSES)
    header = table.split("\n\n")[1].splitlines()[0]
    assert all(row.count("|") == header.count("|") for row in table.split("\n\n")[1].splitlines())
