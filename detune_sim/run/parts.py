"""PREFIX.parts/: a run's samples as numpy .npz parts written as the run goes, and meta.json."""
import json
import os
import shutil
from pathlib import Path

import numpy as np

from .outputs import PARTS_META

COLUMNS = ("tau", "time_s", "angle", "velocity", "moment")
BENDING_COLUMNS = ("bending", "bending_velocity", "lift")     # bending-torsion runs only
PART_SAMPLES = 25_000       # samples per .npz part of PREFIX.parts (12 blades: 7.6 MB)
RESERVE = ".meta-reserve"   # a file of RESERVE_BYTES while the run goes (see fail)
RESERVE_BYTES = 1 << 17


class PartsWriter:
    """PREFIX.parts/: part-NNNNNN.npz (tau, time_s, angle, velocity, moment of consecutive
    samples, uncompressed) written atomically (temporary name, then rename) as the run goes,
    and meta.json (params, span, interrupted, summary) rewritten at the end; ``load_parts``
    reads it back."""

    def __init__(self, path, meta: dict, overwrite=False, part_samples=PART_SAMPLES):
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise FileExistsError(f"{self.path} exists")
            if self.path.is_dir() and not (self.path / PARTS_META).exists() and any(
                    self.path.iterdir()):
                raise FileExistsError(f"{self.path} is a folder that is not a run's parts; "
                                      "not replacing it")
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self.path.mkdir(parents=True)
        self.part_samples = part_samples
        self.meta = dict(meta, status="running")
        self._cols, self._count, self.parts, self.bytes, self.samples = None, 0, 0, 0, 0
        self._write_meta()
        # room kept for the last meta.json: on a full disk, fail() frees it to say why
        (self.path / RESERVE).write_bytes(b"\0" * RESERVE_BYTES)

    def _write_meta(self):
        tmp = self.path / (PARTS_META + ".tmp")
        try:
            tmp.write_text(json.dumps(self.meta, default=float))
            os.replace(tmp, self.path / PARTS_META)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise

    def append(self, tau, time_s, angle, velocity, moment, *bending) -> bool:
        """Copy one block into the part being filled (one preallocated buffer of part_samples
        rows per column, no list of blocks and no concatenation); True when a part was
        written.  Parts hold exactly part_samples samples (the last one fewer).  bending: a
        bending-torsion run's (bending h/c, bending_velocity 1/s, lift), columns of their own."""
        block = (tau, time_s, angle, velocity, moment, *bending)
        if self._cols is None:
            self._cols = [np.empty((self.part_samples,) + np.shape(c)[1:]) for c in block]
        written, i, n = False, 0, np.shape(tau)[0]
        while i < n:
            take = min(n - i, self.part_samples - self._count)
            for buf, col in zip(self._cols, block):
                buf[self._count:self._count + take] = col[i:i + take]
            self._count += take
            i += take
            if self._count == self.part_samples:
                self.flush()
                written = True
        return written

    def flush(self):
        """Write the part being filled, then meta.json with the span now on disk (so an
        unfinished run's metadata says what its parts hold).  A failed write (a full disk)
        removes the part's temporary file and raises the OSError: the parts before stay."""
        if not self._count:
            return
        cols = [c[:self._count] for c in self._cols]
        self._count = 0
        name = self.path / f"part-{self.parts:06d}.npz"
        tmp = self.path / f".part-{self.parts:06d}.tmp"
        try:
            with open(tmp, "wb") as f:
                np.savez(f, **dict(zip(COLUMNS + BENDING_COLUMNS, cols)))
            os.replace(tmp, name)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise
        self.parts += 1
        self.samples += cols[0].size
        self.bytes += name.stat().st_size
        self.meta.update(parts=self.parts, samples=self.samples,
                         span_tau_written=[0.0, float(cols[0][-1])])
        self._write_meta()

    def close(self, **meta):
        self.flush()
        self.meta.update(meta, parts=self.parts, samples=self.samples)
        self.meta["status"] = "interrupted" if self.meta.get("interrupted") else "complete"
        self._write_meta()
        (self.path / RESERVE).unlink(missing_ok=True)

    def fail(self, reason: str):
        """status failed with the reason and the span on disk, in the room kept for it."""
        (self.path / RESERVE).unlink(missing_ok=True)
        self.meta.update(status="failed", reason=reason, parts=self.parts, samples=self.samples,
                         span_tau=self.meta.get("span_tau_written", [0.0, 0.0]))
        self._write_meta()


def load_parts(path) -> dict:
    """PREFIX.parts -> {tau, time_s, angle, velocity, moment: concatenated arrays, meta}; a
    bending-torsion run's bending, bending_velocity and lift too.

    An unfinished run's parts (status running or failed: killed, or a write failed) are read
    as they are, every complete part, with a warning saying what was recovered."""
    import warnings
    path = Path(path)
    meta = json.loads((path / PARTS_META).read_text())
    files = sorted(path.glob("part-*.npz"))
    if meta.get("status") in ("running", "failed"):
        span = meta.get("span_tau_written") or [0.0, 0.0]
        warnings.warn(f"{path}: an unfinished run (status {meta['status']}"
                      + (f": {meta['reason']}" if meta.get("reason") else "")
                      + f"): {len(files)} complete part(s), tau 0..{span[1]:.6g}; "
                      "`detune-sim repair` marks it recovered", stacklevel=2)
    out = {"meta": meta}
    cols = {k: [] for k in COLUMNS}
    for f in files:
        with np.load(f) as z:
            if len(cols) == len(COLUMNS) and BENDING_COLUMNS[0] in z.files:
                cols.update({k: [] for k in BENDING_COLUMNS})
            for k in cols:
                cols[k].append(z[k])
    for k, v in cols.items():
        out[k] = np.concatenate(v) if v else np.zeros((0,) if k in ("tau", "time_s") else (0, 0))
    return out
