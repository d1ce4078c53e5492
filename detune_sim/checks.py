"""Argument checks shared by the modules: ValueError naming the parameter and its range."""
import numpy as np


def finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def positive(name: str, value) -> float:
    v = finite(name, value)
    if v <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value) -> float:
    v = finite(name, value)
    if v < 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def blade_index(blade, n_blades: int) -> int:
    if int(blade) != blade or not 0 <= blade < n_blades:
        raise ValueError(f"blade must be an integer in [0, {n_blades - 1}], got {blade}")
    return int(blade)
