"""Read detune_sim MCAP files back: summary, conversion to Rerun, raw messages for ROS replay.

Damaged files never surface as raw tracebacks: an unreadable file raises ``TelemetryFileError``
(one line), a readable MCAP without the detune_sim layout ``TelemetryFormatError``; a truncated
or partly corrupted file yields what is readable, and says so in ``ReplaySummary.problem`` and
a ``TelemetryRecoveryWarning``.
"""
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from .mcap_writer import (METADATA_PARAMS, METADATA_RESULTS, METADATA_TIP_TIMING, TIP_TIMING_TOPICS,
                          TOPIC_BLADES, TOPIC_DAMPING, TOPIC_DAMPING_EIG, TOPIC_TT_DEFLECTION,
                          TOPIC_TT_ONCE_PER_REV, TOPIC_TT_TOA, TOPICS, DampingThresholds,
                          split_joints)
from .ros2_schemas import (decode_float64_multiarrays, decode_joint_states, modal_labels,
                           parse_qos_yaml, tip_timing_labels)

MAGIC = b"\x89MCAP0\r\n"


class TelemetryFileError(Exception):
    """The file cannot be read as MCAP at all."""


class TelemetryFormatError(TelemetryFileError):
    """A readable MCAP that lacks what detune_sim needs (topics, types, encodings)."""


class TelemetryRecoveryWarning(UserWarning):
    """Part of a damaged file was read; the message says what was lost."""


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no detail"
    return f"{type(exc).__name__}: {text[:160]}"


@dataclass
class TopicInfo:
    topic: str
    schema_name: str
    schema_encoding: str
    message_encoding: str
    message_count: int
    qos: list = field(default_factory=list)      # [ros2_schemas.QosProfile]
    metadata: dict = field(default_factory=dict)


@dataclass
class ReplaySummary:
    """What an MCAP holds; ``problem`` is None for an intact file."""

    path: Path
    topics: dict
    message_count: int
    start_ns: int | None
    end_ns: int | None
    params: dict          # metadata 'detune_sim' (strings)
    results: dict         # metadata 'detune_sim.results' (strings, JSON)
    problem: str | None = None

    @property
    def start_s(self):
        return None if self.start_ns is None else self.start_ns * 1e-9

    @property
    def end_s(self):
        return None if self.end_ns is None else self.end_ns * 1e-9

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None else (self.end_ns - self.start_ns) * 1e-9

    def run_status(self) -> str | None:
        """'interrupted ...' / 'complete ...' from a detune-sim run's results, else None."""
        flag = _json(self.results, "interrupted")
        if flag is None:
            return None
        span = _json(self.results, "span_tau") or [0.0, float("nan")]
        asked = _json(self.results, "duration_tau_requested")
        asked = float("nan") if asked is None else asked
        if flag:
            return (f"interrupted: simulated tau {span[0]:g} to {span[1]:.6g} of {asked:.6g} "
                    "requested (interrupted: true)")
        return f"complete: tau {span[0]:g} to {span[1]:.6g}"

    def layout_problems(self) -> list:
        """Differences from the detune_sim topic layout (missing topics, other types)."""
        problems = []
        for name, topic in TOPICS.items():
            info = self.topics.get(name)
            if info is None:
                problems.append(f"no {name} topic")
            elif (info.schema_name, info.schema_encoding, info.message_encoding) != (
                    topic.schema.name, "ros2msg", "cdr"):
                problems.append(f"{name} is {info.schema_name} ({info.schema_encoding}/"
                                f"{info.message_encoding}), expected {topic.schema.name} "
                                "(ros2msg/cdr)")
        return problems

    def __str__(self):
        """A short aligned table: the file, its topics, the run's parameters one line each
        (lists and nested values summarised, long ones cut), the verdict and the run status."""
        lines = [f"{self.path}: {self.message_count} messages, "
                 f"{self.duration_s:.6g} s simulated"]
        rows = []
        for info in self.topics.values():
            qos = info.qos[0] if info.qos else None
            rows.append((info.topic, info.schema_name, str(info.message_count),
                         f"{qos.reliability}/{qos.durability}/{qos.history} {qos.depth}"
                         if qos else "-"))
        if rows:
            rows.insert(0, ("topic", "type", "messages", "QoS"))
            w = [max(len(r[i]) for r in rows) for i in range(3)]
            lines += [f"  {a:<{w[0]}}  {b:<{w[1]}}  {c:>{w[2]}}  {d}" for a, b, c, d in rows]
        params = ordered_params(self.params)
        if params:
            width = max(len(k) for k in params)
            lines.append("  parameters:")
            room = max(40, LINE_WIDTH - 6 - width)
            lines += [f"    {k:<{width}}  {short_value(v, room)}" for k, v in params.items()]
        verdict = _verdict(_json(self.results, "summary"))
        if verdict:
            lines.append(f"  verdict: {verdict}")
        run = self.run_status()
        if run:
            lines.append(f"  RUN: {run}")
        if self.problem:
            lines.append(f"  PROBLEM: {self.problem}")
        return "\n".join(lines)


