"""Synthesis of tip-timing data: when each blade passes each probe, and the deflection it implies.

Geometry (docs in PHYSICS.md "Blade tip timing"; all derived here):

* Rotor angle phi(t), increasing in the direction of rotation; the once-per-revolution (OPR)
  pulses are at phi = 2 pi n.  Blade j (undeflected, at the probes' chord station) is at casing
  angle ``phi + beta_0 - 2 pi j / N``: blade j + 1 trails blade j, as the cascade's blade n + 1
  lies against the rotation (detune_sim.conventions), so blades pass a probe in the order
  0, 1, 2, ...  beta_0 = ``TipTimingConfig.reference_rad``.
* A probe at casing angle theta_p sees blade j of revolution n when
  ``phi(t) + u_j(t) / R = 2 pi n + phi*_pj``, ``phi*_pj = (theta_p - beta_0 + 2 pi j / N) mod 2 pi``,
  where u_j is the tip displacement along the rotation that the probe sees (m) and R the tip
  radius.  The blade moves while it passes, so this is solved as the implicit equation it is
  (Newton on the interpolated motion, to rounding).
* What the probe sees.  The probe looks at a fixed axial position: the one of chord station s
  of the undeflected tip section.  Chord frame (x along the chord, y normal, conventions): the
  rotation is along ``-(sin xi, cos xi)``, the axial direction ``(cos xi, -sin xi)`` (xi the
  stagger from axial).  A section twisted by alpha (leading edge up) about x0 and moved by h
  chords along +y has its chord line at ``(e cos alpha, h c - e sin alpha)``, e the distance
  from the axis along the chord.  The probe sees the point of that line at its axial position,
  ``e' = (e_s cos xi + h c sin xi) / cos(xi - alpha)`` with ``e_s = (s - x0) c``, so

      u = e_s sin xi - e' sin(xi - alpha) - h c cos xi          (exact for a rigid section)
        = ((s - x0) alpha - h) c / cos xi + O(alpha^2)          (linearised)

  i.e. a chord-normal displacement w = -(s - x0) c alpha + h c shifts the arrival by
  ``-w / cos xi`` of tip travel, not ``w cos xi``: the material point moves along the rotation
  by ``-w cos xi``, and the probe, fixed axially, sees a point of the chord that slides by
  ``-w sin xi tan xi`` more (the material point also moves axially by -w sin xi).  The
  second-order term is ``alpha tan(xi)`` relative (1.7 % at alpha = 0.01, xi = 59.5 deg); the
  exact form is used.
* Deflection from the arrival time (what a rig computes): ``x = R (2 pi n + phi*_pj -
  phi_ref(t_arrival))`` with phi_ref the rotor angle from the OPR pulses (a not-a-knot cubic
  spline through (t_n, 2 pi n): exact for constant speed and for a constant-acceleration ramp).
  Positive along the rotation (the blade early), as bladesight's tip deflection.
* Interpolation of the sampled motion: piecewise cubic Hermite on the record's angles and rates
  (exact slopes).  Its error is at most ``dt^4 / 384 max|alpha''''|``: relative
  ``(omega dt)^4 / 384`` for a harmonic motion at omega, 1.6e-4 at the simulator's largest
  step (omega dt = 0.5), 4e-6 at omega dt = 0.2 (``hermite_error_bound``).  Without rates the
  slopes of a not-a-knot cubic spline are used (the bound then is 5/384).
"""
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import BadInput
from .config import TipTimingConfig

NEWTON_STEPS = 30
MAX_ALPHA = 0.2          # rad: beyond it the probe can leave the chord; rigid-section formula
MAX_PLUNGE = 0.1         # chords: moves the point seen along the chord by h tan(xi) (0.17 c at
                         # xi = 59.5 deg; a twist of MAX_ALPHA moves it by 0.1-0.22 c at
                         # station 0.9, x0 0.5)


def hermite_error_bound(omega_rad_s: float, dt_s: float) -> float:
    """Largest relative error of the Hermite interpolation of a harmonic motion at omega."""
    return float((omega_rad_s * dt_s) ** 4 / 384.0)


