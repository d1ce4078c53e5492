"""Where a streaming run's samples go: PREFIX.parts/, PREFIX.mcap and PREFIX.rrd, and a live
Foxglove view and a tip-timing rig (run.tip_timing.TipTimingSink) when asked, behind one
interface, opened and closed together (``Sinks``, an ExitStack).

Every sink takes ``start(RunStart)`` once (parameters, the model's modes), ``states(Block)`` per
simulated block (dimensional: seconds, rad/s, the moment unit), ``identified(t, labels, d, f)``
per damping track window, ``finish(RunEnd)`` when the run's result is known, and ``close()``
always (also after an error or a signal: the file stays valid with what was written).  ``flush()`` makes
what was sent so far readable (after each part of PREFIX.parts).
"""
import errno
import os
from contextlib import ExitStack, contextmanager
from dataclasses import asdict, dataclass

import numpy as np

from ..telemetry.mcap_writer import (CONFIG_TOPIC, FRAME_ID, TIP_TIMING_CHANNEL_METADATA,
                                     TIP_TIMING_TOPICS, TOPIC_BLADES, TOPIC_CONFIG,
                                     TOPIC_DAMPING, TOPIC_DAMPING_EIG, TOPIC_DIAGNOSTICS, TOPICS,
                                     TelemetryWriter, assess_damping, bending_arrays,
                                     bending_channel_metadata, blade_names, channel_metadata,
                                     config_json, damping_message, diagnostics_message,
                                     joint_names, tip_timing_messages, to_ns)
from ..telemetry.ros2_schemas import JointStateEncoder, encode_string, tip_timing_layout
from .parts import PartsWriter

MCAP_ZSTD_LEVEL = 1         # zstd level 1: the ratio of level 3 (1.93) at ~1/5 of its time
MCAP_CHUNK = 1 << 20        # 1 MB chunks (mcap's default): the open chunk is part of the peak memory
RERUN_SAMPLES_PER_PERIOD = 16   # the dashboard's blade series: >= 16 samples per shortest period
RERUN_BATCH = 5_000         # decimated samples per Rerun send (per entity): fewer, larger sends


@dataclass(frozen=True)
class Block:
    """Consecutive samples: time (n,) tau and s; angle (n, N) rad; velocity rad/s; moment in
    the run's moment unit; a bending-torsion run's bending, its rate and the lift too."""

    tau: np.ndarray
    time_s: np.ndarray
    angle: np.ndarray
    velocity: np.ndarray
    moment: np.ndarray
    bending: np.ndarray | None = None           # bending-torsion: h/c (n, N)
    bending_velocity: np.ndarray | None = None  # d(h/c)/dt, 1/s
    lift: np.ndarray | None = None              # the lift in the run's lift unit (C_L, N/m)

    @property
    def positions(self) -> np.ndarray:
        """(n, N) angles, or (n, 2N) (h, alpha): what the identification takes."""
        return self.angle if self.bending is None else np.concatenate([self.bending, self.angle],
                                                                      axis=1)


@dataclass(frozen=True)
class RunStart:
    """What every sink records first: the parameters and the model's modes (labels, d, nu);
    tip_timing: the rig's description (mcap_writer.tip_timing_metadata) when it runs."""

    params: dict
    n_blades: int
    moment_unit: str
    span_s: float
    eig: tuple              # (labels, damping, frequency)
    rrd_step: int
    tip_timing: dict | None = None
    bending: dict | None = None     # bending-torsion: mcap_writer.bending_units(scales)


@dataclass(frozen=True)
class RunEnd:
    """What every sink records last: the span simulated and why it ended (``final``), the
    result (RunResult.as_json()), the model's and the identified modes, the root locus."""

    final: dict             # span_tau, duration_tau, duration_tau_requested, interrupted, warnings
    result: dict
    end_s: float
    locus: dict | None
    modes_eig: list
    modes_identified: list

    @property
    def summary(self) -> dict:
        return {"modes": self.result["modes"], "verdict": self.result["verdict"]}


def rotor_config(run: RunStart) -> str:
    """The run's /rotor_config text (JSON): what was run, as the ROS node latches its own."""
    return config_json({"source": "detune-sim run", "params": run.params,
                        **({"tip_timing": run.tip_timing} if run.tip_timing else {})})


