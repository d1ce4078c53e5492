"""Planning the time-domain model of a rotor: sample its aerodynamic tables, resolve the
resonance crossings next to modes, fit (timedomain.rfa) and check the coupled model.

``fit_aero`` samples ``aero`` on the lattice covering the fit band, finds the acoustic-resonance
crossings of each group (aero.tables.group_crossings), decides for each whether a mode of the
group is near enough to resolve it with a cut and which way the cut leans (``cut_leans``), adds
the cluster samples about the resolved ones and fits.  A rational fit is constrained on its band
only; outside it, a lightly damped free pole with a large residue can couple with the blades into
an unstable eigenvalue that the aerodynamics do not have (measured: cases 4 and 5 at
k_ref = 1.05, +3.6e-3 at nu = 0.63).  So the coupled model is built (statespace) and each group
with an unstable non-structural eigenvalue is fitted again with another number of free poles,
up to MAX_REFITS times.

The planned fit is cached beside the tables it came from (``fit-<hash>.npz`` in the tables'
cache directory, when ``aero`` has one): the key hashes the lattice samples themselves, the
structure, k_ref, band, tolerance, the tables' file (geometry, flow, discretisation and solver),
the source of the modules the plan runs (FINGERPRINT_SOURCES) and their constants as they are at
the call, so a stored fit is only used for exactly the inputs, code and settings that made it.
A cached plan builds the model without fitting (measured: bench/bench_setup.py).

A bending-torsion structure (rotor.BendingTorsionStructure) is planned the same way on (2N, 2N)
load matrices (aero.tables.RotorAero(dofs=2)): 2P x 2P groups, fitted in the mass-normalised
scale (rfa ``weights``), on a band covering the uncoupled and the in-vacuo coupled frequencies.
"""
import hashlib
import json
from pathlib import Path
import sys

import numpy as np

from ..aero.tables import clear_cache, group_crossings, read_npz, save_npz, source_fingerprint, \
    warn_unreadable
from ..errors import BadNumbers
from .rfa import BRANCH_ANGLE, CLUSTER, RESOLVE_WITHIN, RotorFit, _same_phase, aero_period, \
    band_for, fit_rotor, sample_points
from .statespace import build_state_space, unstable_groups

MAX_REFITS = 4      # refits of the groups whose coupled model has an unstable aerodynamic pole
FIT_FORMAT = 1      # bump when a stored fit changes meaning
STORE_FITS = True   # the cache of planned fits (off where a test replaces the planner's functions)
FIT_FILES = "fit-*.npz"     # the stored fits in a cache directory
_HERE = Path(__file__).parent
FINGERPRINT_SOURCES = (*sorted(_HERE.glob("*.py")), _HERE.parent / "stability.py",
                       _HERE.parent / "rotor.py", _HERE.parent / "aero" / "resonance.py",
                       _HERE.parent / "aero" / "tables.py")
_FINGERPRINT = source_fingerprint(FINGERPRINT_SOURCES)


def fit_aero(aero, structure, k_ref: float, band=None, tol: float | None = None,
             workers: int = 1) -> RotorFit:
    """The RotorFit of plan_model."""
    return plan_model(aero, structure, k_ref, band, tol, workers)[0]


