"""Faults met by `detune-sim run` as users meet them (issue 19 items 5 and 6): a disk that fills
in the middle of a run, and kill -9 (power loss) followed by `detune-sim repair`.  The files
left are read back by their own readers."""
import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from detune_sim.run import load_parts

ROOT = Path(__file__).resolve().parents[1]
COARSE = ["--cells", "20", "--periods", "20"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    warm = subprocess.run([sys.executable, "-m", "detune_sim.cli", "run", "--case", "1",
                           "--duration", "20", "--out", str(d / "warm"), *COARSE],
                          capture_output=True, text=True, cwd=ROOT, env=_env(d), timeout=600)
    assert warm.returncode == 0, warm.stderr
    return d


def _env(cache):
    return dict(os.environ, DETUNE_SIM_CACHE=str(cache), PYTHONUNBUFFERED="1")


def _start(out, cache, duration="4000"):
    return subprocess.Popen([sys.executable, "-m", "detune_sim.cli", "run", "--case", "1",
                             "--duration", duration, "--out", str(out), *COARSE],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=_env(cache))


def _wait_for_part(out, proc, n=1, timeout=300):
    deadline = time.monotonic() + timeout
    while len(list(Path(f"{out}.parts").glob("part-*.npz"))) < n:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)


def _stream_messages(path) -> int:
    """Messages an MCAP's records hold, read in order (no summary needed)."""
    n = 0
    try:
        for record in StreamReader(open(path, "rb")).records:
            n += isinstance(record, Message)
    except Exception:       # noqa: BLE001 - the end of an unfinished file
        pass
    return n


