"""The virtual tip-timing rig's configuration: probes, rotor speed, noise, validated.

``TipTimingConfig.from_dict`` is what a rotor file's ``[tip_timing]`` table goes through: every
key is checked (unknown keys, types, ranges) and a bad one raises ``errors.BadInput`` with one
line naming the key and its valid range.  ``parse_probes`` reads the command-line form
``--tip-timing 0,37,95,162`` (probe angles, everything else at its default).

Angles are casing angles in degrees, measured in the direction of rotation from the
once-per-revolution sensor's reference; see ``probes`` for the geometry.
"""
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..conventions import Scales
from ..errors import BadInput

DEFAULT_STATION = 0.9        # chords from the leading edge
DEFAULT_RADIUS_M = 0.3
DEFAULT_PER_REV = 7.3        # omega_0 in cycles per revolution (asynchronous: not an integer)
MAX_PROBES = 16
MAX_RAMP_PER_REV = 0.01      # |fractional speed change per revolution|
MAX_MISSING = 0.5
# A rig's scales for a rotor without [scales] (the run's default, c = 1 m and U = 1 m/s, makes
# omega_0 = k rad/s and a revolution last 46 s): a 5 cm tip chord at 400 m/s relative speed,
# omega_0 = 8000 k rad/s (1.27 kHz), 174 rev/s (10 500 rpm) at per_rev = 7.3, tip speed 329 m/s
# at the default radius
RIG_SCALES = Scales(chord_m=0.05, speed_m_s=400.0)


class ConfigKeyError(BadInput):
    """A bad tip-timing key: ``key`` (for a rotor file's line) and ``reason`` (the message
    without its source)."""

    def __init__(self, message: str, key: str, reason: str):
        super().__init__(message)
        self.key, self.reason = key, reason


def rig_scales(scales: Scales) -> Scales:
    """The scales a tip-timing rig runs at: ``scales``, or RIG_SCALES' chord and speed when
    they are the nondimensional default (1 m, 1 m/s; a density is kept)."""
    if scales.chord_m == 1.0 and scales.speed_m_s == 1.0:
        return Scales(RIG_SCALES.chord_m, RIG_SCALES.speed_m_s, scales.density_kg_m3)
    return scales


