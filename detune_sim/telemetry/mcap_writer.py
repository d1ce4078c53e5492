"""Streaming, chunked MCAP writer (ROS 2 profile) for detune_sim runs; no ROS installation needed.

Topics (message encoding cdr, schemas ros2msg as rosbag2 writes them, offered QoS in channel
metadata ``offered_qos_profiles`` plus ``topic_type_hash``):

* /blade_states, sensor_msgs/msg/JointState, reliable/volatile/keep_last 10: joints
  blade_00..NN, position = angle [rad], velocity [rad/s], effort = aerodynamic moment (unit in
  channel metadata ``effort_unit``), header.stamp = simulated time, frame_id "rotor".
  A bending-torsion run (``bending=bending_units(scales)``): joints blade_00/bending ..
  blade_NN/bending, then blade_00/torsion .. blade_NN/torsion; the bending joints' position
  h/c (m, h c, with [scales]), velocity 1/s (m/s), effort the aerodynamic lift (C_L, or N/m
  with a density); channel metadata ``bending_position_unit``, ``bending_velocity_unit``,
  ``bending_effort_unit`` beside ``effort_unit`` (the torsion joints' moment).  A torsion
  run's channels and bytes are as before.
* /modal_damping, std_msgs/msg/Float64MultiArray, reliable/volatile/keep_last 10: identified
  damping d and frequency omega/omega_0 per mode at each sliding-window end.
* /modal_damping_eig, std_msgs/msg/Float64MultiArray, reliable/transient_local/keep_last 1
  (latched): the model eigenvalues, at the first and last state time.
* /diagnostics, diagnostic_msgs/msg/DiagnosticArray, reliable/volatile/keep_last 10:
  OK/WARN/ERROR from the least damping against ``DampingThresholds``.
* /rotor_config, std_msgs/msg/String, reliable/transient_local/keep_last 1 (latched), only when
  the writer is given ``rotor_config`` (registered after the others: their ids are unchanged):
  one message at t = 0, JSON of what was run (``config_json``), as the ROS node latches it.

Float64MultiArray carries the modal numbers because it is the standard ROS message a user can
plot as-is (Foxglove / PlotJuggler: ``/modal_damping/data[j]``) and a monitor can read without
a custom package; its layout labels the rows and the modes (``ros2_schemas.modal_layout``).
DiagnosticStatus key/values are strings: right for a status panel, not for plotting, so they
carry the verdict on /diagnostics, not the time series.  MCAP log and publish times are the
simulated time.  Run parameters go to the metadata record ``detune_sim`` (string values, JSON
for non-strings); what a full replay needs (root locus, modes, unit, thresholds) to
``detune_sim.results``.

Tip timing (channels registered only when the writer is given ``tip_timing``; the other
channels and their bytes are unchanged), one message per revolution n on each, all three stamped
at the end of the revolution (its next once-per-revolution pulse, when its data is complete),
std_msgs/msg/Float64MultiArray, reliable/volatile/keep_last 10:

* /tip_timing/once_per_rev: [start_s, end_s, n]: the revolution's pulse times (s) and index.
* /tip_timing/toa: time of arrival (s, simulated time) of each blade at each probe,
  ``data[p * N + j]``; dims labelled ``probe_deg:<angles>`` and ``blade:<names>``
  (``ros2_schemas.tip_timing_layout``); NaN for a missing pulse.
* /tip_timing/deflection: the tip deflection the arrival implies (um, positive along the
  rotation), same layout.
Channel metadata: ``unit``, ``quantity``, ``layout``; the rig (probes, station, radius, speed,
noise, the blades' reference frequency) in the metadata record ``detune_sim.tip_timing``.
"""
import json
import math
import signal
import struct
import threading
import zlib
from array import array
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, ChunkIndex, DataEnd, Footer, Header, Metadata, MetadataIndex,
                          Schema, Statistics, SummaryOffset)
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType

from .ros2_schemas import (DIAGNOSTIC_ARRAY, ERROR, FLOAT64_MULTI_ARRAY, JOINT_STATE, OK, STALE,
                           STRING, WARN, DiagnosticStatus, JointStateEncoder, QosProfile,
                           Ros2Schema, encode_diagnostic_array, encode_float64_multiarray,
                           encode_string, modal_layout, once_per_rev_layout, qos_yaml,
                           tip_timing_layout)

TOPIC_BLADES = "/blade_states"
TOPIC_DAMPING = "/modal_damping"
TOPIC_DAMPING_EIG = "/modal_damping_eig"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_CONFIG = "/rotor_config"
TOPIC_TT_ONCE_PER_REV = "/tip_timing/once_per_rev"
TOPIC_TT_TOA = "/tip_timing/toa"
TOPIC_TT_DEFLECTION = "/tip_timing/deflection"
METADATA_TIP_TIMING = "detune_sim.tip_timing"
FRAME_ID = "rotor"
HARDWARE_ID = "detune_sim/rotor"
METADATA_PARAMS = "detune_sim"
METADATA_RESULTS = "detune_sim.results"
LIBRARY = f"detune_sim telemetry; {LIBRARY_IDENTIFIER}"

STREAM_QOS = QosProfile()                                      # rclcpp default QoS(10)
LATCHED_QOS = QosProfile(depth=1, durability="transient_local")


@dataclass(frozen=True)
class Topic:
    name: str
    schema: Ros2Schema
    qos: QosProfile