def plan_model(aero, structure, k_ref: float, band=None, tol: float | None = None,
               workers: int = 1) -> tuple:
    """(RotorFit, StateSpaceModel).  Sample ``aero`` (callable k -> (N, N), or aero.tables.RotorAero, whose many() computes in
    `workers` processes and whose cascade gives the resonance crossings) on the lattice covering
    `band` (default band_for the structure at k_ref), and rfa.CLUSTER about each resolved
    crossing, fit it, and refit the groups whose model with `structure` is unstable in an
    aerodynamic eigenvalue.  The group period is 2 if the aerodynamics or the structure
    alternate, else 1."""
    band = band_for(band_frequencies(structure), k_ref) if band is None else band
    k = sample_points(band)
    a = _sample(aero, k, workers, structure.n_dofs)
    path = _fit_path(aero, structure, k_ref, band, tol, k, a)
    fit = _load_fit(path, structure)
    if fit is not None:
        try:
            return fit, build_state_space(structure, fit, k_ref)
        except Exception as exc:       # noqa: BLE001 (a stored fit that does not build: replan)
            warn_unreadable(path, None, "time-domain fit cache file", exc)
    dofs = structure.dofs
    period = aero_period(a, dofs=dofs)
    if period == 1 and not structure.repeats(1) and structure.n_blades % 2 == 0 \
            and structure.repeats(2):
        period = 2
    crossings = (group_crossings(aero.cascade, structure.n_blades, period, k[0], k[-1])
                 if hasattr(aero, "cascade") else ())
    cluster = None
    if crossings:
        leans = cut_leans(structure, k, a, k_ref, period, crossings)
        crossings = [(kc, ph, lean) for (kc, ph), lean in zip(crossings, leans)]
        near = [kc + sign * CLUSTER for kc, _, lean in crossings if lean for sign in (-1, 1)]
        if near:
            near = np.concatenate(near)
            lattice = k
            k = np.unique(np.round(np.concatenate([k, near[(near > k[0]) & (near < k[-1])]]), 12))
            a = _sample(aero, k, workers, structure.n_dofs)
            cluster = ~np.isin(k, lattice)
    skip, fit, bad, memo = {}, None, None, {}
    for _ in range(MAX_REFITS + 1):         # a refit fits and solves again only the bad groups
        fit = fit_rotor(k, a, period, crossings, tol, cluster=cluster, skip=skip, dofs=dofs,
                        weights=fit_weights(structure, period), previous=fit, only=bad)
        model = build_state_space(structure, fit, k_ref, memo)
        bad = unstable_groups(model)
        if not bad:
            break
        for q in bad:
            skip.setdefault(q, set()).add(fit.groups[q].n_poles - fit.groups[q].n_branch)
    _store_fit(path, fit)
    return fit, model


def _fit_path(aero, structure, k_ref, band, tol, k, a) -> Path | None:
    """fit-<hash>.npz in the tables' cache directory (None without one)."""
    cache_dir, tables = getattr(aero, "cache_dir", None), getattr(aero, "path", None)
    if cache_dir is None or tables is None or not STORE_FITS:
        return None
    h = hashlib.sha256(json.dumps(
        {"format": FIT_FORMAT, "code": _FINGERPRINT, "settings": _settings(),
         "tables": tables.name,
         "k_ref": float(k_ref), "band": [float(b) for b in band],
         "tol": None if tol is None else float(tol),
         "structure": structure.as_dict()},
        sort_keys=True).encode())
    h.update(np.ascontiguousarray(k, dtype=float).tobytes())
    h.update(np.ascontiguousarray(a, dtype=complex).tobytes())
    return Path(cache_dir) / f"fit-{h.hexdigest()[:20]}.npz"


def _settings() -> dict:
    """The planner's module constants as they are now (a program may change them)."""
    from . import rfa, statespace, vectfit
    skip = {"FINGERPRINT_SOURCES", "STORE_FITS", "FIT_FILES"}
    return {m.__name__.rsplit(".", 1)[-1]: {n: repr(v) for n, v in sorted(vars(m).items())
                                            if n.isupper() and n not in skip}
            for m in (rfa, vectfit, statespace, sys.modules[__name__])}


def _load_fit(path, structure=None) -> RotorFit | None:
    """The stored fit at path, or None: absent, or unreadable (aero.tables.read_npz: one
    warning naming the file; planned again, and the new fit replaces the file)."""
    if path is None:
        return None

    def fit(f):
        r = RotorFit.from_arrays(f)
        if structure is not None and r.n_blades != structure.n_blades:
            raise ValueError(f"a fit of {r.n_blades} blades, not {structure.n_blades}")
        return r

    return read_npz(path, fit, "time-domain fit cache file")


def _store_fit(path, fit: RotorFit) -> None:
    if path is not None:
        save_npz(path, **fit.to_arrays())


def clear_fits(cache_dir) -> int:
    """Remove the stored fits (FIT_FILES) in cache_dir; returns how many."""
    return clear_cache(cache_dir, FIT_FILES)


def band_frequencies(structure) -> np.ndarray:
    """omega / omega_0 the fit band must cover: the blade frequencies, and for bending and
    torsion the uncoupled and in-vacuo coupled frequencies of both motions."""
    if structure.dofs == 1:
        return structure.freq_ratio
    return np.concatenate([structure.dof_freq, structure.vacuum_frequencies()])


