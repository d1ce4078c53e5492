"""detune_sim: supersonic flutter of aerodynamically and structurally detuned rotors.

The dense systems here are a few hundred unknowns: a multi-threaded BLAS only adds contention on
a shared machine (measured 1 ms single-threaded vs 140 ms with two threads under load for a
220 x 220 complex solve), so one BLAS thread is the default unless the user set it already.
"""
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"


def __getattr__(name):
    """``detune_sim.Rotor`` on first use (the package itself stays light to import)."""
    if name == "Rotor":
        from .rotor import Rotor
        return Rotor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