TOPICS = {
    TOPIC_BLADES: Topic(TOPIC_BLADES, JOINT_STATE, STREAM_QOS),
    TOPIC_DAMPING: Topic(TOPIC_DAMPING, FLOAT64_MULTI_ARRAY, STREAM_QOS),
    TOPIC_DAMPING_EIG: Topic(TOPIC_DAMPING_EIG, FLOAT64_MULTI_ARRAY, LATCHED_QOS),
    TOPIC_DIAGNOSTICS: Topic(TOPIC_DIAGNOSTICS, DIAGNOSTIC_ARRAY, STREAM_QOS),
}
CONFIG_TOPIC = Topic(TOPIC_CONFIG, STRING, LATCHED_QOS)
TIP_TIMING_TOPICS = {
    name: Topic(name, FLOAT64_MULTI_ARRAY, STREAM_QOS)
    for name in (TOPIC_TT_ONCE_PER_REV, TOPIC_TT_TOA, TOPIC_TT_DEFLECTION)}
TIP_TIMING_CHANNEL_METADATA = {
    TOPIC_TT_ONCE_PER_REV: {"unit": "s,s,1", "quantity": "once-per-revolution pulses",
                            "layout": "[start_s, end_s, revolution]"},
    TOPIC_TT_TOA: {"unit": "s", "quantity": "time of arrival (simulated time)",
                   "layout": "data[p * n_blades + j]: probe p, blade j; NaN: missing pulse"},
    TOPIC_TT_DEFLECTION: {"unit": "um", "quantity": "tip deflection, positive along the rotation",
                          "layout": "data[p * n_blades + j]: probe p, blade j; NaN: missing pulse"},
}
COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
ZSTD_LEVEL = 3      # zstandard.compress's default, what mcap's Writer uses


def blade_names(n_blades: int) -> list:
    """Joint names blade_00 .. blade_NN (zero-padded to the width of the largest index)."""
    width = max(2, len(str(n_blades - 1)))
    return [f"blade_{i:0{width}d}" for i in range(n_blades)]


BENDING, TORSION = "bending", "torsion"       # a bending-torsion run's joint suffixes


def joint_names(n_blades: int, bending: bool = False) -> list:
    """/blade_states joints: blade_NN (torsion), or for bending and torsion blade_NN/bending of
    every blade then blade_NN/torsion of every blade (the model's motion-major order)."""
    names = blade_names(n_blades)
    if not bending:
        return names
    return [f"{n}/{BENDING}" for n in names] + [f"{n}/{TORSION}" for n in names]


def split_joints(names) -> tuple:
    """(blade names, bending: bool) of a /blade_states joint list (joint_names' inverse).
    ValueError for a list that is neither layout."""
    names = list(names)
    n = len(names) // 2
    if names and all("/" not in x for x in names):
        return names, False
    blades = [x.removesuffix(f"/{BENDING}") for x in names[:n]]
    if (len(names) == 2 * n and names[:n] == [f"{b}/{BENDING}" for b in blades]
            and names[n:] == [f"{b}/{TORSION}" for b in blades]):
        return blades, True
    raise ValueError(f"joints {names[:4]}...: neither blade_NN nor blade_NN/bending, "
                     "blade_NN/torsion")


def bending_units(scales) -> dict:
    """A bending-torsion run's /blade_states units (conventions.Scales): bending position in
    h/c, or m (h c) with [scales]; its rate 1/s or m/s; the lift C_L or N/m; factor: h/c ->
    the position unit.  The torsion joints keep rad, rad/s and the moment unit."""
    dimensional = scales.dimensional
    return {"position": scales.bending_unit, "velocity": "m/s" if dimensional else "1/s",
            "effort": scales.lift_unit, "factor": scales.bending_factor}


def bending_channel_metadata(bending: dict) -> dict:
    """The /blade_states channel metadata a bending-torsion run adds (effort_unit stays the
    torsion joints' moment unit)."""
    return {"joints": "blade_NN/bending of every blade, then blade_NN/torsion",
            "position_unit": f"{BENDING}: {bending['position']}, {TORSION}: rad",
            "velocity_unit": f"{BENDING}: {bending['velocity']}, {TORSION}: rad/s",
            "bending_position_unit": bending["position"],
            "bending_velocity_unit": bending["velocity"],
            "bending_effort_unit": bending["effort"],
            "bending_effort": "aerodynamic lift, positive +y (towards the next blade)"}


def bending_arrays(bending: dict, angle, velocity, moment, h, h_velocity, lift) -> list:
    """[position, velocity, effort] (n, 2N) of a bending-torsion block: bending in h/c, 1/s
    and the lift unit (the record's) scaled to bending_units', then the torsion."""
    f = float(bending["factor"])
    return [np.concatenate([np.asarray(h, float) * f, np.asarray(angle, float)], axis=1),
            np.concatenate([np.asarray(h_velocity, float) * f, np.asarray(velocity, float)],
                           axis=1),
            np.concatenate([np.asarray(lift, float), np.asarray(moment, float)], axis=1)]


def to_ns(time_s) -> np.ndarray:
    """Simulated seconds -> int64 nanoseconds (MCAP log time and header stamp)."""
    t = np.atleast_1d(np.asarray(time_s, dtype=float))
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError("times must be finite and >= 0 s (MCAP times are unsigned)")
    return np.rint(t * 1e9).astype(np.int64)


