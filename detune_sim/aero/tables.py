"""The rotor's aerodynamic tables: A(k), the N x N moment matrix of one cascade at real k.

``RotorAero`` computes A(k) with the cascade solver (C_M on 1/2 rho U^2 c^2 per rad, conventions
.py), keeps every value in memory and, with a cache directory, on disk: one ``.npz`` per geometry,
flow, elastic axis, blade count and discretisation (the key is stored in the file and its hash
names it), holding the k computed so far.  Writes go to a temporary file renamed over the old
one (a reader never sees half a file) after merging what another process may have added.
The default directory is $DETUNE_SIM_CACHE, else $XDG_CACHE_HOME/detune_sim, else
~/.cache/detune_sim; ``cache_dir=None`` keeps the tables in memory only.

``dofs=2`` (bending and torsion): A(k) is the (2N, 2N) load matrix [[C_L,h, C_L,alpha], [C_M,h,
C_M,alpha]] (aero.influence.rotor_motion_matrix; conventions.MOTIONS order, h per unit h/c,
alpha per rad), both motions from one factorisation per phase (CascadeSolver.motions); its
tables have a key of their own ("dofs": 2), the torsion tables' keys are unchanged.
"""
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, replace
from functools import partial
import hashlib
import json
import os
from pathlib import Path
import tempfile

import numpy as np

from ..workers import kill_pool, start_pool
from .cascade import CascadeSolver, Discretisation
from ..conventions import MOTIONS
from .influence import rotor_matrix_from_phases, rotor_phases
from .resonance import resonance_crossings

SWEEP_DISC = Discretisation(cells=50, periods=40)
CACHE_ENV = "DETUNE_SIM_CACHE"
FORMAT = 1                      # bump when the stored values change meaning


def default_cache_dir() -> Path:
    """$DETUNE_SIM_CACHE, else $XDG_CACHE_HOME/detune_sim, else ~/.cache/detune_sim."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "detune_sim"


TABLE_FILES = "aero-*.npz"      # the tables' files in a cache directory


def cache_files(cache_dir=None, pattern: str = TABLE_FILES) -> list:
    """The files matching pattern in cache_dir (default directory), sorted."""
    d = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return sorted(d.glob(pattern)) if d.is_dir() else []


def clear_cache(cache_dir=None, pattern: str = TABLE_FILES) -> int:
    """Remove the files matching pattern (default: the tables) in cache_dir (default
    directory); returns how many."""
    files = cache_files(cache_dir, pattern)
    for f in files:
        f.unlink(missing_ok=True)
    return len(files)


def save_npz(path: Path, **arrays) -> None:
    """np.savez to a temporary file renamed over path: a reader never sees half a file.  A
    failed write (read-only or full cache) leaves nothing behind: it only costs recomputation."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except OSError:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)


_WARNED = set()                 # (path, inode, size, mtime) of the unreadable files warned about


def read_npz(path, reader, what="cache file"):
    """reader(the NpzFile at path), or None: absent, or unreadable.  An unreadable file
    (truncated, garbled, empty, not a file: anything np.load or the reader raises) costs only
    recomputation: one warning line naming it (once per file version), and the caller's next
    save_npz replaces it.  What fuzzing the tables' and the fits' files raised: BadZipFile
    (truncation, a garbled header or CRC), EOFError (empty), NotImplementedError (a garbled zip
    version), KeyError (a garbled member name), ValueError (a garbled .npy header, pickled
    data), OSError (a garbled offset), IsADirectoryError.  The zip's CRCs are checked before
    np.load so that a garbled .npy header (a huge shape) is never allocated."""
    import zipfile

    path = Path(path)
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    except OSError as exc:
        warn_unreadable(path, None, what, exc)
        return None
    try:
        with open(path, "rb") as fh:
            if fh.read(4) != b"PK\x03\x04":
                raise zipfile.BadZipFile("not an .npz file (no zip header)" if stat.st_size
                                         else "empty file")
            with zipfile.ZipFile(fh) as z:
                bad = z.testzip()
                if bad is not None:
                    raise zipfile.BadZipFile(f"member {bad} fails its CRC check")
        with np.load(path, allow_pickle=False) as f:
            return reader(f)
    except Exception as exc:           # noqa: BLE001 (whatever the damage: recompute, replace)
        warn_unreadable(path, stat, what, exc)
        return None