def fit_weights(structure, period: int):
    """None (torsion), or the uncoupled masses of a group's slots (bending and torsion: the
    first cell's, (motion, blade) order) relative to their mean torsion inertia."""
    if structure.dofs == 1:
        return None
    from ..stability import group_slots
    slots = group_slots(structure.n_blades, period, structure.dofs)
    return structure.dof_mass[slots] / structure.inertia.mean()


def _sample(aero, k, workers, n_blades):
    """(n_k, n, n) samples; n_blades: the matrix size (blades, or 2N degrees of freedom)."""
    if hasattr(aero, "many"):
        a = aero.many(k, workers)
    else:
        a = np.array([np.asarray(aero(x), dtype=complex) for x in k])
    if a.ndim != 3 or a.shape[1:] != (n_blades,) * 2:
        raise ValueError(f"aero(k) must return ({n_blades}, {n_blades}) matrices, got {a.shape[1:]}")
    if not np.all(np.isfinite(a)):
        raise BadNumbers("aero(k) returned non-finite values on the band")
    return a


def cut_leans(structure, k, a, k_ref: float, period: int, crossings) -> list:
    """For each crossing (k_cr, beta_deg): 0 if the group's nearest mode is rfa.RESOLVE_WITHIN
    or more from k_cr (the needle is left out), else the lean of a cut away from it: +1
    (towards higher frequency) if it lies below k_cr, -1 above.  The modes are p-k roots at k_ref with A
    interpolated linearly between the samples (k, a); a mode belongs to the cell phase that
    carries most of its shape (with non-repeating structure: the nearest mode of any phase)."""
    from ..stability import k_method, p_k_method     # analyses at real k: one floor below

    def interpolated(x):                     # linear in k, clamped; x a k or an array of them
        x = np.asarray(x, dtype=float)
        i = np.clip(np.searchsorted(k, x) - 1, 0, k.size - 2)
        w = np.clip((x - k[i]) / (k[i + 1] - k[i]), 0.0, 1.0)[..., None, None]
        return (1.0 - w) * a[i] + w * a[i + 1]

    interpolated.batched = True              # stability: one call per p-k iteration

    try:
        roots = p_k_method(structure, interpolated, k_ref, tol=1e-8)
    except RuntimeError:
        roots = k_method(structure, interpolated, k_ref)
    s_mode = k_ref * (roots.damping + 1j * roots.frequency)
    owner = roots.ibpa_deg if period == 1 else roots.pair_phase_deg    # dominant cell phase
    leans = []
    for kc, ph in crossings:
        mine = (np.array([_same_phase(o, ph) for o in owner]) if structure.repeats(period)
                else np.ones(s_mode.size, bool))
        pool = s_mode[mine] if mine.any() else s_mode
        nearest = pool[np.argmin(np.abs(pool.imag - kc))].imag
        if abs(nearest - kc) >= RESOLVE_WITHIN:
            leans.append(0)
            continue
        leans.append(_between(pool, kc, 1 if nearest < kc else -1))
    return leans


def _between(modes, kc: float, lean: int) -> float:
    """The lean of a cut from i kc that leaves every mode within RESOLVE_WITHIN on its own side
    (those below kc under the cut, those above over it): `lean` (+-BRANCH_ANGLE, away from the
    nearest mode) if it does, else the angle halfway between the two sides' nearest rays (modes
    on both sides: a randomly mistuned rotor), as a fraction of BRANCH_ANGLE."""
    modes = modes[np.abs(modes.imag - kc) < RESOLVE_WITHIN]
    angle = np.degrees(np.arctan2(modes.imag - kc, -modes.real))    # from -Re s, + towards +Im
    below, above = angle[modes.imag < kc], angle[modes.imag >= kc]
    low = below.max() if below.size else -90.0
    high = above.min() if above.size else 90.0
    if low < lean * BRANCH_ANGLE < high or low >= high:
        return float(lean)            # separates them, or no straight cut can: as before
    mid = float(np.clip(0.5 * (low + high), -BRANCH_ANGLE, BRANCH_ANGLE) / BRANCH_ANGLE)
    return mid if mid else 1e-6 * lean       # 0 is "not resolved"
