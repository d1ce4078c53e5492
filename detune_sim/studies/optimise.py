"""Intentional frequency detuning that stabilises a paper case best (``study optimise``).

Patterns (blade j = 0..11, bound: peak-to-peak spread max f - min f <= max_detuning):
* alternate: one parameter delta in [-max, max]; f_j = 1 + delta/2 (odd j), 1 - delta/2 (even j)
  (delta > 0: odd blades high, rotor.RotorStructure.alternate);
* abc: three levels x in [-max/2, max/2]^3 repeating A B C A B C ...; f_j = 1 + x_(j mod 3) - mean x;
* free: twelve levels x in [-max/2, max/2]^12; f_j = 1 + x_j - mean x.
Objective (minimised): the least damping d of kernel.py (largest least-stable d over the k range,
d > 0 unstable), i.e. the stability margin -d is maximised; with ``robust`` = sigma > 0, the 95 %
quantile of d over a fixed set of random mistunings f + sigma z (common random numbers, seeds as
in mistuning.py), i.e. the 5 % quantile of the margin.  ``spacing``: spacing detuning levels
tried (each its own table); the best over them is reported.

A bending-torsion rotor: the pattern is its torsion detuning; the bending frequencies (x_alpha,
g_h) stay the file's.  With ``robust``, each random mistuning moves a blade's bending frequency by
its torsion frequency's factor (mistuning.py's default ``perturb = both``).

Search: scipy.optimize.differential_evolution (vectorized: each generation's population is one
call, evaluated on the cluster in blocks of stacked eigen-solves, ``updating='deferred'``), then a
local polish by compass search (the 2n neighbours of the best point evaluated as one batch on the
cluster, step halved when none improves) -- the objective is a max of eigenvalues: not smooth.
"""
from dataclasses import dataclass, field
import json
from pathlib import Path
import sys

import numpy as np
from scipy.optimize import differential_evolution

from ..aero.tables import SWEEP_DISC
from ..cases import CALIBRATED, CASES, paper_rotor
from ..ranges import parse_values
from .cluster import check_workers, start_study
from ..errors import ClusterLost, IOFault
from .common import DEFAULT_OUT, check_float, check_int, k_grid, k_values, stopped, \
    study_rotor
from .kernel import kernel_terms, least_damping
from .mistuning import SAMPLE_COST_S, TARGET_TASK_S, bending_frequencies, sample_frequencies, \
    sample_seeds
from .store import io_fault, open_study, write_text
from .tables import Tables

PATTERNS = ("alternate", "abc", "free")
MAX_DETUNING = 0.5
ROBUST_QUANTILE = 95.0
POLISH_TOL = 1e-4           # final compass step, as a fraction of max_detuning


def n_parameters(pattern, n_blades=12):
    return {"alternate": 1, "abc": 3, "free": n_blades}[pattern]


def bounds(pattern, max_detuning, n_blades=12):
    m = max_detuning if pattern == "alternate" else max_detuning / 2
    return [(-m, m)] * n_parameters(pattern, n_blades)


def frequencies(pattern, x, n_blades=12) -> np.ndarray:
    """(C, N) blade frequency ratios of candidates x (C, n_parameters)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if pattern == "alternate":
        sign = np.where(np.arange(n_blades) % 2 == 1, 1.0, -1.0)
        return 1.0 + 0.5 * x[:, :1] * sign
    levels = x - x.mean(axis=1, keepdims=True)
    return 1.0 + (levels[:, np.arange(n_blades) % 3] if pattern == "abc" else levels)


def evaluate_candidates(table, inertia, g, freq, z, robust, bending=None) -> np.ndarray:
    """Task: objective of each candidate row of freq (C, N); z (R, N) or None.  Bending-torsion:
    bending (N,) the rotor's omega_h/omega_0, inertia M_s and g (2N,) (kernel.kernel_terms)."""
    if z is None or robust == 0.0:
        if bending is not None:
            freq = np.concatenate([np.broadcast_to(bending, freq.shape), freq], axis=1)
        return least_damping(table, inertia, freq, g).damping
    stacked = (freq[:, None, :] + robust * z[None]).reshape(-1, freq.shape[1])
    if bending is not None:
        nominal = np.repeat(freq, z.shape[0], axis=0)
        f_h = bending_frequencies(bending, 1.0, stacked / nominal)
        stacked = np.concatenate([f_h, stacked], axis=1)
    d = least_damping(table, inertia, stacked, g).damping.reshape(freq.shape[0], z.shape[0])
    return np.percentile(d, ROBUST_QUANTILE, axis=1)


