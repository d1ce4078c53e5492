"""Run every benchmark, each in a fresh process, then render the README's tables:
.venv/bin/python -m bench [--ros] [--verify]

--ros adds the ROS 2 benchmark; --verify adds the time-domain verification runs (torsion, and
bending-torsion for cases 1 and 5) and the bending study (bending.py, ~20 min).  The plunge and
bending verifications (verify_plunge.py ~20 s, verify_bending.py ~40 s) always run."""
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
for name in ("verify_plunge", "verify_bending"):
    print(f"== {name}.py", flush=True)
    subprocess.run([sys.executable, "-m", f"bench.{name}"], cwd=root, check=True)
if "--verify" in sys.argv:
    print("== verify_timedomain.py", flush=True)
    subprocess.run([sys.executable, "-m", "bench.verify_timedomain"], cwd=root, check=True)
    print("== verify_timedomain.py --bending 0.7,0.1", flush=True)
    subprocess.run([sys.executable, "-m", "bench.verify_timedomain", "--bending", "0.7,0.1",
                    "--cases", "1,5", "--k", "0.9,1.0,1.1"], cwd=root, check=True)
    print("== bending.py", flush=True)
    subprocess.run([sys.executable, "-m", "bench.bending"], cwd=root, check=True)
subprocess.run([sys.executable, "-m", "bench.readme"], cwd=root, check=True)
