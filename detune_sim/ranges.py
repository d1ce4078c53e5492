"""Parsing of command-line value lists: 'start:stop:step' (stop included), 'a,b,c' or 'a'."""
import numpy as np


def parse_values(text: str, name: str) -> np.ndarray:
    """Values of a range or list; ValueError naming the parameter on bad input."""
    text = str(text).strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(np.isfinite(parts)):
                raise ValueError
            if step == 0 or (stop - start) * step < 0:
                raise ValueError(f"{name}: range '{text}' is empty or reversed (need step with the "
                                 "sign of stop - start, step != 0)")
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            return start + step * np.arange(n)
        vals = np.array([float(p) for p in text.split(",")])
    except ValueError as exc:
        if str(exc):
            raise
        raise ValueError(f"{name}: cannot parse '{text}' (use start:stop:step, a,b,c or a value)") from None
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ValueError(f"{name}: values must be finite numbers, got '{text}'")
    return vals
