"""Rotors outside the paper through the commands and the Python face users run (issue 18): a
24-blade rotor file through `detune-sim run` (bounded memory, complete files), and a script
without a __main__ guard calling simulate() (its workers never re-run it)."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from detune_sim.run import load_parts

ROOT = Path(__file__).resolve().parents[1]
FAN = ROOT / "detune_sim" / "rotors" / "template.toml"    # the 24-blade fan of the issue
PEAK_RSS_MB = 600           # the bound for a 24-blade 400-tau run (main and workers)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_24_blade_rotor_file_through_run(tmp_path, cache):
    rotor = tmp_path / "fan.toml"
    rotor.write_text(FAN.read_text())
    out = tmp_path / "fan"
    # the run is the child of a small wrapper whose RUSAGE_CHILDREN is this run's alone (the
    # largest resident set of the CLI and its worker processes)
    wrapper = textwrap.dedent(f"""
        import resource, subprocess, sys
        done = subprocess.run([sys.executable, "-m", "detune_sim.cli", "run", {str(rotor)!r},
                               "--duration", "400", "--cells", "20", "--periods", "20",
                               "--out", {str(out)!r}, "--json"], capture_output=True, text=True)
        sys.stderr.write(done.stderr)
        print(done.stdout)
        print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
        sys.exit(done.returncode)
    """)
    done = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True,
                          cwd=ROOT, env=dict(os.environ, DETUNE_SIM_CACHE=str(cache)),
                          timeout=1200)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    result, peak_mb = json.loads(lines[0]), float(lines[-1])
    assert peak_mb < PEAK_RSS_MB, peak_mb
    assert len(result["modes"]) == 24 and not result["interrupted"]
    assert result["rotor"]["name"] == "fan section at 90 % span"
    assert result["rotor"]["paper_case"] is None
    least = max(result["modes"], key=lambda m: m["damping_eig"])
    assert abs(least["damping_eig"] - least["damping_exact"]) <= max(
        0.05 * abs(least["damping_exact"]), 2e-5)
    parts = load_parts(f"{out}.parts")
    assert parts["meta"]["status"] == "complete" and parts["angle"].shape == (8001, 24)
    assert parts["meta"]["rotor"]["blades"] == 24
    with open(f"{out}.mcap", "rb") as f:                  # indexed reader: a finished file
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        names = next(m for _, _, m in reader.iter_messages(topics=["/blade_states"]))
    assert stats.message_count > 8001 and names is not None


SCRIPT = """\
# a user's script with no `if __name__ == "__main__":` guard
print("script body ran", flush=True)
from detune_sim import Rotor
from detune_sim.aero.cascade import Discretisation
from detune_sim.run import simulate

result = simulate(Rotor.paper(1), 1.0, duration=60.0, out={out!r},
                  disc=Discretisation(cells=20, periods=20))
print("verdict:", result.verdict_line(), flush=True)
memory = simulate(Rotor.paper(3), 1.0, duration=60.0, disc=Discretisation(cells=20, periods=20))
print("in memory:", memory.record.angle.shape, flush=True)
"""


def test_unguarded_script_is_safe(tmp_path, cache):
    """multiprocessing's spawn would import the script again in every worker (a runaway);
    detune_sim's workers fork while single-threaded, else spawn without the parent's main."""
    script = tmp_path / "user_script.py"
    script.write_text(SCRIPT.format(out=str(tmp_path / "c1")))
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, env=dict(os.environ, DETUNE_SIM_CACHE=str(cache)),
                          timeout=900)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("script body ran") == 1, done.stdout
    assert "verdict: UNSTABLE" in done.stdout or "verdict: STABLE" in done.stdout
    assert "in memory: (1201, 12)" in done.stdout
    assert load_parts(tmp_path / "c1.parts")["meta"]["status"] == "complete"


def test_workers_never_import_the_main_script():
    """The mainless spawn context, at the source: the child's preparation has no main."""
    from multiprocessing import spawn

    from detune_sim.workers import MainlessSpawnContext, process_pool
    data = spawn.get_preparation_data("x")
    assert "init_main_from_path" in data or "init_main_from_name" in data   # pytest's main
    with process_pool(1, "spawn") as pool:
        assert isinstance(pool._mp_context, MainlessSpawnContext)
        assert pool.submit(np.add, 1, 2).result(timeout=120) == 3
