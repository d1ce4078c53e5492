"""Monte-Carlo random blade-frequency mistuning of a rotor (``study mistuning``): a paper case or
``--rotor FILE``.

Sample j of sigma index i: blade frequencies f = f_case + sigma z, z ~ N(0, 1) per blade (additive,
on top of the case's own detuning; for the tuned case this is rotor.random_mistuning(12, sigma,
seed)), z drawn from numpy's default_rng(seed_ij) with seed_ij from
SeedSequence(seed, spawn_key=(i, j)): a sample's draws depend on the seed and its (sigma, sample)
indices only -- never on the block, the worker or the order of completion -- so an interrupted
and resumed study equals an uninterrupted one bit for bit.  seed_ij is the ``seed`` column.

Per sample: the least damping over the k range (kernel.py, k-method eq. 8 on the sweep grid with
the resonance crossings), where it occurs and the dominant IBPA of that mode.  The case's table is
computed once (tasks, on-disk cache) and broadcast to the workers once; a task evaluates a block
of samples with one stacked eigen-solve.

Bending-torsion rotors (``--perturb``, default ``both``): the torsion frequencies are drawn as
above, f_alpha = f_alpha,case + sigma z, and each blade's bending frequency moves by the same
factor, f_h = f_h,case f_alpha / f_alpha,case (a blade that is stiffer is stiffer in both: its
omega_h/omega_alpha stays the file's; the relative scatter is sigma z / f_alpha,case, = sigma z
for a tuned blade).  ``--perturb torsion``: the bending frequencies stay the file's.  The same
seeds and draws as a torsion rotor; x_alpha, the masses and g as the file.  The Parquet table
then also holds bending_freq_NN, least_bending_share (the critical mode's kinetic-energy fraction
in bending) and the flags torsion_perturbed / bending_perturbed; summary.json says ``perturbed``.
The tuned reference keeps the file's x_alpha and g_h, torsion frequencies 1 and every bending
frequency at the file's mean one.
"""
from dataclasses import dataclass, field
from pathlib import Path
import sys

import numpy as np

from ..aero.tables import SWEEP_DISC
from dataclasses import replace

from ..cases import CALIBRATED
from ..rotor import BendingTorsionStructure, RotorStructure
from .cluster import start_study, task_id
from ..errors import ClusterLost, IOFault
from .common import DEFAULT_OUT, check_float, check_int, k_grid, k_values, stopped, \
    study_rotor
from .kernel import kernel_terms, least_damping
from .store import BlockStore, io_fault, write_text
from .tables import Tables

SIGMA_MAX = 0.3
PERTURB = {"both": "torsion and bending frequencies, by the same factor per blade "
                   "(f_h = f_h,case f_alpha / f_alpha,case)",
           "torsion": "torsion frequencies only (bending frequencies as the rotor file)"}
PERCENTILES = (5.0, 50.0, 95.0)
SAMPLE_COST_S = 7.5e-5       # seconds per sample and k point (stacked 12 x 12 eig; measured 5e-5 in bench)
TARGET_TASK_S = 0.3          # -> ~0.2 s tasks (bench: 87 samples at 46 k); 2-5 ms per-task overhead


@dataclass(frozen=True)
class Quantile:
    q: float
    value: float
    ci: tuple              # distribution-free 95 % interval (binomial order statistics)


@dataclass(frozen=True)
class SigmaSummary:
    sigma: float
    n: int
    p_flutter: float       # fraction of samples with least damping d > 0
    p_flutter_ci: tuple    # Wilson 95 % interval
    mean: float
    mean_se: float
    quantiles: tuple       # Quantile at PERCENTILES

    def as_json(self):
        return {"sigma": self.sigma, "n": self.n, "p_flutter": self.p_flutter,
                "p_flutter_ci95": list(self.p_flutter_ci), "mean": self.mean, "mean_se": self.mean_se,
                "percentiles": {f"{q.q:g}": {"value": q.value, "ci95": list(q.ci)}
                                for q in self.quantiles}}


