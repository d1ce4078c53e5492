"""Where a run writes: the output paths of a prefix, checks that they can be written (before
any work), what an existing output is, and whether the outputs fit on the disk."""
import json
import os
import shutil
from pathlib import Path

from ..places import try_writing

FORMATS = ("npz", "mcap", "rrd")              # the in-memory batch form (batch.save)
STREAM_FORMATS = ("parts", "mcap", "rrd")     # the streaming run
PARTS_META = "meta.json"


def output_paths(prefix) -> dict:
    p = Path(prefix)
    return {ext: p.with_name(p.name + "." + ext) for ext in ("npz", "parts", "mcap", "rrd")}


def describe_existing(path) -> str:
    """'PATH' plus what it is when it comes from a run that did not finish."""
    path = Path(path)
    note = ""
    try:
        if path.suffix == ".parts" and (path / PARTS_META).is_file():
            note = _partial_note(json.loads((path / PARTS_META).read_text()))
        elif path.suffix == ".mcap" and path.is_file():
            from ..telemetry.replay import replay_summary
            summ = replay_summary(path)
            if summ.problem:
                note = "partial: unfinished file, " + summ.problem
            else:
                note = _partial_note({k: _loads(v) for k, v in summ.results.items()})
    except Exception:      # noqa: BLE001 - only a description; the refusal stands anyway
        note = ""
    return f"{path} ({note})" if note else str(path)


def _loads(text):
    try:
        return json.loads(text)
    except (TypeError, ValueError):
        return text


def _partial_note(meta: dict) -> str:
    if meta.get("status") == "running":
        return "partial: unfinished run"
    if meta.get("interrupted"):
        span = meta.get("span_tau") or [0, 0]
        return (f"partial: interrupted at tau = {span[1]:.6g} of "
                f"{meta.get('duration_tau_requested', float('nan')):.6g}")
    return ""


def existing_ancestor(path) -> Path:
    """The nearest ancestor of path (or path itself) that exists."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def writable_location(path, option: str) -> Path:
    """Check that `path` (a file to create, its folders made if needed) can be written; a
    one-line ValueError naming `option` if not.  Nothing is created."""
    path = Path(path)
    if path.is_dir() and path.suffix not in (".parts",):
        raise ValueError(f"{option}: {path} is a directory, expected a file name or prefix")
    base = existing_ancestor(path.parent)
    if not base.is_dir():
        raise ValueError(f"{option}: {base} is not a directory (in {path})")
    if _read_only(base):
        raise ValueError(f"{option}: cannot write in {base} (read-only file system)")
    try:                     # the only sure test (root, /proc, network file systems): try it
        try_writing(base)
    except OSError as exc:
        raise ValueError(f"{option}: cannot write in {base} "
                         f"({(exc.strerror or str(exc)).lower()})") from None
    return base


def _read_only(folder) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def check_outputs(prefix, overwrite=False, formats=FORMATS, option="--out") -> dict:
    """The output paths; FileExistsError if one exists and not overwrite (nothing is touched),
    ValueError naming `option` if the place cannot be written."""
    paths = output_paths(prefix)
    writable_location(paths[formats[0]], option)
    existing = [describe_existing(paths[f]) for f in formats if paths[f].exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{option}: {', '.join(existing)} already exist(s); pass "
                              f"--overwrite to replace, or choose another {option} prefix")
    return paths


RRD_FIXED = 1_500_000        # the dashboard's panels, blueprint and drawn plots (bytes)
RRD_PER_SCALAR = 40         # per decimated sample and blade series (angle, moment)


def estimate_size(n_samples: int, n_blades: int, rrd_step: int = 1) -> dict:
    """Upper estimates of the output sizes in bytes, calibrated on measured runs (case 1,
    12 blades, pluck, 100 / 1000 / 4000 / 20000 tau: parts 0.62 / 6.1 / 24 / 122 MB, MCAP
    0.65 / 6.2 / 25 / 124 MB, .rrd 1.2 / 6.3 / 10.2 / 48.5 MB with every 7th sample): the parts
    exactly (uncompressed float64), the MCAP uncompressed (zstd halves a decay, not noise), the
    .rrd from its fixed part and the samples the dashboard gets (every rrd_step-th)."""
    from ..telemetry.mcap_writer import blade_names
    from ..telemetry.ros2_schemas import JointStateEncoder
    enc = JointStateEncoder(blade_names(n_blades), "rotor")
    parts = n_samples * (2 + 3 * n_blades) * 8
    mcap = n_samples * (enc.size + 31 + 16)            # uncompressed: zstd only shrinks it
    rrd = RRD_FIXED + -(-n_samples // max(1, rrd_step)) * 2 * n_blades * RRD_PER_SCALAR
    return {"parts": parts, "mcap": mcap, "rrd": rrd, "total": parts + mcap + rrd}


def check_space(path, needed: int, max_size=None):
    """ValueError if `needed` bytes exceed max_size or the free space where path goes."""
    if max_size is not None and needed > max_size:
        raise ValueError(f"--max-size: the outputs would take about {needed / 1e6:.4g} MB, "
                         f"more than --max-size {max_size / 1e6:.4g} MB; shorten --duration, "
                         "raise --dt or --max-size")
    free = shutil.disk_usage(existing_ancestor(Path(path).parent)).free
    if needed > free:
        raise ValueError(f"--duration: the outputs would take about {needed / 1e6:.4g} MB, "
                         f"only {free / 1e6:.4g} MB free in {existing_ancestor(Path(path).parent)}"
                         "; shorten --duration or raise --dt")