@dataclass(frozen=True)
class TipSection:
    """The blade tip section: chord (m), elastic axis x0 (chords from the LE), stagger from
    axial (deg, in (0, 90))."""

    chord_m: float
    x0: float
    stagger_deg: float

    def __post_init__(self):
        if not (np.isfinite(self.chord_m) and self.chord_m > 0):
            raise BadInput(f"chord_m must be > 0, got {self.chord_m}")
        if not np.isfinite(self.x0):
            raise BadInput(f"x0 must be finite, got {self.x0}")
        if not 0.0 < self.stagger_deg < 90.0:
            raise BadInput(f"stagger_deg must be in (0, 90), got {self.stagger_deg}")

    @classmethod
    def from_cascade(cls, cascade, chord_m: float) -> "TipSection":
        return cls(float(chord_m), float(cascade.x0), float(cascade.stagger_deg))

    def displacement(self, station: float, alpha, h=0.0):
        """u (m, along the rotation) seen at chord station s for twist alpha (rad) and plunge h
        (chords), and its derivatives du/dalpha (m/rad), du/dh (m/chord)."""
        xi, c = np.radians(self.stagger_deg), self.chord_m
        e_s = (station - self.x0) * c
        a = e_s * np.cos(xi) + h * c * np.sin(xi)
        tan = np.tan(xi - alpha)
        u = e_s * np.sin(xi) - a * tan - h * c * np.cos(xi)
        return u, a / np.cos(xi - alpha) ** 2, -c * np.sin(xi) * tan - c * np.cos(xi)

    def gain(self, station: float) -> float:
        """Linear du/dalpha at alpha = 0: (s - x0) c / cos(xi) (m/rad)."""
        return (station - self.x0) * self.chord_m / np.cos(np.radians(self.stagger_deg))


def _slopes(time, y, rate):
    if rate is not None:
        return np.asarray(rate, dtype=float)
    return CubicSpline(time, y, axis=0)(time, 1)


@dataclass(frozen=True)
class BladeMotion:
    """Sampled blade motion: time (n,) s; angle (n, N) rad, rate (n, N) rad/s (None: spline
    slopes); plunge h (n, N) chords and its rate (chords/s), None for torsion only."""

    time_s: np.ndarray
    angle: np.ndarray
    rate: np.ndarray | None = None
    plunge: np.ndarray | None = None
    plunge_rate: np.ndarray | None = None
    _slopes: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        t = np.asarray(self.time_s, dtype=float)
        a = np.asarray(self.angle, dtype=float)
        if t.ndim != 1 or t.size < 4 or a.shape[:1] != t.shape or a.ndim != 2:
            raise BadInput(f"blade motion needs >= 4 samples: time (n,), angle (n, N); got "
                           f"{t.shape}, {a.shape}")
        if not np.all(np.diff(t) > 0) or not np.all(np.isfinite(a)):
            raise BadInput("blade motion: times must increase and angles be finite")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "angle", a)
        h = None if self.plunge is None else np.asarray(self.plunge, dtype=float)
        if h is not None and h.shape != a.shape:
            raise BadInput(f"plunge must have the angles' shape {a.shape}, got {h.shape}")
        object.__setattr__(self, "plunge", h)
        object.__setattr__(self, "_slopes", (
            _slopes(t, a, self.rate),
            None if h is None else _slopes(t, h, self.plunge_rate)))

    @property
    def n_blades(self) -> int:
        return self.angle.shape[1]

    @classmethod
    def from_record(cls, record) -> "BladeMotion":
        """A SimulationRecord's motion: angles rad, velocities rad/s, and a bending-torsion
        record's plunge h/c and its rate 1/s."""
        return cls(record.time_s, record.angle, record.velocity,
                   getattr(record, "bending", None), getattr(record, "bending_velocity", None))

    def at(self, t, blade):
        """(alpha, alpha', h, h') at times t (s) of blades ``blade`` (arrays of one shape);
        h = h' = 0 without plunge."""
        time = self.time_s
        i = np.clip(np.searchsorted(time, t, side="right") - 1, 0, time.size - 2)
        dt = time[i + 1] - time[i]
        s = (t - time[i]) / dt
        s2, s3 = s * s, s * s * s
        w = (2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2)
        dw = (6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s)

        def hermite(y, m):
            y0, y1, m0, m1 = y[i, blade], y[i + 1, blade], m[i, blade], m[i + 1, blade]
            value = w[0] * y0 + w[1] * dt * m0 + w[2] * y1 + w[3] * dt * m1
            slope = (dw[0] * y0 + dw[2] * y1) / dt + dw[1] * m0 + dw[3] * m1
            return value, slope

        alpha, alpha_dot = hermite(self.angle, self._slopes[0])
        if self.plunge is None:
            zero = np.zeros_like(alpha)
            return alpha, alpha_dot, zero, zero
        return (alpha, alpha_dot) + hermite(self.plunge, self._slopes[1])


