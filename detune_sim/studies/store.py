"""Results persisted as tasks complete, so that an interrupted study resumes (``--resume``).

* ``open_study``: the output folder and its ``study.json`` manifest (the options that determine
  the results); a second run into the same folder needs ``--resume`` and the same options.
* ``BlockStore``: a Parquet dataset that grows by one file per completed block of samples
  (``samples/part-SSS-BBBBB.parquet``, written to a temporary name and renamed, so a file is
  either whole or absent); ``done()`` says which blocks exist.
* ``GridStore``: a Zarr group of fixed-shape arrays filled point by point, with a ``done`` mask.
"""
import contextlib
import json
import os
from pathlib import Path

import numpy as np

from ..errors import BadInput, IOFault
from ..places import try_writing

MANIFEST = "study.json"


def _jsonable(x):
    return json.loads(json.dumps(x, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


def check_place(out, option="--out") -> Path:
    """The study folder `out` can be made (or is a folder) and written in: BadInput (exit 2,
    one line naming the option) otherwise.  Nothing is left behind (a probe file is created
    and removed: the only sure test, for root, read-only mounts, /proc)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"{option}: {out} is a file, not a folder; choose another {option}")
    base = out
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise BadInput(f"{option}: {base} is a file, so {out} cannot be made; choose another "
                       f"{option}")
    try:
        try_writing(base)
    except OSError as exc:
        reason = (exc.strerror or str(exc) or type(exc).__name__).lower()
        raise BadInput(f"{option}: cannot write in {base} (a file there: {reason}); choose "
                       f"another {option}") from None
    return out


def open_study(out, config: dict, resume: bool, create=True) -> Path:
    """Create (create=False: only check) or reopen the study folder; BadInput (one line naming
    the option, exit 2) on conflicts and on a place that cannot be written."""
    out = check_place(out)
    manifest = out / MANIFEST
    config = _jsonable(config)
    if manifest.exists():
        if not resume:
            raise BadInput(f"--out: {out} already holds a study; pass --resume to continue it "
                           f"or choose another --out")
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError) as exc:
            raise BadInput(f"--resume: {manifest} is unreadable ({exc}); choose another "
                           f"--out") from None
        diff = [k for k in list(config) + [k for k in old if k not in config] if old.get(k) != config.get(k)]
        if diff:
            k = diff[0]
            raise BadInput(f"--resume: {out} was started with {k} = {old.get(k)!r}, "
                           f"not {config.get(k)!r}; use the same options or another --out")
    else:
        if out.exists() and any(out.iterdir()) and not resume:
            raise BadInput(f"--out: {out} exists and is not empty; choose another --out")
        if not create:
            return out
        with io_fault(f"writing {manifest}"):
            out.mkdir(parents=True, exist_ok=True)
            _atomic_write(manifest, json.dumps(config, indent=1).encode())
    return out


@contextlib.contextmanager
def io_fault(what, kept=""):
    """OSError while writing -> IOFault (exit 5, one line): what failed, and what is kept."""
    try:
        yield
    except OSError as exc:
        if isinstance(exc, IOFault):
            raise
        reason = exc.strerror or str(exc) or type(exc).__name__
        raise IOFault(f"{what} failed ({reason})" + (f"; {kept}" if kept else "")) from None


def _atomic_write(path: Path, data: bytes):
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path, text: str) -> Path:
    """A study's result file, whole or not at all (temporary file renamed); IOFault on error."""
    path = Path(path)
    with io_fault(f"writing {path}"):
        _atomic_write(path, text.encode())
    return path


class BlockStore:
    """Parquet dataset of sample blocks keyed by (series index, block index)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def _name(series, block):
        return f"part-{series:03d}-{block:05d}.parquet"

    def done(self) -> set:
        out = set()
        for p in self.folder.glob("part-*.parquet"):
            _, s, b = p.stem.split("-")
            out.add((int(s), int(b)))
        return out

    def write(self, series, block, columns: dict):
        """columns: name -> 1-D array, in column order (pyarrow directly: ~1 ms per block)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = self.folder / self._name(series, block)
        tmp = self.folder / f".{path.name}.{os.getpid()}.tmp"
        with io_fault(f"writing {path}"):
            try:
                pq.write_table(pa.table(columns), tmp)
                os.replace(tmp, path)
            except OSError:
                tmp.unlink(missing_ok=True)
                raise

    def read(self):
        """All blocks in (series, block) order."""
        import pandas as pd
        import pyarrow.parquet as pq

        files = sorted(self.folder.glob("part-*.parquet"))
        if not files:
            return pd.DataFrame()
        return pd.concat([pq.read_table(f).to_pandas() for f in files], ignore_index=True)


class GridStore:
    """Zarr group of arrays over a fixed grid, written point by point; ``done`` marks the points."""

    def __init__(self, path, shape, variables: dict, resume: bool):
        """variables: name -> (trailing shape, dtype); NaN-filled (done: 0) when created."""
        import zarr

        self.path = Path(path)
        self.shape = tuple(shape)
        if resume and self.path.exists():
            self.group = zarr.open_group(str(self.path), mode="r+")
        else:
            self.group = zarr.open_group(str(self.path), mode="w")
            for name, (extra, dtype) in variables.items():
                fill = 0 if np.dtype(dtype).kind in "iub" else np.nan
                self.group.create_array(name, shape=self.shape + tuple(extra), dtype=dtype,
                                        fill_value=fill, chunks=self.shape + tuple(extra))
            self.group.create_array("done", shape=self.shape, dtype="int8", fill_value=0,
                                    chunks=self.shape)

    def done(self) -> np.ndarray:
        return self.group["done"][...].astype(bool)

    def write(self, index: tuple, values: dict):
        with io_fault(f"writing {self.path}"):
            for name, v in values.items():
                self.group[name][index] = v
            self.group["done"][index] = 1    # last: a point is done once all its values are in

    def read(self, name) -> np.ndarray:
        return self.group[name][...]