PARAM_WIDTH = 96          # a parameter's value: at most this many characters by default
LINE_WIDTH = 100          # the summary's parameter lines: at most this wide (values cut with …)
FIRST = ("case", "mach", "k", "excitation", "duration_tau", "duration_tau_requested", "dt_tau",
         "spacing_detuning", "freq_detuning", "model")


def ordered_params(params: dict) -> dict:
    """The parameters a reader looks for first, then the rest in the file's order."""
    head = {k: params[k] for k in FIRST if k in params}
    return {**head, **{k: v for k, v in params.items() if k not in head}}


def _num(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def short_value(v, limit: int = PARAM_WIDTH) -> str:
    """One short cell for a parameter's value (JSON text is parsed first): numbers to 4
    significant digits, lists as 'n × v' / 'a, b alternating (n values)' / 'a .. b (n values)',
    lists of records as 'n entries', dicts as 'key: value; ...', text cut with '…'."""
    if isinstance(v, str):
        try:
            parsed = json.loads(v)
        except ValueError:
            parsed = v
        if not isinstance(parsed, str):
            return short_value(parsed, limit)
        text = v
    elif isinstance(v, bool) or v is None:
        text = json.dumps(v)
    elif isinstance(v, (int, float)):
        text = _num(v)
    elif isinstance(v, (list, tuple)):
        nums = [x for x in v if isinstance(x, (int, float)) and not isinstance(x, bool)]
        if not v:
            text = "none"
        elif all(isinstance(x, dict) for x in v):
            text = f"{len(v)} entries"
        elif len(v) > 3 and len(nums) == len(v):
            if len(set(nums)) == 1:
                text = f"{len(v)} × {_num(nums[0])}"
            elif len(set(nums[0::2])) == 1 and len(set(nums[1::2])) == 1:
                text = f"{_num(nums[0])}, {_num(nums[1])} alternating ({len(v)} values)"
            elif len(set(nums[1:])) == 1:
                text = f"{_num(nums[0])}, then {len(v) - 1} × {_num(nums[1])}"
            else:
                text = f"{_num(min(nums))} .. {_num(max(nums))} ({len(v)} values)"
        else:
            text = ", ".join(short_value(x, 30) for x in v)
    elif isinstance(v, dict):
        text = "; ".join(f"{k}: {short_value(x, 40)}" for k, x in v.items())
    else:
        text = str(v)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _verdict(summary) -> str | None:
    """'UNSTABLE: least-stable beta=-60/2, d = +1.012e-03 (model)' from a run's summary."""
    verdict = (summary or {}).get("verdict") if isinstance(summary, dict) else None
    if not verdict:
        return None
    try:
        d = f"{float(verdict['damping_eig']):+.3e}"
    except (KeyError, TypeError, ValueError):
        d = "n/a"
    state = "STABLE" if verdict.get("stable") else "UNSTABLE"
    return f"{state}: least-stable mode {verdict.get('least_stable')}, d = {d} (model; > 0 unstable)"


@dataclass(frozen=True)
class ReplayMessage:
    """One raw CDR message with what a ROS publisher needs (``data`` is the serialized bytes)."""

    topic: str
    schema_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    qos: tuple


def _qos(channel: Channel) -> list:
    try:
        return parse_qos_yaml(channel.metadata.get("offered_qos_profiles", ""))
    except (ValueError, KeyError, TypeError):
        return []


class _Source:
    """One MCAP file: index-based reading when the summary is intact, else a linear scan."""

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.is_file():
            raise TelemetryFileError(f"{self.path}: no such file")
        try:
            size = self.path.stat().st_size
            with open(self.path, "rb") as f:
                head = f.read(len(MAGIC))
                f.seek(max(0, size - len(MAGIC)))
                tail = f.read(len(MAGIC))
        except OSError as exc:
            raise TelemetryFileError(f"{self.path}: cannot read ({exc.strerror})") from None
        if size == 0:
            raise TelemetryFileError(f"{self.path}: empty file")
        if head != MAGIC:
            raise TelemetryFileError(f"{self.path}: not an MCAP file (bad magic bytes)")
        self.summary = self._read_summary() if tail == MAGIC and size > 2 * len(MAGIC) else None
        self.damage = None
        self.lost_chunks = []

    @property
    def problem(self) -> str | None:
        notes = [] if self.summary else ["no summary section (unfinished or truncated file)"]
        if self.lost_chunks:
            notes.append(f"{len(self.lost_chunks)} damaged chunk(s) skipped "
                         f"(first: {self.lost_chunks[0]})")
        return "; ".join(notes + ([self.damage] if self.damage else [])) or None

    def _read_summary(self):
        try:
            with open(self.path, "rb") as f:
                summary = make_reader(f).get_summary()
        except Exception:   # noqa: BLE001 - any parse failure means: scan linearly instead
            return None
        return summary if summary is not None and summary.statistics is not None else None

    def _damaged(self, count: int, exc: BaseException):
        reason = "the file ends inside a record" if isinstance(exc, EndOfFile) else _describe(exc)
        self.damage = f"{count} messages readable, the rest is lost ({reason})"

    def records(self):
        """Schema, Channel, Message and Metadata records in file order.

        A chunk whose data is damaged (CRC, decompression) is skipped; damage to the record
        framing ends the readable part.
        """
        self.lost_chunks, count = [], 0
        wanted = (Schema, Channel, Message, Metadata)
        with open(self.path, "rb") as f:
            try:
                for record in StreamReader(f, emit_chunks=True).records:
                    if isinstance(record, Chunk):
                        try:
                            inner = breakup_chunk(record, validate_crc=True)
                        except Exception as exc:   # noqa: BLE001 - skip this chunk only
                            self.lost_chunks.append(_describe(exc))
                            continue
                        for item in inner:
                            count += isinstance(item, Message)
                            yield item
                    elif isinstance(record, wanted):
                        count += isinstance(record, Message)
                        yield record
            except Exception as exc:   # noqa: BLE001 - a damaged tail ends the readable part
                self._damaged(count, exc)

    def messages(self, topics=None, *, ordered: bool = True):
        """(channel, schema, message); log-time order via the index when ``ordered`` and the
        summary is intact (stops at damage), else file order (skips damaged chunks)."""
        if not ordered or self.summary is None or not self.summary.chunk_indexes:
            yield from self._scanned_messages(topics)
            return
        count = 0
        with open(self.path, "rb") as f:
            try:
                for schema, channel, message in make_reader(f).iter_messages(topics=topics):
                    count += 1
                    yield channel, schema, message
            except Exception as exc:   # noqa: BLE001
                self._damaged(count, exc)

    def _scanned_messages(self, topics):
        schemas, channels = {}, {}
        for record in self.records():
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message) and record.channel_id in channels:
                channel = channels[record.channel_id]
                if topics is None or channel.topic in topics:
                    yield channel, schemas.get(channel.schema_id), record

    def indexed_metadata(self) -> dict | None:
        """Metadata records via the summary's index; None if that fails."""
        try:
            with open(self.path, "rb") as f:
                return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
        except Exception:   # noqa: BLE001 - the caller scans instead
            return None