@dataclass(frozen=True)
class RotorSpeed:
    """phi(t) = Omega_0 (t - t_start) + accel (t - t_start)^2 / 2 (rad)."""

    omega_0: float
    accel: float
    t_start: float

    @classmethod
    def of(cls, config: TipTimingConfig, omega_0_rad_s: float, t_start: float) -> "RotorSpeed":
        w = config.rotor_speed_rad_s(omega_0_rad_s)
        return cls(w, config.ramp_per_rev * w * w / (2 * np.pi), float(t_start))

    def angle(self, t):
        tau = np.asarray(t) - self.t_start
        return self.omega_0 * tau + 0.5 * self.accel * tau * tau

    def speed(self, t):
        return self.omega_0 + self.accel * (np.asarray(t) - self.t_start)

    def time_at(self, phi):
        """The time of rotor angle phi (rad) (stable root of the quadratic)."""
        disc = self.omega_0 ** 2 + 2 * self.accel * np.asarray(phi, dtype=float)
        if np.any(disc <= 0):
            raise BadInput("tip_timing.ramp_per_rev: the rotor would stop during the run "
                           f"(Omega_0 = {self.omega_0:.6g} rad/s, acceleration {self.accel:.6g})")
        return self.t_start + 2 * np.asarray(phi) / (self.omega_0 + np.sqrt(disc))


@dataclass
class TipTimingData:
    """Tip-timing data of R revolutions, P probes, N blades.

    once_per_rev_s (R + 1,): OPR pulse times (s), revolution n is [t_n, t_{n+1}).
    toa_s (R, P, N): time of arrival of blade j at probe p in revolution n (s), NaN if missing.
    deflection_um (R, P, N): tip deflection implied by the arrival (micrometres, positive along
    the rotation), NaN if missing.  exact_um: the noise-free deflection at the true arrival
    (synthesis only, else None).  omega_0_rad_s: the blades' reference frequency (rad/s).
    first_revolution: the index of revolution 0 here (a block of a longer record).
    """

    probes_deg: np.ndarray
    n_blades: int
    once_per_rev_s: np.ndarray
    toa_s: np.ndarray
    deflection_um: np.ndarray
    omega_0_rad_s: float
    radius_m: float
    reference_rad: float
    config: dict = field(default_factory=dict)
    exact_um: np.ndarray | None = None
    first_revolution: int = 0

    @property
    def revolutions(self) -> int:
        return self.toa_s.shape[0]

    @property
    def rev_per_s(self) -> np.ndarray:
        """Mean speed of each revolution (rev/s), (R,)."""
        return 1.0 / np.diff(self.once_per_rev_s)

    def head(self, revolutions: int) -> "TipTimingData":
        """The first ``revolutions`` revolutions (all if fewer)."""
        return self.span(0, revolutions)

    def span(self, start: int, stop: int) -> "TipTimingData":
        """Revolutions start .. stop - 1 (clipped to the record)."""
        r = min(int(stop), self.revolutions)
        a = max(0, min(int(start), r))
        return replace(self, once_per_rev_s=self.once_per_rev_s[a:r + 1], toa_s=self.toa_s[a:r],
                       deflection_um=self.deflection_um[a:r],
                       exact_um=None if self.exact_um is None else self.exact_um[a:r],
                       first_revolution=self.first_revolution + a)

    @classmethod
    def join(cls, blocks) -> "TipTimingData":
        """Consecutive blocks (as ``Synthesizer.revolutions`` gives them) as one record."""
        blocks = [b for b in blocks if b.revolutions]
        if not blocks:
            raise BadInput("no complete revolution of tip-timing data")
        for a, b in zip(blocks, blocks[1:]):
            if b.first_revolution != a.first_revolution + a.revolutions:
                raise ValueError(f"tip-timing blocks not consecutive: revolution "
                                 f"{a.first_revolution + a.revolutions} then {b.first_revolution}")
        exact = None if any(b.exact_um is None for b in blocks) else \
            np.concatenate([b.exact_um for b in blocks])
        return replace(blocks[0], once_per_rev_s=np.concatenate(
            [blocks[0].once_per_rev_s[:1]] + [b.once_per_rev_s[1:] for b in blocks]),
            toa_s=np.concatenate([b.toa_s for b in blocks]),
            deflection_um=np.concatenate([b.deflection_um for b in blocks]), exact_um=exact)

    def nominal_angle(self) -> np.ndarray:
        """2 pi n + phi*_pj (rad), (R, P, N): the rotor angle at which an undeflected blade
        arrives."""
        return nominal_angle(self.revolutions, self.probes_deg, self.n_blades,
                             self.reference_rad)


