"""Studies at scale on Dask (issue 12): random mistuning, stability maps, detuning optimisation.

Layering: geometry -> aero -> rotor -> stability/reproduce -> studies.  Only this package imports
dask (the [studies] extra); the numerical kernel (kernel.py) is plain numpy.
API: ``study_mistuning``, ``study_map``, ``study_optimise`` (and their result classes).
"""
_EXPORTS = {"study_mistuning": "mistuning", "MistuningResult": "mistuning", "study_map": "maps",
            "MapResult": "maps", "study_optimise": "optimise", "OptimiseResult": "optimise"}

__all__ = list(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(name)
