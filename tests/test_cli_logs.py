"""`detune-sim logs`: only openers that this shell can run, the others with how to get them."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _logs(folder, path_dirs):
    env = dict(os.environ, PATH=os.pathsep.join(str(d) for d in path_dirs))
    done = subprocess.run([sys.executable, "-m", "detune_sim.cli", "logs", str(folder)],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_logs_suggests_ros2_bag_play_only_when_ros2_is_on_path(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a_run_with_a_rather_long_name_indeed.mcap", "b.rrd", "c.json"):
        (logs / name).write_bytes(b"")
    venv_bin = Path(sys.executable).parent
    out = _logs(logs, ["/usr/bin", "/bin"])                  # a shell without .venv/bin
    assert "ros2 bag play" not in out.split("note:")[0]
    assert "note: ros2 bag play: no ros2 on PATH" in out
    shown = (lambda p: os.path.relpath(p, ROOT) if p.absolute().is_relative_to(ROOT) else str(p))
    assert f"{shown(venv_bin / 'rerun')} {logs / 'b.rrd'}" in out           # the .venv's own
    assert f"{shown(venv_bin / 'python')} -m json.tool {logs / 'c.json'}" in out
    rows = [line for line in out.splitlines() if line.startswith(str(logs))]
    columns = {len(line) - len(line.split(" ", 1)[1].lstrip(" ")) for line in rows}
    assert len(rows) == 3 and len(columns) == 1              # the openers line up

    fake = tmp_path / "bin"
    fake.mkdir()
    ros2 = fake / "ros2"
    ros2.write_text("#!/bin/sh\nexit 0\n")
    ros2.chmod(0o755)
    out = _logs(logs, [fake, venv_bin, "/usr/bin", "/bin"])
    assert f"ros2 bag play {logs / 'a_run_with_a_rather_long_name_indeed.mcap'}" in out
    assert "note:" not in out and f"rerun {logs / 'b.rrd'}" in out
