"""Catalog of bad inputs to every command's outputs: exit 2, one line naming the option, no
traceback, checked before any work, no existing file changed.  Plus --help / --version of every
console script."""
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dask_cluster import free_port
from detune_sim import __version__
from detune_sim.telemetry.mcap_writer import TelemetryWriter

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def place(tmp_path_factory):
    d = tmp_path_factory.mktemp("place")
    (d / "a_file").write_text("not a folder")
    with TelemetryWriter(d / "log.mcap", 2, moment_unit="C_M") as w:
        w.write_states(np.arange(3) * 0.1, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)))
    (d / "log.replay.rrd").write_bytes(b"keep me")
    (d / "old.mcap").write_bytes(b"old run")
    return d


def _snapshot(d):
    return {p: p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


CASES = [
    (["run", "--out", "{d}/a_file/x"], "--out"),
    (["run", "--out", "/proc/detune/x"], "--out"),
    (["run", "--out", "{d}/old"], "--out"),                    # old.mcap exists
    (["run", "--max-size", "1K"], "--max-size"),
    (["run", "--max-size", "lots"], "--max-size"),
    (["run", "--duration", "1e13", "--dt", "0.05"], "--duration"),   # not enough disk
    (["run", "--cells", "2"], "--cells"),
    (["run", "--out", ""], "--out"),                            # an empty prefix
    (["run", "--out", "/dev/null"], "--out"),                   # wrote /dev/null.parts, ...
    (["run", "--seed", "-1"], "--seed"),
    (["run", "--cache", "{d}/a_file"], "--cache"),              # ran without a cache
    (["run", "--cache", "/proc/detune"], "--cache"),
    (["reproduce", "--out", "{d}/a_file"], "--out"),
    (["reproduce", "--out", "/proc/detune"], "--out"),
    (["calibrate", "--out", "{d}/a_file/sub"], "--out"),
    (["replay", "{d}/log.mcap", "--rrd", "/proc/detune/x.rrd"], "--rrd"),
    (["replay", "{d}/log.mcap", "--rrd", "{d}/a_file/x.rrd"], "--rrd"),
    (["replay", "{d}/log.mcap", "--rrd", "{d}/log.replay.rrd"], "--rrd"),   # it exists
    (["replay", "{d}/log.mcap", "--connect", "foo:bar"], "--connect"),
    (["replay", "{d}/log.mcap", "--connect", "http://127.0.0.1:9876/proxy"], "--connect"),
    (["replay", "{d}/log.mcap", "--connect", "rerun+http://127.0.0.1:{port}/proxy"], "--connect"),
    (["replay", "{d}/missing.mcap"], "missing.mcap"),
]


@pytest.mark.parametrize("argv,option", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_output_location(place, argv, option, tmp_path):
    argv = [a.format(d=place, port=free_port()) for a in argv]
    if argv[0] == "run" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "r")]
    before = _snapshot(place)
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli"] + argv, capture_output=True,
                       text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert _snapshot(place) == before
    assert not list(tmp_path.iterdir())


def test_existing_outputs_offer_overwrite_or_prefix(place):
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "run", "--out",
                        str(place / "old")], capture_output=True, text=True, cwd=ROOT)
    assert "old.mcap" in p.stderr and "--overwrite" in p.stderr and "prefix" in p.stderr


COMMANDS = ["aero", "reproduce", "cache", "calibrate", "run", "replay", "logs"]


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_and_default(command):
    from detune_sim.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    for action in sub._actions:
        if action.dest == "help":
            continue
        assert action.help, f"{command} {action.option_strings or action.dest}: no help"
    text = sub.format_help()
    assert "default:" in text


@pytest.mark.parametrize("script", ["detune-sim", "detune-rotor-node", "detune-monitor-node"])
def test_console_scripts_help_and_version(script):
    exe = Path(sys.executable).parent / script
    v = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=60)
    assert v.returncode == 0 and __version__ in v.stdout
    h = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert h.returncode == 0 and "usage" in h.stdout.lower()
    if script != "detune-sim":
        assert "--ros-args -p" in h.stdout
        names = ["case", "real_time_factor"] if "rotor" in script else ["window_s", "method"]
        assert all(n in h.stdout for n in names)