def tip_timing_channels(run: RunStart) -> list:
    """[(topic, schema, channel metadata)] of the tip-timing topics of a run that has them."""
    if run.tip_timing is None:
        return []
    return [(name, topic.schema, channel_metadata(topic, "", TIP_TIMING_CHANNEL_METADATA[name]))
            for name, topic in TIP_TIMING_TOPICS.items()]


class PartsSink:
    def __init__(self, path, overwrite, part_samples):
        self.path, self.overwrite, self.part_samples = path, overwrite, part_samples
        self.writer = None

    def start(self, run: RunStart):
        self.writer = PartsWriter(self.path, run.params, self.overwrite, self.part_samples)

    def states(self, b: Block) -> bool:
        """True when a part was completed (the other sinks flush then)."""
        return self.writer.append(b.tau, b.time_s, b.angle, b.velocity, b.moment,
                                  *_bending_columns(b))

    def identified(self, *window):
        pass

    def flush(self):
        pass

    def finish(self, end: RunEnd):
        if end.final.get("io_fault"):           # the parts' own span: what reached the disk
            self.writer.meta.update(summary=end.summary)
            try:
                self.writer.flush()
            finally:
                self.fail(end.final["io_fault"])
            return
        self.writer.close(**end.final, summary=end.summary)

    @property
    def bytes(self) -> int:
        return self.writer.bytes if self.writer else 0

    def fail(self, reason: str):
        """Mark the parts failed (what is on disk stays; meta.json says why and what span)."""
        if self.writer is None:
            return
        try:
            self.writer.fail(reason)
        except OSError:
            pass                        # meta.json keeps the span of the last part written

    def close(self):
        w = self.writer
        if w is not None and w.meta.get("status") == "running":
            try:
                w.flush()
            except OSError as exc:
                self.fail(f"{exc.strerror or exc}")
                return
            self.fail(w.meta.get("reason") or "the run ended before its end")


class McapSink:
    def __init__(self, path, overwrite):
        self.path, self.overwrite, self.writer = path, overwrite, None

    def start(self, run: RunStart):
        self.writer = TelemetryWriter(self.path, run.n_blades, moment_unit=run.moment_unit,
                                      params=run.params, overwrite=self.overwrite,
                                      handle_signals=False, compression="zstd",
                                      compression_level=MCAP_ZSTD_LEVEL, chunk_size=MCAP_CHUNK,
                                      rotor_config=rotor_config(run), tip_timing=run.tip_timing,
                                      bending=run.bending)
        self.eig, self.eig_status = run.eig, assess_damping("eigen", *run.eig)
        self.writer.write_damping(0.0, *run.eig, eig=True)
        self.writer.write_diagnostics(0.0, [self.eig_status])

    def states(self, b: Block):
        self.writer.write_states(b.time_s, b.angle, b.velocity, b.moment,
                                 *_bending_columns(b))

    def identified(self, t, labels, d, f):
        self.writer.write_damping(t, labels, d, f)
        self.writer.write_diagnostics(t, [assess_damping("identified", labels, d, f),
                                          self.eig_status])

    def tip_timing(self, data):
        """Revolutions of tip-timing data (tiptiming.probes.TipTimingData)."""
        self.writer.write_tip_timing(data.once_per_rev_s, data.toa_s, data.deflection_um,
                                     data.first_revolution)

    def flush(self):
        pass

    def finish(self, end: RunEnd):
        self.writer.write_damping(end.end_s, *self.eig, eig=True)
        self.writer.set_results(root_locus=end.locus,
                                modes_eig=[asdict(m) for m in end.modes_eig],
                                modes_identified=[asdict(m) for m in end.modes_identified],
                                summary=end.summary, **end.final)

    @property
    def bytes(self) -> int:
        return _size(self.path)

    def close(self):
        if self.writer is not None:
            self.writer.close()


