"""Run every benchmark in one process: .venv/bin/python -m bench"""
import runpy
import sys
from pathlib import Path

import detune_sim  # noqa: F401  (one BLAS thread)

here = Path(__file__).parent
for script in sorted(here.glob("bench_*.py")):
    if script.stem == "bench_ros" and "--ros" not in sys.argv:
        print(f"== {script.name}: skipped (pass --ros)")
        continue
    print(f"== {script.name}")
    sys.argv = [str(script)]
    runpy.run_path(str(script), run_name="__main__")
