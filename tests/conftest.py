import sys
from pathlib import Path

import detune_sim  # noqa: F401  (first: one BLAS thread before numpy starts, see detune_sim/__init__)

sys.path.insert(0, str(Path(__file__).parent))