def nominal_angle(revolutions: int, probes_deg, n_blades: int, reference_rad: float):
    theta = np.radians(np.asarray(probes_deg, dtype=float))
    star = np.mod(theta[:, None] - reference_rad + 2 * np.pi * np.arange(n_blades) / n_blades,
                  2 * np.pi)
    return 2 * np.pi * np.arange(revolutions)[:, None, None] + star[None]


def deflection_from_toa(toa_s, once_per_rev_s, probes_deg, n_blades, reference_rad,
                        radius_m, first: int = 0) -> np.ndarray:
    """Tip deflection (um, along the rotation) from arrival times (R, P, N) and OPR pulses;
    revolution 0 of toa_s starts at pulse ``first`` (pulses around the revolutions steady the
    rotor angle's spline at their ends)."""
    pulses = np.asarray(once_per_rev_s, dtype=float)
    phi_ref = CubicSpline(pulses, 2 * np.pi * (np.arange(pulses.size) - first))
    nominal = nominal_angle(toa_s.shape[0], probes_deg, n_blades, reference_rad)
    with np.errstate(invalid="ignore"):
        return 1e6 * radius_m * (nominal - phi_ref(toa_s))


def _arrivals(motion, section, config, rotor, target, blade):
    """Solve phi(t) + u_j(t)/R = target for t (Newton, vectorised); returns t and u (m)."""
    t = rotor.time_at(target - rotor.angle(rotor.t_start))
    radius = config.radius_m
    for _ in range(NEWTON_STEPS):
        alpha, alpha_dot, h, h_dot = motion.at(t, blade)
        u, du_da, du_dh = section.displacement(config.station, alpha, h)
        g = rotor.angle(t) + u / radius - target
        slope = rotor.speed(t) + (du_da * alpha_dot + du_dh * h_dot) / radius
        step = g / slope
        t = t - step
        if np.all(np.abs(step) <= 4 * np.finfo(float).eps * np.maximum(np.abs(t), 1.0)):
            break
    alpha, _, h, _ = motion.at(t, blade)
    if np.max(np.abs(alpha)) > MAX_ALPHA:
        raise BadInput(f"blade twist reaches {np.max(np.abs(alpha)):.3g} rad: beyond "
                       f"{MAX_ALPHA} rad the probe may leave the chord (tip timing)")
    if motion.plunge is not None and np.max(np.abs(h)) > MAX_PLUNGE:
        raise BadInput(f"blade plunge reaches {np.max(np.abs(h)):.3g} chords: beyond "
                       f"{MAX_PLUNGE} chords the probe may leave the chord (tip timing)")
    return t, section.displacement(config.station, alpha, h)[0]