def _topic_info(channel: Channel, schema, count: int) -> TopicInfo:
    return TopicInfo(channel.topic, schema.name if schema else "",
                     schema.encoding if schema else "", channel.message_encoding, count,
                     _qos(channel), dict(channel.metadata))


def replay_summary(path, *, verify: bool = False) -> ReplaySummary:
    """Topics, message counts, time span and run parameters of an MCAP file.

    Uses the file's summary section when intact; otherwise (or with ``verify=True``, which also
    checks every chunk's CRC) scans the file and reports what was readable.
    """
    source = _Source(path)
    meta = source.indexed_metadata() if source.summary is not None and not verify else None
    if meta is not None:
        s = source.summary
        counts = s.statistics.channel_message_counts
        topics = {c.topic: _topic_info(c, s.schemas.get(c.schema_id), counts.get(c.id, 0))
                  for c in s.channels.values()}
        total = s.statistics.message_count
        span = (s.statistics.message_start_time, s.statistics.message_end_time) if total else None
    else:
        meta, schemas, channels, counts, span = {}, {}, {}, {}, None
        for record in source.records():
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                meta[record.name] = dict(record.metadata)
            elif isinstance(record, Message):
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                t = record.log_time
                span = (t, t) if span is None else (min(span[0], t), max(span[1], t))
        topics = {c.topic: _topic_info(c, schemas.get(c.schema_id), counts.get(c.id, 0))
                  for c in channels.values()}
        total = sum(counts.values())
    return ReplaySummary(source.path, topics, total, span[0] if span else None,
                         span[1] if span else None, meta.get(METADATA_PARAMS, {}),
                         meta.get(METADATA_RESULTS, {}), source.problem)


