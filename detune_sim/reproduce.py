"""The paper's five cases: sweeps, design points, unstable intervals and the comparison.

k in this module is the paper's k; the aerodynamics and eq. (7) use k_full = k_scale * k
(ModelParameters.k_scale = 1: the paper's k is on the full chord, its stated definition).
Damping is the paper's d (eq. 8, d > 0 unstable) of the least-stable mode.  ``min_damping`` is the
least damping reached over the k range, i.e. the largest least-stable d (the worst case), on the
sweep grid (step dk plus every resonance crossing).
"""
from dataclasses import dataclass, field, replace
import os

import numpy as np

from . import analyses
from .aero.cascade import CascadeSolver
from .aero.tables import SWEEP_DISC, RotorAero
from .cases import CASES, DESIGN_K, N_BLADES, ModelParameters, build
from .conventions import wave_direction
from .stability import k_method, k_sweep, root_locus

K_RANGE = (0.5, 1.6)
WORKERS = min(2, os.cpu_count() or 1)   # processes for the sweep grid's aerodynamic solves

PAPER = {
    1: {"unstable_k": [[1.0, 1.3]], "design_ibpa_deg": 60.0, "design": "neutral"},
    2: {"unstable_k": [[1.06, 1.18]]},
    3: {"unstable_k": [[1.02, 1.25]]},
    4: {"unstable_k": [[1.0, 1.2]], "design_ibpa_deg": 142.0, "design": "neutral"},
    5: {"unstable_k": [], "design_ibpa_deg": -38.0, "design": "stable"},
}
EDGE_TOL = 0.03       # |k| agreement of an interval edge with the paper's two-digit values
NEUTRAL_TOL = 2e-4    # |d| below which a design point counts as neutral (~10 % of |d| scale)


@dataclass
class DesignPoint:
    damping: float
    frequency: float
    ibpa_deg: float          # dominant travelling-wave harmonic of the mode
    adjacent_phase_deg: float  # arg(alpha_1 / alpha_0): phase of blade 1 relative to blade 0
    pair_phase_deg: float
    wave: str
    shape: np.ndarray = field(repr=False)


@dataclass
class CaseResult:
    case: int
    title: str
    k: np.ndarray                 # paper's k grid
    damping: np.ndarray           # least-stable d on the grid
    ibpa_deg: np.ndarray          # its dominant IBPA
    unstable_k: list
    design: DesignPoint
    min_damping: float
    min_damping_k: float
    locus: object                 # stability.RootLocus at the design point

    def as_json(self):
        d = self.design
        return {"case": self.case, "title": self.title,
                "unstable_k": [[round(a, 4), round(b, 4)] for a, b in self.unstable_k],
                "design_point": {"k": DESIGN_K, "damping": d.damping, "frequency": d.frequency,
                                 "ibpa_deg": d.ibpa_deg, "adjacent_phase_deg": d.adjacent_phase_deg,
                                 "pair_phase_deg": d.pair_phase_deg, "wave": d.wave},
                "min_damping": self.min_damping, "min_damping_k": self.min_damping_k}


def _design(structure, aero, k_full) -> DesignPoint:
    mode = k_method(structure, aero, k_full).least_stable()
    shape = np.asarray(mode.shape)
    adj = float(np.degrees(np.angle(shape[1] / shape[0]))) if abs(shape[0]) > 1e-12 else float("nan")
    pair = float(mode.pair_phase_deg) if mode.pair_phase_deg is not None else float("nan")
    return DesignPoint(float(mode.damping), float(mode.frequency), float(mode.ibpa_deg), adj, pair,
                       wave_direction(np.radians(mode.ibpa_deg)), shape)


def sweep_grid(cascade, k_range, dk, k_scale, n_blades=N_BLADES):
    """The paper's k grid: analyses.sweep_grid (dk plus every resonance crossing)."""
    return analyses.sweep_grid(cascade, n_blades, k_range, dk, k_scale)


