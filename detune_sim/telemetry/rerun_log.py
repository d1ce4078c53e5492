"""Rerun logging of a run (rerun-sdk 0.41): a .rrd that opens as a dashboard.

Timelines: ``tau`` (sequence: the nondimensional time U t / c in thousandths, TAU_TICKS per
unit, so 400 tau reads 400k; Rerun's timelines are integers or dates/durations) and ``sim_time``
(duration: seconds, tau * seconds_per_tau).  The default view uses ``tau`` when the run has no
dimensional scales (chord 1 m and speed 1 m/s: its "seconds" are just tau) and ``sim_time`` when
the chord and speed are given.  Entities:

* ``/verdict``: markdown shown on top: case, STABLE / UNSTABLE, the least-stable mode and its d
  (model, exact, p-k, identified) and a table of the least-stable modes; from the run's summary
  (``log_summary``), else from the model's eigenvalues and the latest identified window.
* ``/blades/angle/blade_NN``, ``/blades/moment/blade_NN``: Scalars, bulk-sent with send_columns.
* ``/damping/identified/<mode>`` (sliding windows), ``/damping/eig/<mode>`` (model, constant),
  ``/damping/limits/{unstable,warn}``: Scalars of the paper's d (> 0 unstable).
* ``/root_locus/plane/{design,eig,identified,limits}``: d (x) vs omega/omega_0 (y); ``plane``
  carries a transform that flips y (Rerun's 2-D views point y down) and stretches the d axis
  (2-D views keep x and y to one scale; d spans ~1e-2, omega ~1e-1).  Only the least-stable
  model mode is labelled (the verdict table lists the others); ``identified`` changes with the
  time cursor (the latest window).
* ``/rotor/{disk,labels,blades,wave}``: the rotor drawn around a disk, each blade a bold chord
  at its stagger turned by its angle, amplified so that the largest |angle| of each frame is
  drawn as max_display_deg (or by a fixed factor): red angle > 0, blue < 0, grey to saturated
  with |angle|; ``wave`` (orange) the blade angles as a closed polar curve inside the disk, the
  travelling wave.  One frame per 1/frames_per_period of the dominant period, played back at
  ``fps``; beyond max_frames the frames go stroboscopic (whole periods plus one step), so long
  runs still show the travelling wave.
* ``/run/params``: the run parameters as a markdown table.
"""
import json
import math
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .mcap_writer import DampingThresholds, blade_names

APP_ID = "detune_sim"
SIM_TIME = "sim_time"
TAU = "tau"
TAU_TICKS = 1000           # tau timeline ticks per unit tau
VERDICT = "/verdict"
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
    """Rotor animation.  amplification None: each frame is scaled so that its largest |angle|
    is drawn as max_display_deg (the wave stays readable as the motion grows or decays; the
    time series show the amplitude); a number: a fixed factor."""

    amplification: float | None = None
    max_display_deg: float = 30.0
    frames_per_period: int = 16
    max_frames: int = 5000
    fps: float = 16.0


def _entity(part) -> str:
    return rr.escape_entity_path_part(str(part))


def _sim_time(t) -> rr.TimeColumn:
    """Seconds -> a sim_time column, rounded to the nanosecond like the MCAP stamps."""
    ns = np.rint(np.asarray(t, float) * 1e9).astype(np.int64)
    return rr.TimeColumn(SIM_TIME, duration=ns.astype("timedelta64[ns]"))


def _indexes(t, seconds_per_tau: float):
    """sim_time (s) and tau columns of a block of times in seconds."""
    t = np.asarray(t, float)
    tau = np.rint(t / seconds_per_tau * TAU_TICKS).astype(np.int64)
    return [_sim_time(t), rr.TimeColumn(TAU, sequence=tau)]


def _estimate_period(t, x):
    """Dominant period from zero crossings of the most active column; None if too few."""
    x = np.asarray(x, float)
    x = x[:, np.argmax(np.std(x, axis=0))] if x.ndim == 2 else x
    x = x - np.mean(x)
    crossings = np.flatnonzero(np.signbit(x[1:]) != np.signbit(x[:-1]))
    if crossings.size < 3:
        return None
    return 2.0 * (t[crossings[-1]] - t[crossings[0]]) / (crossings.size - 1)


