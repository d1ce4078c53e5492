"""Which unknowns reproduce the paper's tuned result (case 1)?

The tuned rotor with g = 0 is unstable exactly where some allowed interblade phase angle
sigma_r = 2 pi r / N has Im C_M(sigma_r, k) > 0 (stability.py proves the sign rule), so case 1
depends on the aerodynamics and geometry alone.  The scan varies the elastic axis, gap and
stagger near the default, the chord basis of k (the paper's k read as full chord or semichord),
and the summation (infinite cascade, or the periodic sum truncated after a modest number of
blades below with no tail, as 'stacking until convergence' may have been done), and scores each
combination against the paper: unstable for 1.0 < k < 1.3, neutral at k = 1 with the least
stable mode a forward wave at 60 deg.
"""
from dataclasses import asdict, dataclass, field
import itertools

import numpy as np
from scipy.optimize import brentq

from .aero.cascade import CascadeSolver, Discretisation
from .aero.influence import rotor_phases
from .geometry import Cascade

PAPER_CASE1 = {"unstable_k": [1.0, 1.3], "design_k": 1.0, "design_ibpa_deg": 60.0}


@dataclass
class TunedBoundary:
    """Least-stable aerodynamic damping of the tuned rotor over a k grid (paper's k)."""

    params: dict
    k: np.ndarray
    max_im_cm: np.ndarray        # max over the rotor's sigma_r of Im C_M (> 0: unstable)
    ibpa_deg: np.ndarray         # the sigma_r attaining it
    unstable: list = field(default_factory=list)
    score: float = np.inf

    def summary(self) -> dict:
        d = asdict(self)
        for key in ("k", "max_im_cm", "ibpa_deg"):
            d[key] = np.round(d[key], 6).tolist()
        return d


def _wrap_deg(a):
    return float((np.degrees(a) + 180.0) % 360.0 - 180.0)


def least_stable_im(cascade, k, n_blades, disc, x0s):
    """(max Im C_M, its sigma) over the rotor's phases, for each elastic axis in x0s."""
    sigma = rotor_phases(n_blades, 1)
    s = CascadeSolver(cascade, k, disc)
    out = []
    for x0 in x0s:
        im = s.tuned(sigma, x0=x0).cm.imag
        i = int(np.argmax(im))
        out.append((float(im[i]), _wrap_deg(sigma[i])))
    return out


def _edges(k, f, evaluate):
    """Zero crossings of f on the grid, refined by brentq on evaluate."""
    out = []
    for i in range(k.size - 1):
        if np.sign(f[i]) != np.sign(f[i + 1]):
            out.append(brentq(evaluate, k[i], k[i + 1], xtol=1e-4))
    return out


def intervals_from_edges(k, f, edges):
    """Unstable intervals [lo, hi] from the sign of f and the refined edges."""
    pts = [k[0]] + list(edges) + [k[-1]]
    out = []
    for lo, hi in zip(pts[:-1], pts[1:]):
        mid = 0.5 * (lo + hi)
        if np.interp(mid, k, f) > 0:
            out.append([float(lo), float(hi)])
    return out


WINDOW_LO = 0.95   # the paper's statements concern k >= 1; instability below is reported, not scored


def score(unstable, design_ibpa, design_im, scale_im):
    """Distance to the paper's case 1 on k >= WINDOW_LO: interval edges, design-point neutrality
    and mode (intervals are clipped to the window; the low-k branch is listed in the summary)."""
    unstable = [[max(a, WINDOW_LO), b] for a, b in unstable if b > WINDOW_LO]
    if len(unstable) != 1:
        return 10.0 + len(unstable)
    lo, hi = unstable[0]
    pl, ph = PAPER_CASE1["unstable_k"]
    mode = 0.0 if abs(design_ibpa - PAPER_CASE1["design_ibpa_deg"]) < 1 else 0.5
    return abs(lo - pl) + abs(hi - ph) + abs(design_im) / scale_im + mode


def scan(gaps, staggers, x0s, k_scales, methods, k_paper, n_blades=12,
         disc=Discretisation(cells=30, periods=30), mach=1.15, progress=None):
    """All combinations; methods: 'infinite' or 'stack:N' (N periods below, no tail)."""
    results = []
    combos = list(itertools.product(gaps, staggers, k_scales, methods))
    for j, (gap, stagger, k_scale, method) in enumerate(combos):
        d = disc if method == "infinite" else Discretisation(
            cells=disc.cells, periods=int(method.split(":")[1]), tail=False)
        cascade = Cascade(mach=mach, stagger_deg=stagger, gap=gap)
        grid = np.array([least_stable_im(cascade, k_scale * kp, n_blades, d, x0s) for kp in k_paper])
        for ix, x0 in enumerate(x0s):
            f = grid[:, ix, 0]
            evaluate = lambda kp: least_stable_im(cascade, k_scale * kp, n_blades, d, [x0])[0][0]
            edges = _edges(k_paper, f, evaluate)
            unstable = intervals_from_edges(k_paper, f, edges)
            i1 = int(np.argmin(np.abs(k_paper - PAPER_CASE1["design_k"])))
            params = {"gap": float(gap), "stagger_deg": float(stagger), "x0": float(x0),
                      "k_scale": float(k_scale), "method": method}
            tb = TunedBoundary(params, k_paper.copy(), f.copy(), grid[:, ix, 1].copy(), unstable)
            tb.score = score(unstable, grid[i1, ix, 1], grid[i1, ix, 0], np.max(np.abs(f)))
            results.append(tb)
        if progress:
            progress(j + 1, len(combos))
    return sorted(results, key=lambda r: r.score)
