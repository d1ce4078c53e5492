"""The stability of a rotor by the three frequency-domain methods, in one call.

``stability(rotor, k)`` at one reference reduced frequency k_ref = omega_0 c / U gives every
mode by the k-method (paper eq. 8 at k = k_ref), p-k and the exact root of the continued
aerodynamics (continuation.py: what the time-domain model's eigenvalues converge to); over a
range ``stability(rotor, (k_min, k_max, dk))`` it gives the least-stable d of each method and
the flutter intervals.  Why the three differ and where they agree: README "Three numbers per
mode" (all three share the flutter boundary d = 0 when g = 0).

Over a range the k-method runs on the sweep grid (dk plus every acoustic-resonance crossing,
interval edges by brentq: what ``reproduce`` does for the paper's cases); the p-k and exact
roots, which cost a continuation each, run on the grid of step ``dk_roots`` (their interval
edges are interpolated on it: resolution dk_roots).  Intervals of the k-method are given in its
own k (the reduced frequency of the motion, as the paper reports them) and in k_ref = k / nu.

A bending-torsion rotor (rotor.BendingTorsionStructure) is solved as the 2N x 2N problem on the
two-degree-of-freedom tables (aero.tables.RotorAero(dofs=2)); its modes are labelled by group
and rank ('sigma=+30/1', '/2') and by their bending or torsion participation.
"""
from dataclasses import dataclass, field

import numpy as np

from .aero.resonance import resonance_crossings
from .aero.tables import SWEEP_DISC, RotorAero, prefetch
from .identify import label_modes, match_modes
from .stability import k_method, k_sweep, participation

WORKERS = 2
DK_ROOTS = 0.05
EDGE_XTOL = 1e-4
MERGE_GAP = 2e-3     # stable gaps narrower than this (a resonance cusp dipping below 0) merged


@dataclass(frozen=True)
class ModeRoots:
    """One mode at one k_ref: d and nu = omega / omega_0 by each method."""

    label: str
    damping_k_method: float
    frequency_k_method: float
    damping_pk: float
    frequency_pk: float
    damping_exact: float
    frequency_exact: float
    exact_converged: bool
    exact_estimate: float
    bending_share: float | None = None      # bending-torsion rotors: kinetic energy in bending

    def as_json(self) -> dict:
        return {k: v for k, v in self.__dict__.items()
                if not (k == "bending_share" and v is None)}


@dataclass(frozen=True)
class PointStability:
    """Every mode at one k_ref, least stable first; the verdict from the exact root (the
    p-k root where the continuation did not converge)."""

    k_ref: float
    modes: tuple

    @property
    def least_stable(self) -> ModeRoots:
        return self.modes[0]

    @property
    def damping(self) -> float:
        m = self.least_stable
        return m.damping_exact if m.exact_converged else m.damping_pk

    @property
    def stable(self) -> bool:
        return self.damping < 0

    def as_json(self) -> dict:
        return {"k_ref": self.k_ref, "stable": self.stable, "least_stable": self.modes[0].label,
                "damping": self.damping, "modes": [m.as_json() for m in self.modes]}


@dataclass(frozen=True)
class RangeStability:
    """Least-stable d of each method over a k range and the flutter intervals."""

    k: np.ndarray                       # the k-method's sweep grid (k of the motion)
    damping_k_method: np.ndarray
    k_ref: np.ndarray                   # the roots' grid
    damping_pk: np.ndarray
    damping_exact: np.ndarray
    exact_converged: np.ndarray
    intervals_k_method: list            # [[k_lo, k_hi]] in the k-method's k
    intervals_k_method_k_ref: list      # the same edges as k_ref = k / nu
    intervals_pk: list                  # [[k_ref_lo, k_ref_hi]]
    intervals_exact: list
    points: tuple = field(repr=False)   # PointStability on the roots' grid

    @property
    def stable(self) -> bool:
        return not self.intervals_pk

    def as_json(self) -> dict:
        return {"k": self.k.tolist(), "damping_k_method": self.damping_k_method.tolist(),
                "k_ref": self.k_ref.tolist(), "damping_pk": self.damping_pk.tolist(),
                "damping_exact": self.damping_exact.tolist(),
                "exact_converged": self.exact_converged.tolist(),
                "unstable_k_method_k": self.intervals_k_method,
                "unstable_k_method_k_ref": self.intervals_k_method_k_ref,
                "unstable_pk_k_ref": self.intervals_pk, "unstable_exact_k_ref": self.intervals_exact,
                "stable": self.stable}