def warn_unreadable(path, stat, what, exc):
    import warnings

    ident = (str(path),) + ((stat.st_ino, stat.st_size, stat.st_mtime_ns) if stat else ())
    if ident in _WARNED:
        return
    _WARNED.add(ident)
    reason = " ".join(str(exc).split()) or type(exc).__name__
    warnings.warn(f"{what} {path} is unreadable ({type(exc).__name__}: {reason[:200]}); "
                  "recomputing it and replacing the file", UnreadableCacheFile, stacklevel=3)


class UnreadableCacheFile(RuntimeWarning):
    """A cache file could not be read: it is recomputed and replaced."""


def source_fingerprint(paths) -> str:
    """Hash of the source files at paths: what was computed by other code is not reused."""
    h = hashlib.sha256()
    for path in paths:
        h.update(Path(path).read_bytes())
    return h.hexdigest()[:16]


def _conventions_text() -> str:
    """What the solver takes from conventions.py (the motions, V(x), the time factor), not the
    rest of that file: an edit to Scales or to a summary text keeps the tables."""
    import inspect

    from .. import conventions as c
    return "\n".join([repr((c.TIME_FACTOR, c.MOTIONS, c.UNIT)),
                      inspect.getsource(c.check_motion), inspect.getsource(c.normal_velocity)])


_FINGERPRINT = hashlib.sha256((source_fingerprint(
    [Path(__file__).parent / name for name in ("cascade.py", "kernels.py", "special.py",
                                               "tail.py", "influence.py")])
    + _conventions_text()).encode()).hexdigest()[:16]


def _key(cascade, n_blades, disc, dofs=1) -> dict:
    key = {"format": FORMAT, "solver": _FINGERPRINT, "cascade": asdict(cascade),
           "n_blades": int(n_blades), "disc": asdict(disc)}
    if dofs != 1:
        key["dofs"] = int(dofs)
    return key


