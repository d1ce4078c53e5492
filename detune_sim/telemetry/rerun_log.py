"""Rerun logging of a run (rerun-sdk 0.41): a .rrd that opens as a dashboard.

Timelines (both durations): ``tau`` (the nondimensional time U t / c, one second of the timeline
per unit tau, so the time field reads "+400.0s" at tau = 400) and ``sim_time`` (seconds, tau *
seconds_per_tau).  The time panel uses ``tau`` when the run has no dimensional scales and
``sim_time`` when the chord and speed are given.

Rerun's time-series views label a duration axis in minutes past 60 s ("+6m 40s" for 400) and a
sequence axis as "#400 000" (measured in the 0.41 web viewer), so the dashboard's three time
plots are drawn in 2-D views with axes of their own, in tau ("0 100 200 300 400"), with a time
cursor that follows the timeline; Rerun's own time-series views of the same data are the
second tab ("interactive").  Entities:

* ``/verdict``: markdown shown on top: case, STABLE / UNSTABLE, the least-stable mode and its d
  (model, exact, p-k, identified) and a table of the least-stable modes; from the run's summary
  (``log_summary``), else from the model's eigenvalues and the latest identified window.
* ``/plots/{angle,moment,damping}``: the drawn plots: ``series/...`` in data units (tau, value;
  d on an asinh scale, linear within +-DAMPING_LINEAR) under a transform into a PLOT_W x PLOT_H
  box, ``axes/...`` the frame, zero line, ticks and their values, ``cursor`` the time cursor.
  Blades have one colour each (BLADE_COLORS), the colour of their number in the rotor view;
  modes with d > 0 are red.  The moment axis is scaled to the response after the first
  SPIKE_TAU: a larger initial spike is clipped at the frame and its peak given in the plot.
* ``/blades/angle/blade_NN``, ``/blades/moment/blade_NN``: Scalars (the interactive tab),
  bulk-sent with send_columns, in the blades' colours.
* ``/damping/identified/<mode>`` (sliding windows), ``/damping/eig/<mode>`` (model, constant),
  ``/damping/limits/{unstable,warn}``: Scalars of the paper's d (> 0 unstable).
* ``/root_locus/plane/{design,eig,identified,limits}``: d (x) vs omega/omega_0 (y); ``plane``
  carries a transform that flips y (Rerun's 2-D views point y down) and stretches the d axis
  (2-D views keep x and y to one scale; d spans ~1e-2, omega ~1e-1); ``/root_locus/axes`` its
  frame, ticks, values and key.  Only the least-stable model mode is labelled (the verdict
  table lists the others); ``identified`` changes with the time cursor (the latest window).
* ``/rotor/{disk,labels,blades,wave,key}``: the rotor drawn around a disk, each blade a bold
  chord at its stagger turned by its angle, amplified so that the largest |angle| of each frame
  is drawn as max_display_deg (or by a fixed factor): red angle > 0, blue < 0, grey to
  saturated with |angle|; ``wave`` (orange) the blade angles as a closed polar curve inside the
  disk, the travelling wave; ``labels`` the blade numbers in the blades' plot colours.  One
  frame per 1/frames_per_period of the dominant period, played back at ``fps``; beyond
  max_frames the frames go stroboscopic (whole periods plus one step), so long runs still show
  the travelling wave.
* ``/run/params``: the run parameters as a markdown table (long values summarised).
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
from .replay import ordered_params, short_value

APP_ID = "detune_sim"
SIM_TIME = "sim_time"
TAU = "tau"
VERDICT = "/verdict"
ANGLE = "/blades/angle"
MOMENT = "/blades/moment"
BENDING = "/blades/bending"         # bending-torsion runs: h (h/c, or m) and the lift
LIFT = "/blades/lift"
BENDING_DISPLAY = 0.3               # the rotor view: each frame's largest |h| drawn as this
                                    # fraction of the blade spacing
DAMPING = "/damping"
ROTOR = "/rotor"
LOCUS = "/root_locus"
PLANE = f"{LOCUS}/plane"
PARAMS = "/run/params"
PLOTS = "/plots"
PLOT_W, PLOT_H = 5.5, 1.0          # the drawn plots' box (view units)
SPIKE_TAU = 1.0                    # the moment axis is scaled to the response after this
DAMPING_LINEAR = 1e-3              # the damping axis: asinh(d / this), linear within +-this
TITLE_MAX = 40                     # view titles fit their panels (tests check the length)

_DISK_RADIUS = 1.0
_STAGGER_RAD = math.radians(30.0)   # display only: chords drawn 30 deg off the tangent
_STABLE, _UNSTABLE, _GREY = (60, 120, 220), (220, 50, 40), (150, 150, 150)
_WARN, _MODEL, _INK, _FRAME = (230, 140, 20), (40, 170, 90), (40, 40, 40), (120, 120, 120)


def blade_colors(n: int) -> np.ndarray:
    """One colour per blade, round the hue circle (neighbours close, opposite blades apart):
    (n, 3) uint8, the same in the plots, the interactive series and the rotor's numbers."""
    import colorsys
    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb(j / n, 0.85, 0.78)]
                     for j in range(n)], dtype=np.uint8)