@dataclass(frozen=True)
class StabilityReport:
    """stability()'s answer: the rotor, the point(s) and, for a range, the sweep."""

    rotor: object
    points: tuple
    sweep: RangeStability | None = None

    @property
    def stable(self) -> bool:
        return self.sweep.stable if self.sweep is not None else self.points[0].stable

    def verdict_line(self) -> str:
        if self.sweep is None:
            p = self.points[0]
            m = p.least_stable
            return (f"{'STABLE' if p.stable else 'UNSTABLE'} at k = {p.k_ref:g}: least-stable "
                    f"mode {m.label}, d = {p.damping:+.3e} (exact root; p-k {m.damping_pk:+.3e}, "
                    f"k-method {m.damping_k_method:+.3e})")
        s = self.sweep
        span = f"k = {s.k_ref[0]:g}..{s.k_ref[-1]:g}"
        if s.stable:
            worst = int(np.argmax(s.damping_pk))
            return (f"STABLE over {span} (p-k; least stable d = {s.damping_pk[worst]:+.3e} at "
                    f"k = {s.k_ref[worst]:g})")
        ranges = ", ".join(f"{a:.4g}..{b:.4g}" for a, b in s.intervals_pk)
        return f"UNSTABLE over {span}: flutter for k in {ranges} (p-k; exact roots agree at d = 0)"

    def as_json(self) -> dict:
        r = self.rotor
        return {"rotor": r.as_dict(), "stable": self.stable, "verdict": self.verdict_line(),
                "points": [p.as_json() for p in self.points],
                "sweep": None if self.sweep is None else self.sweep.as_json()}


def stability(rotor, k=None, *, dk_roots: float = DK_ROOTS, disc=SWEEP_DISC, cache="default",
              workers: int = WORKERS, progress=None, tables: RotorAero | None = None
              ) -> StabilityReport:
    """The stability of `rotor` at k (a number: one k_ref; (k_min, k_max, dk): a range; None:
    the rotor's operating k).  progress(done, total) per point of the roots' grid."""
    aero = tables or RotorAero(rotor.cascade, rotor.n_blades, disc, cache_dir=cache,
                               dofs=rotor.structure.dofs)
    if k is None or np.ndim(k) == 0:
        k_ref = rotor.k_operating if k is None else float(k)
        return StabilityReport(rotor, (point_stability(rotor, aero, k_ref, workers),))
    k_min, k_max, dk = (float(x) for x in k)
    grid = sweep_grid(rotor.cascade, rotor.n_blades, (k_min, k_max), dk)
    prefetch(aero, grid, workers)
    sweep = k_sweep(rotor.structure, aero, grid)
    d_k = np.asarray(sweep.least_stable_damping)
    iv_k = k_method_intervals(rotor.structure, aero, grid, d_k)
    # an edge that is a crossing maps to k_ref = k / nu; the range's own ends stay where they are
    nu_edge = {e: 1.0 if e in (grid[0], grid[-1]) else
               k_method(rotor.structure, aero, e).least_stable().frequency
               for iv in iv_k for e in iv}
    roots_k = np.round(np.arange(k_min, k_max + 0.5 * dk_roots, dk_roots), 10)
    roots_k = roots_k[roots_k <= k_max + 1e-12]
    points = []
    for i, kr in enumerate(roots_k):
        points.append(point_stability(rotor, aero, float(kr), workers))
        if progress:
            progress(i + 1, roots_k.size)
    d_pk = np.array([max(m.damping_pk for m in p.modes) for p in points])
    d_ex = np.array([max(m.damping_exact for m in p.modes) for p in points])
    conv = np.array([all(m.exact_converged for m in p.modes) for p in points])
    rs = RangeStability(grid, d_k, roots_k, d_pk, d_ex, conv, iv_k,
                        [[a / nu_edge[a], b / nu_edge[b]] for a, b in iv_k],
                        interpolated_intervals(roots_k, d_pk),
                        interpolated_intervals(roots_k, d_ex), tuple(points))
    return StabilityReport(rotor, tuple(points), rs)


