"""PREFIX.parts/: a run's samples as numpy .npz parts written as the run goes, and meta.json."""
import json
import os
import shutil
from pathlib import Path

import numpy as np

from .outputs import PARTS_META

PART_SAMPLES = 25_000       # samples per .npz part of PREFIX.parts (12 blades: 7.6 MB)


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

    def _write_meta(self):
        tmp = self.path / (PARTS_META + ".tmp")
        tmp.write_text(json.dumps(self.meta, default=float))
        os.replace(tmp, self.path / PARTS_META)

    def append(self, tau, time_s, angle, velocity, moment) -> bool:
        """Copy one block into the part being filled (one preallocated buffer of part_samples
        rows per column, no list of blocks and no concatenation); True when a part was
        written.  Parts hold exactly part_samples samples (the last one fewer)."""
        block = (tau, time_s, angle, velocity, moment)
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
        if not self._count:
            return
        cols = [c[:self._count] for c in self._cols]
        self._count = 0
        name = self.path / f"part-{self.parts:06d}.npz"
        tmp = self.path / f".part-{self.parts:06d}.tmp"
        with open(tmp, "wb") as f:
            np.savez(f, **dict(zip(("tau", "time_s", "angle", "velocity", "moment"), cols)))
        os.replace(tmp, name)
        self.parts += 1
        self.samples += cols[0].size
        self.bytes += name.stat().st_size

    def close(self, **meta):
        self.flush()
        self.meta.update(meta, parts=self.parts, samples=self.samples)
        self.meta["status"] = "interrupted" if self.meta.get("interrupted") else "complete"
        self._write_meta()


def load_parts(path) -> dict:
    """PREFIX.parts -> {tau, time_s, angle, velocity, moment: concatenated arrays, meta}."""
    path = Path(path)
    meta = json.loads((path / PARTS_META).read_text())
    files = sorted(path.glob("part-*.npz"))
    out = {"meta": meta}
    cols = {k: [] for k in ("tau", "time_s", "angle", "velocity", "moment")}
    for f in files:
        with np.load(f) as z:
            for k in cols:
                cols[k].append(z[k])
    for k, v in cols.items():
        out[k] = np.concatenate(v) if v else np.zeros((0,) if k in ("tau", "time_s") else (0, 0))
    return out