def _markdown(params: dict) -> str:
    rows = "\n".join(f"| {k} | {str(v).replace('|', '/')} |" for k, v in params.items())
    return "| parameter | value |\n|---|---|\n" + rows


def _fmt(x) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "n/a"
    return f"{x:+.3e}" if np.isfinite(x) else "n/a"


def _num(x) -> str:
    try:
        return f"{float(x):g}"
    except (TypeError, ValueError):
        return str(x)


def summary_modes(labels, damping, frequency, identified=None, references=None) -> dict:
    """A run summary's {"modes", "verdict"} (as detune_sim.run.summary) from the model's modes,
    the identified ones ({label: (d, f)}) and the references ({label: {damping_exact, ...}})."""
    identified, references = identified or {}, references or {}
    modes = []
    for label, d, f in zip(labels, damping, frequency):
        i = identified.get(label)
        modes.append({"label": label, "damping_eig": float(d), "frequency_eig": float(f),
                      "damping_identified": None if i is None else float(i[0]),
                      "frequency_identified": None if i is None else float(i[1]),
                      **references.get(label, {})})
    if not modes:
        return {"modes": [], "verdict": None}
    least = max(modes, key=lambda m: m["damping_eig"])
    return {"modes": modes, "verdict": {
        "stable": bool(least["damping_eig"] < 0), "least_stable": least["label"],
        "damping_eig": least["damping_eig"], "damping_exact": least.get("damping_exact"),
        "damping_pk": least.get("damping_pk")}}


def verdict_markdown(summary: dict, params: dict | None = None, n_rows: int = 3) -> str:
    """The verdict panel: case, STABLE / UNSTABLE, the least-stable mode's d from every source,
    and the least-stable modes as a table."""
    params = params or {}
    verdict, modes = summary.get("verdict"), summary.get("modes") or []
    what = []
    if params.get("case") is not None:
        what.append(f"case {params['case']}")
    for key, name in (("mach", "M"), ("k", "k")):
        if params.get(key) is not None:
            what.append(f"{name} = {_num(params[key])}")
    if params.get("excitation"):
        what.append(f"{params['excitation']} excitation")
    if params.get("duration_tau") is not None:
        what.append(f"{_num(params['duration_tau'])} tau")
    title = ", ".join(what) or "run"
    if not verdict:
        return f"## {title}: no modes logged"
    least = next((m for m in modes if m["label"] == verdict["least_stable"]), {})
    source = summary.get("identified_source")
    ident = f"identified{f' ({source})' if source else ''}"
    state = "STABLE" if verdict["stable"] else "UNSTABLE"
    line = (f"## {'✅' if verdict['stable'] else '⚠️'} {state} — {title}\n\n"
            f"least-stable mode **{verdict['least_stable']}**: d = "
            f"**{_fmt(verdict['damping_eig'])}** (time-domain model), exact "
            f"{_fmt(verdict.get('damping_exact'))}, p-k {_fmt(verdict.get('damping_pk'))}, "
            f"{ident} {_fmt(least.get('damping_identified'))} (d > 0: unstable)\n\n")
    rows = sorted(modes, key=lambda m: -m["damping_eig"])[:n_rows]
    table = [f"| mode | d model | d exact | d p-k | d {ident} | omega/omega_0 |",
             "|---|---|---|---|---|---|"]
    table += [f"| {m['label']} | {_fmt(m['damping_eig'])} | {_fmt(m.get('damping_exact'))} | "
              f"{_fmt(m.get('damping_pk'))} | {_fmt(m.get('damping_identified'))} | "
              f"{float(m['frequency_eig']):.4f} |" for m in rows]
    return line + "\n".join(table) + f"\n\n({len(rows)} least-stable of {len(modes)} modes)"


_WAVE_POINTS = 120