def analyse_case(number, structure, aero, k_grid, k_scale) -> CaseResult:
    """Sweep, design point, interval edges (brentq) and worst damping for one case."""
    sweep = k_sweep(structure, aero, k_scale * k_grid)
    d = np.asarray(sweep.least_stable_damping)
    ibpa = np.array([m.ibpa_deg for m in sweep.least_stable_modes])
    unstable = analyses.k_method_intervals(structure, aero, k_grid, d, k_scale)
    i = int(np.argmax(d))          # on the grid: it holds every resonance crossing, whose cusps
    worst, worst_k = d[i], k_grid[i]   # a local interpolant would overshoot
    return CaseResult(number, CASES[number].title, k_grid, d, ibpa, unstable,
                      _design(structure, aero, k_scale * DESIGN_K), float(worst), float(worst_k),
                      root_locus(structure, aero, k_scale * DESIGN_K))


@dataclass
class Reproduction:
    params: ModelParameters
    cases: list
    comparison: list

    def as_json(self):
        return {"parameters": self.params.as_dict(), "cases": [c.as_json() for c in self.cases],
                "comparison": self.comparison}


def reproduce(params: ModelParameters, k_range=K_RANGE, dk=0.01, n_blades=N_BLADES,
              disc=SWEEP_DISC, progress=None, tables=None, workers=WORKERS) -> Reproduction:
    """All five cases; cases sharing a geometry share one cached aerodynamic table (``tables``,
    keyed by the Cascade without its elastic axis, may be passed in to share it between parameter
    sets: register their x0 first with ``prepare_tables``)."""
    if not dk > 0:
        raise ValueError(f"dk must be > 0, got {dk}")
    if not k_range[0] < k_range[1] or k_range[0] <= 0:
        raise ValueError(f"k range must satisfy 0 < k_min < k_max, got {k_range}")
    tables = {} if tables is None else tables
    out = []
    x0_free = lambda c: replace(c, x0=0.0)
    for j, number in enumerate(sorted(CASES)):
        cascade, structure = build(number, params, n_blades)
        base = tables.setdefault(x0_free(cascade), RotorAero(cascade, n_blades, disc))
        aero = base.for_x0(cascade.x0)
        k_grid = sweep_grid(cascade, k_range, dk, params.k_scale, n_blades)
        base.prefetch(params.k_scale * k_grid, workers)
        out.append(analyse_case(number, structure, aero, k_grid, params.k_scale))
        if progress:
            progress(j + 1, len(CASES))
    return Reproduction(params, out, compare(out))


def prepare_tables(param_sets, n_blades=N_BLADES, disc=SWEEP_DISC) -> dict:
    """Shared aerodynamic tables for several parameter sets: one solver per geometry and k,
    every set's elastic axis computed from it."""
    tables = {}
    for p in param_sets:
        for number in CASES:
            cascade, _ = build(number, p, n_blades)
            key = replace(cascade, x0=0.0)
            if key in tables:
                tables[key].for_x0(cascade.x0)
            else:
                tables[key] = RotorAero(cascade, n_blades, disc)
    return tables


def _interval_verdict(model, paper):
    if not paper:
        return ("agrees" if not model else "differs",
                "stable over the range" if not model else f"unstable on {_fmt(model)}")
    if len(model) != len(paper):
        return "differs", f"{len(model)} unstable interval(s) {_fmt(model)} vs {_fmt(paper)}"
    dev = max(max(abs(a - c), abs(b - e)) for (a, b), (c, e) in zip(model, paper))
    return ("agrees" if dev <= EDGE_TOL else "differs"), f"edges differ by up to {dev:.3f} in k"


def _fmt(iv):
    return ", ".join(f"({a:.3f}, {b:.3f})" for a, b in iv) if iv else "none"


def _length(iv):
    return sum(b - a for a, b in iv)