def channel_metadata(topic: Topic, moment_unit: str, extra: dict | None = None) -> dict:
    """A channel's metadata (MCAP and the live Foxglove view alike): offered QoS, type hash,
    the moment unit of /blade_states."""
    metadata = {"offered_qos_profiles": qos_yaml([topic.qos]),
                "topic_type_hash": topic.schema.type_hash}
    if topic.name == TOPIC_BLADES:
        metadata["effort_unit"] = moment_unit
    metadata.update(extra or {})
    return metadata


def damping_message(labels, damping, frequency) -> bytes:
    """A /modal_damping (or /modal_damping_eig) message: d and omega/omega_0 per mode."""
    d = np.asarray(damping, dtype=float).ravel()
    f = np.asarray(frequency, dtype=float).ravel()
    if not len(labels) == d.size == f.size:
        raise ValueError("labels, damping and frequency must have the same length")
    return encode_float64_multiarray(modal_layout(labels), np.concatenate([d, f]))


def diagnostics_message(t_ns: int, statuses) -> bytes:
    """A /diagnostics message of ``statuses`` stamped t_ns."""
    return encode_diagnostic_array(t_ns, FRAME_ID, statuses)


def config_json(config: dict) -> str:
    """The /rotor_config text: JSON (NaN as null)."""
    return json.dumps(_jsonable(config), allow_nan=False)


def metadata_strings(values: dict) -> dict:
    """MCAP metadata needs str -> str: strings as-is, anything else as JSON (NaN -> null)."""
    return {str(k): v if isinstance(v, str) else json.dumps(_jsonable(v), allow_nan=False)
            for k, v in values.items()}


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


# ---------------------------------------------------------------- diagnostics policy

@dataclass(frozen=True)
class DampingThresholds:
    """Levels from the least damping d (largest d; d > 0 unstable, the paper's eq. 8).

    ERROR if d >= error_at, WARN if d > error_at - warn_margin, else OK.
    """

    error_at: float = 0.0
    warn_margin: float = 0.005

    @property
    def warn_at(self) -> float:
        return self.error_at - self.warn_margin

    def level(self, d: float) -> int:
        if not np.isfinite(d):
            return STALE
        if d >= self.error_at:
            return ERROR
        return WARN if d > self.warn_at else OK


def assess_damping(source: str, labels, damping, frequency,
                   thresholds: DampingThresholds = DampingThresholds()) -> DiagnosticStatus:
    """DiagnosticStatus of one set of modes (``source`` e.g. 'identified' or 'eigen')."""
    d = np.asarray(damping, dtype=float)
    f = np.asarray(frequency, dtype=float)
    name = f"{HARDWARE_ID}: modal damping ({source})"
    finite = np.flatnonzero(np.isfinite(d))
    common = [("error_at", f"{thresholds.error_at:.6g}"), ("warn_at", f"{thresholds.warn_at:.6g}")]
    if finite.size == 0:
        return DiagnosticStatus(STALE, name, "no finite damping estimate", HARDWARE_ID,
                                tuple(common))
    j = finite[np.argmax(d[finite])]
    level = thresholds.level(d[j])
    verdict = {OK: "stable", WARN: "low damping margin", ERROR: "UNSTABLE (flutter)"}[level]
    values = [("least_damping", f"{d[j]:.6g}"), ("least_damped_mode", str(labels[j])),
              ("least_damped_frequency", f"{f[j]:.6g}"), *common]
    values += [(f"damping[{label}]", f"{x:.6g}") for label, x in zip(labels, d)]
    return DiagnosticStatus(level, name, f"{verdict}: d = {d[j]:+.4g} ({labels[j]})",
                            HARDWARE_ID, tuple(values))


# ---------------------------------------------------------------- signals