class FoxgloveSink:
    """The live Foxglove view (telemetry.foxglove_live.LiveView, owned by the caller, started
    here after the set-up): every message of the MCAP, the same topics, schemas, bytes and log
    times, in the same order per topic.  The run starts once a client subscribes to
    /blade_states (or ``wait_s`` pass); ``stopped()`` (a signal) ends that wait and the pacing."""

    path = None

    def __init__(self, live, wait_s: float, stopped=lambda: False):
        self.live, self.wait_s, self.stopped = live, wait_s, stopped
        self.encoder = self.eig = self.eig_status = self.layout = None
        self.waited = None                  # True: a client was there at the start

    def start(self, run: RunStart):
        self.encoder = JointStateEncoder(joint_names(run.n_blades, run.bending is not None),
                                         FRAME_ID)
        self.bending = run.bending
        channels = [(t.name, t.schema, channel_metadata(
                        t, run.moment_unit, None if run.bending is None or t.name != TOPIC_BLADES
                        else bending_channel_metadata(run.bending)))
                    for t in (*TOPICS.values(), CONFIG_TOPIC)] + tip_timing_channels(run)
        if run.tip_timing is not None:
            self.layout = tip_timing_layout(run.tip_timing["probes_deg"],
                                            blade_names(run.n_blades))
        self.live.start(channels)
        self.live.say(f"foxglove: {self.live.url} (Foxglove: Open connection > Foxglove "
                      "WebSocket); the run starts when a client subscribes to /blade_states"
                      + (f" or in {self.wait_s:g} s" if self.wait_s < float("inf") else ""))
        self.waited = self.live.wait_for_client(TOPIC_BLADES, self.wait_s, self.stopped)
        if not self.waited and not self.stopped():
            self.live.say(f"foxglove: no client within {self.wait_s:g} s; running (a client "
                          "that connects later sees the run from then on)")
        self.eig, self.eig_status = run.eig, assess_damping("eigen", *run.eig)
        self.live.log(TOPIC_CONFIG, encode_string(rotor_config(run)), 0)
        self.live.log(TOPIC_DAMPING_EIG, damping_message(*run.eig), 0)
        self.live.log(TOPIC_DIAGNOSTICS, diagnostics_message(0, [self.eig_status]), 0)

    def states(self, b: Block):
        t_ns = to_ns(b.time_s)
        arrays = (b.angle, b.velocity, b.moment) if self.bending is None else bending_arrays(
            self.bending, b.angle, b.velocity, b.moment, *_bending_columns(b))
        block = self.encoder.encode(t_ns, *arrays)
        self.live.log_many(TOPIC_BLADES, block, self.encoder.size, t_ns, self.stopped)

    def identified(self, t, labels, d, f):
        t_ns = int(to_ns(t)[0])
        self.live.log(TOPIC_DAMPING, damping_message(labels, d, f), t_ns)
        self.live.log(TOPIC_DIAGNOSTICS, diagnostics_message(
            t_ns, [assess_damping("identified", labels, d, f), self.eig_status]), t_ns)

    def tip_timing(self, data):
        for topic, t_ns, message in tip_timing_messages(
                self.layout, data.once_per_rev_s, data.toa_s, data.deflection_um,
                data.first_revolution):
            self.live.log(topic, message, t_ns)

    def flush(self):
        pass

    def finish(self, end: RunEnd):
        self.live.log(TOPIC_DAMPING_EIG, damping_message(*self.eig), int(to_ns(end.end_s)[0]))

    @property
    def bytes(self) -> int:
        return 0

    def close(self):
        pass                                # the caller stops the server (after its summary)


def _space_errno(path, probe: int = 16 << 20) -> int:
    """Why a writer thread stopped, which Rerun does not say: ENOSPC when the place of `path`
    has or takes less than `probe` more bytes (an unlinked probe file), else EIO.  16 MiB, well
    over a page: the MCAP writer cuts a chunk it could not write back off its file (up to
    MCAP_CHUNK and more freed again), so a full disk can show over 1 MiB free by the time
    Rerun's stop is seen (CI and a fresh clone: 'EIO' with the 1 MiB probe)."""
    where = os.path.dirname(os.path.abspath(path))
    full = (errno.ENOSPC, errno.EDQUOT)
    try:
        st = os.statvfs(where)
        if st.f_bavail * st.f_frsize < probe:
            return errno.ENOSPC
        fd = os.open(where, os.O_TMPFILE | os.O_WRONLY)
    except OSError as exc:
        return exc.errno if exc.errno in full else errno.EIO
    try:
        os.posix_fallocate(fd, 0, probe)
        return errno.EIO
    except OSError as exc:
        return exc.errno if exc.errno in full else errno.EIO
    finally:
        os.close(fd)