class RotorAero:
    """A(k_full) of one cascade for an N-blade rotor, cached per k (callable for stability.py).

    ``x0s``: further elastic axes to compute with the same solver at every k (the kernels do not
    depend on x0), so that parameter sets differing only in x0 share the expensive set-up; their
    matrices are handed to the RotorAero views in ``self.siblings`` (see ``for_x0``).
    cache_dir: directory of the on-disk tables, "default" for default_cache_dir(), None: memory.
    dofs: 1 (torsion: (N, N) moment matrices) or 2 (bending and torsion: (2N, 2N) load matrices).
    """

    def __init__(self, cascade, n_blades, disc=SWEEP_DISC, x0s=(), cache_dir="default",
                 dofs=1):
        if dofs not in (1, 2):
            raise ValueError(f"dofs must be 1 or 2, got {dofs}")
        self.cascade, self.n_blades, self.disc, self.dofs = cascade, n_blades, disc, int(dofs)
        self.cache_dir = default_cache_dir() if cache_dir == "default" else (
            None if cache_dir is None else Path(cache_dir))
        self.cache = {}
        self.siblings = {cascade.x0: self}
        self._load()
        for x0 in x0s:
            self.for_x0(x0)

    @property
    def period(self) -> int:
        return self.cascade.period

    def for_x0(self, x0):
        """The RotorAero of the same geometry with elastic axis x0, sharing the solves."""
        if x0 not in self.siblings:
            other = RotorAero.__new__(RotorAero)
            other.cascade, other.n_blades, other.disc = replace(self.cascade, x0=x0), self.n_blades, self.disc
            other.dofs = self.dofs
            other.cache_dir, other.cache, other.siblings = self.cache_dir, {}, self.siblings
            other._load()
            self.siblings[x0] = other
        return self.siblings[x0]

    def __call__(self, k):
        key = round(float(k), 12)
        if key not in self.cache:
            for x0, a in _rotor_matrices(self.cascade, self.n_blades, self.disc, self._missing(key), key,
                                         self.dofs).items():
                self.siblings[x0].cache[key] = a
            self._save_all()
        return self.cache[key]

    def many(self, ks, workers=1) -> np.ndarray:
        """(n_k, N, N) (dofs 2: (n_k, 2N, 2N)) at ks, computing the missing ones with `workers`
        processes."""
        self.prefetch(ks, workers)
        return np.array([self(k) for k in ks])

    def store(self, ks, matrices) -> None:
        """Add matrices computed elsewhere (e.g. on a Dask worker) for ks, and save them."""
        for k, a in zip(ks, matrices):
            self.cache[round(float(k), 12)] = np.asarray(a, dtype=complex)
        self._save_all()

    def _missing(self, key):
        return [x0 for x0, s in self.siblings.items() if key not in s.cache]

    def missing(self, ks) -> list:
        """The k (rounded keys, sorted) at which some sibling x0 has no matrix yet."""
        return sorted({round(float(k), 12) for k in ks}
                      - set.intersection(*(set(s.cache) for s in self.siblings.values())))

    def prefetch(self, ks, workers=1, progress=None) -> int:
        """Fill the caches (every sibling x0) at ks: ``prefetch(self, ...)``."""
        return prefetch(self, ks, workers, progress)

    def _keep(self, k, mats: dict) -> None:
        for x0, a in mats.items():
            self.siblings[x0].cache.setdefault(k, a)

    # ------------------------------------------------------------------ disk
    @property
    def path(self) -> Path | None:
        if self.cache_dir is None:
            return None
        text = json.dumps(self._table_key(), sort_keys=True)
        return self.cache_dir / f"aero-{hashlib.sha256(text.encode()).hexdigest()[:20]}.npz"

    def _read(self) -> dict:
        """The k -> matrix stored in the file; {} if there is none (or another key's); an
        unreadable file warns once (read_npz) and is replaced by the next save."""
        path = self.path
        if path is None:
            return {}
        key = self._table_key()
        n = self.n_blades * getattr(self, "dofs", 1)

        def tables(f):
            if json.loads(str(f["key"])) != key:
                return {}
            k, a = np.asarray(f["k"], dtype=float), np.asarray(f["a"])
            if k.ndim != 1 or a.shape != (k.size, n, n) or a.dtype.kind != "c" \
                    or not (np.all(np.isfinite(k)) and np.all(np.isfinite(a))):
                raise ValueError(f"k {k.shape} and matrices {a.shape} {a.dtype} do not make "
                                 f"a table of {n} x {n} finite complex matrices")
            return {round(float(x), 12): m for x, m in zip(k, a)}

        return read_npz(path, tables, "aerodynamic table cache file") or {}

    def _load(self):
        for k, a in self._read().items():
            self.cache.setdefault(k, a)

    def _save(self):
        path = self.path
        if path is None or not self.cache:
            return
        disk = self._read()
        merged = {**disk, **self.cache}
        if path.exists() and len(merged) == len(disk):
            return
        ks = np.array(sorted(merged))
        save_npz(path, k=ks, a=np.array([merged[k] for k in ks]),
                 key=json.dumps(self._table_key()))

    def _save_all(self):
        for s in self.siblings.values():
            s._save()

    def _table_key(self) -> dict:
        return _key(self.cascade, self.n_blades, self.disc, getattr(self, "dofs", 1))


