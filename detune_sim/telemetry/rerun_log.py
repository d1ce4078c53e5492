"""Rerun logging of a run (rerun-sdk 0.41): a .rrd that opens as a dashboard.

Timeline ``sim_time`` (duration, seconds of simulated time).  Entities:

* ``/blades/angle/blade_NN``, ``/blades/moment/blade_NN``: Scalars, bulk-sent with send_columns.
* ``/damping/identified/<mode>`` (sliding windows), ``/damping/eig/<mode>`` (model, constant),
  ``/damping/limits/{unstable,warn}``: Scalars of the paper's d (> 0 unstable).
* ``/root_locus/plane/{design,eig,identified,limits}``: d (x) vs omega/omega_0 (y); ``plane``
  carries a y-flip transform because Rerun's 2-D views point y down.  ``identified`` changes
  with the time cursor (the latest window).
* ``/rotor/{disk,labels,blades}``: the rotor drawn around a disk, each blade a chord line
  turned by its angle times an amplification factor, one frame per 1/frames_per_period of the
  dominant period, played back at ``fps``; beyond max_frames the frames go stroboscopic (whole
  periods plus one step), so long runs still show the travelling wave.
* ``/run/params``: the run parameters as a markdown table.
"""
import math
import uuid
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .mcap_writer import DampingThresholds, blade_names

APP_ID = "detune_sim"
SIM_TIME = "sim_time"
ANGLE = "/blades/angle"
MOMENT = "/blades/moment"
DAMPING = "/damping"
ROTOR = "/rotor"
LOCUS = "/root_locus"
PLANE = f"{LOCUS}/plane"
PARAMS = "/run/params"

_DISK_RADIUS = 1.0
_STAGGER_RAD = math.radians(30.0)   # display only: chords drawn 30 deg off the tangent
_STABLE, _UNSTABLE, _GREY = (60, 120, 220), (220, 50, 40), (150, 150, 150)


@dataclass(frozen=True)
class RerunOptions:
    """Rotor animation; amplification None: the largest |angle| is drawn as max_display_deg."""

    amplification: float | None = None
    max_display_deg: float = 20.0
    frames_per_period: int = 16
    max_frames: int = 5000
    fps: float = 16.0


def _entity(part) -> str:
    return rr.escape_entity_path_part(str(part))


def _sim_time(t) -> rr.TimeColumn:
    """Seconds -> a sim_time column, rounded to the nanosecond like the MCAP stamps."""
    ns = np.rint(np.asarray(t, float) * 1e9).astype(np.int64)
    return rr.TimeColumn(SIM_TIME, duration=ns.astype("timedelta64[ns]"))


def _series(rec, path: str, t, values):
    rec.send_columns(path, indexes=[_sim_time(t)],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def _estimate_period(t, x):
    """Dominant period from zero crossings of the most active column; None if too few."""
    x = np.asarray(x, float)
    x = x[:, np.argmax(np.std(x, axis=0))] if x.ndim == 2 else x
    x = x - np.mean(x)
    crossings = np.flatnonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))
    if crossings.size < 3:
        return None
    return 2.0 * (t[crossings[-1]] - t[crossings[0]]) / (crossings.size - 1)


def _amplification(angle, options: RerunOptions) -> float:
    """Factor that draws the largest |angle| as options.max_display_deg."""
    peak = float(np.max(np.abs(angle))) if np.size(angle) else 0.0
    return math.radians(options.max_display_deg) / peak if peak > 0 else 1.0


def _markdown(params: dict) -> str:
    rows = "\n".join(f"| {k} | {str(v).replace('|', '/')} |" for k, v in params.items())
    return "| parameter | value |\n|---|---|\n" + rows