@dataclass
class SpacingRun:
    spacing: float
    x: np.ndarray
    objective: float
    history: list
    evaluations: int


@dataclass
class OptimiseResult:
    case: int | None                # the paper case, None for a rotor file
    pattern: str
    max_detuning: float
    robust: float
    spacing: float                  # spacing detuning of the best pattern
    x: np.ndarray                   # best pattern's parameters
    freq: np.ndarray                # its blade frequency ratios
    objective: float                # least damping d (robust: its 95 % quantile)
    least_damping: float            # the best pattern's own least damping (no random part)
    k: np.ndarray
    curve: np.ndarray               # its least-stable d over k
    cases: dict                     # paper case (or "rotor") -> (least damping, curve)
    runs: list                      # SpacingRun per spacing level
    out: Path | None = None
    files: list = field(default_factory=list)
    cluster: str = ""
    rotor: str = ""                 # the base rotor's name
    bending: np.ndarray | None = None   # bending-torsion: the (file's) omega_h/omega_0 per blade

    @property
    def label(self) -> str:
        return f"case {self.case}" if self.case is not None else self.rotor

    def as_json(self):
        return {"study": "optimise", "case": self.case, "rotor": self.rotor,
                "pattern": self.pattern,
                "max_detuning": self.max_detuning, "robust": self.robust,
                "best": {"spacing_detuning": self.spacing, "parameters": self.x.tolist(),
                         "freq_ratio": self.freq.tolist(), "objective": self.objective,
                         "least_damping": self.least_damping,
                         "spread": float(self.freq.max() - self.freq.min())},
                "paper_cases": {str(n): v[0] for n, v in self.cases.items()},
                "runs": [{"spacing_detuning": r.spacing, "parameters": r.x.tolist(),
                          "objective": r.objective, "evaluations": r.evaluations} for r in self.runs],
                "cluster": self.cluster, "files": [str(p) for p in self.files],
                "convention": "objective minimised: least damping d (d > 0 unstable)"
                              + (f", 95 % quantile under mistuning std {self.robust}" if self.robust else ""),
                **({} if self.bending is None else {
                    "model": "bending-torsion", "bending_freq_ratio": self.bending.tolist(),
                    "detuned": "torsion frequencies (bending frequencies as the rotor file)"})}


class Objective:
    """Vectorized objective for differential_evolution: x (n, C) -> (C,), on the cluster."""

    def __init__(self, runner, table_future, structure, pattern, z, robust, n_k, history):
        self.runner, self.table, self.structure = runner, table_future, structure
        self.pattern, self.z, self.robust, self.history = pattern, z, robust, history
        per = SAMPLE_COST_S * n_k * (1 if z is None or robust == 0 else z.shape[0])
        self.block = int(np.clip(round(TARGET_TASK_S / per), 1, 5000))
        self.evaluations = 0

    def batch(self, candidates) -> np.ndarray:
        freq = frequencies(self.pattern, candidates, self.structure.n_blades)
        st = self.structure
        inertia, _, g = kernel_terms(st)
        bending = () if st.dofs == 1 else (st.bending_freq_ratio,)
        futures = [self.runner.submit(evaluate_candidates, self.table, inertia,
                                      g, freq[i:i + self.block], self.z, self.robust, *bending,
                                      name="optimise-candidates")
                   for i in range(0, freq.shape[0], self.block)]
        out = np.concatenate(self.runner.results(futures))
        self.evaluations += out.size
        return out

    def __call__(self, x):
        values = self.batch(np.asarray(x).T)
        best = min([h["best"] for h in self.history] + [float(values.min())])
        self.history.append({"generation": len(self.history), "evaluations": self.evaluations,
                             "population_best": float(values.min()),
                             "population_median": float(np.median(values)), "best": best})
        return values