@dataclass
class MistuningResult:
    case: int | None                # the paper case, None for a rotor file
    sigma: tuple
    samples: object                 # pandas DataFrame, one row per sample
    summary: list                   # SigmaSummary per sigma
    case_damping: float             # the case's own least damping (sigma = 0)
    case_k: float
    tuned_damping: float            # the tuned rotor (case 1) on the same k grid
    k: np.ndarray                   # paper's k grid (with resonance crossings)
    out: Path | None
    files: list = field(default_factory=list)
    blocks_computed: int = 0
    blocks_reused: int = 0
    cluster: str = ""
    k_solves: int = 0               # aerodynamic k solves computed (not found in the disk cache)
    rotor: str = ""                 # the base rotor's name
    perturb: str | None = None      # bending-torsion: 'both' or 'torsion' (PERTURB); None: torsion
    case_mode: str = ""             # the rotor's critical mode (kernel.LeastDamping.label)

    @property
    def label(self) -> str:
        return f"case {self.case}" if self.case is not None else self.rotor

    def as_json(self):
        extra = {} if self.perturb is None else {
            "model": "bending-torsion", "perturb": self.perturb, "perturbed": PERTURB[self.perturb],
            "case_least_mode": self.case_mode}
        return {"study": "mistuning", "case": self.case, "rotor": self.rotor, **extra,
                "sigma": list(self.sigma),
                "samples_per_sigma": int(self.summary[0].n) if self.summary else 0,
                "case_least_damping": self.case_damping, "case_least_k": self.case_k,
                "tuned_least_damping": self.tuned_damping,
                "k_range": [float(self.k[0]), float(self.k[-1])], "k_points": int(self.k.size),
                "summary": [s.as_json() for s in self.summary],
                "blocks_computed": self.blocks_computed, "blocks_reused": self.blocks_reused,
                "k_solves": self.k_solves, "cluster": self.cluster, "files": [str(p) for p in self.files],
                "convention": "d > 0 unstable; least damping = largest least-stable d over k"}


def sample_seeds(seed, i_sigma, samples) -> np.ndarray:
    """seed_ij of each sample j (int64): SeedSequence(seed, spawn_key=(i_sigma, j))."""
    return np.array([np.random.SeedSequence(seed, spawn_key=(i_sigma, int(j)))
                     .generate_state(1, np.uint64)[0] >> np.uint64(1) for j in samples], dtype=np.int64)


def sample_frequencies(base, sigma, seeds) -> np.ndarray:
    """(S, N) frequency ratios f_case + sigma z, z from default_rng(seed_ij)."""
    base = np.asarray(base, dtype=float)
    z = np.array([np.random.default_rng(int(s)).standard_normal(base.size) for s in seeds])
    return base + sigma * z.reshape(len(seeds), base.size)


def bending_frequencies(bending, base, freq, perturb="both") -> np.ndarray:
    """(S, N) bending frequency ratios of samples whose torsion frequencies are freq (S, N):
    the rotor's bending (N,) scaled by freq / base per blade ('both'), or as they are
    ('torsion')."""
    bending = np.asarray(bending, dtype=float)
    if perturb == "torsion":
        return np.broadcast_to(bending, np.shape(freq)).copy()
    return bending * (freq / np.asarray(base, dtype=float))


def evaluate_block(table, inertia, g, base, sigma, i_sigma, seed, start, stop, bending=None,
                   perturb="both") -> dict:
    """Task: samples start..stop-1 of one sigma, one stacked eigen-solve.  Bending-torsion:
    bending (N,) the rotor's omega_h/omega_0, inertia M_s and g (2N,) (kernel.kernel_terms)."""
    samples = np.arange(start, stop)
    seeds = sample_seeds(seed, i_sigma, samples)
    freq = sample_frequencies(base, sigma, seeds)
    if bending is None:
        r = least_damping(table, inertia, freq, g)
        return {"sample": samples, "seed": seeds, "freq": freq, "least_damping": r.damping,
                "least_k": r.k, "least_mode": r.mode_ibpa_deg}
    f_h = bending_frequencies(bending, base, freq, perturb)
    r = least_damping(table, inertia, np.concatenate([f_h, freq], axis=1), g)
    return {"sample": samples, "seed": seeds, "freq": freq, "bending_freq": f_h,
            "least_damping": r.damping, "least_k": r.k, "least_mode": r.mode_ibpa_deg,
            "least_bending_share": r.bending_share, "perturb": perturb}


def block_frame(sigma, block: dict) -> dict:
    """The Parquet columns of one block, in the table's column order (bending-torsion: with
    bending_freq_NN, least_bending_share and the torsion_/bending_perturbed flags)."""
    cols = {"sigma": np.full(block["sample"].size, float(sigma)), "sample": block["sample"],
            "seed": block["seed"]}
    cols.update({f"freq_{j:02d}": block["freq"][:, j] for j in range(block["freq"].shape[1])})
    bending = "bending_freq" in block
    if bending:
        f_h = block["bending_freq"]
        cols.update({f"bending_freq_{j:02d}": f_h[:, j] for j in range(f_h.shape[1])})
    cols.update({k: block[k] for k in ("least_damping", "least_k", "least_mode")})
    if bending:
        size = block["sample"].size
        cols["least_bending_share"] = block["least_bending_share"]
        cols["torsion_perturbed"] = np.full(size, True)
        cols["bending_perturbed"] = np.full(size, block["perturb"] == "both")
    return cols