class RerunLogger:
    """Incremental logging to one RecordingStream; call ``finish()`` last (sends the blueprint)."""

    def __init__(self, rec: rr.RecordingStream, n_blades: int, *, moment_unit: str,
                 options: RerunOptions = RerunOptions(),
                 thresholds: DampingThresholds = DampingThresholds(), span_s: float | None = None):
        self.rec = rec
        self.names = blade_names(n_blades)
        self.moment_unit = moment_unit
        self.options = options
        self.thresholds = thresholds
        self._span = span_s
        self._amp = options.amplification
        self._frame_dt = None
        self._next_frame = None
        self._t_range = [math.inf, -math.inf]
        self._locus = []        # (d, frequency) arrays, for the view bounds
        self._eig = None
        theta = 0.5 * math.pi + 2.0 * math.pi * np.arange(n_blades) / n_blades
        self._theta = theta
        self._chord = min(0.35, 0.8 * 2.0 * math.pi * _DISK_RADIUS / n_blades)
        self._centres = 1.12 * _DISK_RADIUS * np.column_stack([np.cos(theta), np.sin(theta)])
        circle = np.linspace(0.0, 2.0 * math.pi, 121)
        rec.log(f"{ROTOR}/disk", rr.LineStrips2D(
            [np.column_stack([np.cos(circle), -np.sin(circle)]) * _DISK_RADIUS],
            colors=[_GREY]), static=True)
        rec.log(f"{ROTOR}/labels", rr.Points2D(
            self._centres * [0.8, -0.8], radii=rr.components.Radius.ui_points(1.0),
            labels=[n.removeprefix("blade_") for n in self.names], colors=[_GREY]), static=True)
        rec.log(PLANE, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        for name, color in (("unstable", _UNSTABLE), ("warn", (230, 160, 30))):
            rec.log(f"{DAMPING}/limits/{name}", rr.SeriesLines(colors=[color], widths=[1.0]),
                    static=True)

    # ---- static content

    def log_params(self, params: dict):
        self.rec.log(PARAMS, rr.TextDocument(_markdown(params), media_type="text/markdown"),
                     static=True)

    def log_root_locus(self, root_locus: dict | None):
        """Design-point root locus {'ibpa_deg', 'damping', 'frequency'}: labelled points."""
        if not root_locus:
            return
        d = np.asarray(root_locus["damping"], float)
        f = np.asarray(root_locus["frequency"], float)
        labels = [f"{x:+.0f}°" for x in np.asarray(root_locus["ibpa_deg"], float)]
        self._locus.append((d, f))
        self.rec.log(f"{PLANE}/design", rr.Points2D(
            np.column_stack([d, f]), labels=labels, radii=rr.components.Radius.ui_points(3.0),
            colors=[_UNSTABLE if x > self.thresholds.error_at else _STABLE for x in d]),
            static=True)

    def log_eig(self, labels, damping, frequency):
        """Model eigenvalues: points on the locus and constant lines in the damping plot."""
        d, f = np.asarray(damping, float), np.asarray(frequency, float)
        self._eig = (list(labels), d)
        self._locus.append((d, f))
        self.rec.log(f"{PLANE}/eig", rr.Points2D(
            np.column_stack([d, f]), labels=list(labels),
            radii=rr.components.Radius.ui_points(5.0), colors=[(40, 170, 90)]), static=True)

    # ---- time series

    def log_states(self, t, angle, moment):
        """One block: time (n,), angle and moment (n, n_blades)."""
        t = np.asarray(t, float)
        angle, moment = np.asarray(angle, float), np.asarray(moment, float)
        self._t_range = [min(self._t_range[0], t[0]), max(self._t_range[1], t[-1])]
        for j, name in enumerate(self.names):
            _series(self.rec, f"{ANGLE}/{name}", t, angle[:, j])
            _series(self.rec, f"{MOMENT}/{name}", t, moment[:, j])
        self._log_frames(t, angle)

    def log_identified(self, t, labels, damping, frequency):
        """Sliding-window estimates: t (k,), damping and frequency (k, n_modes)."""
        t = np.atleast_1d(np.asarray(t, float))
        d = np.asarray(damping, float).reshape(t.size, -1)
        f = np.asarray(frequency, float).reshape(t.size, -1)
        for j, label in enumerate(labels):
            _series(self.rec, f"{DAMPING}/identified/{_entity(label)}", t, d[:, j])
        self._locus.append((d.ravel(), f.ravel()))
        points = np.stack([d, f], axis=-1).reshape(-1, 2)
        columns = rr.Points2D.columns(positions=points, labels=list(labels) * t.size)
        self.rec.send_columns(f"{PLANE}/identified",
                              indexes=[_sim_time(t)],
                              columns=columns.partition([len(labels)] * t.size))

    def _log_frames(self, t, angle):
        if self._frame_dt is None:
            self._start_animation(t, angle)
        frame_times = np.arange(self._next_frame, t[-1] + 0.5 * self._frame_dt, self._frame_dt)
        frame_times = frame_times[frame_times <= t[-1]]
        if frame_times.size == 0:
            return
        self._next_frame = frame_times[-1] + self._frame_dt
        idx = np.unique(np.clip(np.searchsorted(t, frame_times), 0, t.size - 1))
        limit = math.radians(80.0)
        turn = np.clip(self._amp * angle[idx], -limit, limit)           # (frames, blades)
        psi = self._theta + 0.5 * math.pi - _STAGGER_RAD + turn
        half = 0.5 * self._chord * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        strips = np.stack([self._centres + half, self._centres - half], axis=-2)
        strips[..., 1] *= -1.0                                           # y down on screen
        share = np.clip(turn / math.radians(self.options.max_display_deg), -1.0, 1.0)
        rgb = np.where(share[..., None] > 0, _UNSTABLE, _STABLE)
        colors = (255 - np.abs(share)[..., None] * (255 - rgb)).astype(np.uint8)
        n = len(self.names)
        columns = rr.LineStrips2D.columns(strips=strips.reshape(-1, 2, 2),
                                          colors=colors.reshape(-1, 3),
                                          radii=np.full(idx.size * n, 0.012))
        self.rec.send_columns(f"{ROTOR}/blades", indexes=[_sim_time(t[idx])],
                              columns=columns.partition([n] * idx.size))

    def _start_animation(self, t, angle):
        opts = self.options
        span = self._span if self._span else t[-1] - t[0]
        period = _estimate_period(t, angle)
        cap = span / opts.max_frames
        if period is None:
            dt = cap
        elif period / opts.frames_per_period >= cap:
            dt = period / opts.frames_per_period
        else:   # stroboscopic: whole periods plus one step, so the motion still advances
            dt = period * (math.ceil(cap / period) + 1.0 / opts.frames_per_period)
        self._frame_dt = max(dt, np.finfo(float).tiny)
        self._next_frame = t[0]
        if self._amp is None:
            self._amp = _amplification(angle, opts)

    # ---- end

    def finish(self) -> rrb.Blueprint:
        """Constant lines (eigenvalues, thresholds) over the logged span; send the blueprint."""
        t0, t1 = self._t_range
        if t0 <= t1:
            ends = [t0, t1] if t1 > t0 else [t0]
            th = self.thresholds
            _series(self.rec, f"{DAMPING}/limits/unstable", ends, [th.error_at] * len(ends))
            _series(self.rec, f"{DAMPING}/limits/warn", ends, [th.warn_at] * len(ends))
            if self._eig is not None:
                for label, d in zip(*self._eig):
                    _series(self.rec, f"{DAMPING}/eig/{_entity(label)}", ends, [d] * len(ends))
        self._log_limit_lines()
        blueprint = dashboard(self.moment_unit, self.playback_speed, self.locus_bounds())
        self.rec.send_blueprint(blueprint, make_active=True, make_default=True)
        return blueprint

    @property
    def playback_speed(self) -> float:
        """Simulated seconds per wall second so that the rotor frames play at ``fps``."""
        return float(self._frame_dt * self.options.fps) if self._frame_dt else 1.0

    def locus_bounds(self):
        """((d_min, d_max), (f_min, f_max)) of everything on the root-locus plane, padded."""
        if not self._locus:
            return None
        d = np.concatenate([np.ravel(a) for a, _ in self._locus] + [[self.thresholds.error_at]])
        f = np.concatenate([np.ravel(b) for _, b in self._locus])
        d, f = d[np.isfinite(d)], f[np.isfinite(f)]
        if f.size == 0:
            return None
        pad_d = 0.1 * (np.ptp(d) or 0.01)
        pad_f = 0.1 * (np.ptp(f) or 0.01)
        return ((d.min() - pad_d, d.max() + pad_d), (f.min() - pad_f, f.max() + pad_f))

    def _log_limit_lines(self):
        bounds = self.locus_bounds()
        if bounds is None:
            return
        (_, _), (f0, f1) = bounds
        th = self.thresholds
        self.rec.log(f"{PLANE}/limits", rr.LineStrips2D(
            [[[th.error_at, f0], [th.error_at, f1]], [[th.warn_at, f0], [th.warn_at, f1]]],
            colors=[_UNSTABLE, (230, 160, 30)], labels=["d = 0 (unstable)", "warn"]),
            static=True)


def dashboard(moment_unit: str, playback_speed: float = 1.0, locus_bounds=None) -> rrb.Blueprint:
    """Default layout: time series left; rotor, root locus and parameters right."""
    bounds = None
    if locus_bounds is not None:
        (d0, d1), (f0, f1) = locus_bounds
        bounds = rrb.VisualBounds2D(x_range=[d0, d1], y_range=[-f1, -f0])   # plane is y-flipped
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(origin=ANGLE, name="Blade angle [rad]"),
                rrb.TimeSeriesView(origin=MOMENT, name=f"Aerodynamic moment [{moment_unit}]"),
                rrb.TimeSeriesView(origin=DAMPING, name="Modal damping d (> 0 unstable)"),
            ),
            rrb.Vertical(
                rrb.Spatial2DView(origin=ROTOR, name="Rotor (deflection amplified)"),
                rrb.Spatial2DView(origin=LOCUS, name="Root locus: d vs omega/omega_0",
                                  visual_bounds=bounds),
                rrb.TextDocumentView(origin=PARAMS, name="Run parameters"),
                row_shares=[4, 4, 2],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=SIM_TIME, playback_speed=playback_speed),
    )