def compass_polish(objective, x, fx, lo, hi, step, tol):
    """Compass search from x: all 2n neighbours x +- step e_i (clipped to the bounds) in one batch;
    move to the best if it improves, else halve the step; until step < tol."""
    x = np.array(x, dtype=float)
    n = x.size
    while step >= tol:
        trial = np.repeat(x[None], 2 * n, axis=0)
        trial[np.arange(n), np.arange(n)] += step
        trial[n + np.arange(n), np.arange(n)] -= step
        trial = np.clip(trial, lo, hi)
        values = objective.batch(trial)
        i = int(np.argmin(values))
        if values[i] < fx:
            x, fx = trial[i], float(values[i])
        else:
            step /= 2
    return x, fx


def _check_spacing(spacing, rotor) -> tuple:
    if spacing is None:
        return (abs(rotor.cascade.spacing_detuning),)
    vals = parse_values(spacing, "--spacing") if isinstance(spacing, str) else np.atleast_1d(spacing)
    if vals.size > 20:
        raise ValueError(f"--spacing takes at most 20 levels, got {vals.size}")
    for v in vals:
        check_float("--spacing", float(v), 0.0, 0.5)
    return tuple(float(v) for v in vals)


def study_optimise(case=1, pattern="alternate", max_detuning=0.1, robust=0.0, spacing=None,
                   k="0.9:1.3:0.01", seed=1, popsize=15, maxiter=60, robust_samples=100, out=None,
                   resume=False, scheduler=None, workers=None, params=CALIBRATED, disc=SWEEP_DISC,
                   plot=True, runner=None, cache_dir="default", progress=None,
                   rotor=None) -> OptimiseResult:
    """Detuning optimisation of `rotor` (default paper case `case` with `params`; module
    docstring); results under `out` (default logs/studies/optimise-<case<N> or the rotor file's
    name>-<pattern>).  The structure (mass ratio, r_alpha, g) and the geometry are the rotor's;
    its own frequencies are replaced by the pattern.  The best pattern is compared with the
    paper's five cases (a paper rotor) or with the rotor as it is (a rotor file)."""
    rotor, tag, case = study_rotor(rotor, case, params)
    n = rotor.n_blades
    if pattern == "alternate" and n % 2:
        raise ValueError(f"--pattern alternate needs an even blade count, the rotor has {n}")
    if pattern not in PATTERNS:
        raise ValueError(f"--pattern must be one of {', '.join(PATTERNS)}, got {pattern!r}")
    max_detuning = check_float("--max-detuning", max_detuning, 0.0, MAX_DETUNING, lo_open=True,
                               hi_open=False)
    robust = check_float("--robust", robust, 0.0, 0.3)
    spacings = _check_spacing(spacing, rotor)
    ks = k_values(k)
    seed = check_int("--seed", seed, 0, 2 ** 63 - 1)
    popsize = check_int("--popsize", popsize, 2, 1000)
    maxiter = check_int("--maxiter", maxiter, 1, 100000)
    robust_samples = check_int("--robust-samples", robust_samples, 2, 100000)
    out = Path(out) if out is not None else DEFAULT_OUT / f"optimise-{tag}-{pattern}"
    config = {"study": "optimise", "rotor": rotor.as_dict(), "pattern": pattern,
              "max_detuning": max_detuning, "robust": robust, "spacing": spacings, "k": ks,
              "seed": seed, "popsize": popsize, "maxiter": maxiter,
              "robust_samples": robust_samples, "disc": disc.__dict__}
    open_study(out, config, resume, create=False)          # before any expensive work
    check_workers(workers)
    base_cascade, structure = rotor.cascade, rotor.structure
    sign = -1.0 if base_cascade.spacing_detuning < 0 else 1.0
    cascades = [_with_spacing(base_cascade, sign * s) for s in spacings]
    z = None
    if robust > 0:
        z = sample_frequencies(np.zeros(n), 1.0, sample_seeds(seed, 0, range(robust_samples)))
    runner, own, out = start_study(out, config, resume, scheduler, workers, progress, runner)
    runs_path = out / "runs"
    try:
        with io_fault(f"making {runs_path}"):
            runs_path.mkdir(exist_ok=True)
        tables = Tables(runner, n, disc, lambda c: k_grid(c, ks, 1.0, n), 1.0, cache_dir,
                        rotor.dofs)
        # what the best pattern is compared with: the paper's cases, or the rotor as it is
        paper = ({c: (r.cascade, r.structure) for c in sorted(CASES)
                  for r in [paper_rotor(c, params)]} if case is not None else
                 {"rotor": (rotor.cascade, rotor.structure)})
        for c, _ in paper.values():
            tables.request(c)
        runs = []
        for i, (s, cascade) in enumerate(zip(spacings, cascades)):
            done = runs_path / f"spacing-{i:02d}.json"
            if resume and done.exists():            # a completed spacing level is not redone
                r = json.loads(done.read_text())
                runs.append(SpacingRun(s, np.array(r["x"]), r["objective"], r["history"], r["evaluations"]))
                continue
            table = tables.table(cascade)
            shared = runner.scatter(table)
            history = []
            obj = Objective(runner, shared, structure, pattern, z, robust, table.k.size, history)
            b = bounds(pattern, max_detuning, n)
            de = differential_evolution(obj, b, popsize=popsize, maxiter=maxiter, rng=seed,
                                        polish=False, vectorized=True, updating="deferred",
                                        init="latinhypercube")
            lo, hi = np.array(b).T
            x, fx = compass_polish(obj, de.x, float(de.fun), lo, hi, 0.05 * max_detuning,
                                   POLISH_TOL * max_detuning)
            history.append({"generation": "polish", "evaluations": obj.evaluations,
                            "best": fx, "de_best": float(de.fun), "de_message": str(de.message)})
            run = SpacingRun(s, x, fx, history, obj.evaluations)
            write_text(done, json.dumps({"x": x.tolist(), "objective": fx, "history": history,
                                         "evaluations": obj.evaluations}, default=float))
            runs.append(run)
        best = min(runs, key=lambda r: r.objective)
        table = tables.table(cascades[runs.index(best)])
        freq = frequencies(pattern, best.x, n)
        inertia, _, g = kernel_terms(structure)
        dof_freq = freq if structure.dofs == 1 else \
            np.concatenate([structure.bending_freq_ratio[None], freq], axis=1)
        own_d = least_damping(table, inertia, dof_freq, g)
        curves = {}
        for name, (c, st) in paper.items():
            t = tables.table(c)
            st_inertia, st_freq, st_g = kernel_terms(st)
            r = least_damping(t, st_inertia, st_freq[None], st_g)
            curves[name] = (float(r.damping[0]), t.k_paper, r.curve[0])
    except (ClusterLost, IOFault, KeyboardInterrupt) as exc:
        kept = sum((runs_path / f"spacing-{i:02d}.json").exists() for i in range(len(spacings)))
        raise stopped(exc, kept, len(spacings), "spacing levels", out) from None
    finally:
        if own:
            runner.close()
    result = OptimiseResult(case, pattern, max_detuning, robust, best.spacing, best.x, freq[0],
                            best.objective, float(own_d.damping[0]), table.k_paper, own_d.curve[0],
                            curves, runs, out, cluster=runner.description, rotor=rotor.name,
                            bending=None if structure.dofs == 1 else structure.bending_freq_ratio)
    hist = out / "convergence.json"
    write_text(hist, json.dumps([{"spacing_detuning": r.spacing, "history": r.history}
                                 for r in runs], indent=1, default=float))
    summary = out / "summary.json"
    result.files += [hist, summary]
    if plot:
        from .plots import optimise_figure
        with io_fault(f"writing {out / 'best.png'}"):
            result.files.append(optimise_figure(result, out / "best.png"))
    write_text(summary, json.dumps(result.as_json(), indent=1, default=float))
    return result


def _with_spacing(cascade, d):
    from dataclasses import replace
    return replace(cascade, spacing_detuning=d)


def print_summary(result, file=sys.stdout):
    print(f"# {result.label}, pattern {result.pattern}, spread <= {result.max_detuning:g}"
          + (f", robust to sigma = {result.robust:g}" if result.robust else ""), file=file)
    print(f"best: spacing detuning {result.spacing:g}, objective {result.objective:+.4e}, "
          f"least damping {result.least_damping:+.4e}", file=file)
    print("freq ratio: " + " ".join(f"{f:.4f}" for f in result.freq), file=file)
    print(("paper cases: " if result.case is not None else "compared with: ")
          + ", ".join(f"{n}: {v[0]:+.3e}" for n, v in result.cases.items()), file=file)
    print(f"# {sum(r.evaluations for r in result.runs)} evaluations; {result.cluster}", file=file)
    for p in result.files:
        print(f"written: {p}", file=file)
