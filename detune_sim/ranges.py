"""Parsing of command-line value lists: 'start:stop:step' (stop included), 'a,b,c' or 'a'."""
import numpy as np


def _number(text: str, name: str, whole: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{name}: cannot parse '{whole}' (use start:stop:step, a,b,c or a value)") from None
    if not np.isfinite(v):
        raise ValueError(f"{name}: values must be finite numbers, got '{whole}'")
    return v


def parse_values(text: str, name: str) -> np.ndarray:
    """Values of a range or list; ValueError naming the parameter on bad input."""
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"{name}: a range is start:stop:step, got '{text}'")
        start, stop, step = (_number(p, name, text) for p in parts)
        if step == 0 or (stop - start) * step < 0:
            raise ValueError(f"{name}: range '{text}' is empty or reversed (need step with the "
                             "sign of stop - start, step != 0)")
        n = int(np.floor((stop - start) / step + 1e-9)) + 1
        return start + step * np.arange(n)
    return np.array([_number(p, name, text) for p in text.split(",")])