class _SignalFinisher:
    """On SIGINT/SIGTERM finish the file at a safe point, then hand the signal on.

    A signal arriving inside a write is deferred to the end of that write.  After finishing,
    a Python handler that was installed before (SIGINT: KeyboardInterrupt) is called; for a
    default action SystemExit(128 + signum) is raised so ``finally`` blocks still run.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, finish):
        self._finish = finish
        self._depth = 0
        self._pending = None
        self._previous = {}
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in self.SIGNALS:
            previous = signal.getsignal(sig)
            if previous in (signal.SIG_IGN, None):
                continue
            self._previous[sig] = previous
            signal.signal(sig, self._handle)

    def restore(self):
        for sig, previous in self._previous.items():
            signal.signal(sig, previous)
        self._previous = {}

    @contextmanager
    def busy(self):
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            if self._depth == 0 and self._pending is not None:
                pending, self._pending = self._pending, None
                self._fire(*pending)

    def _handle(self, signum, frame):
        if self._depth:
            self._pending = (signum, frame)
        else:
            self._fire(signum, frame)

    def _fire(self, signum, frame):
        previous = self._previous.get(signum, signal.SIG_DFL)
        self.restore()
        self._finish()
        if callable(previous):
            previous(signum, frame)
        else:
            raise SystemExit(128 + signum)


# ---------------------------------------------------------------- MCAP records

_MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = 31          # opcode (1) + length (8) + channel (2) + sequence (4) + 2 times (16)
_MESSAGE_DTYPE_CACHE = {}


def _message_dtype(size: int) -> np.dtype:
    """One MCAP Message record with a ``size``-byte body as a packed numpy record."""
    if size not in _MESSAGE_DTYPE_CACHE:
        _MESSAGE_DTYPE_CACHE[size] = np.dtype([
            ("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
            ("log_time", "<u8"), ("publish_time", "<u8"), ("data", "u1", (size,))])
    return _MESSAGE_DTYPE_CACHE[size]


class _DiskFile:
    """An unbuffered file whose write() writes everything or raises: what a failed write
    (a full disk) leaves is known to the byte, so the writer can cut the file back to its last
    complete record (a buffered file keeps half a chunk in its buffer and writes it later)."""

    def __init__(self, raw):
        self._raw = raw

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        done = 0
        while done < len(view):
            n = self._raw.write(view[done:])
            if not n:
                raise OSError(28, "No space left on device (short write)", self._raw.name)
            done += n
        return done

    def tell(self) -> int:
        return self._raw.tell()

    def seek(self, offset, whence=0) -> int:
        return self._raw.seek(offset, whence)

    def truncate(self, size=None) -> int:
        return self._raw.truncate(size)

    def flush(self):
        pass

    def close(self):
        self._raw.close()

    @property
    def closed(self) -> bool:
        return self._raw.closed


class _ChunkedWriter:
    """The subset of ``mcap.writer.Writer`` that TelemetryWriter uses, writing the same bytes
    (same chunk boundaries, records, indexes, statistics and summary; tests/test_telemetry.py
    compares the files), plus ``add_fixed_messages``: a whole block of equal-size messages of
    one channel as one numpy array of Message records, split into chunks by arithmetic.

    mcap's Writer costs ~4-5 us per message in Python (a Message object, struct packs, a
    BytesIO write and an index tuple each); here a block costs a few numpy copies and the
    compression of its chunks."""

    def __init__(self, stream, chunk_size: int, compression: CompressionType,
                 level: int = ZSTD_LEVEL):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        if compression == CompressionType.ZSTD:
            import zstandard
            # zstandard.compress(data) is ZstdCompressor(level=3).compress(data) (what mcap's
            # Writer calls), without a new compression context per chunk
            self._compress = zstandard.ZstdCompressor(level=level).compress
            self._compression_name = "zstd"
        elif compression == CompressionType.LZ4:
            import lz4.frame
            self._compress, self._compression_name = lz4.frame.compress, "lz4"
        else:
            self._compress, self._compression_name = None, ""
        self._schemas, self._channels = {}, {}
        # the chunk indexes of the summary, compact: 8 integers per chunk and (chunk, channel,
        # offset) per message index (a ChunkIndex object is ~1.3 kB: 9 MB at 7000 chunks)
        self._chunk_fields, self._index_offsets = array("Q"), array("Q")
        self._metadata_indexes = []
        self._counts = {}                    # channel -> messages (order of first message)
        self._message_count = self._chunk_count = 0
        self.lost_messages = 0               # messages of chunks a failed write dropped
        self.good = 0                        # end of the last record known to be on disk
        self._start_time = self._end_time = 0
        self._reset_chunk()

    # ------------------------------------------------------------ chunk in progress
    def _reset_chunk(self):
        self._pieces, self._size = [], 0
        self._index = {}                     # channel -> [(log times, offsets)] arrays
        self._n_chunk = 0
        self._chunk_start = self._chunk_end = 0

    def _append(self, data: bytes):
        self._pieces.append(data)
        self._size += len(data)

    def _note_messages(self, channel: int, log_times: np.ndarray, offsets: np.ndarray):
        lo, hi = int(log_times.min()), int(log_times.max())
        if self._n_chunk == 0:
            self._chunk_start, self._chunk_end = lo, hi
        else:
            self._chunk_start = min(self._chunk_start, lo)
            self._chunk_end = max(self._chunk_end, hi)
        if self._message_count == 0:
            self._start_time, self._end_time = lo, hi
        else:
            self._start_time = min(self._start_time, lo)
            self._end_time = max(self._end_time, hi)
        self._index.setdefault(channel, []).append((log_times, offsets))
        self._counts[channel] = self._counts.get(channel, 0) + log_times.size
        self._n_chunk += log_times.size
        self._message_count += log_times.size

    def _write_record(self, record):
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._stream.write(data)
        return len(data)

    def _finalize_chunk(self):
        """Write the open chunk and its message indexes, then flush: a failed write (a full
        disk) truncates the file back to the chunk's start, leaves the writer as before the
        chunk (its messages are not counted) and raises the OSError."""
        if self._n_chunk == 0:
            return
        start = self._stream.tell()
        saved = (self._chunk_count, len(self._chunk_fields), len(self._index_offsets))
        try:
            self._write_chunk()
            self._stream.flush()
        except OSError:
            self._rollback(start, saved)
            raise
        self.good = self._stream.tell()

    def _rollback(self, start, saved):
        """Undo a chunk that could not be written (file truncated to `start`)."""
        self._chunk_count = saved[0]
        del self._chunk_fields[saved[1]:]
        del self._index_offsets[saved[2]:]
        for channel, entries in self._index.items():
            self._counts[channel] -= sum(t.size for t, _ in entries)
        self._message_count -= self._n_chunk
        self.lost_messages += self._n_chunk
        self._reset_chunk()
        try:
            self._stream.seek(start)
            self._stream.truncate()
        except OSError:
            pass

    def _write_chunk(self):
        self._chunk_count += 1
        if self._compress:
            data = b"".join(self._pieces)
            crc, pieces = zlib.crc32(data), [self._compress(data)]
        else:                              # the pieces go to the file as they are
            crc, pieces = 0, self._pieces
            for piece in pieces:
                crc = zlib.crc32(piece, crc)
        stored = sum(len(p) for p in pieces)
        name = self._compression_name.encode()
        head = struct.pack("<BQQQQI", Opcode.CHUNK, 8 * 3 + 4 + 4 + len(name) + 8 + stored,
                           self._chunk_start, self._chunk_end, self._size, crc)
        head += struct.pack("<I", len(name)) + name + struct.pack("<Q", stored)
        chunk_offset = self._stream.tell()
        self._stream.write(head)
        for piece in pieces:
            self._stream.write(piece)
        index_start = chunk_offset + len(head) + stored
        offsets, parts, position = {}, [], index_start
        for channel, entries in self._index.items():
            pairs = np.empty((sum(t.size for t, _ in entries), 2), dtype="<u8")
            row = 0
            for t, o in entries:
                pairs[row:row + t.size, 0] = t
                pairs[row:row + t.size, 1] = o
                row += t.size
            body = pairs.tobytes()
            record = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(body), channel,
                                 len(body)) + body
            offsets[channel] = position
            position += len(record)
            parts.append(record)
        self._stream.write(b"".join(parts))
        self._chunk_fields.extend((self._chunk_start, self._chunk_end, chunk_offset,
                                   len(head) + stored, position - index_start, stored,
                                   self._size, len(offsets)))
        for channel, offset in offsets.items():
            self._index_offsets.extend((channel, offset))
        self._reset_chunk()

    def _chunk_indexes(self):
        """The ChunkIndex records, one at a time, from the compact fields."""
        fields, offsets, k = self._chunk_fields, self._index_offsets, 0
        for i in range(0, len(fields), 8):
            start, end, offset, length, index_length, stored, size, n_index = fields[i:i + 8]
            index = {int(offsets[k + 2 * j]): int(offsets[k + 2 * j + 1]) for j in range(n_index)}
            k += 2 * n_index
            yield ChunkIndex(
                message_start_time=start, message_end_time=end, chunk_start_offset=offset,
                chunk_length=length, message_index_offsets=index,
                message_index_length=index_length, compression=self._compression_name,
                compressed_size=stored, uncompressed_size=size)

    # ------------------------------------------------------------ Writer's interface
    def start(self, profile: str = "", library: str = LIBRARY_IDENTIFIER):
        self._stream.write(_MAGIC)
        self._write_record(Header(profile, library))
        self.good = self._stream.tell()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        builder = RecordBuilder()
        schema.write(builder)
        self._append(builder.end())
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict = {}) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=metadata)
        self._channels[channel.id] = channel
        builder = RecordBuilder()
        channel.write(builder)
        self._append(builder.end())
        return channel.id

    def add_metadata(self, name: str, data: dict):
        offset = self._stream.tell()
        length = self._write_record(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))
        self.good = self._stream.tell()

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0):
        offset = self._size
        self._append(struct.pack("<BQHIQQ", Opcode.MESSAGE, 22 + len(data), channel_id,
                                 sequence, log_time, publish_time) + bytes(data))
        self._note_messages(channel_id, np.array([log_time], np.uint64),
                            np.array([offset], np.uint64))
        if self._size > self._chunk_size:
            self._finalize_chunk()

    def add_fixed_messages(self, channel_id: int, records: np.ndarray, reused: bool = False):
        """Message records built with ``_message_dtype`` (log_time filled in), in order;
        the same bytes and chunk boundaries as one add_message per row.  reused: the caller
        will overwrite ``records`` (a reused buffer), so what stays in the open chunk is
        copied (at most one chunk)."""
        size = records.dtype.itemsize
        flat = records.view(np.uint8).reshape(-1)
        log_times = records["log_time"]
        i, n = 0, records.size
        while i < n:
            # the chunk is finished after the first message that takes it past chunk_size
            room = self._chunk_size - self._size
            take = min(n - i, max(room // size + 1, 1))
            if take:
                offsets = self._size + size * np.arange(take, dtype=np.uint64)
                self._append(flat[i * size:(i + take) * size])
                self._note_messages(channel_id, log_times[i:i + take], offsets)
                i += take
            if self._size > self._chunk_size:
                self._finalize_chunk()
        if reused:
            self._pieces = [bytes(p) if isinstance(p, np.ndarray) else p for p in self._pieces]
            self._index = {ch: [(t.copy(), o) for t, o in entries]
                           for ch, entries in self._index.items()}

    def finish(self):
        self._finalize_chunk()
        self._write_record(DataEnd(0))
        summary_start = self._stream.tell()
        builder = RecordBuilder()
        groups = []

        def group(opcode, records):
            start = builder.count
            for record in records:
                record.write(builder)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + start,
                                        group_length=builder.count - start))

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=dict(self._counts), chunk_count=self._chunk_count,
            message_count=self._message_count, metadata_count=len(self._metadata_indexes),
            message_start_time=self._start_time, message_end_time=self._end_time,
            schema_count=len(self._schemas))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes())
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + builder.count
        for record in groups:
            record.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20,
                                     summary_start if summary else 0, offset_start), crc)
        self._stream.write(summary)
        self._write_record(Footer(summary_start=summary_start if summary else 0,
                                  summary_offset_start=offset_start, summary_crc=crc))
        self._stream.write(_MAGIC)


def tip_timing_messages(layout, once_per_rev_s, toa_s, deflection_um,
                        first_revolution: int = 0) -> list:
    """[(topic, t_ns, CDR bytes)] of revolutions of tip-timing data (pulses (R + 1,) s, arrival
    times and deflections (R, P, N), ``layout`` = ros2_schemas.tip_timing_layout): per
    revolution /tip_timing/once_per_rev, /toa, /deflection, stamped at its end (the MCAP's, the
    live Foxglove view's and the ROS node's messages alike)."""
    pulses = np.asarray(once_per_rev_s, dtype=float)
    toa = np.asarray(toa_s, dtype=float)
    defl = np.asarray(deflection_um, dtype=float)
    (_, p, _), (_, n, _) = layout
    shape = (pulses.size - 1, p, n)
    if toa.shape != shape or defl.shape != shape:
        raise ValueError(f"once_per_rev_s (R + 1,), toa_s and deflection_um (R, {p}, {n}) "
                         f"expected; got {pulses.shape}, {toa.shape}, {defl.shape}")
    opr = once_per_rev_layout()
    out = []
    for i, t_ns in enumerate(to_ns(pulses[1:]) if shape[0] else []):
        t_ns = int(t_ns)
        out += [(TOPIC_TT_ONCE_PER_REV, t_ns, encode_float64_multiarray(
                    opr, [pulses[i], pulses[i + 1], float(first_revolution + i)])),
                (TOPIC_TT_TOA, t_ns, encode_float64_multiarray(layout, toa[i].ravel())),
                (TOPIC_TT_DEFLECTION, t_ns, encode_float64_multiarray(layout, defl[i].ravel()))]
    return out


# ---------------------------------------------------------------- writer

class TelemetryWriter:
    """Write a run to an MCAP file block by block; memory stays bounded by one chunk.

    Use as a context manager (or call ``close()``).  The file is created exclusively:
    ``FileExistsError`` if it exists unless ``overwrite=True``.  While open, SIGINT/SIGTERM
    finish the file before the signal takes effect (``handle_signals=False`` to opt out).
    ``thresholds`` (those used for the /diagnostics statuses) are recorded in the results
    metadata so that a replay draws the same limits.  ``compression_level`` (zstd only; 3 is
    mcap's Writer): level 1 compresses these messages as well (ratio 1.93 vs 1.93) about 5
    times faster, which is what the streaming run uses.
    """

    def __init__(self, path, n_blades: int, *, moment_unit: str, params: dict | None = None,
                 overwrite: bool = False, compression: str = "zstd",
                 compression_level: int = ZSTD_LEVEL, chunk_size: int = 1 << 20,
                 thresholds: DampingThresholds = DampingThresholds(),
                 handle_signals: bool = True, tip_timing: dict | None = None,
                 rotor_config: str | None = None, bending: dict | None = None):
        if compression not in COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(COMPRESSION)}")
        if compression == "zstd" and not -7 <= compression_level <= 22:
            raise ValueError(f"compression_level must be in -7..22, got {compression_level}")
        self.path = Path(path)
        self.names = blade_names(n_blades)
        self.bending = bending
        self._encoder = JointStateEncoder(joint_names(n_blades, bending is not None), FRAME_ID)
        try:
            self._file = _DiskFile(open(self.path, "wb" if overwrite else "xb", buffering=0))
        except FileExistsError:
            raise FileExistsError(f"{self.path} exists; refusing to overwrite it "
                                  "(pass overwrite=True to replace it)") from None
        self._writer = _ChunkedWriter(self._file, chunk_size, COMPRESSION[compression],
                                      level=compression_level)
        self._writer.start(profile="ros2", library=LIBRARY)
        self._results = {"moment_unit": moment_unit, "n_blades": n_blades,
                         "thresholds": asdict(thresholds)}
        if bending is not None:
            self._results["bending"] = {k: v for k, v in bending.items() if k != "factor"}
        self._schema_ids = {}
        self._channels = {name: self._register(topic, moment_unit, self._blade_extra(name))
                          for name, topic in TOPICS.items()}
        self._sequence = dict.fromkeys(TOPICS, 0)
        self._tip_timing = None
        if tip_timing is not None:
            self._start_tip_timing(tip_timing)
        if rotor_config is not None:
            self._channels[TOPIC_CONFIG] = self._register(CONFIG_TOPIC, moment_unit)
            self._sequence[TOPIC_CONFIG] = 0
        self._last_state_ns = -1
        self._records = None                 # reused Message-record buffer (_state_records)
        self.message_count = 0
        self.closed = False
        self.failure = None                  # the OSError a full disk ended the file with
        self._writer.add_metadata(METADATA_PARAMS, metadata_strings(params or {}))
        if tip_timing is not None:
            self._writer.add_metadata(METADATA_TIP_TIMING, metadata_strings(tip_timing))
        self._signals = _SignalFinisher(self.close) if handle_signals else None
        if rotor_config is not None:
            self._add(TOPIC_CONFIG, 0, encode_string(rotor_config))

    def _blade_extra(self, name: str) -> dict | None:
        """None (torsion: the channels as before), or the bending joints' units."""
        if self.bending is None or name != TOPIC_BLADES:
            return None
        return bending_channel_metadata(self.bending)

    def _register(self, topic: Topic, moment_unit: str, extra: dict | None = None) -> int:
        schema_id = self._schema_ids.get(topic.schema.name) if extra is not None else None
        if schema_id is None:
            schema_id = self._writer.register_schema(topic.schema.name, "ros2msg",
                                                     topic.schema.definition.encode())
            self._schema_ids.setdefault(topic.schema.name, schema_id)
        return self._writer.register_channel(topic.name, "cdr", schema_id,
                                             channel_metadata(topic, moment_unit, extra))

    def _start_tip_timing(self, tip_timing: dict):
        """Register the tip-timing channels (after the others: their ids are unchanged)."""
        try:
            probes = [float(a) for a in tip_timing["probes_deg"]]
            n_blades = int(tip_timing["n_blades"])
        except (KeyError, TypeError, ValueError):
            raise ValueError("tip_timing needs probes_deg (deg) and n_blades") from None
        if n_blades != len(self.names):
            raise ValueError(f"tip_timing has {n_blades} blades, the run {len(self.names)}")
        self._tip_timing = tip_timing_layout(probes, self.names)
        for name, topic in TIP_TIMING_TOPICS.items():
            self._channels[name] = self._register(topic, "", TIP_TIMING_CHANNEL_METADATA[name])
            self._sequence[name] = 0

    @contextmanager
    def _writing(self):
        if self.closed:
            raise RuntimeError(f"{self.path} is closed")
        if self._signals is None:
            yield
        else:
            with self._signals.busy():
                yield

    def _add(self, topic: str, t_ns: int, data):
        self._writer.add_message(self._channels[topic], t_ns, data, t_ns, self._sequence[topic])
        self._sequence[topic] += 1
        self.message_count += 1

    def write_states(self, time_s, angle, velocity, moment, bending=None,
                     bending_velocity=None, lift=None):
        """One block of blade states: time (n,), angle/velocity/moment (n, n_blades); a
        bending-torsion writer (bending=units) also takes bending (h/c), its rate (1/s) and
        the lift (its unit) and writes them as the blade_NN/bending joints."""
        t_ns = to_ns(time_s)
        if np.any(np.diff(t_ns) < 0) or t_ns[0] < self._last_state_ns:
            raise ValueError("blade-state times must not decrease")
        shape = (t_ns.size, len(self.names))
        arrays = [np.asarray(a, dtype=float) for a in (angle, velocity, moment)]
        if any(a.shape != shape for a in arrays):
            raise ValueError(f"angle, velocity and moment must have shape {shape}")
        if (self.bending is None) != (bending is None):
            raise ValueError("bending states go to a bending-torsion writer (bending=units) "
                             "and only there")
        if self.bending is not None:
            extra = [np.asarray(a, dtype=float) for a in (bending, bending_velocity, lift)]
            if any(a.shape != shape for a in extra):
                raise ValueError(f"bending, bending_velocity and lift must have shape {shape}")
            arrays = bending_arrays(self.bending, *arrays, *extra)
        with self._writing():
            self._writer.add_fixed_messages(self._channels[TOPIC_BLADES],
                                            self._state_records(t_ns, arrays), reused=True)
            self._sequence[TOPIC_BLADES] += t_ns.size
            self.message_count += t_ns.size
            self._last_state_ns = int(t_ns[-1])

    def _state_records(self, t_ns, arrays) -> np.ndarray:
        """MCAP Message records of a block of JointState messages, CDR bodies included, in a
        buffer reused from block to block (the constant fields, names and frame are filled in
        once; a fresh multi-MB array per block costs its page faults again)."""
        enc, m = self._encoder, t_ns.size
        if self._records is None or self._records.size < m:
            rec = np.empty(max(m, 1), dtype=_message_dtype(enc.size))
            rec["opcode"] = Opcode.MESSAGE
            rec["length"] = 22 + enc.size
            rec["channel"] = self._channels[TOPIC_BLADES]
            rec["data"] = enc.template
            self._records = rec
        rec = self._records[:m]
        seq = self._sequence[TOPIC_BLADES]
        rec["sequence"] = np.arange(seq, seq + m, dtype=np.int64) & 0xFFFFFFFF
        rec["log_time"] = t_ns
        rec["publish_time"] = t_ns
        body = rec["data"]
        sec, nanosec = np.divmod(t_ns, 1_000_000_000)
        body[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(m, 4)
        body[:, 8:12] = nanosec.astype("<u4").view(np.uint8).reshape(m, 4)
        width = 8 * enc.n
        for offset, values in zip(enc.offsets, arrays):
            body[:, offset:offset + width] = np.ascontiguousarray(values, "<f8").view(np.uint8)
        return rec

    def write_damping(self, time_s: float, labels, damping, frequency, *, eig: bool = False):
        """Modal damping d and frequency per mode on /modal_damping (or /modal_damping_eig)."""
        data = damping_message(labels, damping, frequency)
        with self._writing():
            self._add(TOPIC_DAMPING_EIG if eig else TOPIC_DAMPING, int(to_ns(time_s)[0]), data)

    def write_diagnostics(self, time_s: float, statuses):
        """A DiagnosticArray of ``statuses`` (see ``assess_damping``) on /diagnostics."""
        t_ns = int(to_ns(time_s)[0])
        with self._writing():
            self._add(TOPIC_DIAGNOSTICS, t_ns, diagnostics_message(t_ns, statuses))

    def write_tip_timing(self, once_per_rev_s, toa_s, deflection_um, first_revolution: int = 0):
        """Revolutions of tip-timing data: pulses (R + 1,) s, arrival times and deflections
        (R, P, N); one message per revolution on each tip-timing topic, stamped at its end."""
        if self._tip_timing is None:
            raise RuntimeError("tip timing is off for this file (TelemetryWriter(tip_timing=...))")
        messages = tip_timing_messages(self._tip_timing, once_per_rev_s, toa_s, deflection_um,
                                       first_revolution)
        with self._writing():
            for topic, t_ns, data in messages:
                self._add(topic, t_ns, data)

    def set_results(self, **results):
        """Results stored at close in metadata ``detune_sim.results`` (JSON values)."""
        self._results.update(results)

    def close(self):
        """Finish the MCAP (summary, indexes, footer); idempotent."""
        if self.closed:
            return
        with self._signals.busy() if self._signals else nullcontext():
            self.closed = True
            try:
                self._writer.add_metadata(METADATA_RESULTS, metadata_strings(self._results))
                self._writer.finish()
            except OSError as exc:
                # a full disk: the chunks written so far stay (a half-written summary goes);
                # without a summary a streaming reader reads them, `detune-sim repair`
                # indexes them
                self.failure = exc
                try:
                    self._file.seek(self._writer.good)
                    self._file.truncate()
                except OSError:
                    pass
            finally:
                try:
                    self._file.close()
                except OSError as exc:
                    self.failure = getattr(self, "failure", None) or exc
        if self._signals is not None:
            self._signals.restore()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ---------------------------------------------------------------- whole record

def tip_timing_metadata(data) -> dict:
    """What TelemetryWriter(tip_timing=...) records of a tiptiming.TipTimingData."""
    return {**data.config, "probes_deg": [float(a) for a in data.probes_deg],
            "n_blades": data.n_blades, "omega_0_rad_s": data.omega_0_rad_s,
            "radius_m": data.radius_m, "reference_rad": data.reference_rad}


def _events(record, writer: TelemetryWriter, thresholds: DampingThresholds,
            tip_timing=None) -> list:
    """Low-rate messages of a record as (time_s, order, write call), sorted by time."""
    t0, t1 = float(record.time_s[0]), float(record.time_s[-1])
    eig = record.modes_eig
    eig_args = ([m.label for m in eig], [m.damping for m in eig], [m.frequency for m in eig])
    eig_status = [assess_damping("eigen", *eig_args, thresholds)] if eig else []
    events = []
    if eig:
        events += [(t, 0, partial(writer.write_damping, t, *eig_args, eig=True)) for t in {t0, t1}]
        events.append((t0, 1, partial(writer.write_diagnostics, t0, eig_status)))
    if record.track is not None:
        tr = record.track
        windows = [(float(t), list(tr.labels), tr.damping[i], tr.frequency[i])
                   for i, t in enumerate(np.asarray(tr.time_s, dtype=float))]
    elif record.modes_identified:       # no track: the whole-run estimate at the end
        ident = record.modes_identified
        windows = [(t1, [m.label for m in ident], [m.damping for m in ident],
                    [m.frequency for m in ident])]
    else:
        windows = []
    for t, labels, d, f in windows:
        status = assess_damping("identified", labels, d, f, thresholds)
        events.append((t, 2, partial(writer.write_damping, t, labels, d, f)))
        events.append((t, 3, partial(writer.write_diagnostics, t, [status, *eig_status])))
    if tip_timing is not None:
        tt = tip_timing
        events += [(float(tt.once_per_rev_s[i + 1]), 4, partial(
            writer.write_tip_timing, tt.once_per_rev_s[i:i + 2], tt.toa_s[i:i + 1],
            tt.deflection_um[i:i + 1], first_revolution=i)) for i in range(tt.revolutions)]
    return sorted(events, key=lambda e: e[:2])


def write_mcap(record, path, *, overwrite: bool = False, block: int = 10_000,
               thresholds: DampingThresholds = DampingThresholds(), tip_timing=None,
               **writer_options) -> Path:
    """Write a SimulationRecord to ``path``, all topics merged in time order.

    /modal_damping gets the track windows, or without a track the whole-run identified modes
    at the last time; /diagnostics an eigen status at t0 and [identified, eigen] per window.
    tip_timing: a tiptiming.TipTimingData of the record (adds the /tip_timing topics).
    """
    t = np.asarray(record.time_s, dtype=float)
    if t.size == 0:
        raise ValueError("the record has no time steps")
    bending = None
    if record.bending is not None:
        from ..conventions import Scales
        scales = Scales(**record.params["scales"]) if record.params.get("scales") else Scales()
        bending = bending_units(scales)
    with TelemetryWriter(path, record.n_blades, moment_unit=record.moment_unit,
                         params=record.params, overwrite=overwrite, thresholds=thresholds,
                         tip_timing=None if tip_timing is None else tip_timing_metadata(tip_timing),
                         bending=bending, **writer_options) as writer:
        writer.set_results(root_locus=record.root_locus,
                           modes_eig=[asdict(m) for m in record.modes_eig],
                           modes_identified=[asdict(m) for m in record.modes_identified])
        events = _events(record, writer, thresholds, tip_timing)
        positions = [int(np.searchsorted(t, e[0], "right")) for e in events]
        k = start = 0
        for stop in sorted(set(range(block, t.size, block)) | set(positions) | {t.size}):
            while k < len(events) and positions[k] <= start:
                events[k][2]()
                k += 1
            if stop > start:
                more = () if bending is None else (
                    record.bending[start:stop], record.bending_velocity[start:stop],
                    record.lift[start:stop])
                writer.write_states(t[start:stop], record.angle[start:stop],
                                    record.velocity[start:stop], record.moment[start:stop],
                                    *more)
                start = stop
        for _, _, write in events[k:]:
            write()
    return writer.path