@pytest.fixture
def small_disk(tmp_path):
    """A 200 MB tmpfs where this machine allows mounting one (root), unmounted at teardown."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root (the injected-ENOSPC test covers the rest)")
    mnt = tmp_path / f"disk-{uuid.uuid4().hex[:6]}"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200m", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("this machine does not allow mounting a tmpfs")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_disk_full_mid_run(small_disk, cache):
    """A disk that fills while the run goes: the run ends like an interrupt, in one line and
    exit status 5; the parts on disk load, meta.json says failed, why, and their span; the MCAP
    reads in order; `repair` makes every file whole."""
    out = small_disk / "r"
    proc = _start(out, cache)
    _wait_for_part(out, proc)
    with open(small_disk / "filler", "wb") as f:         # the disk fills: ~8 MB left
        for margin in (8e6, 16e6, 32e6):                  # the run writes meanwhile
            try:
                os.posix_fallocate(f.fileno(), 0, int(shutil.disk_usage(small_disk).free
                                                      - margin))
                break
            except OSError:
                continue
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 5, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], stderr
    assert "detune-sim repair" in lines[0] and "Traceback" not in stderr
    assert not list(Path(f"{out}.parts").glob(".part-*.tmp"))      # no half part left
    meta = json.loads(Path(f"{out}.parts", "meta.json").read_text())
    assert meta["status"] == "failed" and "No space left on device" in meta["reason"]
    with pytest.warns(UserWarning, match="unfinished run"):
        parts = load_parts(f"{out}.parts")
    assert parts["tau"].size == meta["samples"] and parts["tau"][-1] == meta["span_tau"][1]
    assert np.all(np.diff(parts["tau"]) > 0) and parts["tau"][0] == 0.0
    assert _stream_messages(f"{out}.mcap") >= parts["tau"].size
    (small_disk / "filler").unlink()
    rep = subprocess.run([sys.executable, "-m", "detune_sim.cli", "repair", str(out)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert rep.returncode == 0, rep.stderr
    with open(f"{out}.mcap", "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count >= parts["tau"].size


def test_rerun_writer_stopped_by_a_full_disk_says_no_space(small_disk):
    """Rerun's file writer says only that its thread stopped; the run's error names the full
    disk whichever writer (MCAP or Rerun) meets it first, also once the MCAP writer has cut
    its failed chunk back off the disk (2 MiB free again: CI's case)."""
    from detune_sim.run.sinks import Block, RerunSink, RunStart
    sink = RerunSink(small_disk / "r.rrd", overwrite=True)
    sink.start(RunStart(params={"case": 1}, n_blades=4, moment_unit="1", span_s=1.0,
                        eig=(["m0"], [-0.01], [1.0]), rrd_step=1))
    sink.flush()
    with open(small_disk / "filler", "wb") as f:
        os.posix_fallocate(f.fileno(), 0, shutil.disk_usage(small_disk).free)
    t = np.arange(20000) * 1e-3
    rng = np.random.default_rng(0)
    try:
        with pytest.raises(OSError) as err:
            for k in range(50):
                sink.states(Block(tau=t, time_s=t + k, angle=rng.random((t.size, 4)),
                                  velocity=rng.random((t.size, 4)),
                                  moment=rng.random((t.size, 4))))
                sink.flush()
        assert err.value.errno == errno.ENOSPC
        assert "No space left on device" in str(err.value) and "Rerun" in str(err.value)
        # the MCAP writer cuts back a chunk it could not write (1 MB chunks): space comes back
        filler = small_disk / "filler"
        os.truncate(filler, filler.stat().st_size - (2 << 20))
        with pytest.raises(OSError) as again:
            sink.flush()
        assert again.value.errno == errno.ENOSPC, again.value
    finally:
        sink.close()


def test_kill_9_then_repair(tmp_path, cache):
    """Power loss: meta.json's span is current as parts complete; the MCAP has no summary and
    the .rrd does not verify until `detune-sim repair`, which keeps every sample and the
    originals; replay and load_parts say what they recovered."""
    out = tmp_path / "r"
    proc = _start(out, cache, duration="1e6")
    # a part is renamed into place before meta.json says so: killed at two parts, meta.json
    # could still say one (a suite saw it); at three, the second's meta.json is long written
    _wait_for_part(out, proc, n=3)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    meta = json.loads(Path(f"{out}.parts", "meta.json").read_text())
    assert meta["status"] == "running" and meta["parts"] >= 2
    with pytest.warns(UserWarning, match="unfinished run"):
        parts = load_parts(f"{out}.parts")
    assert parts["tau"][-1] == meta["span_tau_written"][1] and parts["tau"].size >= 50000
    with open(f"{out}.mcap", "rb") as f:                 # no summary: the indexed reader fails
        with pytest.raises(Exception):
            make_reader(f).get_summary().statistics.message_count
    in_order = _stream_messages(f"{out}.mcap")
    before = Path(f"{out}.mcap").read_bytes()
    rep = subprocess.run([sys.executable, "-m", "detune_sim.cli", "repair", str(out)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert rep.returncode == 0, rep.stderr
    assert "marked recovered" in rep.stdout and "rewritten indexed" in rep.stdout
    assert Path(f"{out}.mcap.unrepaired").read_bytes() == before       # the original kept
    with open(f"{out}.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary.statistics.message_count == in_order
    verify = subprocess.run([sys.executable, "-c", "import sys; from rerun_cli.__main__ import "
                             "main; sys.exit(main())", "rrd", "verify", f"{out}.rrd"],
                            capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    recovered = load_parts(f"{out}.parts")
    assert recovered["meta"]["status"] == "recovered"
    assert recovered["meta"]["span_tau"] == [0.0, float(parts["tau"][-1])]
    rp = subprocess.run([sys.executable, "-m", "detune_sim.cli", "replay", f"{out}.mcap"],
                        capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert rp.returncode == 0 and "/blade_states" in rp.stdout, rp.stderr
    again = subprocess.run([sys.executable, "-m", "detune_sim.cli", "repair", str(out)],
                           capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert again.returncode == 0 and again.stdout.count("nothing to do") == 3, again.stdout


def test_injected_write_failure(tmp_path, cache):
    """Where no tmpfs can be mounted: ENOSPC injected into the MCAP's writes after 3 MB, through
    the command (a runner that patches the writer's file): the same ending."""
    out = tmp_path / "r"
    runner = (
        "import errno, sys\n"
        "from detune_sim.telemetry import mcap_writer\n"
        "real = mcap_writer._DiskFile.write\n"
        "def write(self, data):\n"
        "    if self.tell() > 3_000_000:\n"
        f"        raise OSError({errno.ENOSPC}, 'No space left on device')\n"
        "    return real(self, data)\n"
        "mcap_writer._DiskFile.write = write\n"
        "from detune_sim.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n")
    done = subprocess.run([sys.executable, "-c", runner, "run", "--case", "1", "--duration",
                           "2000", "--out", str(out), *COARSE], capture_output=True, text=True,
                          cwd=ROOT, env=_env(cache), timeout=600)
    assert done.returncode == 5, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "r.mcap failed" in done.stderr
    assert _stream_messages(f"{out}.mcap") > 0
    meta = json.loads(Path(f"{out}.parts", "meta.json").read_text())
    assert meta["status"] == "failed"
    parts = load_parts(f"{out}.parts") if meta["samples"] else None
    assert parts is None or parts["tau"][-1] == meta["span_tau"][1]