def auto_block(n_k) -> int:
    return int(np.clip(round(TARGET_TASK_S / (SAMPLE_COST_S * n_k)), 10, 5000))


def _check_sigma(sigma) -> tuple:
    if isinstance(sigma, str):
        from ..ranges import parse_values
        sigma = parse_values(sigma, "--sigma")
    s = tuple(float(x) for x in np.atleast_1d(np.asarray(sigma, dtype=float)))
    if not s or len(s) > 100:
        raise ValueError(f"--sigma needs 1 to 100 values, got {len(s)}")
    for x in s:
        check_float("--sigma", x, 0.0, SIGMA_MAX)
    if len(set(s)) != len(s):
        raise ValueError(f"--sigma values must be distinct, got {','.join(f'{x:g}' for x in s)}")
    return s


def _check_perturb(perturb, rotor):
    """'both' / 'torsion' for a bending-torsion rotor (None: 'both'); None for a torsion rotor."""
    if rotor.dofs == 1:
        if perturb not in (None, "torsion"):
            raise ValueError(f"--perturb {perturb} needs a bending-torsion rotor (model = "
                             f"\"bending-torsion\"); a torsion rotor takes only torsion")
        return None
    if perturb is None:
        return "both"
    if perturb not in PERTURB:
        raise ValueError(f"--perturb must be one of {', '.join(PERTURB)}, got {perturb!r}")
    return perturb


def tuned_structure(structure):
    """The reference: the same structure with torsion frequencies 1 (bending-torsion: every
    bending frequency at the mean of the structure's)."""
    n = structure.n_blades
    tuned = RotorStructure(structure.mass_ratio, structure.r_alpha, np.ones(n), structure.damping)
    if structure.dofs == 1:
        return tuned
    return BendingTorsionStructure.from_torsion(
        tuned, np.full(n, np.mean(structure.bending_freq_ratio)), structure.x_alpha,
        structure.bending_damping)