def open_recording(rrd_out=None, *, spawn: bool = False, connect: str | None = None,
                   overwrite: bool = False, name: str | None = None) -> rr.RecordingStream:
    """A RecordingStream to a .rrd file and/or a viewer (spawned, or a gRPC url).

    Use it as a context manager: leaving it finishes the file.
    """
    if rrd_out is None and not spawn and not connect:
        raise ValueError("give rrd_out, spawn=True or connect=<url>")
    sinks = []
    if rrd_out is not None:
        rrd_out = Path(rrd_out)
        if rrd_out.exists() and not overwrite:
            raise FileExistsError(f"{rrd_out} exists; refusing to overwrite it "
                                  "(--overwrite, or overwrite=True in Python, replaces it)")
        rrd_out.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(rrd_out))
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
    if spawn:
        rec.spawn(connect=False)
    if spawn or connect:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks)
    if name:
        rec.send_recording_name(name)
    return rec


def log_record(rec: rr.RecordingStream, record, *, options: RerunOptions = RerunOptions(),
               thresholds: DampingThresholds = DampingThresholds(), block: int = 50_000):
    """Log a whole SimulationRecord to ``rec``."""
    t = np.asarray(record.time_s, float)
    if options.amplification is None:     # from the whole run, not just the first block
        options = replace(options, amplification=_amplification(record.angle, options))
    logger = RerunLogger(rec, record.n_blades, moment_unit=record.moment_unit, options=options,
                         thresholds=thresholds, span_s=float(t[-1] - t[0]))
    logger.log_params(record.params)
    logger.log_root_locus(record.root_locus)
    if record.modes_eig:
        logger.log_eig([m.label for m in record.modes_eig], [m.damping for m in record.modes_eig],
                       [m.frequency for m in record.modes_eig])
    for start in range(0, t.size, block):
        stop = start + block
        logger.log_states(t[start:stop], record.angle[start:stop], record.moment[start:stop])
    if record.track is not None:
        logger.log_identified(record.track.time_s, record.track.labels, record.track.damping,
                              record.track.frequency)
    elif record.modes_identified:       # as write_mcap: the whole-run estimate at the end
        modes = record.modes_identified
        logger.log_identified([t[-1]], [m.label for m in modes], [[m.damping for m in modes]],
                              [[m.frequency for m in modes]])
    return logger.finish()


def write_rrd(record, path, *, overwrite: bool = False, options: RerunOptions = RerunOptions(),
              thresholds: DampingThresholds = DampingThresholds()) -> Path:
    """Write ``record`` to a .rrd that ``rerun PATH`` opens as a dashboard."""
    rec = open_recording(path, overwrite=overwrite, name=Path(path).stem)
    with rec:
        log_record(rec, record, options=options, thresholds=thresholds)
    return Path(path)