def compare(cases) -> list:
    """Each of the paper's statements with the model's value and a verdict."""
    by = {c.case: c for c in cases}
    rows = []
    for n, ref in PAPER.items():
        c = by[n]
        verdict, how = _interval_verdict(c.unstable_k, ref["unstable_k"])
        rows.append({"claim": f"case {n}: unstable k range", "paper": _fmt(ref["unstable_k"]),
                     "model": _fmt(c.unstable_k), "verdict": verdict, "detail": how})
        if "design_ibpa_deg" in ref:
            got = c.design.adjacent_phase_deg if CASES[n].spacing or CASES[n].frequency else c.design.ibpa_deg
            dev = abs((got - ref["design_ibpa_deg"] + 180) % 360 - 180)
            rows.append({"claim": f"case {n}: least-stable mode at k = 1 (phase, deg)",
                         "paper": f"{ref['design_ibpa_deg']:+.0f}", "model": f"{got:+.1f} ({c.design.wave})",
                         "verdict": "agrees" if dev <= 15 else "differs", "detail": f"{dev:.1f} deg apart"})
        if ref.get("design") == "neutral":
            ok = abs(c.design.damping) <= NEUTRAL_TOL
            rows.append({"claim": f"case {n}: neutrally stable at k = 1", "paper": "d = 0",
                         "model": f"d = {c.design.damping:+.2e}", "verdict": "agrees" if ok else "differs",
                         "detail": f"|d| {'<=' if ok else '>'} {NEUTRAL_TOL:g}"})
    l1 = _length(by[1].unstable_k)
    each = all(_length(by[n].unstable_k) < l1 or (not by[n].unstable_k and l1 > 0) for n in (2, 3)) and \
        all(by[n].min_damping < by[1].min_damping for n in (2, 3))
    rows.append({"claim": "each detuning alone improves stability (cases 2, 3 vs 1)",
                 "paper": "yes", "model": f"unstable length {l1:.3f} -> {_length(by[2].unstable_k):.3f}, "
                 f"{_length(by[3].unstable_k):.3f}; worst d {by[1].min_damping:+.2e} -> "
                 f"{by[2].min_damping:+.2e}, {by[3].min_damping:+.2e}",
                 "verdict": "agrees" if each else "differs", "detail": ""})
    neither = bool(by[2].unstable_k) and bool(by[3].unstable_k)
    rows.append({"claim": "neither detuning alone stabilises the whole range", "paper": "yes",
                 "model": "yes" if neither else "no", "verdict": "agrees" if neither else "differs", "detail": ""})
    only5 = not by[5].unstable_k and all(by[n].unstable_k for n in (1, 2, 3, 4))
    stable = [n for n in by if not by[n].unstable_k]
    rows.append({"claim": "only case 5 is stable over the whole range", "paper": "yes",
                 "model": f"stable cases: {stable or 'none'}", "verdict": "agrees" if only5 else "differs",
                 "detail": ""})
    placement = (not by[5].unstable_k) != (not by[4].unstable_k) or \
        abs(by[4].min_damping - by[5].min_damping) > 0.2 * abs(by[1].min_damping)
    rows.append({"claim": "placement of the high-frequency blades matters (case 4 vs 5)", "paper": "yes",
                 "model": f"worst d {by[4].min_damping:+.2e} vs {by[5].min_damping:+.2e}",
                 "verdict": "agrees" if placement else "differs", "detail": ""})
    return rows


def design_pressures(result: CaseResult, params: ModelParameters, disc=SWEEP_DISC):
    """[odd, even] SurfacePressure of the design-point least-stable mode, per radian of the larger
    of the two reference blades' amplitudes (blade 1 = R_o, blade 0 = R_e, pair 0)."""
    cascade, _ = build(result.case, params)
    shape = result.design.shape
    amp = np.array([shape[1], shape[0]]) / max(abs(shape[0]), abs(shape[1]))
    solver = CascadeSolver(cascade, params.k_scale * DESIGN_K, disc, period=2)
    return solver.surface_pressure(np.radians(result.design.pair_phase_deg), moving=amp)