def _periodic_interp(x, m: int):
    """Trigonometric interpolation of (frames, n) samples around the rotor to m points (the
    curve passes through the blades' values)."""
    n = x.shape[-1]
    if m <= n:
        return x
    spec = np.fft.rfft(x, axis=-1)
    if n % 2 == 0:
        spec[..., -1] *= 0.5          # split the Nyquist term so the curve stays real
    return np.fft.irfft(spec, m, axis=-1) * (m / n)


def _blade_colors(share):
    """share in [-1, 1] -> red (> 0) / blue (< 0), from a grey at 0 to saturated at |1|."""
    rgb = np.where(share[..., None] > 0, (215, 25, 28), (30, 90, 215))
    mix = 0.45 + 0.55 * np.abs(share)[..., None]
    return (160 - mix * (160 - rgb)).astype(np.uint8)


class RerunLogger:
    design_labels = 0      # root-locus points labelled: the least stable few (0: none; the
    eig_labels = 1         # verdict table lists the least-stable modes)

    """Incremental logging to one RecordingStream; call ``finish()`` last (sends the blueprint).

    seconds_per_tau: the tau timeline from the seconds logged (default: the params' value from
    ``log_params``, else 1).  ``log_summary(summary)`` (the run's summary: modes and verdict)
    fills the verdict panel; without it the panel is built from the model's eigenvalues and the
    latest identified dampings (no exact / p-k references).
    """

    def __init__(self, rec: rr.RecordingStream, n_blades: int, *, moment_unit: str,
                 options: RerunOptions = RerunOptions(),
                 thresholds: DampingThresholds = DampingThresholds(), span_s: float | None = None,
                 seconds_per_tau: float | None = None, timeline: str | None = None):
        self.rec = rec
        self.names = blade_names(n_blades)
        self.moment_unit = moment_unit
        self.options = options
        self.thresholds = thresholds
        self.seconds_per_tau = seconds_per_tau
        self.timeline = timeline
        self.params = {}
        self.summary = None
        self._identified = {}
        self._span = span_s
        self._amp = options.amplification
        self._frame_dt = None
        self._next_frame = None
        self._t_range = [math.inf, -math.inf]
        self._locus = []        # (d, frequency) arrays, for the view bounds
        self._eig = None
        theta = 0.5 * math.pi + 2.0 * math.pi * np.arange(n_blades) / n_blades
        self._theta = theta
        self._chord = min(0.5, 0.9 * 2.0 * math.pi * _DISK_RADIUS / n_blades)
        self._centres = 1.25 * _DISK_RADIUS * np.column_stack([np.cos(theta), np.sin(theta)])
        circle = np.linspace(0.0, 2.0 * math.pi, 121)
        ring = np.column_stack([np.cos(circle), -np.sin(circle)])
        rec.log(f"{ROTOR}/disk", rr.LineStrips2D(
            [ring * _DISK_RADIUS, ring * 0.6 * _DISK_RADIUS], colors=[(110, 110, 110)],
            radii=rr.components.Radius.ui_points(1.5)), static=True)
        rec.log(f"{ROTOR}/labels", rr.Points2D(
            self._centres * [1.42, -1.42], radii=rr.components.Radius.ui_points(0.5),
            labels=[n.removeprefix("blade_") for n in self.names], colors=[_GREY]), static=True)
        rec.log(PLANE, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        for name, color in (("unstable", _UNSTABLE), ("warn", (230, 160, 30))):
            rec.log(f"{DAMPING}/limits/{name}", rr.SeriesLines(colors=[color], widths=[1.0]),
                    static=True)

    # ---- static content

    @property
    def _to_s(self) -> float:
        return float(self.seconds_per_tau or self.params.get("seconds_per_tau") or 1.0)

    def _series(self, path: str, t, values):
        self.rec.send_columns(path, indexes=_indexes(t, self._to_s),
                              columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

    def log_params(self, params: dict):
        self.params = dict(params or {})
        self.rec.log(PARAMS, rr.TextDocument(_markdown(params), media_type="text/markdown"),
                     static=True)

    def log_summary(self, summary: dict | None):
        """The run's summary ({"modes": [...], "verdict": {...}} as detune_sim.run.summary):
        the verdict panel (sent at finish)."""
        if summary and summary.get("modes"):
            self.summary = summary

    def _least_stable(self, d, n):
        d = np.asarray(d, float)
        order = np.argsort(-np.where(np.isfinite(d), d, -np.inf))
        return set(order[:n].tolist())

    def log_root_locus(self, root_locus: dict | None):
        """Design-point root locus {'ibpa_deg', 'damping', 'frequency'}: points, labelled with
        their interblade phase angle only for the ``design_labels`` least stable (hover shows the
        others' positions)."""
        if not root_locus:
            return
        d = np.asarray(root_locus["damping"], float)
        f = np.asarray(root_locus["frequency"], float)
        keep = self._least_stable(d, self.design_labels)
        labels = [f"{x:+.0f}°" if i in keep else ""
                  for i, x in enumerate(np.asarray(root_locus["ibpa_deg"], float))]
        self._locus.append((d, f))
        self.rec.log(f"{PLANE}/design", rr.Points2D(
            np.column_stack([d, f]), labels=labels, radii=rr.components.Radius.ui_points(3.0),
            colors=[_UNSTABLE if x > self.thresholds.error_at else _STABLE for x in d]),
            static=True)

    def log_eig(self, labels, damping, frequency):
        """Model eigenvalues: points on the locus (the least-stable few labelled) and constant
        lines in the damping plot."""
        d, f = np.asarray(damping, float), np.asarray(frequency, float)
        self._eig = (list(labels), d, f)
        self._locus.append((d, f))
        keep = self._least_stable(d, self.eig_labels)
        self.rec.log(f"{PLANE}/eig", rr.Points2D(
            np.column_stack([d, f]), labels=[lab if i in keep else ""
                                             for i, lab in enumerate(labels)],
            radii=rr.components.Radius.ui_points(5.0), colors=[(40, 170, 90)]), static=True)

    # ---- time series

    def log_states(self, t, angle, moment):
        """One block: time (n,) in seconds, angle and moment (n, n_blades)."""
        t = np.asarray(t, float)
        angle, moment = np.asarray(angle, float), np.asarray(moment, float)
        self._t_range = [min(self._t_range[0], t[0]), max(self._t_range[1], t[-1])]
        for j, name in enumerate(self.names):
            self._series(f"{ANGLE}/{name}", t, angle[:, j])
            self._series(f"{MOMENT}/{name}", t, moment[:, j])
        self._log_frames(t, angle)

    def log_identified(self, t, labels, damping, frequency):
        """Sliding-window estimates: t (k,), damping and frequency (k, n_modes)."""
        t = np.atleast_1d(np.asarray(t, float))
        d = np.asarray(damping, float).reshape(t.size, -1)
        f = np.asarray(frequency, float).reshape(t.size, -1)
        for j, label in enumerate(labels):
            self._series(f"{DAMPING}/identified/{_entity(label)}", t, d[:, j])
            self._identified[label] = (d[-1, j], f[-1, j])
        self._locus.append((d.ravel(), f.ravel()))
        points = np.stack([d, f], axis=-1).reshape(-1, 2)
        columns = rr.Points2D.columns(positions=points)
        self.rec.send_columns(f"{PLANE}/identified", indexes=_indexes(t, self._to_s),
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
        frames = angle[idx]
        if self._amp is None:                                            # per frame
            peak = np.max(np.abs(frames), axis=1, keepdims=True)
            amp = math.radians(self.options.max_display_deg) / np.where(peak > 0, peak, 1.0)
        else:
            amp = self._amp
        turn = np.clip(amp * frames, -limit, limit)                      # (frames, blades)
        psi = self._theta + 0.5 * math.pi - _STAGGER_RAD + turn
        half = 0.5 * self._chord * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        strips = np.stack([self._centres + half, self._centres - half], axis=-2)
        strips[..., 1] *= -1.0                                           # y down on screen
        share = np.clip(turn / math.radians(self.options.max_display_deg), -1.0, 1.0)
        colors = _blade_colors(share)
        n = len(self.names)
        columns = rr.LineStrips2D.columns(strips=strips.reshape(-1, 2, 2),
                                          colors=colors.reshape(-1, 3),
                                          radii=np.full(idx.size * n, 0.05))
        index = _indexes(t[idx], self._to_s)
        self.rec.send_columns(f"{ROTOR}/blades", indexes=index,
                              columns=columns.partition([n] * idx.size))
        # the travelling wave: blade angles as a closed polar curve inside the disk
        smooth = _periodic_interp(share, _WAVE_POINTS)                   # (frames, points)
        r = 0.78 * _DISK_RADIUS * (1.0 + 0.3 * np.clip(smooth, -1.2, 1.2))
        phi = self._theta[0] + 2.0 * math.pi * np.arange(_WAVE_POINTS) / _WAVE_POINTS
        wave = np.stack([r * np.cos(phi), -r * np.sin(phi)], axis=-1)
        wave = np.concatenate([wave, wave[:, :1]], axis=1)               # closed
        self.rec.send_columns(f"{ROTOR}/wave", indexes=index,
                              columns=rr.LineStrips2D.columns(
                                  strips=list(wave), colors=np.tile([[240, 170, 40]], (idx.size, 1)),
                                  radii=np.full(idx.size, 0.02)))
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

    # ---- end

    def verdict(self) -> str:
        """The verdict panel's markdown (from log_summary, else the model and identified)."""
        summary = self.summary
        if summary is None and self._eig is not None:
            summary = summary_modes(*self._eig, identified=self._identified)
            summary["identified_source"] = "latest window"
        return verdict_markdown(summary or {}, self.params)

    @property
    def default_timeline(self) -> str:
        """``timeline`` if given; sim_time when the run has dimensional scales (chord or speed
        other than 1), else tau."""
        if self.timeline:
            return self.timeline
        scales = self.params.get("scales") or {}
        if isinstance(scales, str):          # an MCAP's metadata holds it as JSON text
            try:
                scales = json.loads(scales)
            except ValueError:
                scales = {}
        dimensional = (scales.get("chord_m", 1.0), scales.get("speed_m_s", 1.0)) != (1.0, 1.0)
        return SIM_TIME if dimensional or self._to_s != 1.0 else TAU

    def finish(self) -> rrb.Blueprint:
        """Constant lines (eigenvalues, thresholds) over the logged span, the verdict; send the
        blueprint."""
        t0, t1 = self._t_range
        if t0 <= t1:
            ends = [t0, t1] if t1 > t0 else [t0]
            th = self.thresholds
            self._series(f"{DAMPING}/limits/unstable", ends, [th.error_at] * len(ends))
            self._series(f"{DAMPING}/limits/warn", ends, [th.warn_at] * len(ends))
            if self._eig is not None:
                for label, d in zip(*self._eig[:2]):
                    self._series(f"{DAMPING}/eig/{_entity(label)}", ends, [d] * len(ends))
        self._log_limit_lines()
        self.rec.log(PLANE, rr.Transform3D(scale=[self.locus_x_scale, -1.0, 1.0]), static=True)
        self.rec.log(VERDICT, rr.TextDocument(self.verdict(), media_type="text/markdown"),
                     static=True)
        bounds = self.locus_bounds()
        if bounds is not None:
            (d0, d1), fb = bounds
            bounds = ((d0 * self.locus_x_scale, d1 * self.locus_x_scale), fb)
        blueprint = dashboard(self.moment_unit, self.playback_speed, bounds,
                              timeline=self.default_timeline, fps=self.playback_fps,
                              time_range=self._time_range())
        self.rec.send_blueprint(blueprint, make_active=True, make_default=True)
        return blueprint

    @property
    def locus_x_scale(self) -> float:
        """Display stretch of the root locus' d axis (Rerun's 2-D views keep x and y to the
        same scale): the d span drawn as wide as 1.3 times the frequency span."""
        bounds = self.locus_bounds()
        if bounds is None:
            return 1.0
        (d0, d1), (f0, f1) = bounds
        return float(1.3 * (f1 - f0) / (d1 - d0)) if d1 > d0 and f1 > f0 else 1.0

    def _time_range(self):
        t0, t1 = self._t_range
        if not t0 <= t1:
            return None
        if self.default_timeline == TAU:
            return rr.TimeRange(
                start=rrb.TimeRangeBoundary.absolute(seq=int(round(t0 / self._to_s * TAU_TICKS))),
                end=rrb.TimeRangeBoundary.absolute(seq=int(round(t1 / self._to_s * TAU_TICKS))))
        return rr.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=float(t0)),
                            end=rrb.TimeRangeBoundary.absolute(seconds=float(t1)))

    @property
    def playback_fps(self) -> float:
        """tau-timeline ticks per wall second so that the rotor frames play at ``fps``."""
        if not self._frame_dt:
            return float(TAU_TICKS)
        return float(self._frame_dt / self._to_s * TAU_TICKS * self.options.fps)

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
            colors=[_UNSTABLE, (230, 160, 30)], labels=["d = 0", ""]),
            static=True)