def _mode_colors(damping, error_at: float) -> list:
    """Unstable modes (d > error_at) red shades, stable ones blue-green-grey shades."""
    d = np.asarray(damping, float)
    reds = [(215, 30, 30), (240, 110, 20), (170, 20, 90), (250, 60, 120)]
    cool = [(40, 90, 200), (30, 150, 150), (110, 110, 190), (60, 140, 70), (120, 120, 120),
            (20, 60, 120), (90, 170, 210), (130, 90, 60)]
    out, r, c = [], 0, 0
    for x in d:
        if np.isfinite(x) and x > error_at:
            out.append(reds[r % len(reds)])
            r += 1
        else:
            out.append(cool[c % len(cool)])
            c += 1
    return out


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


def _duration(timeline: str, seconds) -> rr.TimeColumn:
    """A duration column, rounded to the nanosecond like the MCAP stamps."""
    ns = np.rint(np.asarray(seconds, float) * 1e9).astype(np.int64)
    return rr.TimeColumn(timeline, duration=ns.astype("timedelta64[ns]"))


def _indexes(t, seconds_per_tau: float):
    """sim_time (s) and tau (one timeline second per tau) columns of times in seconds."""
    t = np.asarray(t, float)
    return [_duration(SIM_TIME, t), _duration(TAU, t / seconds_per_tau)]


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
    rows = "\n".join(f"| {k} | {short_value(v, 110).replace('|', '/')} |"
                     for k, v in ordered_params(params).items())
    return "| parameter | value |\n|---|---|\n" + rows


def _fmt(x) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "n/a"
    return f"{x:+.3e}" if np.isfinite(x) else "n/a"


def _num(x) -> str:
    try:
        return f"{float(x):.6g}"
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
    if params.get("case") not in (None, "null"):      # an MCAP's metadata: JSON text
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
            f"{ident} {_fmt(least.get('damping_identified'))} (d > 0: unstable); "
            f"the {min(n_rows, len(modes))} least-stable of {len(modes)} modes:\n\n")
    rows = sorted(modes, key=lambda m: -m["damping_eig"])[:n_rows]
    table = [f"| mode | d model | d exact | d p-k | d {ident} | omega/omega_0 |",
             "|---|---|---|---|---|---|"]
    table += [f"| {m['label']} | {_fmt(m['damping_eig'])} | {_fmt(m.get('damping_exact'))} | "
              f"{_fmt(m.get('damping_pk'))} | {_fmt(m.get('damping_identified'))} | "
              f"{float(m['frequency_eig']):.4f} |" for m in rows]
    return line + "\n".join(table)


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


# ---------------------------------------------------------------- drawn plots

def nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    """About n round values (1, 2, 2.5, 5 x 10^k apart) within [lo, hi]."""
    span = hi - lo
    if not (np.isfinite(span) and span > 0):
        return np.array([lo]) if np.isfinite(lo) else np.array([])
    base = 10.0 ** math.floor(math.log10(span / n))
    step = next(m * base for m in (1, 2, 2.5, 5, 10) if span / (m * base) <= n)
    ticks = np.arange(math.ceil(lo / step - 1e-9) * step, hi + 1e-9 * span, step)
    return np.where(np.abs(ticks) < 1e-9 * step, 0.0, ticks)


def tick_label(v: float) -> str:
    """A tick's value: plain within 1e-3 .. 1e5, else like 5e-4."""
    a = abs(v)
    if a == 0:
        return "0"
    if 1e-3 <= a < 1e5:
        return f"{v:.6g}"
    m, e = f"{v:.1e}".split("e")
    return f"{m.rstrip('0').rstrip('.')}e{int(e)}"


CHAR = 0.06      # a label's character width in plot-box units (PLOT_H = 1), roughly


def _left(x: float, text: str, h: float = 1.0) -> float:
    """The centre of a label whose left end is at x (labels are drawn centred)."""
    return x + 0.5 * CHAR * h * len(text)


def _right(x: float, text: str, h: float = 1.0) -> float:
    return x - 0.5 * CHAR * h * len(text)


def _radius(points: float):
    return rr.components.Radius.ui_points(points)