class Synthesizer:
    """Tip-timing synthesis as the blade motion arrives, revolution by revolution.

    The rotor turns from ``t_start`` (s) with the config's speed law; revolution n (counted from
    ``first_revolution``) is [t_n, t_{n+1}) between its once-per-revolution pulses.  ``ready(t)``
    says how many revolutions a motion known up to t completes (every arrival inside it, with
    a margin for the largest deflection), ``needed_from()`` the earliest time the next one
    still needs, and ``revolutions(motion, stop)`` synthesises the next ones up to ``stop``.
    Noise and missing pulses are drawn per revolution from (seed, n), so the data are the same
    however the motion is cut into blocks; the deflections use the pulses' rotor angle (a
    not-a-knot spline through at least five pulses around the block: exact at constant speed and
    over a constant-acceleration ramp, as over the whole record).  plunge: the motions will carry
    a plunge (bending-torsion), so the margin holds MAX_PLUNGE with MAX_ALPHA.
    """

    def __init__(self, section: TipSection, config: TipTimingConfig, n_blades: int,
                 omega_0_rad_s: float, t_start: float = 0.0, first_revolution: int = 0,
                 plunge: bool = False):
        self.section, self.config, self.n_blades = section, config, int(n_blades)
        self.omega_0_rad_s = float(omega_0_rad_s)
        self.rotor = RotorSpeed.of(config, omega_0_rad_s, t_start)
        self.beta_0 = config.reference_rad(self.n_blades)
        self.first = int(first_revolution)
        self.next = self.first                      # the next revolution to synthesise
        self.entropy = (config.seed if config.seed is not None
                        else np.random.SeedSequence().entropy)
        plunges = (-MAX_PLUNGE, 0.0, MAX_PLUNGE) if plunge else (0.0,)
        u = max(abs(section.displacement(config.station, a, h)[0])
                for a in (-MAX_ALPHA, MAX_ALPHA) for h in plunges)
        self.margin_rad = max(0.02 * np.pi, 1.5 * u / config.radius_m)

    def _angle_at(self, n) -> float:
        return 2 * np.pi * (n - self.first)

    def ready(self, t_end: float) -> int:
        """The revolution after the last one a motion known up to t_end (s) completes."""
        if self.rotor.speed(t_end) <= 0:
            raise BadInput("tip_timing.ramp_per_rev: the rotor stops before the end of the run")
        return self.first + int(np.floor((self.rotor.angle(t_end) - self.margin_rad)
                                         / (2 * np.pi)))

    def needed_from(self) -> float:
        """The earliest time (s) of the motion that the next revolution needs."""
        return float(self.rotor.time_at(max(self._angle_at(self.next) - self.margin_rad, 0.0)))

    def pulses(self, lo: int, hi: int) -> np.ndarray:
        """Once-per-revolution pulse times (s) of revolutions lo..hi (hi - lo + 1 values)."""
        return self.rotor.time_at(self._angle_at(np.arange(lo, hi + 1)))

    def revolutions(self, motion: BladeMotion, stop: int) -> "TipTimingData":
        """Revolutions next..stop-1 from the motion (which must cover them: ``ready``)."""
        lo, n, cfg = self.next, self.n_blades, self.config
        if motion.n_blades != n:
            raise BadInput(f"blade motion of {motion.n_blades} blades, the rig has {n}")
        count = max(int(stop) - lo, 0)
        target = self._angle_at(lo) + nominal_angle(count, cfg.probes_deg, n, self.beta_0)
        blade = np.broadcast_to(np.arange(n), target.shape)
        toa, u = _arrivals(motion, self.section, cfg, self.rotor, target, blade)
        measured = toa + self._jitter(lo, toa)
        around = self.pulses(max(lo - 2, self.first), lo + count + 2)
        deflection = deflection_from_toa(measured, around, cfg.probes_deg, n, self.beta_0,
                                         cfg.radius_m, first=lo - max(lo - 2, self.first))
        self.next = lo + count
        return self._data(lo, measured, deflection, 1e6 * u)

    def empty(self) -> "TipTimingData":
        """No revolutions yet: the rig's description (telemetry.mcap_writer.tip_timing_metadata)."""
        none = np.zeros((0, self.config.n_probes, self.n_blades))
        return self._data(self.next, none, none, none)

    def _data(self, lo, toa, deflection, exact) -> "TipTimingData":
        cfg, s = self.config, self.section
        return TipTimingData(np.asarray(cfg.probes_deg, dtype=float), self.n_blades,
                             self.pulses(lo, lo + toa.shape[0]), toa, deflection,
                             self.omega_0_rad_s, cfg.radius_m, self.beta_0,
                             {**cfg.as_dict(), "chord_m": s.chord_m, "x0": s.x0,
                              "stagger_deg": s.stagger_deg},
                             exact_um=exact, first_revolution=lo)

    def _jitter(self, lo: int, toa: np.ndarray) -> np.ndarray:
        """Arrival-time noise (s) of revolutions lo.. (NaN: a missing pulse), drawn per
        revolution from (seed, revolution)."""
        cfg = self.config
        out = np.zeros(toa.shape)
        for i in range(toa.shape[0]):
            rng = np.random.default_rng([self.entropy, lo + i])
            us, um = rng.standard_normal((2,) + toa.shape[1:])
            gone = rng.random(toa.shape[1:])
            out[i] = 1e-6 * cfg.noise_us * us - (1e-6 * cfg.noise_um * um / (
                self.rotor.speed(toa[i]) * cfg.radius_m))
            out[i][gone < cfg.missing] = np.nan
        return out


