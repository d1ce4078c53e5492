"""`detune-sim repair PREFIX`: the files of a run that did not finish (kill -9, power loss, a
crash) made whole again, keeping every sample that reached the disk.

* PREFIX.parts/: every complete part is valid (parts are renamed into place whole); meta.json
  gets the span the parts hold, ``status: recovered`` and what it was;
* PREFIX.mcap without a summary (mcap's indexed reader fails): its records read in order up
  to the first damaged one and written again as an indexed MCAP, as `mcap recover` does (the
  original kept as PREFIX.mcap.unrepaired);
* PREFIX.rrd that does not verify: rewritten by Rerun's own `rerun rrd merge`, which reads
  what is valid (the original kept as PREFIX.rrd.unrepaired).
A complete file is left as it is.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

from ..errors import BadInput
from .outputs import PARTS_META, output_paths


def repair(prefix) -> list:
    """Repair PREFIX's files; one line per file saying what was found and done."""
    paths = output_paths(prefix)
    if not any(paths[k].exists() for k in ("parts", "mcap", "rrd")):
        raise BadInput(f"PREFIX: no {paths['parts'].name}, {paths['mcap'].name} or "
                       f"{paths['rrd'].name} at {Path(prefix).parent or '.'}")
    lines = []
    if paths["parts"].exists():
        lines.append(repair_parts(paths["parts"]))
    if paths["mcap"].exists():
        lines.append(repair_mcap(paths["mcap"]))
    if paths["rrd"].exists():
        lines.append(repair_rrd(paths["rrd"]))
    return lines


def repair_parts(path: Path) -> str:
    import numpy as np
    meta_path = path / PARTS_META
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    if meta.get("status") in ("complete", "interrupted", "recovered"):
        return f"{path}: {meta['status']}, nothing to do"
    parts = sorted(path.glob("part-*.npz"))
    samples, last = 0, 0.0
    for f in parts:
        with np.load(f) as z:
            samples += z["tau"].size
            last = float(z["tau"][-1])
    for tmp in path.glob(".part-*.tmp"):          # a part that was being written
        tmp.unlink()
    before = meta.get("status", "no meta.json")
    meta.update(status="recovered", interrupted=True, span_tau=[0.0, last],
                duration_tau=last, parts=len(parts), samples=samples,
                recovered={"from_status": before, "parts": len(parts), "samples": samples})
    tmp = path / (PARTS_META + ".tmp")
    tmp.write_text(json.dumps(meta, default=float))
    os.replace(tmp, meta_path)
    return (f"{path}: was {before}; {len(parts)} complete part(s), {samples} samples, "
            f"tau 0..{last:.6g}: meta.json marked recovered")


def _indexed(path: Path) -> bool:
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:       # noqa: BLE001 - any failure of the indexed reader: not indexed
        return False


def repair_mcap(path: Path) -> str:
    if _indexed(path):
        return f"{path}: indexed, nothing to do"
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer
    out = path.with_name(path.name + ".repairing")
    counts = {"messages": 0, "channels": 0, "schemas": 0, "metadata": 0}
    problem, last_ns = None, 0
    with open(path, "rb") as src, open(out, "wb") as dst:
        writer, started = Writer(dst, compression=CompressionType.ZSTD), False
        try:
            for record in StreamReader(src, record_size_limit=1 << 30).records:
                if isinstance(record, Header):
                    writer.start(record.profile, record.library)
                    started = True
                elif isinstance(record, Schema):
                    writer.register_schema(record.name, record.encoding, record.data)
                    counts["schemas"] += 1
                elif isinstance(record, Channel):
                    writer.register_channel(record.topic, record.message_encoding,
                                            record.schema_id, record.metadata)
                    counts["channels"] += 1
                elif isinstance(record, Message):
                    writer.add_message(record.channel_id, record.log_time, record.data,
                                       record.publish_time, record.sequence)
                    counts["messages"] += 1
                    last_ns = max(last_ns, record.log_time)
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, record.metadata)
                    counts["metadata"] += 1
        except Exception as exc:   # noqa: BLE001 - the damaged tail: everything before is kept
            problem = f"{type(exc).__name__}: {' '.join(str(exc).split())[:80]}"
        if not started:
            out.unlink()
            raise BadInput(f"{path}: not an MCAP file (no header); left as it is")
        writer.add_metadata("detune_sim.repair", {"repaired": "true",
                                                  "messages": str(counts["messages"]),
                                                  "last_log_time_ns": str(last_ns),
                                                  "stopped_at": problem or "end of file"})
        writer.finish()
    os.replace(path, path.with_name(path.name + ".unrepaired"))
    os.replace(out, path)
    return (f"{path}: no summary; {counts['messages']} messages on {counts['channels']} "
            f"channels up to t = {last_ns * 1e-9:.6g} s rewritten indexed"
            + (f" (stopped at {problem})" if problem else "")
            + f"; the original is {path.name}.unrepaired")


def _rerun(*args) -> subprocess.CompletedProcess:
    """Rerun's own command line (rerun-sdk's `rerun`)."""
    return subprocess.run([sys.executable, "-c", "import sys; from rerun_cli.__main__ import "
                           "main; sys.argv[0] = 'rerun'; sys.exit(main())", *args],
                          capture_output=True, text=True)


def repair_rrd(path: Path) -> str:
    if _rerun("rrd", "verify", str(path)).returncode == 0:
        return f"{path}: verifies, nothing to do"
    out = path.with_name(path.name + ".repairing")
    done = _rerun("rrd", "merge", str(path), "-o", str(out))
    if done.returncode != 0 or not out.exists():
        out.unlink(missing_ok=True)
        return f"{path}: does not verify and Rerun could not rewrite it ({done.stderr.strip()[-120:]})"
    os.replace(path, path.with_name(path.name + ".unrepaired"))
    os.replace(out, path)
    return f"{path}: did not verify; rewritten by `rerun rrd merge` (the original is " \
           f"{path.name}.unrepaired)"