@dataclass(frozen=True)
class TipTimingConfig:
    """A tip-timing rig.

    probes_deg: casing angles of the probes (deg, [0, 360), distinct, 1..16 of them).
    station: chord station the probes look at (chords from the leading edge, [0, 1]).
    radius_m: tip radius (m, > 0): deflection = radius x angle.
    per_rev: rotor speed as omega_0 / Omega, the reference blade frequency in cycles per
        revolution (> 0, default 7.3 when neither is given); or rev_per_s: the rotor speed in
        revolutions per second of the run's seconds (> 0); not both.
    ramp_per_rev: linear speed ramp, fractional change of the speed per revolution
        (Omega(t) = Omega_0 (1 + ramp f_0 t), f_0 = Omega_0 / 2 pi; |ramp| <= 0.01).
    noise_um: probe noise as a tip deflection (micrometres, standard deviation, >= 0).
    noise_us: arrival-time jitter (microseconds, standard deviation, >= 0); both add.
    missing: probability that a pulse is missing ([0, 0.5]).
    once_per_rev_deg: casing angle of blade 0 at the once-per-revolution pulse (deg); None:
        half a blade pitch, so that no blade passes a probe at 0 deg at a revolution boundary.
    seed: seed of the noise and the missing pulses (None: fresh entropy).
    """

    probes_deg: tuple = (0.0, 37.0, 95.0, 162.0)
    station: float = DEFAULT_STATION
    radius_m: float = DEFAULT_RADIUS_M
    per_rev: float | None = None
    rev_per_s: float | None = None
    ramp_per_rev: float = 0.0
    noise_um: float = 0.0
    noise_us: float = 0.0
    missing: float = 0.0
    once_per_rev_deg: float | None = None
    seed: int | None = None

    def __post_init__(self):
        _check(self, "tip_timing")

    @property
    def n_probes(self) -> int:
        return len(self.probes_deg)

    def rotor_speed_rad_s(self, omega_0_rad_s: float) -> float:
        """Omega_0 (rad/s) at the start of the run, for the blades' reference frequency."""
        if self.rev_per_s is not None:
            return 2.0 * np.pi * self.rev_per_s
        return float(omega_0_rad_s) / self.per_rev

    def reference_rad(self, n_blades: int) -> float:
        """Casing angle (rad) of blade 0 at the once-per-revolution pulse."""
        if self.once_per_rev_deg is None:
            return np.pi / n_blades
        return float(np.radians(self.once_per_rev_deg))

    def as_dict(self) -> dict:
        """JSON-ready fields (what ``from_dict`` reads back)."""
        d = asdict(self)
        d["probes_deg"] = list(self.probes_deg)
        return d

    @classmethod
    def from_dict(cls, d: dict, source: str = "tip_timing") -> "TipTimingConfig":
        """A config from a mapping (a rotor file's ``[tip_timing]`` table); ``source`` prefixes
        the messages, e.g. ``"rotor.toml [tip_timing]"``.  BadInput on any bad key."""
        if not isinstance(d, dict):
            raise BadInput(f"{source}: must be a table of keys, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            reason = f"unknown key (valid: {', '.join(sorted(known))})"
            raise ConfigKeyError(f"{source}: unknown key {unknown[0]!r} (valid: "
                                 f"{', '.join(sorted(known))})", unknown[0], reason)
        kw = dict(d)
        if "probes_deg" in kw:
            kw["probes_deg"] = _probe_list(kw["probes_deg"], f"{source}.probes_deg")
        obj = cls.__new__(cls)
        for f in fields(cls):
            object.__setattr__(obj, f.name, kw.get(f.name, f.default))
        _check(obj, source)
        return obj


def parse_probes(text: str, name: str = "--tip-timing") -> TipTimingConfig:
    """``'0,37,95,162'`` -> a config with these probe angles (deg) and defaults for the rest."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        angles = [float(p) for p in parts]
    except ValueError:
        raise BadInput(f"{name}: probe angles are comma-separated degrees, e.g. 0,37,95,162; "
                       f"got {text!r}") from None
    return TipTimingConfig.from_dict({"probes_deg": angles}, name)


def with_probes(config: "TipTimingConfig | None", text: str,
                name: str = "--tip-timing") -> TipTimingConfig:
    """``config`` (a rotor file's rig; None: the defaults) with the probes of ``text``
    ('0,37,95,162', deg): what ``run --tip-timing`` and the node's tip_timing_probes give."""
    probes = parse_probes(text, name).probes_deg
    base = config.as_dict() if config is not None else {}
    return TipTimingConfig.from_dict({**base, "probes_deg": list(probes)}, name)


def _fail(source: str, key: str, reason: str, message: str | None = None):
    """ConfigKeyError '<source>.<key> <reason>' (or ``message``)."""
    raise ConfigKeyError(message or f"{source}.{key} {reason}", key, reason)


def _probe_list(value, name) -> tuple:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        source, _, key = name.rpartition(".")
        _fail(source, key, f"must be a list of 1..{MAX_PROBES} angles in [0, 360) deg, "
                           f"got {value!r}")
    return tuple(value)


def _number(obj, key, source, lo=None, hi=None, *, lo_open=False, hi_open=False, none=False,
            integer=False):
    value = getattr(obj, key)
    if value is None and none:
        return
    span = (f"{'(' if lo_open else '['}{'-inf' if lo is None else f'{lo:g}'}, "
            f"{'inf' if hi is None else f'{hi:g}'}{')' if hi_open else ']'}")
    want = "an integer" if integer else f"a number in {span}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or (integer and not float(value).is_integer()):
        _fail(source, key, f"must be {want}{' or absent' if none else ''}, got {value!r}")
    v = float(value)
    bad = (not np.isfinite(v) or (lo is not None and (v < lo or (lo_open and v == lo)))
           or (hi is not None and (v > hi or (hi_open and v == hi))))
    if bad:
        _fail(source, key, f"must be in {span}, got {value!r}")
    object.__setattr__(obj, key, int(v) if integer else v)


def _check(obj: TipTimingConfig, source: str):
    probes = _probe_list(obj.probes_deg, f"{source}.probes_deg")
    if not 1 <= len(probes) <= MAX_PROBES:
        _fail(source, "probes_deg", f"must have 1..{MAX_PROBES} angles, got {len(probes)}")
    angles = []
    for a in probes:
        if isinstance(a, bool) or not isinstance(a, (int, float, np.integer, np.floating)) \
                or not np.isfinite(a) or not 0.0 <= a < 360.0:
            _fail(source, "probes_deg", f"must be angles in [0, 360) deg, got {a!r}")
        angles.append(float(a))
    if len(set(angles)) != len(angles):
        _fail(source, "probes_deg", f"must be distinct, got {angles}")
    object.__setattr__(obj, "probes_deg", tuple(angles))
    _number(obj, "station", source, 0.0, 1.0)
    _number(obj, "radius_m", source, 0.0, None, lo_open=True)
    _number(obj, "per_rev", source, 0.0, None, lo_open=True, none=True)
    _number(obj, "rev_per_s", source, 0.0, None, lo_open=True, none=True)
    if obj.per_rev is not None and obj.rev_per_s is not None:
        reason = "give per_rev (omega_0 per revolution) or rev_per_s, not both"
        _fail(source, "rev_per_s", reason, f"{source}: {reason}")
    if obj.per_rev is None and obj.rev_per_s is None:
        object.__setattr__(obj, "per_rev", DEFAULT_PER_REV)
    _number(obj, "ramp_per_rev", source, -MAX_RAMP_PER_REV, MAX_RAMP_PER_REV)
    _number(obj, "noise_um", source, 0.0)
    _number(obj, "noise_us", source, 0.0)
    _number(obj, "missing", source, 0.0, MAX_MISSING)
    _number(obj, "once_per_rev_deg", source, 0.0, 360.0, hi_open=True, none=True)
    _number(obj, "seed", source, 0, None, none=True, integer=True)