@pytest.mark.parametrize("argv", [["aero", "--k", "1.0"], ["aero", "--k", "1.0", "--json"]])
def test_output_into_a_closed_pipe_stops_quietly(argv):
    """`detune-sim ... | head` once head has exited: nothing on stderr and the status of a Unix
    tool stopped by SIGPIPE, 141 (it printed 'error: [Errno 32] Broken pipe' and exited 1)."""
    read, write = os.pipe()
    os.close(read)                     # every write to the pipe now fails
    exe = Path(sys.executable).parent / "detune-sim"
    try:
        p = subprocess.run([str(exe), *argv], stdout=write, stderr=subprocess.PIPE, text=True,
                           timeout=60)
    finally:
        os.close(write)
    assert p.returncode == 128 + signal.SIGPIPE and p.stderr == "", p.stderr


def test_replay_writes_a_recording_only_when_asked(place, tmp_path):
    """`replay LOG` prints the summary and writes nothing (it wrote LOG.replay.rrd, 740 MB for
    a long log, and a 0-byte file on a full disk that blocked the next replay)."""
    log = tmp_path / "log.mcap"
    log.write_bytes((place / "log.mcap").read_bytes())
    p = subprocess.run([sys.executable, "-m", "detune_sim.cli", "replay", str(log)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0 and "/blade_states" in p.stdout, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["log.mcap"]


def test_out_in_a_folder_this_user_cannot_enter(tmp_path):
    """--out under a folder closed to the user (pytest's tmp_path, root's only, seen as nobody:
    tests/as_nobody.py): one line naming --out, exit 2."""
    from as_nobody import main_as_nobody, open_folder
    if os.geteuid() != 0:
        pytest.skip("needs root to become nobody")
    with open_folder() as logs:
        code, err = main_as_nobody(["run", "--case", "1", "--out", tmp_path / "x"],
                                   logs / "stderr")
    assert code == 2 and err.count("\n") == 1, err
    assert f"--out: cannot reach {tmp_path / 'x'} (Permission denied)" in err, err
    assert list(tmp_path.iterdir()) == []


def test_importing_the_cli_leaves_a_programs_signals_alone():
    """A user's program that imports detune_sim.cli keeps Python's SIGINT / SIGTERM handlers
    (the start-up handler is the command's own, installed while its imports load)."""
    probe = ("import signal, detune_sim.cli; "
             "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler, "
             "signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.split() == ["True", "True"], done.stderr


# the run as its console script, with SIGINT sent while the run's modules load
SIGNAL_WHILE_LOADING = """import os, signal, sys
class SignalWhileLoading:
    def find_spec(self, name, path=None, target=None):
        if name == "detune_sim.run":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, SignalWhileLoading())
sys.argv = ["detune-sim", "run", "--case", "1", "--duration", "10", "--out", {out!r}]
from detune_sim.cli import main
sys.exit(main())
"""


def test_ctrl_c_while_the_run_loads_says_so_and_writes_nothing(tmp_path):
    """The signal is taken once the modules have loaded (a KeyboardInterrupt inside them had
    printed `detune-sim run: ` and nothing more, or ended the process by SIGINT)."""
    program = tmp_path / "program.py"
    program.write_text(SIGNAL_WHILE_LOADING.format(out=str(tmp_path / "run")))
    cold = tmp_path / "cache"            # a cold table cache: the set-up starts table workers
    done = subprocess.run([sys.executable, "-m", "program"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120, env=dict(os.environ, DETUNE_SIM_CACHE=str(cold)))
    assert done.returncode == 130, (done.returncode, done.stderr)
    # one line (no worker's traceback), taken where the modules are done: still starting (a few
    # lines of the command between its steps say only `interrupted`), or in the set-up
    assert done.stderr.strip() in (
        "detune-sim run: interrupted during the set-up (aerodynamic tables and fit; the table "
        "samples computed so far are cached): nothing simulated, no files written",
        "detune-sim run: interrupted while starting: nothing simulated, no files written",
        "detune-sim run: interrupted"), done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()
                  if p.name not in ("__pycache__", "cache")) == ["program.py"]
