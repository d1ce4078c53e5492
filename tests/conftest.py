import sys
from pathlib import Path

import detune_sim  # noqa: F401  (first: one BLAS thread before numpy starts, see detune_sim/__init__)

sys.path.insert(0, str(Path(__file__).parent))

import os
import tempfile

# aerodynamic tables of the tests in a cache of their own (not the user's), shared by the session
os.environ.setdefault("DETUNE_SIM_CACHE", tempfile.mkdtemp(prefix="detune_sim_test_cache_"))
