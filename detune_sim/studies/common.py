"""What every study shares: option checks (one-line ValueErrors naming the option, raised before
any expensive work), the k grid with the rotor's resonance crossings, and the default output."""
from pathlib import Path

import numpy as np

from ..aero.cascade import Discretisation
from ..aero.resonance import resonance_crossings
from ..cases import CALIBRATED, DEFAULTS, get_case
from ..ranges import parse_values

DEFAULT_OUT = Path("logs") / "studies"
K_MAX_POINTS = 2001


def check_case(case) -> int:
    try:
        return get_case(case).number
    except ValueError:
        raise ValueError(f"--case must be one of 1, 2, 3, 4, 5, got {case!r}") from None


def params_for(defaults: bool):
    return DEFAULTS if defaults else CALIBRATED


def k_values(k) -> np.ndarray:
    """The user's k grid (paper's k): 'start:stop:step', 'a,b,c' or an array; >= 2 increasing > 0."""
    ks = parse_values(k, "--k") if isinstance(k, str) else np.atleast_1d(np.asarray(k, dtype=float))
    if ks.size < 2 or ks.size > K_MAX_POINTS:
        raise ValueError(f"--k needs 2 to {K_MAX_POINTS} values, got {ks.size}")
    if not (np.all(np.isfinite(ks)) and ks[0] > 0 and np.all(np.diff(ks) > 0)):
        raise ValueError(f"--k values must be finite, > 0 and increasing, got {k!r}")
    if ks[-1] > 10:
        raise ValueError(f"--k values must be in (0, 10], got up to {ks[-1]}")
    return ks


def k_grid(cascade, ks, k_scale, n_blades) -> np.ndarray:
    """ks plus every k in their range where an allowed phase sits on an acoustic resonance (the
    least damping has a cusp there a uniform grid would step over; as reproduce.sweep_grid)."""
    cross = [k / k_scale for k, _, _ in resonance_crossings(cascade, n_blades, k_scale * ks[0],
                                                             k_scale * ks[-1])]
    return np.unique(np.round(np.concatenate([ks, cross]), 10))


def check_int(name, value, lo, hi) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def check_float(name, value, lo, hi, lo_open=False, hi_open=True) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) \
        and np.isfinite(value) and (value > lo if lo_open else value >= lo) \
        and (value < hi if hi_open else value <= hi)
    if not ok:
        rng = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
        raise ValueError(f"{name} must be in {rng}, got {value!r}")
    return float(value)


def disc_for(cells, periods) -> Discretisation:
    cells = check_int("--cells", cells, 8, 400)
    periods = check_int("--periods", periods, 4, 400)
    return Discretisation(cells=cells, periods=periods)


def stopped(exc, kept: int, total: int, what: str, out):
    """The one line of a study stopped by a lost cluster (ClusterLost), a failed write
    (IOFault) or a signal (KeyboardInterrupt: errors.Interrupted), of the same class: what
    happened, what is kept, that --resume continues."""
    from ..errors import Interrupted
    tail = f"{kept} of {total} {what} are kept in {out}; run the same command with --resume " \
           f"to continue"
    if isinstance(exc, KeyboardInterrupt):
        import signal

        from .cluster import note_signal
        note_signal(None)                  # said now: not raised again by the study's loop
        signum = getattr(exc, "signum", signal.SIGINT)
        return Interrupted(f"interrupted ({signal.Signals(signum).name}); {tail}", signum)
    return type(exc)(f"{exc}; {tail}")


def study_rotor(rotor, case, params):
    """(rotor, label, case): the study's base rotor (a rotor.Rotor, e.g. from --rotor FILE) or
    paper case `case` with `params`; label names it (and the default output folder: case<N> or
    the file's name); case is the paper case's number, or None.  A bending-torsion rotor
    (rotor.dofs 2) is taken as it is (no paper case is one)."""
    if rotor is not None:
        from ..rotor import Rotor
        if not isinstance(rotor, Rotor):
            raise ValueError(f"rotor must be a detune_sim Rotor, got {type(rotor).__name__}")
        n = rotor.paper_case()
        if n is not None:
            return rotor, f"case{n}", n
        stem = Path(rotor.source).stem if rotor.source else rotor.name
        return rotor, "".join(c if c.isalnum() or c in "-_" else "-" for c in stem)[:40], None
    from ..cases import paper_rotor
    n = check_case(case)
    return paper_rotor(n, params), f"case{n}", n


def alternate_pattern(freq) -> tuple | None:
    """(detuning, high) when the frequencies are the alternate pattern 1 +- delta/2 (tuned:
    (0, 'odd')), else None."""
    f = np.asarray(freq, dtype=float)
    if np.all(f == f[0]):
        return (float(2 * (f[0] - 1.0)), "odd") if f[0] == 1.0 else None
    if f.size % 2 or not (np.all(f[0::2] == f[0]) and np.all(f[1::2] == f[1])):
        return None
    high = "odd" if f[1] > f[0] else "even"
    hi, lo = max(f[0], f[1]), min(f[0], f[1])
    if not np.isclose(hi - 1.0, 1.0 - lo, rtol=0, atol=1e-12):
        return None
    return float(round(hi - lo, 12)), high