class _Axes:
    """Frame, ticks with values and axis names of a plot box (view units) in a 2-D view."""

    def __init__(self, rec, path: str):
        self.rec, self.path = rec, path

    def draw(self, box, xticks, yticks, xlabel: str, ylabel: str, notes=(), xcentre=True):
        """box (x0, y0, x1, y1), y down; ticks [(position, text)]; notes [(x, y, text, rgb)];
        xcentre: the x axis' name centred under the box, else at its right end."""
        x0, y0, x1, y1 = box
        h = y1 - y0
        tl = 0.035 * h
        lines = [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]
        lines += [[[x, y1], [x, y1 + tl]] for x, _ in xticks]
        lines += [[[x0, y], [x0 - tl, y]] for y, _ in yticks]
        grid = [[[x, y0], [x, y1]] for x, _ in xticks] + [[[x0, y], [x1, y]] for y, _ in yticks]
        self.rec.log(f"{self.path}/grid", rr.LineStrips2D(grid, colors=[(225, 225, 225)],
                                                          radii=_radius(0.5)), static=True)
        self.rec.log(f"{self.path}/frame", rr.LineStrips2D(lines, colors=[_FRAME],
                                                           radii=_radius(0.8)), static=True)
        pos = [[x, y1 + 0.13 * h] for x, _ in xticks] + \
              [[x0 - 0.05 * h - 0.025 * h * len(t), y] for y, t in yticks]
        text = [t for _, t in xticks] + [t for _, t in yticks]
        self.rec.log(f"{self.path}/values", rr.Points2D(
            pos, labels=text, colors=[_INK], radii=_radius(0.01),
            show_labels=True), static=True)
        xname = 0.5 * (x0 + x1) if xcentre else _right(x1, xlabel, h)
        names = [[xname, y1 + 0.29 * h], [_left(x0 - 0.3 * h, ylabel, h), y0 - 0.17 * h]]
        self.rec.log(f"{self.path}/names", rr.Points2D(
            names, labels=[xlabel, ylabel], colors=[_INK], radii=_radius(0.01),
            show_labels=True), static=True)
        if notes:
            self.rec.log(f"{self.path}/notes", rr.Points2D(
                [[x, y] for x, y, _, _ in notes], labels=[t for _, _, t, _ in notes],
                colors=[c for *_, c in notes], radii=_radius(0.01), show_labels=True),
                static=True)


class _Plot:
    """A time plot drawn in a 2-D view under PATH: series in data units (x tau, y value, y
    mapped by ``fy``) under PATH/series with a transform into the PLOT_W x PLOT_H box (set by
    ``frame``), axes under PATH/axes, a time cursor PATH/cursor."""

    def __init__(self, rec, path: str, fy=None):
        self.rec, self.path = rec, path
        self.fy = fy or (lambda y: np.asarray(y, float))
        self.blocks = {}          # series name -> number of blocks logged
        self.last = {}            # series name -> last point (joins the next block)
        self.axes = _Axes(rec, f"{path}/axes")
        self.xr = self.yr = None

    def add(self, name: str, x, y, color, width: float = 0.7, clip=None):
        """Append a block of a line series (static, one child entity per block)."""
        pts = np.column_stack([np.asarray(x, float), self.fy(y)])
        if name in self.last:
            pts = np.vstack([self.last[name], pts])
        self.last[name] = pts[-1:]
        b = self.blocks.get(name, 0)
        self.blocks[name] = b + 1
        self._strip(f"{name}/b{b:04d}", pts, color, width, clip)
        return f"{name}/b{b:04d}", pts

    def _strip(self, sub, pts, color, width, clip=None):
        if clip is not None:
            pts = np.column_stack([pts[:, 0], np.clip(pts[:, 1], *clip)])
        self.rec.log(f"{self.path}/series/{sub}", rr.LineStrips2D(
            [pts], colors=[color], radii=_radius(width)), static=True)

    def put(self, sub: str, x, y, color, width=0.7, points: bool = False):
        """A whole series at once (replaces an earlier one of the same name)."""
        pts = np.column_stack([np.asarray(x, float), self.fy(y)])
        if points:
            self.rec.log(f"{self.path}/series/{sub}", rr.Points2D(
                pts, colors=[color], radii=_radius(2.2)), static=True)
        else:
            self._strip(sub, pts, color, width)

    def to_box(self, x, y):
        """Data (x, mapped y) -> box coordinates."""
        (x0, x1), (y0, y1) = self.xr, self.yr
        return ((np.asarray(x, float) - x0) * PLOT_W / (x1 - x0),
                PLOT_H * (y1 - np.asarray(y, float)) / (y1 - y0))

    def frame(self, xr, yr, yticks, xlabel, ylabel, notes=(), zero: bool = True):
        """Fix the ranges (data x, mapped y), draw the axes; yticks [(data y, text)], notes
        [(x, y, text, rgb)] in box coordinates."""
        (x0, x1), (y0, y1) = xr, yr
        x1 = x1 if x1 > x0 else x0 + 1.0
        y1 = y1 if y1 > y0 else y0 + 1.0
        self.xr, self.yr = (x0, x1), (y0, y1)
        sx, sy = PLOT_W / (x1 - x0), PLOT_H / (y1 - y0)
        self.rec.log(f"{self.path}/series", rr.Transform3D(
            translation=[-x0 * sx, y1 * sy, 0.0], scale=[sx, -sy, 1.0]), static=True)
        xt = [(self.to_box(v, y0)[0], tick_label(v)) for v in nice_ticks(x0, x1)]
        yt = [(float(self.to_box(x0, self.fy([v])[0])[1]), t) for v, t in yticks]
        yt = [(y, t) for y, t in yt if -1e-9 <= y <= PLOT_H + 1e-9]
        self.axes.draw((0.0, 0.0, PLOT_W, PLOT_H), xt, yt, xlabel, ylabel, notes,
                       xcentre=False)
        if zero and y0 < float(self.fy([0.0])[0]) < y1:
            yz = float(self.to_box(x0, self.fy([0.0])[0])[1])
            self.rec.log(f"{self.path}/axes/zero", rr.LineStrips2D(
                [[[0.0, yz], [PLOT_W, yz]]], colors=[(0, 0, 0)], radii=_radius(0.9)),
                static=True)

    def cursor(self, t, tau, seconds_per_tau):
        """The time cursor at each of the times t (s; tau the same in tau)."""
        if self.xr is None or not len(t):
            return
        x = self.to_box(tau, 0.0)[0]
        x = np.clip(x, 0.0, PLOT_W)
        strips = np.stack([np.column_stack([x, np.zeros_like(x)]),
                           np.column_stack([x, np.full_like(x, PLOT_H)])], axis=1)
        self.rec.send_columns(f"{self.path}/cursor", indexes=_indexes(t, seconds_per_tau),
                              columns=rr.LineStrips2D.columns(
                                  strips=strips, colors=np.tile([[20, 20, 20]], (x.size, 1)),
                                  radii=np.full(x.size, -1.2)))