class TableJob:
    """The missing samples of `aero` at ks, computed in worker processes (workers.process_pool)
    while the caller goes on: ``ready(timeout)`` collects what is done, ``kill()`` stops now.
    What is collected goes into aero's caches and, on ``save()``, to disk."""

    def __init__(self, aero: RotorAero, ks, workers: int = 2, method: str | None = None):
        self.aero = aero
        self.todo = aero.missing(ks)
        self.done = 0
        self.pool = None
        self._pending = {}
        if self.todo:
            job = partial(_rotor_matrices, aero.cascade, aero.n_blades, aero.disc,
                          list(aero.siblings), dofs=aero.dofs)
            self.pool, futures = start_pool(min(int(workers), len(self.todo)), method,
                                            [(job, (k,)) for k in self.todo])
            try:
                self._pending = dict(zip(futures, self.todo))
            except BaseException:         # a signal here: no caller holds this job to kill it
                self.kill()
                raise

    @property
    def total(self) -> int:
        return len(self.todo)

    def ready(self, timeout: float | None = 0.0) -> bool:
        """Collect the samples finished within timeout s (None: all); True when every one is
        in (a failed sample raises its error here)."""
        if self._pending:
            finished, _ = wait(self._pending, timeout, return_when=FIRST_COMPLETED)
            for f in finished:
                self.aero._keep(self._pending.pop(f), f.result())
                self.done += 1
        if not self._pending and self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None
        return not self._pending

    def kill(self) -> None:
        if self.pool is not None:
            kill_pool(self.pool)
            self.pool, self._pending = None, {}

    def save(self) -> None:
        self.aero._save_all()


def prefetch(aero: RotorAero, ks, workers: int = 1, progress=None) -> int:
    """Compute the missing samples of `aero` at ks (with `workers` processes from 4 samples on)
    and cache them; returns how many.  Interruptible: Ctrl-C / SIGTERM (a KeyboardInterrupt
    here) kills the workers at once and keeps, on disk too, the samples already computed.
    progress(done, total) after each sample."""
    todo = aero.missing(ks)
    if not todo:
        return 0
    try:
        if workers < 2 or len(todo) < 4:
            for i, k in enumerate(todo):
                aero._keep(k, _rotor_matrices(aero.cascade, aero.n_blades, aero.disc,
                                              list(aero.siblings), k, aero.dofs))
                if progress:
                    progress(i + 1, len(todo))
            return len(todo)
        job, shown = TableJob(aero, todo, workers), 0
        try:
            while not job.ready(timeout=0.1):
                if progress and job.done > shown:
                    shown = job.done
                    progress(job.done, job.total)
        except BaseException:
            job.kill()
            raise
        if progress:
            progress(job.total, job.total)
        return len(todo)
    finally:
        aero._save_all()


def _rotor_matrices(cascade, n_blades, disc, x0s, k, dofs=1):
    """{x0: N x N rotor matrix} at k for each elastic axis, from one solver set-up (dofs 2:
    the 2N x 2N load matrix, both motions from one factorisation per phase)."""
    s = CascadeSolver(cascade, k, disc)
    phi = rotor_phases(n_blades, s.types)
    out = {}
    for x0 in x0s:
        if dofs != 1:
            out[x0] = _motion_matrix(s.motions(phi, x0=x0), n_blades, s.types)
            continue
        resp = s.tuned(phi, x0=x0).cm if s.types == 1 else s.pair(phi, x0=x0).cm_matrix
        out[x0] = rotor_matrix_from_phases(resp, n_blades, s.types)
    return out


def _motion_matrix(r, n_blades, period) -> np.ndarray:
    """(2N, 2N) [[L_h, L_alpha], [M_h, M_alpha]] of a MotionResult (influence.rotor_motion_matrix)."""
    out = np.empty((2 * n_blades, 2 * n_blades), complex)
    for a, load in enumerate((r.cl, r.cm)):
        for b in range(len(MOTIONS)):
            resp = load[:, 0, 0, b] if period == 1 else load[..., b]
            out[a * n_blades:(a + 1) * n_blades, b * n_blades:(b + 1) * n_blades] = \
                rotor_matrix_from_phases(resp, n_blades, period)
    return out


def group_crossings(cascade, n_blades, period, k_min, k_max) -> list:
    """(k, beta_deg): acoustic-resonance crossings on [k_min, k_max] as phases of cells of
    `period` blades (a cascade phase phi of period P_c is the cell phase phi period / P_c)."""
    ratio = period // cascade.period
    return [(k, float((ph * ratio + 180.0) % 360.0 - 180.0))
            for k, ph, _ in resonance_crossings(cascade, n_blades, k_min, k_max)]