def iter_replay(path, topics=None):
    """Hook for ROS republishing: raw messages in log-time order with their offered QoS.

    ros_node's ``republish`` creates publishers from ``schema_name``/``qos`` and publishes
    ``data`` (already CDR) as serialized messages.  A damaged file ends early with a
    ``TelemetryRecoveryWarning``.
    """
    source = _Source(path)
    qos_cache = {}
    for channel, schema, message in source.messages(topics):
        if channel.id not in qos_cache:
            qos_cache[channel.id] = tuple(_qos(channel))
        yield ReplayMessage(channel.topic, schema.name if schema else "", message.log_time,
                            message.publish_time, message.data, qos_cache[channel.id])
    if source.problem:
        warnings.warn(f"{source.path}: {source.problem}", TelemetryRecoveryWarning, stacklevel=2)


# ---------------------------------------------------------------- MCAP -> Rerun

def _json(results: dict, key: str, default=None):
    try:
        return json.loads(results[key])
    except (KeyError, ValueError):
        return default


def _decoder(factory, schema):
    try:
        return factory.decoder_for("cdr", schema)
    except Exception as exc:   # noqa: BLE001 - an unparsable schema text
        raise TelemetryFormatError(f"schema {schema.name} cannot be parsed ({_describe(exc)})")


def _check_blades(summary: ReplaySummary) -> TopicInfo:
    blades = summary.topics.get(TOPIC_BLADES)
    expected = TOPICS[TOPIC_BLADES].schema.name
    if blades is None:
        found = ", ".join(f"{t.topic} ({t.schema_name})" for t in summary.topics.values())
        raise TelemetryFormatError(f"{summary.path}: no {TOPIC_BLADES} topic; "
                                   f"found: {found or 'none'}")
    if (blades.schema_name, blades.schema_encoding, blades.message_encoding) != (
            expected, "ros2msg", "cdr"):
        raise TelemetryFormatError(f"{summary.path}: {TOPIC_BLADES} is {blades.schema_name} "
                                   f"({blades.schema_encoding}/{blades.message_encoding}), "
                                   f"expected {expected} (ros2msg/cdr)")
    if blades.message_count == 0:
        raise TelemetryFormatError(f"{summary.path}: no readable {TOPIC_BLADES} messages"
                                   + (f" ({summary.problem})" if summary.problem else ""))
    return blades


def mcap_to_rerun(path, rrd_out=None, *, spawn: bool = False, connect: str | None = None,
                  overwrite: bool = False, options=None, block: int = 20_000) -> ReplaySummary:
    """Convert a detune_sim MCAP to Rerun (.rrd file and/or a spawned/connected viewer).

    Streams the file (memory bounded by ``block`` states); ``options``: rerun_log.RerunOptions.
    Returns the summary; its ``problem`` says what could not be read from a damaged file.
    """
    from .rerun_log import RerunOptions, open_recording   # rerun only when converting
    summary = replay_summary(path)
    blades = _check_blades(summary)
    stored = _json(summary.results, "thresholds", {})
    known = set(DampingThresholds.__dataclass_fields__)
    thresholds = DampingThresholds(**{k: float(v) for k, v in stored.items() if k in known}
                                   if isinstance(stored, dict) else {})
    unit = summary.results.get("moment_unit") or blades.metadata.get("effort_unit", "")
    source = _Source(path)
    factory = DecoderFactory()
    with open_recording(rrd_out, spawn=spawn, connect=connect, overwrite=overwrite,
                        name=summary.path.stem) as rec:
        converter = _Converter(rec, summary, unit, options or RerunOptions(), thresholds)
        for channel, schema, message in source.messages(ordered=False):
            topic = TOPICS.get(channel.topic)
            if (topic is None or schema is None or schema.name != topic.schema.name
                    or schema.encoding != "ros2msg" or channel.message_encoding != "cdr"):
                continue
            decode = _decoder(factory, schema)
            if channel.topic == TOPIC_BLADES:
                converter.add_state(message.data, decode, block)
            elif channel.topic in (TOPIC_DAMPING, TOPIC_DAMPING_EIG):
                converter.add_modes(channel.topic, message, decode)
        converter.finish(source.problem)
    summary.problem = source.problem or summary.problem
    if summary.problem:
        warnings.warn(f"{summary.path}: {summary.problem}", TelemetryRecoveryWarning,
                      stacklevel=2)
    return summary