def _asinh(d):
    return np.arcsinh(np.asarray(d, float) / DAMPING_LINEAR)


def damping_ticks(lo: float, hi: float):
    """[(d, text)]: 0, +-DAMPING_LINEAR and every decade up to the range, and 5 x each."""
    out = [(0.0, "0")]
    e = round(math.log10(DAMPING_LINEAR))
    while 10.0 ** e <= max(abs(lo), abs(hi)) * 1.0001:
        for m in (1, 5):
            v = m * 10.0 ** e
            for s in (1, -1):
                if lo <= s * v <= hi:
                    out.append((s * v, f"{'+' if s > 0 else '-'}{m}e{e}"))
        e += 1
    return sorted(out)


def _spread(ys, gap: float):
    """Positions near ys (sorted order kept) at least gap apart."""
    order = np.argsort(ys)
    out = np.array(ys, float)
    for a, b in zip(order[:-1], order[1:]):
        if out[b] - out[a] < gap:
            out[b] = out[a] + gap
    return out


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
                 seconds_per_tau: float | None = None, timeline: str | None = None,
                 bending: dict | None = None):
        self.rec = rec
        self.bending = bending      # bending-torsion: {"position": unit, "effort": unit}
        self.names = blade_names(n_blades)
        self.colors = blade_colors(n_blades)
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
        self._plots = {"angle": _Plot(rec, f"{PLOTS}/angle"),
                       "moment": _Plot(rec, f"{PLOTS}/moment"),
                       "damping": _Plot(rec, f"{PLOTS}/damping", fy=_asinh)}
        if bending is not None:
            self._plots["bending"] = _Plot(rec, f"{PLOTS}/bending")
        self._peak = {"angle": 0.0, "moment": 0.0, "spike": 0.0, "bending": 0.0}
        self._early = []        # moment strips within SPIKE_TAU of the start: (sub, pts, colour)
        self._track = {}        # identified: label -> ([t s], [d])
        self._cursor_t = []     # rotor frame times (s): the plots' time cursor
        self._drawn = False
        self.spike = None       # (peak, clipped at) of the moment's initial spike, if clipped
        theta = 0.5 * math.pi + 2.0 * math.pi * np.arange(n_blades) / n_blades
        self._theta = theta
        self._chord = min(0.5, 0.9 * 2.0 * math.pi * _DISK_RADIUS / n_blades)
        self._centres = 1.25 * _DISK_RADIUS * np.column_stack([np.cos(theta), np.sin(theta)])
        circle = np.linspace(0.0, 2.0 * math.pi, 121)
        ring = np.column_stack([np.cos(circle), -np.sin(circle)])
        rec.log(f"{ROTOR}/disk", rr.LineStrips2D(
            [ring * _DISK_RADIUS, ring * 0.6 * _DISK_RADIUS], colors=[(110, 110, 110)],
            radii=_radius(1.5)), static=True)
        rec.log(f"{ROTOR}/labels", rr.Points2D(
            self._centres * [1.45, -1.45], radii=_radius(0.5),
            labels=[n.removeprefix("blade_") for n in self.names], colors=self.colors,
            show_labels=True), static=True)
        rec.log(f"{ROTOR}/key", rr.Points2D(
            [[-2.3, -1.9], [2.3, -1.9], [-2.3, 1.9], [2.3, 1.9]],
            labels=["chords: red α > 0, blue α < 0", "orange: travelling wave",
                    "numbers: colours of the plots",
                    (f"each frame's largest |α| drawn {options.max_display_deg:g}°"
                     if self._amp is None else f"α drawn × {self._amp:g}")],
            colors=[_INK, (200, 120, 10), _INK, _INK], radii=_radius(0.01), show_labels=True),
            static=True)
        if bending is not None:          # under the first key: the chords' shift
            rec.log(f"{ROTOR}/key_bending", rr.Points2D(
                [[-2.75, -1.6]], labels=[f"chords moved by h, largest {BENDING_DISPLAY:g} pitch"],
                colors=[_INK], radii=_radius(0.01), show_labels=True), static=True)
        rec.log(PLANE, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        for name, color in (("unstable", _UNSTABLE), ("warn", _WARN)):
            rec.log(f"{DAMPING}/limits/{name}", rr.SeriesLines(colors=[color], widths=[1.0]),
                    static=True)
        for j, name in enumerate(self.names):
            for path in (ANGLE, MOMENT) + (() if bending is None else (BENDING, LIFT)):
                rec.log(f"{path}/{name}", rr.SeriesLines(colors=[self.colors[j]], names=[name],
                                                         widths=[1.0]), static=True)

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
            np.column_stack([d, f]), labels=labels, radii=_radius(3.0),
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
            radii=_radius(5.0), colors=[_MODEL]), static=True)

    # ---- time series

    def log_states(self, t, angle, moment, bending=None, lift=None):
        """One block: time (n,) in seconds, angle and moment (n, n_blades); a bending-torsion
        logger's bending (its position unit) and lift too."""
        t = np.asarray(t, float)
        angle, moment = np.asarray(angle, float), np.asarray(moment, float)
        if (bending is None) != (self.bending is None):
            raise ValueError("bending goes to a bending-torsion logger (bending=units), only")
        if bending is not None:
            bending, lift = np.asarray(bending, float), np.asarray(lift, float)
            self._peak["bending"] = max(self._peak["bending"], float(np.max(np.abs(bending))))
        self._t_range = [min(self._t_range[0], t[0]), max(self._t_range[1], t[-1])]
        tau = t / self._to_s
        early = tau < self._t_range[0] / self._to_s + SPIKE_TAU
        self._peak["angle"] = max(self._peak["angle"], float(np.max(np.abs(angle))))
        if early.any():
            self._peak["spike"] = max(self._peak["spike"], float(np.max(np.abs(moment[early]))))
        if (~early).any():
            self._peak["moment"] = max(self._peak["moment"],
                                       float(np.max(np.abs(moment[~early]))))
        for j, name in enumerate(self.names):
            self._series(f"{ANGLE}/{name}", t, angle[:, j])
            self._series(f"{MOMENT}/{name}", t, moment[:, j])
            self._plots["angle"].add(name, tau, angle[:, j], self.colors[j])
            sub, pts = self._plots["moment"].add(name, tau, moment[:, j], self.colors[j])
            if early.any():                  # redrawn clipped if the spike turns out large
                self._early.append((sub, pts, self.colors[j]))
            if bending is not None:
                self._series(f"{BENDING}/{name}", t, bending[:, j])
                self._series(f"{LIFT}/{name}", t, lift[:, j])
                self._plots["bending"].add(name, tau, bending[:, j], self.colors[j])
        self._log_frames(t, angle, bending)
        if not self._drawn:              # provisional axes for a live viewer; redrawn at finish
            self._draw_time_plots(cursor=False)
            self._drawn = True

    def log_identified(self, t, labels, damping, frequency):
        """Sliding-window estimates: t (k,), damping and frequency (k, n_modes)."""
        t = np.atleast_1d(np.asarray(t, float))
        d = np.asarray(damping, float).reshape(t.size, -1)
        f = np.asarray(frequency, float).reshape(t.size, -1)
        for j, label in enumerate(labels):
            self._series(f"{DAMPING}/identified/{_entity(label)}", t, d[:, j])
            self._identified[label] = (d[-1, j], f[-1, j])
            track = self._track.setdefault(label, ([], []))
            track[0].extend(t.tolist())
            track[1].extend(d[:, j].tolist())
        self._locus.append((d.ravel(), f.ravel()))
        points = np.stack([d, f], axis=-1).reshape(-1, 2)
        columns = rr.Points2D.columns(positions=points, colors=np.tile([[30, 30, 30]],
                                                                       (points.shape[0], 1)))
        self.rec.send_columns(f"{PLANE}/identified", indexes=_indexes(t, self._to_s),
                              columns=columns.partition([len(labels)] * t.size))

    def _log_frames(self, t, angle, bending=None):
        if self._frame_dt is None:
            self._start_animation(t, angle)
        frame_times = np.arange(self._next_frame, t[-1] + 0.5 * self._frame_dt, self._frame_dt)
        frame_times = frame_times[frame_times <= t[-1]]
        if frame_times.size == 0:
            return
        self._next_frame = frame_times[-1] + self._frame_dt
        idx = np.unique(np.clip(np.searchsorted(t, frame_times), 0, t.size - 1))
        self._cursor_t.extend(t[idx].tolist())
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
        centres = self._centres
        if bending is not None:      # h along the rotation (towards blade j + 1), per frame
            h = bending[idx]
            peak = np.max(np.abs(h), axis=1, keepdims=True)
            spacing = 2.0 * math.pi * 1.25 * _DISK_RADIUS / len(self.names)
            shift = BENDING_DISPLAY * spacing * h / np.where(peak > 0, peak, 1.0)
            tangent = np.column_stack([-np.sin(self._theta), np.cos(self._theta)])
            centres = centres + shift[..., None] * tangent
        strips = np.stack([centres + half, centres - half], axis=-2)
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

    # ---- the drawn plots

    def _tau_range(self):
        t0, t1 = self._t_range
        if self._span and t0 <= t1:
            t1 = max(t1, t0 + self._span)
        return t0 / self._to_s, t1 / self._to_s

    def _xlabel(self, extra: str = "") -> str:
        s = self._to_s
        base = "tau = U t / c" + ("" if s == 1.0 else f"  (t = {s:.4g} s × tau)")
        return base + extra

    def moment_range(self):
        """(half range of the moment axis, spike peak or None): the response after SPIKE_TAU,
        padded 10 %; an initial spike larger than twice that is clipped."""
        late, spike = self._peak["moment"], self._peak["spike"]
        if late > 0 and spike > 2.0 * late:
            return 1.1 * late, spike
        return 1.1 * max(late, spike) or 1.0, None

    def _draw_time_plots(self, cursor: bool = True):
        xr = self._tau_range()
        a = 1.08 * self._peak["angle"] or 1.0
        ticks = [(v, tick_label(v)) for v in nice_ticks(-a, a)]
        angle = self._plots["angle"]
        legend = [(PLOT_W + 0.25 + 0.35 * (j // 6), PLOT_H * (j % 6 + 0.5) / 6,
                   n.removeprefix("blade_"), tuple(int(c) for c in self.colors[j]))
                  for j, n in enumerate(self.names)] if len(self.names) <= 24 else []
        angle.frame(xr, (-a, a), ticks, self._xlabel(), "α [rad]", legend)
        m, spike = self.moment_range()
        notes = []
        if spike is not None:
            text = f"t = 0 spike: peak {spike:.3g}, drawn clipped at ±{m:.2g}"
            notes = [(_right(PLOT_W, text), -0.17, text, _UNSTABLE)]
            self.spike = (spike, m)
            for sub, pts, color in self._early:
                self._plots["moment"]._strip(sub, pts, color, 0.7, clip=(-m, m))
        ticks = [(v, tick_label(v)) for v in nice_ticks(-m, m)]
        self._plots["moment"].frame(xr, (-m, m), ticks, self._xlabel(),
                                    f"C_M [{self.moment_unit}]" if self.moment_unit != "C_M"
                                    else "C_M", notes)
        if self.bending is not None:
            b = 1.08 * self._peak["bending"] or 1.0
            unit = self.bending["position"]
            self._plots["bending"].frame(xr, (-b, b), [(v, tick_label(v)) for v in
                                                        nice_ticks(-b, b)],
                                         self._xlabel(), f"h [{unit}]", legend)
        for name in ("angle", "moment") + (("bending",) if self.bending else ()) if cursor \
                else ():
            self._cursor(self._plots[name])

    def _cursor(self, plot):
        if self._cursor_t:
            t = np.asarray(self._cursor_t)
            plot.cursor(t, t / self._to_s, self._to_s)

    def _draw_damping(self):
        plot = self._plots["damping"]
        xr = self._tau_range()
        th = self.thresholds
        values = [th.error_at, th.warn_at]
        labels, d_eig = (self._eig[0], self._eig[1]) if self._eig is not None else ([], [])
        values += [x for x in d_eig if np.isfinite(x)]
        for _, ds in self._track.values():
            values += [x for x in ds if np.isfinite(x)]
        lo, hi = _asinh(min(values)), _asinh(max(values))
        pad = 0.08 * (hi - lo or 1.0)
        ticks = damping_ticks(min(values), max(values))
        colors = dict(zip(labels, _mode_colors(d_eig, th.error_at)))
        for label, (ts, ds) in self._track.items():
            colors.setdefault(label, _GREY)
        for label, d in zip(labels, d_eig):
            plot.put(f"eig/{_entity(label)}", list(xr), [d, d], colors[label], width=0.9)
        for label, (ts, ds) in self._track.items():
            plot.put(f"identified/{_entity(label)}", np.asarray(ts) / self._to_s, ds,
                     colors[label], points=True)
        plot.put("limits/warn", list(xr), [th.warn_at] * 2, _WARN, width=0.6)
        notes = []
        if len(labels):
            keep = sorted(self._least_stable(d_eig, 3) |
                          {i for i, x in enumerate(d_eig) if x > th.error_at})
            (y0, y1) = (lo - pad, hi + pad)
            ys = PLOT_H * (y1 - _asinh([d_eig[i] for i in keep])) / (y1 - y0)
            ys = _spread(ys, 0.17 * PLOT_H)
            texts = [f"{labels[i]} {d_eig[i]:+.1e}" for i in keep]
            notes = [(_left(PLOT_W + 0.08, t), y, t, colors[labels[i]])
                     for i, y, t in zip(keep, ys, texts)]
        right = PLOT_W
        for text, color in (("red: d > 0, unstable", _UNSTABLE),
                            (f"orange: warn d = {tick_label(th.warn_at)}", _WARN),
                            (f"asinh scale, linear within ±{tick_label(DAMPING_LINEAR)}", _INK)):
            notes.append((_right(right, text), -0.17, text, color))
            right -= CHAR * (len(text) + 3)
        text = "lines: model · dots: identified (sliding windows)"
        notes.append((_left(0.0, text), PLOT_H + 0.29, text, _INK))
        plot.frame(xr, (lo - pad, hi + pad), ticks, self._xlabel(),
                   "d", notes)
        self._cursor(plot)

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
        """Constant lines (eigenvalues, thresholds) over the logged span, the drawn plots'
        axes, the verdict; send the blueprint."""
        t0, t1 = self._t_range
        if t0 <= t1:
            ends = [t0, t1] if t1 > t0 else [t0]
            th = self.thresholds
            self._series(f"{DAMPING}/limits/unstable", ends, [th.error_at] * len(ends))
            self._series(f"{DAMPING}/limits/warn", ends, [th.warn_at] * len(ends))
            if self._eig is not None:
                for label, d, color in zip(*self._eig[:2],
                                           _mode_colors(self._eig[1], th.error_at)):
                    path = f"{DAMPING}/eig/{_entity(label)}"
                    self.rec.log(path, rr.SeriesLines(colors=[color], widths=[1.0]),
                                 static=True)
                    self._series(path, ends, [d] * len(ends))
            self._draw_time_plots()
            self._draw_damping()
        self._log_limit_lines()
        self.rec.log(PLANE, rr.Transform3D(scale=[self.locus_x_scale, -1.0, 1.0]), static=True)
        self._draw_locus_axes()
        self.rec.log(VERDICT, rr.TextDocument(self.verdict(), media_type="text/markdown"),
                     static=True)
        bounds = self.locus_view_bounds()
        m, spike = self.moment_range()
        blueprint = dashboard(self.moment_unit, self.playback_speed, bounds,
                              timeline=self.default_timeline, time_range=self._time_range(),
                              angle_range=1.08 * self._peak["angle"] or None,
                              moment_range=m if t0 <= t1 else None,
                              spike=spike is not None, bending=self.bending,
                              bending_range=1.08 * self._peak["bending"] or None)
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
        s = self._to_s if self.default_timeline == TAU else 1.0
        return rr.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=float(t0 / s)),
                            end=rrb.TimeRangeBoundary.absolute(seconds=float(t1 / s)))

    @property
    def playback_fps(self) -> float:
        """Rotor frames per wall second (the options' fps)."""
        return float(self.options.fps)

    @property
    def playback_speed(self) -> float:
        """Timeline seconds per wall second so that the rotor frames play at ``fps`` (on tau:
        tau per wall second)."""
        if not self._frame_dt:
            return 1.0
        per = self._frame_dt * self.options.fps
        return float(per / self._to_s if self.default_timeline == TAU else per)

    def locus_bounds(self):
        """((d_min, d_max), (f_min, f_max)) of everything on the root-locus plane, padded."""
        if not self._locus:
            return None
        th = self.thresholds
        d = np.concatenate([np.ravel(a) for a, _ in self._locus] + [[th.error_at, th.warn_at]])
        f = np.concatenate([np.ravel(b) for _, b in self._locus])
        d, f = d[np.isfinite(d)], f[np.isfinite(f)]
        if f.size == 0:
            return None
        pad_d = 0.1 * (np.ptp(d) or 0.01)
        pad_f = 0.1 * (np.ptp(f) or 0.01)
        return ((d.min() - pad_d, d.max() + pad_d), (f.min() - pad_f, f.max() + pad_f))

    def locus_view_bounds(self):
        """The root-locus view's ((x0, x1), (y0, y1)) in view units (d stretched, y flipped),
        with room for the axes' values and the key."""
        bounds = self.locus_bounds()
        if bounds is None:
            return None
        (d0, d1), (f0, f1) = bounds
        s, h = self.locus_x_scale, f1 - f0
        return ((d0 * s - 0.32 * h, d1 * s + 1.25 * h), (-f1 - 0.22 * h, -f0 + 0.40 * h))

    def _log_limit_lines(self):
        bounds = self.locus_bounds()
        if bounds is None:
            return
        (_, _), (f0, f1) = bounds
        th = self.thresholds
        self.rec.log(f"{PLANE}/limits", rr.LineStrips2D(
            [[[th.error_at, f0], [th.error_at, f1]], [[th.warn_at, f0], [th.warn_at, f1]]],
            colors=[_UNSTABLE, _WARN], radii=_radius(1.0)), static=True)

    def _draw_locus_axes(self):
        bounds = self.locus_bounds()
        if bounds is None:
            return
        (d0, d1), (f0, f1) = bounds
        s, h = self.locus_x_scale, f1 - f0
        xt = [(v * s, tick_label(v)) for v in nice_ticks(d0, d1, 5)]
        yt = [(-v, tick_label(v)) for v in nice_ticks(f0, f1, 5)]
        x0, x1 = d0 * s, d1 * s
        th = self.thresholds
        rows = [("● model modes (time domain)", _MODEL),
                ("● identified (latest window)", (30, 30, 30)),
                ("● design point (k-method), d < 0", _STABLE),
                ("● design point (k-method), d > 0", _UNSTABLE),
                ("| red line: d = 0, flutter", _UNSTABLE),
                (f"| orange line: warn, d = {tick_label(th.warn_at)}", _WARN)]
        key = [(_left(x1 + 0.08 * h, t, 0.6 * h), -f1 + (0.08 + 0.15 * i) * h, t, c)
               for i, (t, c) in enumerate(rows)]
        _Axes(self.rec, f"{LOCUS}/axes").draw((x0, -f1, x1, -f0), xt, yt,
                                              "d (paper eq. 8; > 0 unstable)", "ω/ω₀", key)