def point_stability(rotor, aero, k_ref: float, workers: int = WORKERS) -> PointStability:
    """Every mode at k_ref by the three methods, matched by shape and frequency."""
    from .continuation import continued_roots
    structure = rotor.structure
    km = k_method(structure, aero, k_ref)
    exact = continued_roots(structure, aero, k_ref, branch_points=resonance_crossings(
        rotor.cascade, rotor.n_blades, 0.5 * k_ref, 1.6 * k_ref),
        aero_many=lambda ks: aero.many(ks, workers))
    period = exact.period if exact.period in (1, 2) else 1
    labels, _ = label_modes(exact.shapes, exact.frequency, period, structure.dofs)
    jk = match_modes(exact.p, exact.shapes, km.p, km.shapes)
    shares = exact.bending_share
    shares = [None] * exact.n_modes if shares is None else [float(b) for b in shares]
    labels = [lab if b is None else f"{lab} ({participation(b)})" for lab, b in zip(labels, shares)]
    modes = [ModeRoots(lab, float(km.p[j].real), float(km.p[j].imag), float(pk.real),
                       float(pk.imag), float(p.real), float(p.imag), bool(c), float(e), b)
             for lab, j, pk, p, c, e, b in zip(labels, jk, exact.p_pk, exact.p, exact.converged,
                                               exact.estimate, shares)]
    modes.sort(key=lambda m: -(m.damping_exact if m.exact_converged else m.damping_pk))
    return PointStability(float(k_ref), tuple(modes))


def sweep_grid(cascade, n_blades, k_range, dk, k_scale: float = 1.0) -> np.ndarray:
    """Uniform grid of step dk on k_range plus every k where an allowed phase of the rotor sits
    on an acoustic resonance (the damping has a narrow cusp there that a uniform grid would
    step over).  k_scale: the grid is in k / k_scale (the calibration's reading of the paper's
    k; 1 everywhere else)."""
    k_min, k_max = k_range
    if not (np.isfinite([k_min, k_max, dk]).all() and 0 < k_min < k_max and dk > 0):
        raise ValueError(f"k range must be k_min:k_max:dk with 0 < k_min < k_max and dk > 0, "
                         f"got {k_min}:{k_max}:{dk}")
    base = np.arange(k_min, k_max + 0.5 * dk, dk)
    cross = [kc / k_scale for kc, _, _ in resonance_crossings(cascade, n_blades, k_scale * k_min,
                                                               k_scale * k_max)]
    return np.unique(np.round(np.concatenate([base, cross]), 10))


def _merge(intervals):
    out = []
    for a, b in intervals:
        if out and a - out[-1][1] < MERGE_GAP:
            out[-1][1] = b
        else:
            out.append([a, b])
    return out


def k_method_intervals(structure, aero, grid, d, k_scale: float = 1.0) -> list:
    """[[k_lo, k_hi]] (in grid units, k / k_scale) where the k-method's least-stable d > 0 on
    the grid (d: its values there), edges by brentq to EDGE_XTOL."""
    from scipy.optimize import brentq

    def least(k):
        return float(k_method(structure, aero, k_scale * k).damping.max())

    edges = [brentq(least, grid[i], grid[i + 1], xtol=EDGE_XTOL)
             for i in range(grid.size - 1) if np.sign(d[i]) != np.sign(d[i + 1])]
    pts = [float(grid[0])] + edges + [float(grid[-1])]

    def sign_in(a, b):               # between consecutive edges the sign is constant
        inside = np.flatnonzero((grid >= a) & (grid <= b))
        return d[inside[len(inside) // 2]]
    return _merge([[a, b] for a, b in zip(pts[:-1], pts[1:]) if sign_in(a, b) > 0])


def interpolated_intervals(k, d) -> list:
    """[[lo, hi]] where d > 0, edges linearly interpolated between grid points."""
    out, lo = [], (float(k[0]) if d[0] > 0 else None)
    for i in range(k.size - 1):
        if (d[i] > 0) != (d[i + 1] > 0):
            edge = float(k[i] + (k[i + 1] - k[i]) * d[i] / (d[i] - d[i + 1]))
            if d[i + 1] > 0:
                lo = edge
            else:
                out.append([lo, edge])
                lo = None
    if lo is not None:
        out.append([lo, float(k[-1])])
    return out