class _Converter:
    """Buffers decoded MCAP messages and feeds a RerunLogger."""

    def __init__(self, rec, summary, unit, options, thresholds):
        self.rec, self.summary, self.unit = rec, summary, unit
        self.options, self.thresholds = options, thresholds
        self.logger = None
        self.states, self.decode = [], None
        self.eig, self.tracks = None, {}

    def add_state(self, data: bytes, decode, block: int):
        self.states.append(data)
        self.decode = decode
        if len(self.states) >= block:
            self._flush_states()

    def add_modes(self, topic: str, message, decode):
        try:
            msg = decode(message.data)
            labels = modal_labels([d.label for d in msg.layout.dim])
            data = np.asarray(msg.data, float)
        except Exception:   # noqa: BLE001 - a foreign layout: not ours to plot
            return
        if data.size != 2 * len(labels):
            return
        d, f = data[:len(labels)], data[len(labels):]
        if topic == TOPIC_DAMPING_EIG:
            self.eig = self.eig or (labels, d, f)
        else:
            self.tracks.setdefault(tuple(labels), []).append((message.log_time * 1e-9, d, f))

    def _flush_states(self):
        try:
            t_ns, names, pos, _, effort = decode_joint_states(self.states, self.decode)
        except Exception as exc:   # noqa: BLE001
            raise TelemetryFormatError(f"{self.summary.path}: {TOPIC_BLADES} messages cannot "
                                       f"be decoded ({_describe(exc)})") from None
        self.states = []
        try:
            blades, bending = split_joints(names)
        except ValueError as exc:
            raise TelemetryFormatError(f"{self.summary.path}: {TOPIC_BLADES}: {exc}") from None
        if self.logger is not None and (len(blades), bending) != (
                len(self.logger.names), self.logger.bending is not None):
            raise TelemetryFormatError(f"{self.summary.path}: the number of joints changes "
                                       f"({len(self.logger.names)} -> {len(names)})")
        if self.logger is None:
            from .rerun_log import RerunLogger
            self.logger = RerunLogger(self.rec, len(blades), moment_unit=self.unit,
                                      options=self.options, thresholds=self.thresholds,
                                      span_s=self.summary.duration_s or None,
                                      bending=self._bending_units() if bending else None)
            self.logger.log_params(self.summary.params)
            self.logger.log_root_locus(_json(self.summary.results, "root_locus"))
        if bending:            # blade_NN/bending of every blade, then blade_NN/torsion
            n = len(blades)
            self.logger.log_states(t_ns * 1e-9, pos[:, n:], effort[:, n:], pos[:, :n],
                                   effort[:, :n])
        else:
            self.logger.log_states(t_ns * 1e-9, pos, effort)

    def _bending_units(self) -> dict:
        """The bending joints' units: the channel's metadata, else the results'."""
        info = self.summary.topics.get(TOPIC_BLADES)
        meta = info.metadata if info is not None else {}
        stored = _json(self.summary.results, "bending", {}) or {}
        return {"position": meta.get("bending_position_unit") or stored.get("position", ""),
                "effort": meta.get("bending_effort_unit") or stored.get("effort", "")}

    def finish(self, problem: str | None):
        if self.states:
            self._flush_states()
        if self.logger is None:
            raise TelemetryFormatError(f"{self.summary.path}: no readable {TOPIC_BLADES} "
                                       "messages" + (f" ({problem})" if problem else ""))
        if self.eig is not None:
            self.logger.log_eig(*self.eig)
        for labels, rows in self.tracks.items():
            t, d, f = zip(*rows)
            self.logger.log_identified(np.array(t), list(labels), np.array(d), np.array(f))
        self.logger.log_summary(_json(self.summary.results, "summary"))
        self.logger.finish()


# ---------------------------------------------------------------- tip timing

class NoTipTiming(TelemetryFormatError):
    """A readable log without (complete) tip-timing data."""


