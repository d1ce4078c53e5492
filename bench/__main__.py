"""Run every benchmark, each in a fresh process, then render the README's tables:
.venv/bin/python -m bench [--ros] [--verify]

--ros adds the ROS 2 benchmark; --verify adds the time-domain verification run.  The plunge
verification (verify_plunge.py, ~20 s) always runs."""
from pathlib import Path
import subprocess
import sys

here = Path(__file__).parent
root = here.parent
for script in sorted(here.glob("bench_*.py")):
    if script.stem == "bench_ros" and "--ros" not in sys.argv:
        print(f"== {script.name}: skipped (pass --ros)")
        continue
    print(f"== {script.name}", flush=True)
    subprocess.run([sys.executable, "-m", f"bench.{script.stem}"], cwd=root, check=True)
print("== verify_plunge.py", flush=True)
subprocess.run([sys.executable, "-m", "bench.verify_plunge"], cwd=root, check=True)
if "--verify" in sys.argv:
    print("== verify_timedomain.py", flush=True)
    subprocess.run([sys.executable, "-m", "bench.verify_timedomain"], cwd=root, check=True)
subprocess.run([sys.executable, "-m", "bench.readme"], cwd=root, check=True)