class MotionStream:
    """A Synthesizer fed the motion block by block (a run's, a live node's): ``feed`` returns
    the revolutions each block completes (TipTimingData, or None), and only the motion the
    next revolution still needs is kept (about a revolution plus a block)."""

    KEEP_BEFORE = 2          # samples kept before the time the next revolution needs (Hermite)

    def __init__(self, synth: Synthesizer):
        self.synth = synth
        self.motion = None      # (time s, angle rad, rate rad/s[, plunge chords, rate chords/s])

    def feed(self, time_s, angle, rate, plunge=None, plunge_rate=None) -> "TipTimingData | None":
        """Samples (n,), (n, N), (n, N) [and plunge (n, N) chords, its rate chords/s: every
        block or none] after those fed so far; BadInput from the synthesis (a twist beyond
        MAX_ALPHA, a plunge beyond MAX_PLUNGE) leaves the stream as it was before this block."""
        block = (time_s, angle, rate) + (() if plunge is None else (plunge, plunge_rate))
        block = tuple(np.asarray(a, dtype=float) for a in block)
        if self.motion is not None and len(block) != len(self.motion):
            raise ValueError("tip timing: every block has a plunge or none does")
        motion = block if self.motion is None else tuple(
            np.concatenate([old, new]) for old, new in zip(self.motion, block))
        time = motion[0]
        stop = self.synth.ready(float(time[-1])) if time.size >= 4 else self.synth.next
        if stop <= self.synth.next:
            self.motion = motion
            return None
        data = self.synth.revolutions(BladeMotion(*motion), stop)
        first = max(int(np.searchsorted(time, self.synth.needed_from())) - self.KEEP_BEFORE, 0)
        self.motion = tuple(a[first:] for a in motion)
        return data

    @property
    def samples(self) -> int:
        """Samples of motion kept."""
        return 0 if self.motion is None else self.motion[0].size


def synthesize(motion: BladeMotion, section: TipSection, config: TipTimingConfig,
               omega_0_rad_s: float) -> TipTimingData:
    """Arrival times and deflections of every revolution that the motion record covers, the
    rotor starting at the record's first time.

    omega_0_rad_s: the reference blade frequency (rad/s, the run's omega_0), which sets the
    rotor speed when the config gives per_rev.  Noise and missing pulses from config.seed.
    """
    t0, t1 = float(motion.time_s[0]), float(motion.time_s[-1])
    synth = Synthesizer(section, config, motion.n_blades, omega_0_rad_s, t0)
    stop = synth.ready(t1)
    if stop < 1:
        raise BadInput(f"the run ({t1 - t0:.6g} s) is shorter than one revolution "
                       f"({2 * np.pi / synth.rotor.omega_0:.6g} s) at this rotor speed")
    return synth.revolutions(motion, stop)