def study_mistuning(case=1, k="0.9:1.3:0.01", sigma=(0.005, 0.01, 0.02, 0.04), samples=2000, seed=1,
                    out=None, resume=False, scheduler=None, workers=None, block=None,
                    params=CALIBRATED, disc=SWEEP_DISC, plot=True, runner=None, on_block=None,
                    cache_dir="default", progress=None, rotor=None,
                    perturb=None) -> MistuningResult:
    """Monte-Carlo mistuning study of `rotor` (a Rotor; default paper case `case` with `params`;
    module docstring); results under `out` (default logs/studies/mistuning-<case<N> or the
    rotor file's name>), persisted block by block; `resume` continues an
    interrupted study.  runner: an existing cluster.Runner (else ``connect(scheduler, workers)``).
    on_block(done, total): called after each persisted block.  perturb: a bending-torsion
    rotor's 'both' (default) or 'torsion' (module docstring)."""
    rotor, tag, case = study_rotor(rotor, case, params)
    n = rotor.n_blades
    ks = k_values(k)
    sigmas = _check_sigma(sigma)
    samples = check_int("--samples", samples, 1, 10 ** 8)
    seed = check_int("--seed", seed, 0, 2 ** 63 - 1)
    perturb = _check_perturb(perturb, rotor)
    cascade, structure = rotor.cascade, rotor.structure
    # the reference: the same rotor tuned, uniformly spaced (paper cases: case 1)
    tuned_cascade = replace(cascade, spacing_detuning=0.0)
    tuned = tuned_structure(structure)
    grid = k_grid(cascade, ks, 1.0, n)
    block = auto_block(grid.size) if block is None else check_int("--block", block, 1, 10 ** 6)
    out = Path(out) if out is not None else DEFAULT_OUT / f"mistuning-{tag}"
    config = {"study": "mistuning", "rotor": rotor.as_dict(), "k": ks, "sigma": sigmas,
              "samples": samples, "seed": seed, "block": block, "disc": disc.__dict__}
    if perturb is not None:                 # (a torsion study's manifest is unchanged)
        config["perturb"] = perturb
    runner, own, out = start_study(out, config, resume, scheduler, workers, progress, runner)
    store = BlockStore(out / "samples")
    todo = [(i, b) for i in range(len(sigmas)) for b in range(-(-samples // block))]
    done = store.done()
    n_done = sum(t in done for t in todo)
    try:
        tables = Tables(runner, n, disc, lambda c: k_grid(c, ks, 1.0, n), 1.0, cache_dir,
                        rotor.dofs)
        table = tables.table(cascade)
        inertia, freq, g = kernel_terms(structure)
        base = least_damping(table, inertia, freq[None], g)
        t_table = tables.table(tuned_cascade)
        t_inertia, t_freq, t_g = kernel_terms(tuned)
        t_res = least_damping(t_table, t_inertia, t_freq[None], t_g)
        missing = [t for t in todo if t not in done]
        shared = runner.scatter(table) if missing else None
        bending = () if perturb is None else (structure.bending_freq_ratio, perturb)
        futures, which = [], {}
        for i, b in missing:
            start, stop = b * block, min(samples, (b + 1) * block)
            f = runner.submit(evaluate_block, shared, inertia, g,
                              structure.freq_ratio, sigmas[i], i, seed, start, stop, *bending,
                              name="mistuning-block")
            futures.append(f)
            which[task_id(f)] = (i, b)
        for f, res in runner.as_completed(futures):
            i, b = which[task_id(f)]
            store.write(i, b, block_frame(sigmas[i], res))
            n_done += 1
            if on_block:
                on_block(n_done, len(todo))
    except (ClusterLost, IOFault, KeyboardInterrupt) as exc:
        # what is on disk: a signal between a block's rename and its count left them apart
        kept = len(store.done() & set(todo))
        raise stopped(exc, kept, len(todo), "blocks", out) from None
    finally:
        if own:
            runner.close()
    frame = store.read()
    summary = summarise(frame, sigmas)
    result = MistuningResult(case, sigmas, frame, summary, float(base.damping[0]), float(base.k[0]),
                             float(t_res.damping[0]), grid, out, [out / "samples"],
                             len(missing), len(todo) - len(missing), runner.description, tables.computed,
                             rotor.name, perturb, base.label(0))
    result.files.append(_write_summary(result))
    if plot:
        from .plots import mistuning_figure
        with io_fault(f"writing {out / 'sensitivity.png'}"):
            result.files.append(mistuning_figure(result, out / "sensitivity.png"))
    return result


def summarise(frame, sigmas) -> list:
    from scipy.stats import binom, norm

    z = norm.ppf(0.975)
    out = []
    for s in sigmas:
        d = np.sort(frame.loc[frame["sigma"] == s, "least_damping"].to_numpy())
        n = d.size
        if n == 0:
            continue
        p = float(np.mean(d > 0))
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        qs = []
        for q in PERCENTILES:
            lo = int(binom.ppf(0.025, n, q / 100))             # ranks (1-based) of the interval
            hi = int(binom.ppf(0.975, n, q / 100)) + 1
            ci = (float(d[lo - 1]) if lo >= 1 else -np.inf, float(d[hi - 1]) if hi <= n else np.inf)
            qs.append(Quantile(q, float(np.percentile(d, q)), ci))
        wilson = (float(min(p, max(0.0, centre - half))), float(max(p, min(1.0, centre + half))))
        out.append(SigmaSummary(s, n, p, wilson,
                                float(d.mean()), float(d.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan,
                                tuple(qs)))
    return out


def _write_summary(result) -> Path:
    import json

    return write_text(result.out / "summary.json", json.dumps(result.as_json(), indent=1,
                                                              default=float))


def print_summary(result, file=sys.stdout):
    print(f"# {result.label}: least damping d (> 0 unstable) over k = {result.k[0]:g}..{result.k[-1]:g} "
          f"({result.k.size} points); the rotor {result.case_damping:+.3e} at k = {result.case_k:.3f}, "
          f"tuned {result.tuned_damping:+.3e}", file=file)
    if result.perturb is not None:
        print(f"# bending-torsion: critical mode {result.case_mode}; perturbed: "
              f"{PERTURB[result.perturb]}", file=file)
    print(f"{'sigma':>8} {'n':>7} {'P(flutter)':>11} {'95% CI':>17} {'p5':>11} {'median':>11} "
          f"{'p95':>11}", file=file)
    for s in result.summary:
        q = {x.q: x.value for x in s.quantiles}
        print(f"{s.sigma:8.4f} {s.n:7d} {s.p_flutter:11.4f} [{s.p_flutter_ci[0]:.4f}, {s.p_flutter_ci[1]:.4f}] "
              f"{q[5.0]:+11.3e} {q[50.0]:+11.3e} {q[95.0]:+11.3e}", file=file)
    print(f"# {result.blocks_computed} block(s) computed, {result.blocks_reused} reused; {result.cluster}",
          file=file)
    for p in result.files:
        print(f"written: {p}", file=file)