def _cut(title: str) -> str:
    return title if len(title) <= TITLE_MAX else title[:TITLE_MAX - 1] + "…"


def dashboard(moment_unit: str, playback_speed: float = 1.0, locus_bounds=None, *,
              timeline: str = SIM_TIME, fps: float | None = None, time_range=None,
              angle_range: float | None = None, moment_range: float | None = None,
              spike: bool = False, bending: dict | None = None,
              bending_range: float | None = None) -> rrb.Blueprint:
    """Default layout: the verdict and the run parameters on top; the drawn time plots (tab 1)
    or Rerun's interactive time series (tab 2) left; rotor and root locus right.
    locus_bounds: the root-locus view's ((x0, x1), (y0, y1)) in view units; timeline: the time
    panel's (tau or sim_time); time_range: rr.TimeRange the interactive series show;
    angle_range, moment_range: their half ranges (the moment's excludes a clipped spike)."""
    bounds = None
    if locus_bounds is not None:
        (x0, x1), (y0, y1) = locus_bounds
        bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])
    plot_bounds = rrb.VisualBounds2D(x_range=[-0.45, PLOT_W + 1.05],
                                     y_range=[-0.28, PLOT_H + 0.50])
    x = {} if time_range is None else {"axis_x": rrb.TimeAxis(view_range=time_range)}
    unit = "1 s = 1 tau" if timeline == TAU else "s"

    def y(r):
        return {} if not r else {"axis_y": rrb.ScalarAxis(range=[-r, r])}

    flap = () if bending is None else (
        rrb.Spatial2DView(origin=f"{PLOTS}/bending", name=_cut(
            f"Bending h [{bending['position']}] (colour: blade)"), visual_bounds=plot_bounds),)
    drawn = rrb.Vertical(
        rrb.Spatial2DView(origin=f"{PLOTS}/angle", name="Blade angle α (colour: blade)",
                          visual_bounds=plot_bounds),
        *flap,
        rrb.Spatial2DView(origin=f"{PLOTS}/moment",
                          name=_cut("Aerodynamic moment" + (" (t = 0 spike clipped)"
                                                            if spike else "")),
                          visual_bounds=plot_bounds),
        rrb.Spatial2DView(origin=f"{PLOTS}/damping", name="Modal damping d (> 0 unstable)",
                          visual_bounds=plot_bounds),
        name="Plots (time in tau)")
    flap = () if bending is None else (
        rrb.TimeSeriesView(origin=BENDING, name=_cut(
            f"Bending h [{bending['position']}] vs {timeline}"), **x, **y(bending_range),
            plot_legend=rrb.PlotLegend(visible=False)),
        rrb.TimeSeriesView(origin=LIFT, name=_cut(f"Lift [{bending['effort']}] vs {timeline}"),
                           **x, plot_legend=rrb.PlotLegend(visible=False)))
    interactive = rrb.Vertical(
        rrb.TimeSeriesView(origin=ANGLE, name=_cut(f"Blade angle [rad] vs {timeline}"), **x,
                           **y(angle_range), plot_legend=rrb.PlotLegend(visible=False)),
        *flap,
        rrb.TimeSeriesView(origin=MOMENT, name=_cut(f"Moment [{moment_unit}] vs {timeline}"),
                           **x, **y(moment_range), plot_legend=rrb.PlotLegend(visible=False)),
        rrb.TimeSeriesView(origin=DAMPING, name=_cut(f"Damping d vs {timeline} ({unit})"), **x,
                           plot_legend=rrb.PlotLegend(visible=False)),
        name=_cut(f"Interactive ({timeline}: {unit})"))
    panel = rrb.TimePanel(timeline=timeline, playback_speed=playback_speed, fps=fps,
                          state="collapsed")
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.TextDocumentView(origin=VERDICT, name="Verdict"),
                rrb.TextDocumentView(origin=PARAMS, name="Run parameters"),
                column_shares=[3, 2]),
            rrb.Horizontal(
                rrb.Tabs(drawn, interactive, active_tab=0),
                rrb.Vertical(
                    rrb.Spatial2DView(origin=ROTOR, name="Rotor: blade angles, amplified"
                                      if bending is None else "Rotor: α and h, amplified",
                                      visual_bounds=rrb.VisualBounds2D(
                                          x_range=[-3.9, 3.9], y_range=[-2.25, 2.25])),
                    rrb.Spatial2DView(origin=LOCUS, name="Root locus: d vs ω/ω₀",
                                      visual_bounds=bounds),
                    row_shares=[1, 1]),
                column_shares=[3, 2]),
            row_shares=[6, 15]),
        panel,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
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
    bending = None
    if record.bending is not None:
        from ..conventions import Scales
        from .mcap_writer import bending_units
        bending = bending_units(Scales(**record.params["scales"]) if record.params.get("scales")
                                else Scales())
    logger = RerunLogger(rec, record.n_blades, moment_unit=record.moment_unit, options=options,
                         thresholds=thresholds, span_s=float(t[-1] - t[0]), bending=bending)
    logger.log_params(record.params)
    logger.log_root_locus(record.root_locus)
    if record.modes_eig:
        logger.log_eig([m.label for m in record.modes_eig], [m.damping for m in record.modes_eig],
                       [m.frequency for m in record.modes_eig])
    for start in range(0, t.size, block):
        stop = start + block
        more = () if bending is None else (bending["factor"] * record.bending[start:stop],
                                           record.lift[start:stop])
        logger.log_states(t[start:stop], record.angle[start:stop], record.moment[start:stop],
                          *more)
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