class RerunSink:
    """The Rerun dashboard: blade series decimated to RERUN_SAMPLES_PER_PERIOD samples per
    period of the highest mode (and the last sample), flushed to the .rrd after each part."""

    def __init__(self, path, overwrite):
        self.path, self.overwrite = path, overwrite
        self.rec = self.logger = self.feed = None

    def start(self, run: RunStart):
        from ..telemetry.rerun_log import RerunLogger, open_recording
        self.rec = open_recording(self.path, overwrite=self.overwrite, name=self.path.stem)
        self.logger = RerunLogger(self.rec, run.n_blades, moment_unit=run.moment_unit,
                                  span_s=run.span_s, bending=run.bending)
        self.bending = run.bending
        self.feed = _RerunFeed(self.logger, run.rrd_step)
        self.logger.log_params(run.params)
        self.logger.log_eig(*run.eig)

    def states(self, b: Block):
        if b.bending is None:
            self.feed.add(b.time_s, b.angle, b.moment)
        else:                      # the bending in the MCAP's unit (h/c, or m with [scales])
            self.feed.add(b.time_s, b.angle, b.moment, self.bending["factor"] * b.bending,
                          b.lift)

    def identified(self, t, labels, d, f):
        self.logger.log_identified([t], labels, [d], [f])

    def flush(self):
        self.feed.flush()
        try:
            self.rec.flush(timeout_sec=10.0)
        except RuntimeError as exc:      # its file writer stopped: a write failed (full disk)
            code = _space_errno(self.path)
            raise OSError(code, f"{os.strerror(code)} (the Rerun recording stopped writing: "
                                f"{exc})", str(self.path)) from exc

    def finish(self, end: RunEnd):
        if end.locus is not None:
            self.logger.log_root_locus(end.locus)
        self.logger.log_summary(end.result)         # the dashboard's verdict: every damping

    @property
    def bytes(self) -> int:
        return _size(self.path)

    def close(self):
        if self.feed is not None:
            try:
                self.feed.flush(final=True)      # the last sample is always on the dashboard
            except Exception:   # noqa: BLE001 - the record (MCAP, parts) is complete
                pass
        if self.logger is not None:
            try:
                self.logger.finish()
            except Exception:   # noqa: BLE001 - the data is flushed below regardless
                pass
        if self.rec is not None:
            try:
                self.rec.flush(timeout_sec=30.0)
            except RuntimeError:         # a failed write; the MCAP and the parts hold the run
                pass
            self.rec.disconnect()


class Sinks:
    """The run's sinks, opened in order and closed in reverse by one ExitStack."""

    def __init__(self, paths: dict, overwrite: bool, part_samples: int, foxglove=None,
                 tip_timing=None):
        self.parts = PartsSink(paths["parts"], overwrite, part_samples)
        self.mcap = McapSink(paths["mcap"], overwrite)
        self.rerun = RerunSink(paths["rrd"], overwrite)
        self.foxglove = foxglove            # a FoxgloveSink, only when asked
        self.tip_timing = tip_timing        # a run.tip_timing.TipTimingSink, only when asked
        if tip_timing is not None:          # it writes through the MCAP and the live view
            tip_timing.outputs = [self.mcap] + ([foxglove] if foxglove else [])
        self.all = (self.parts, self.mcap, self.rerun) + ((foxglove,) if foxglove else ()) + (
            (tip_timing,) if tip_timing else ())
        self.files = []
        self._stack = ExitStack()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        """Close every sink opened, in reverse order (each leaves a valid file)."""
        self._stack.close()

    def start(self, run: RunStart):
        self.parts.path.parent.mkdir(parents=True, exist_ok=True)
        for sink in self.all:
            self._stack.callback(sink.close)
            sink.start(run)
            if sink.path is not None:
                self.files.append(sink.path)

    def states(self, b: Block):
        with _naming(self.mcap):
            self.mcap.states(b)
        if self.foxglove is not None:
            self.foxglove.states(b)
        if self.tip_timing is not None:
            with _naming(self.mcap):
                self.tip_timing.states(b)
        with _naming(self.rerun):
            self.rerun.states(b)
        with _naming(self.parts):
            wrote_part = self.parts.states(b)
        if wrote_part:
            for sink in self.all:
                with _naming(sink):
                    sink.flush()

    def identified(self, windows):
        for t, labels, d, f in windows:
            for sink in self.all:
                sink.identified(t, labels, d, f)

    def finish(self, end: RunEnd):
        """Every sink's last records; after a failed write each one on its own: a sink that
        cannot write (a full disk) does not keep the others from finishing."""
        failures = []
        for sink in self.all:
            try:
                sink.finish(end)
            except OSError as exc:
                failures.append(exc)
                if isinstance(sink, PartsSink) and not end.final.get("io_fault"):
                    sink.fail(f"{exc.strerror or exc}")
        if failures and not end.final.get("io_fault"):
            raise failures[0]

    @property
    def bytes(self) -> int:
        return sum(s.bytes for s in self.all)