def dashboard(moment_unit: str, playback_speed: float = 1.0, locus_bounds=None, *,
              timeline: str = SIM_TIME, fps: float | None = None,
              time_range=None) -> rrb.Blueprint:
    """Default layout: the verdict on top; time series left; rotor, root locus and parameters
    right.  timeline: the time panel's (tau or sim_time); fps: its ticks per second (tau);
    time_range: rr.TimeRange the time series show (default: Rerun's)."""
    bounds = None
    if locus_bounds is not None:
        (d0, d1), (f0, f1) = locus_bounds
        bounds = rrb.VisualBounds2D(x_range=[d0, d1], y_range=[-f1, -f0])   # plane is y-flipped
    axis = (f"tau × {TAU_TICKS}" if timeline == TAU else "s") if timeline in (TAU, SIM_TIME) \
        else timeline
    x = {} if time_range is None else {"axis_x": rrb.TimeAxis(view_range=time_range)}
    panel = (rrb.TimePanel(timeline=TAU, fps=fps) if timeline == TAU
             else rrb.TimePanel(timeline=timeline, playback_speed=playback_speed))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.TextDocumentView(origin=VERDICT, name="Verdict"),
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=ANGLE, name=f"Blade angle [rad] vs {axis}", **x, plot_legend=rrb.PlotLegend(visible=False)),
                    rrb.TimeSeriesView(origin=MOMENT,
                                       name=f"Aerodynamic moment [{moment_unit}] vs {axis}", **x, plot_legend=rrb.PlotLegend(visible=False)),
                    rrb.TimeSeriesView(origin=DAMPING,
                                       name=f"Modal damping d (> 0 unstable) vs {axis}", **x),
                ),
                rrb.Vertical(
                    rrb.Spatial2DView(origin=ROTOR, visual_bounds=rrb.VisualBounds2D(
                                          x_range=[-1.9, 1.9], y_range=[-1.9, 1.9]), name="Rotor: blade angle amplified "
                                      "(red > 0, blue < 0), orange: travelling wave"),
                    rrb.Spatial2DView(origin=LOCUS, name="Root locus: d vs omega/omega_0 "
                                      "(d axis stretched): dots design point, "
                                      "green model modes, least stable labelled", visual_bounds=bounds),
                    rrb.TextDocumentView(origin=PARAMS, name="Run parameters"),
                    row_shares=[5, 4, 1],
                ),
                column_shares=[3, 2],
            ),
            row_shares=[7, 16],
        ),
        panel,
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
    if record.modes_eig:
        eig = record.modes_eig
        logger.log_summary(summary_modes(
            [m.label for m in eig], [m.damping for m in eig], [m.frequency for m in eig],
            identified={m.label: (m.damping, m.frequency) for m in record.modes_identified or ()},
            references=getattr(record, "references", None)))
    return logger.finish()


def write_rrd(record, path, *, overwrite: bool = False, options: RerunOptions = RerunOptions(),
              thresholds: DampingThresholds = DampingThresholds()) -> Path:
    """Write ``record`` to a .rrd that ``rerun PATH`` opens as a dashboard."""
    rec = open_recording(path, overwrite=overwrite, name=Path(path).stem)
    with rec:
        log_record(rec, record, options=options, thresholds=thresholds)
    return Path(path)
