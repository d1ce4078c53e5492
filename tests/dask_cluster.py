"""Local processes of the study tests: free ports, stopping by pid, the study's own local
cluster, and an external `dask scheduler` + `dask worker` pair started as a cluster user starts
them."""
from contextlib import contextmanager
import os
from pathlib import Path
import socket
import subprocess
import sys
import time


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(proc, timeout=15):
    """SIGTERM to the process (by its pid), SIGKILL if it is still there after `timeout` s."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@contextmanager
def external_cluster(logs: Path):
    """`dask scheduler` + one single-threaded `dask worker` on 127.0.0.1, on a port of their
    own, logs in `logs`; yields {address, procs, env, bindir, logs}; both stopped by pid."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    bindir = Path(sys.executable).parent
    procs = [subprocess.Popen([str(bindir / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"],
                              stdout=open(logs / "s.log", "w"), stderr=subprocess.STDOUT, env=env)]
    procs.append(subprocess.Popen([str(bindir / "dask"), "worker", address, "--host", "127.0.0.1",
                                   "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
                                  stdout=open(logs / "w.log", "w"), stderr=subprocess.STDOUT,
                                  env=env))
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="2s", set_as_default=False) as c:
                    c.wait_for_workers(1, timeout=60)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        yield {"address": address, "procs": procs, "env": env, "bindir": bindir, "logs": logs}
    finally:
        for p in reversed(procs):
            stop(p)


@contextmanager
def local_runner(workers: int = 2):
    """The studies' own LocalCluster (studies.cluster.connect) with `workers` workers up."""
    from detune_sim.studies.cluster import connect

    runner = connect(None, workers=workers, progress=False, quiet=True)
    try:
        runner.client.wait_for_workers(workers, timeout=60)
        yield runner
    finally:
        runner.close()