def _bending_columns(b: Block) -> tuple:
    """(bending, bending_velocity, lift) of a bending-torsion block, () for torsion."""
    return () if b.bending is None else (b.bending, b.bending_velocity, b.lift)


def _size(path) -> int:
    """Bytes of the file at path so far (0 before it exists)."""
    try:
        return path.stat().st_size
    except OSError:
        return 0


@contextmanager
def _naming(sink):
    """A failed write names the file it failed on."""
    try:
        yield
    except OSError as exc:
        if exc.filename:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(sink.path)) from exc


def rerun_decimation(dt: float, k_ref: float, frequencies=()) -> int:
    """Every how many samples the blade series go to the Rerun dashboard: the largest factor
    that keeps RERUN_SAMPLES_PER_PERIOD samples per period of the highest mode (the model's
    eigenfrequencies omega/omega_0, at least 1.1), so a drawn peak is within 1 - cos(pi / 16)
    = 2 % of the sampled one and the growth or decay envelope is drawn from exact samples.
    The MCAP and the parts keep every sample (the record).  Rerun's SDK holds memory in
    proportion to what it was sent (measured: +20 MB per 2e6 rows of the 24 series, flat
    without them), so this also bounds the run's memory creep."""
    f = [x for x in frequencies if np.isfinite(x)]
    omega = k_ref * max([1.1] + [abs(x) for x in f])          # rad per tau
    return max(1, int(2 * np.pi / omega / (RERUN_SAMPLES_PER_PERIOD * dt)))


class _RerunFeed:
    """The dashboard's blade series: every `step`-th sample of the run (by its index) and
    the last one, sent to the logger in batches of about RERUN_BATCH samples."""

    def __init__(self, logger, step: int):
        self.logger, self.step = logger, step
        self.count = 0                  # samples seen
        self.buf, self.n_buf = [], 0
        self.last = None                # the latest sample (t, angle, moment) not yet sent
        self.sent_last = -1             # index of the latest sample sent

    def add(self, t, *columns):
        """A block: times (n,) and the columns (n, N) log_states takes (angle, moment[,
        bending, lift])."""
        first = (-self.count) % self.step
        if first < t.size:
            sel = slice(first, None, self.step)
            self.buf.append((t[sel],) + tuple(c[sel] for c in columns))
            self.n_buf += self.buf[-1][0].size
            self.sent_last = self.count + first + ((t.size - 1 - first) // self.step) * self.step
        self.count += t.size
        self.last = (t[-1:].copy(),) + tuple(c[-1:].copy() for c in columns)
        if self.n_buf >= RERUN_BATCH:
            self.flush()

    def flush(self, final=False):
        if final and self.last is not None and self.sent_last != self.count - 1:
            self.buf.append(self.last)
            self.sent_last = self.count - 1
        if self.buf:
            t, *columns = (np.concatenate(c) for c in zip(*self.buf))
            self.buf, self.n_buf = [], 0
            self.logger.log_states(t, *columns)