def read_tip_timing(path):
    """The /tip_timing topics of an MCAP as a tiptiming.TipTimingData (exact_um None).

    Revolutions are ordered by index; a revolution missing from any of the three topics is
    dropped, and the data end at the first gap (analyses need consecutive revolutions).
    ``NoTipTiming`` (one line) for a log without them."""
    from ..tiptiming.probes import TipTimingData
    summary = replay_summary(path)
    missing = [t for t in TIP_TIMING_TOPICS if summary.topics.get(t) is None
               or summary.topics[t].message_count == 0]
    if missing:
        raise NoTipTiming(f"{summary.path}: no tip-timing data (no {missing[0]} messages; "
                          "the run was written without tip timing)")
    for name, topic in TIP_TIMING_TOPICS.items():
        info = summary.topics[name]
        if (info.schema_name, info.message_encoding) != (topic.schema.name, "cdr"):
            raise TelemetryFormatError(f"{summary.path}: {name} is {info.schema_name} "
                                       f"({info.message_encoding}), expected "
                                       f"{topic.schema.name} (cdr)")
    meta = _tip_timing_meta(summary, path)
    source, factory = _Source(path), DecoderFactory()
    datas, decoders = {t: {} for t in TIP_TIMING_TOPICS}, {}
    for channel, schema, message in source.messages(list(TIP_TIMING_TOPICS)):
        if channel.topic not in decoders:
            decoders[channel.topic] = _decoder(factory, schema)
        datas[channel.topic][message.log_time] = message.data
    if source.problem:
        warnings.warn(f"{summary.path}: {source.problem}", TelemetryRecoveryWarning, stacklevel=2)
    stamps = sorted(set.intersection(*(set(d) for d in datas.values())))
    if not stamps:
        raise NoTipTiming(f"{summary.path}: no revolution with all three tip-timing messages")
    try:
        arrays = {t: decode_float64_multiarrays([datas[t][s] for s in stamps], decoders[t])
                  for t in TIP_TIMING_TOPICS}
        probes, names = tip_timing_labels(arrays[TOPIC_TT_TOA][0])
    except (ValueError, KeyError, IndexError, AttributeError) as exc:
        raise TelemetryFormatError(f"{summary.path}: tip-timing messages unreadable "
                                   f"({_describe(exc)})") from None
    opr, toa, defl = (arrays[t][1] for t in (TOPIC_TT_ONCE_PER_REV, TOPIC_TT_TOA,
                                             TOPIC_TT_DEFLECTION))
    p, n = len(probes), len(names)
    if (arrays[TOPIC_TT_DEFLECTION][0] != arrays[TOPIC_TT_TOA][0] or opr.shape[1] != 3
            or toa.shape[1] != p * n):
        raise TelemetryFormatError(f"{summary.path}: tip-timing topics of different layouts")
    revs = {int(o[2]): (o, t.reshape(p, n), d.reshape(p, n)) for o, t, d in zip(opr, toa, defl)}
    order = sorted(revs)
    run = [order[0]]
    for r in order[1:]:
        if r != run[-1] + 1:
            warnings.warn(f"{summary.path}: tip-timing revolutions {run[0]}..{run[-1]} used, "
                          f"the data have a gap after them", TelemetryRecoveryWarning,
                          stacklevel=2)
            break
        run.append(r)
    pulses = np.array([revs[r][0][0] for r in run] + [revs[run[-1]][0][1]])
    return TipTimingData(
        np.asarray(probes), n, pulses, np.stack([revs[r][1] for r in run]),
        np.stack([revs[r][2] for r in run]), meta["omega_0_rad_s"], meta["radius_m"],
        meta["reference_rad"], meta)


def _tip_timing_meta(summary, path) -> dict:
    source = _Source(path)
    meta = source.indexed_metadata() if source.summary is not None else None
    if meta is None:
        meta = {r.name: dict(r.metadata) for r in source.records() if isinstance(r, Metadata)}
    raw = meta.get(METADATA_TIP_TIMING)
    if raw is None:
        raise TelemetryFormatError(f"{summary.path}: tip-timing topics without the "
                                   f"'{METADATA_TIP_TIMING}' metadata (the rig's description)")
    out = {}
    for key, value in raw.items():
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    for key in ("omega_0_rad_s", "radius_m", "reference_rad"):
        if not isinstance(out.get(key), (int, float)):
            raise TelemetryFormatError(f"{summary.path}: '{METADATA_TIP_TIMING}' metadata lacks "
                                       f"{key}")
    return out
