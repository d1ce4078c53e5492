"""The rotor file: one TOML description of a rotor that every command reads (README 'Your rotor').

``read(path)`` / ``loads(text, source)`` give a ``rotor.Rotor``; ``dumps(rotor)`` writes one
that reads back equal.  Every key is checked before anything is built: a bad file raises
``errors.BadInput`` with one line naming the file, the line (the TOML parser's, or the key's),
the key and its valid range.  Keys (``SCHEMA``)::

    name = "..."                 # optional (default: the file name)
    blades = 24                  # 2 .. MAX_BLADES
    [flow]       mach            # > 1, with an axial component mach cos(stagger) < 1
    [cascade]    stagger_deg     # (0, 90), from the axial direction
                 gap             # blade spacing / chord along the leading-edge locus, > 0
                 elastic_axis    # chords from the leading edge
                 spacing_detuning = 0.0, narrow = "above-even" | "above-odd"
    [structure]  mass_ratio, r_alpha     # > 0: one value, or one per blade
                 damping_g = 0.0         # >= 0: one value, or one per blade
                 frequencies = [...]     # omega_alpha_j / omega_0 > 0, one per blade; or
                 pattern = "tuned" | "alternate" (detuning, high) | "random" (std, seed)
                 model = "torsion" (default) | "bending-torsion", which adds:
                 x_alpha = 0.0           # centre of gravity aft of the elastic axis on the
                                         # semichord, |x_alpha| < r_alpha: one, or one per blade
                 bending_frequencies     # omega_h_j / omega_0 > 0: one value, or one per blade
                 bending_pattern = "tuned" | "alternate" (bending_detuning, bending_high) |
                                   "random" (bending_std, bending_seed): the one value times
                                   1 +- detuning / 2, or 1 + std N(0, 1)
                 damping_g_bending = 0.0 # g_h >= 0: one value, or one per blade
    [scales]     chord_m, speed_m_s, density_kg_m3    # optional: seconds, N m/m
    [operating]  k               # optional: the default reduced frequency omega_0 c / U
    [tip_timing] probes_deg = [0, 37, 95, 162]          # optional: a tip-timing rig
                 station, radius_m, per_rev | rev_per_s, ramp_per_rev, noise_um, noise_us,
                 missing, once_per_rev_deg, seed        # (tiptiming.config.TipTimingConfig)
"""
import difflib
import math
import re
import tomllib
from pathlib import Path

import numpy as np

from .conventions import Scales
from .errors import BadInput
from .geometry import Cascade
from .rotor import (BENDING_TORSION, TORSION, BendingTorsionStructure, Rotor, RotorStructure,
                    random_mistuning)
from .tiptiming.config import ConfigKeyError, TipTimingConfig

MAX_BLADES = 128
NARROW = ("above-even", "above-odd")
PATTERNS = ("tuned", "alternate", "random")
MODELS = (TORSION, BENDING_TORSION)
SCHEMA = {                                     # table -> key -> what it holds (for messages)
    "": {"name": "a string", "blades": f"an integer in [2, {MAX_BLADES}]"},
    "flow": {"mach": "a number > 1 (relative inlet Mach number)"},
    "cascade": {"stagger_deg": "a number in (0, 90) deg",
                "gap": "a number > 0 (blade spacing / chord)",
                "elastic_axis": "a number (chords from the leading edge)",
                "spacing_detuning": "a number in [0, 1) (0: uniform spacing)",
                "narrow": "one of above-even, above-odd"},
    "structure": {"mass_ratio": "a number > 0, or one per blade",
                  "r_alpha": "a number > 0, or one per blade",
                  "damping_g": "a number >= 0, or one per blade",
                  "frequencies": "one number > 0 per blade (omega_alpha_j / omega_0)",
                  "pattern": "one of tuned, alternate, random",
                  "detuning": "a number in [0, 2) (pattern alternate)",
                  "high": "one of odd, even (pattern alternate)",
                  "std": "a number in [0, 0.3) (pattern random)",
                  "seed": "an integer >= 0 (pattern random)",
                  "model": "one of torsion, bending-torsion",
                  "x_alpha": "a number with |x_alpha| < r_alpha (centre of gravity aft of the "
                             "elastic axis, on the semichord), or one per blade",
                  "bending_frequencies": "a number > 0 (omega_h / omega_0), or one per blade",
                  "bending_pattern": "one of tuned, alternate, random",
                  "bending_detuning": "a number in [0, 2) (bending_pattern alternate)",
                  "bending_high": "one of odd, even (bending_pattern alternate)",
                  "bending_std": "a number in [0, 0.3) (bending_pattern random)",
                  "bending_seed": "an integer >= 0 (bending_pattern random)",
                  "damping_g_bending": "a number >= 0, or one per blade (g_h)"},
    "scales": {"chord_m": "a number > 0 (m)", "speed_m_s": "a number > 0 (m/s)",
               "density_kg_m3": "a number > 0 (kg/m^3)"},
    "operating": {"k": "a number in (0, 10] (reduced frequency omega_0 c / U)"},
    "tip_timing": {"probes_deg": "a list of 1..16 distinct casing angles in [0, 360) deg",
                   "station": "a number in [0, 1] (chords from the leading edge)",
                   "radius_m": "a number > 0 (tip radius, m)",
                   "per_rev": "a number > 0 (omega_0 / rotor speed: cycles per revolution)",
                   "rev_per_s": "a number > 0 (rotor speed, rev/s; instead of per_rev)",
                   "ramp_per_rev": "a number in [-0.01, 0.01] (speed change per revolution)",
                   "noise_um": "a number >= 0 (probe noise, um)",
                   "noise_us": "a number >= 0 (arrival-time jitter, us)",
                   "missing": "a number in [0, 0.5] (share of missing pulses)",
                   "once_per_rev_deg": "a number in [0, 360) (blade 0 at the OPR pulse, deg)",
                   "seed": "an integer >= 0 (noise and missing pulses)"},
}
REQUIRED = {"": ("blades",), "flow": ("mach",), "cascade": ("stagger_deg", "gap", "elastic_axis"),
            "structure": ("mass_ratio", "r_alpha")}
PATTERN_KEYS = {"alternate": ("detuning", "high"), "random": ("std", "seed"), "tuned": ()}
BENDING_KEYS = ("x_alpha", "bending_frequencies", "bending_pattern", "bending_detuning",
                "bending_high", "bending_std", "bending_seed", "damping_g_bending")
BENDING_PATTERN_KEYS = {p: tuple(f"bending_{k}" for k in keys) for p, keys in PATTERN_KEYS.items()}


class _File:
    """The text of one rotor file, to name lines and keys in messages."""

    def __init__(self, text: str, source: str):
        self.text, self.source = text, source

    def line_of(self, table: str, key: str) -> int | None:
        """The line (1-based) where `key` is set in `[table]` ("" for the top level)."""
        current = ""
        for number, line in enumerate(self.text.splitlines(), 1):
            bare = line.split("#", 1)[0].strip()
            header = re.fullmatch(r"\[\s*([A-Za-z0-9_.-]+)\s*\]", bare)
            if header:
                current = header.group(1)
            elif current == table and re.match(rf"{re.escape(key)}\s*=", bare):
                return number
        return None

    def error(self, table: str, key: str, message: str) -> BadInput:
        line = self.line_of(table, key) if key else None
        where = f"{self.source}:{line}" if line else self.source
        name = f"[{table}] {key}" if table else key
        return BadInput(f"{where}: {name}: {message}")


def read(path) -> Rotor:
    """The Rotor described by the rotor file at path (BadInput naming the file if it is bad)."""
    path = Path(path)
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "no such file"
        raise BadInput(f"{path}: {what} (a rotor file: `detune-sim rotor new {path}` writes "
                       "a commented one)")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"{path}: cannot read it ({exc})") from None
    return loads(text, str(path), default_name=path.stem)


def loads(text: str, source: str = "<rotor>", default_name: str = "rotor") -> Rotor:
    """The Rotor of a rotor file's text; `source` names it in messages."""
    f = _File(text, source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        line = re.search(r"at line (\d+)", str(exc))
        where = f"{source}:{line.group(1)}" if line else source
        raise BadInput(f"{where}: not valid TOML: {exc}") from None
    _check_keys(f, data)
    n = _integer(f, "", "blades", data["blades"], 2, MAX_BLADES)
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise f.error("", "name", f"must be {SCHEMA['']['name']}, got {name!r}")
    cascade = _cascade(f, data["flow"], data["cascade"], n)
    structure = _structure(f, data["structure"], n)
    scales = _scales(f, data.get("scales", {}))
    k = data.get("operating", {}).get("k")
    if k is not None:
        k = _number(f, "operating", "k", k, lo=0.0, hi=10.0, lo_open=True, hi_open=False)
    tip_timing = _tip_timing(f, data["tip_timing"]) if "tip_timing" in data else None
    return Rotor(cascade, structure, name=name, scales=scales, k=k, source=source,
                 tip_timing=tip_timing)


def _check_keys(f: _File, data: dict) -> None:
    tables = [t for t in SCHEMA if t]
    for key, value in data.items():
        if key in SCHEMA[""]:
            continue
        if key not in tables:
            raise f.error("", key, "unknown key" + _suggest(key, tables + list(SCHEMA[""]))
                          + f" (tables: {', '.join(tables)}; keys: {', '.join(SCHEMA[''])})")
        if not isinstance(value, dict):
            raise f.error("", key, f"must be a table [{key}], got {value!r}")
        for inner in value:
            if inner not in SCHEMA[key]:
                raise f.error(key, inner, "unknown key" + _suggest(inner, SCHEMA[key])
                              + f" (keys of [{key}]: {', '.join(SCHEMA[key])})")
    for table, keys in REQUIRED.items():
        have = data if table == "" else data.get(table)
        if have is None:
            raise BadInput(f"{f.source}: missing table [{table}] (with {', '.join(keys)})")
        for key in keys:
            if key not in have:
                name = f"[{table}] {key}" if table else key
                raise BadInput(f"{f.source}: missing {name}: {SCHEMA[table][key]}")


def _suggest(word, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.5)
    return f" (did you mean {close[0]}?)" if close else ""


def _number(f, table, key, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=True):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        raise f.error(table, key, f"must be {SCHEMA[table][key]}, got {value!r}")
    return float(value)


def _integer(f, table, key, value, lo, hi) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise f.error(table, key, f"must be {SCHEMA[table][key]}, got {value!r}")
    return value


def _choice(f, table, key, value, options) -> str:
    if value not in options:
        raise f.error(table, key, f"must be {SCHEMA[table][key]}, got {value!r}")
    return value


def _per_blade(f, table, key, value, n, **bounds) -> np.ndarray:
    """One number (every blade) or a list of n numbers, each within bounds."""
    if isinstance(value, list):
        if len(value) != n:
            raise f.error(table, key, f"has {len(value)} values for {n} blades: give one "
                                      f"value, or one per blade")
        return np.array([_number(f, table, key, v, **bounds) for v in value])
    return np.full(n, _number(f, table, key, value, **bounds))


def _cascade(f, flow, geometry, n) -> Cascade:
    mach = _number(f, "flow", "mach", flow["mach"], lo=1.0, lo_open=True)
    stagger = _number(f, "cascade", "stagger_deg", geometry["stagger_deg"], 0.0, 90.0,
                      lo_open=True)
    gap = _number(f, "cascade", "gap", geometry["gap"], lo=0.0, lo_open=True)
    x0 = _number(f, "cascade", "elastic_axis", geometry["elastic_axis"])
    d = _number(f, "cascade", "spacing_detuning", geometry.get("spacing_detuning", 0.0), 0.0, 1.0)
    narrow = _choice(f, "cascade", "narrow", geometry.get("narrow", NARROW[0]), NARROW)
    axial = mach * math.cos(math.radians(stagger))
    if axial >= 1.0:
        raise f.error("flow", "mach", f"the axial Mach number mach cos(stagger_deg) = {axial:.4f} "
                                      f"must be < 1 (a subsonic leading-edge locus): lower mach "
                                      f"or raise [cascade] stagger_deg")
    if d and n % 2:
        raise f.error("cascade", "spacing_detuning", f"alternate spacing needs an even blade "
                                                     f"count, got blades = {n}")
    return Cascade(mach, stagger, gap, x0, d if narrow == "above-even" else -d)


def _structure(f, s, n) -> RotorStructure:
    mass = _per_blade(f, "structure", "mass_ratio", s["mass_ratio"], n, lo=0.0, lo_open=True)
    r_alpha = _per_blade(f, "structure", "r_alpha", s["r_alpha"], n, lo=0.0, lo_open=True)
    g = _per_blade(f, "structure", "damping_g", s.get("damping_g", 0.0), n, lo=0.0)
    if "frequencies" in s and "pattern" in s:
        raise f.error("structure", "pattern", "give either frequencies (one per blade) or a "
                                              "pattern, not both")
    pattern = "per-blade" if "frequencies" in s else _choice(
        f, "structure", "pattern", s.get("pattern", "tuned"), PATTERNS)
    freq = _pattern_factors(f, s, n, pattern, PATTERN_KEYS)
    if pattern == "per-blade":
        value = s["frequencies"]
        if not isinstance(value, list):
            raise f.error("structure", "frequencies", f"must be a list of {n} numbers > 0 "
                                                      f"(one per blade), got {value!r}")
        freq = _per_blade(f, "structure", "frequencies", value, n, lo=0.0, lo_open=True)
    model = _choice(f, "structure", "model", s.get("model", TORSION), MODELS)
    if model == TORSION:
        for key in BENDING_KEYS:
            if key in s:
                raise f.error("structure", key, f"belongs to model = \"{BENDING_TORSION}\" "
                                                f"(the file's model is torsion)")
        return RotorStructure(mass, r_alpha, freq, g)
    return _bending(f, s, n, mass, r_alpha, freq, g)


def _pattern_factors(f, s, n, pattern, owners, prefix="") -> np.ndarray:
    """The (n,) frequency factors of a tuned / alternate / random pattern (None for
    "per-blade"), from the [structure] keys prefix + detuning, high, std, seed (prefix
    "bending_" for the bending frequencies); a key of another pattern is named with the
    pattern it belongs to."""
    what = "frequencies" if not prefix else "bending frequencies"
    key = lambda name: prefix + name  # noqa: E731
    for name in ("detuning", "high", "std", "seed"):
        if key(name) in s and key(name) not in owners.get(pattern, ()):
            owner = next(p for p, keys in owners.items() if key(name) in keys)
            raise f.error("structure", key(name), f"belongs to {key('pattern')} = \"{owner}\", "
                                                  f"the file's {what} are {pattern!r}")
    if pattern == "per-blade":
        return None
    if pattern == "tuned":
        return np.ones(n)
    if pattern == "alternate":
        if n % 2:
            raise f.error("structure", key("pattern"), f"alternate needs an even blade count, "
                                                       f"got blades = {n}")
        if key("detuning") not in s:
            raise f.error("structure", key("pattern"), f"alternate needs {key('detuning')} = "
                                                       f"(a number in [0, 2): {what} 1 +- "
                                                       f"{key('detuning')} / 2)")
        detuning = _number(f, "structure", key("detuning"), s[key("detuning")], 0.0, 2.0)
        high = _choice(f, "structure", key("high"), s.get(key("high"), "odd"), ("odd", "even"))
        return RotorStructure.alternate(n, detuning, high).freq_ratio
    if key("std") not in s:
        raise f.error("structure", key("pattern"), f"random needs {key('std')} = (a number in "
                                                   "[0, 0.3))")
    std = _number(f, "structure", key("std"), s[key("std")], 0.0, 0.3)
    seed = _integer(f, "structure", key("seed"), s.get(key("seed"), 0), 0, 2 ** 63 - 1)
    return random_mistuning(n, std, seed).freq_ratio


def _bending(f, s, n, mass, r_alpha, freq, g) -> BendingTorsionStructure:
    """The bending part of a model = "bending-torsion" [structure]."""
    if "bending_frequencies" not in s:
        raise f.error("structure", "model", f"bending-torsion needs bending_frequencies = "
                                            f"({SCHEMA['structure']['bending_frequencies']})")
    x_alpha = _per_blade(f, "structure", "x_alpha", s.get("x_alpha", 0.0), n)
    bad = np.flatnonzero(np.abs(x_alpha) >= r_alpha)
    if bad.size:
        j = int(bad[0])
        raise f.error("structure", "x_alpha", f"must have |x_alpha| < r_alpha (a positive "
                                              f"definite mass matrix), got {float(x_alpha[j])!r} "
                                              f"with r_alpha {float(r_alpha[j])!r} on blade {j}")
    g_h = _per_blade(f, "structure", "damping_g_bending", s.get("damping_g_bending", 0.0), n,
                     lo=0.0)
    listed = isinstance(s["bending_frequencies"], list)
    if listed and "bending_pattern" in s:
        raise f.error("structure", "bending_pattern", "give either bending_frequencies (one "
                                                      "per blade) or one value and a pattern, "
                                                      "not both")
    base = _per_blade(f, "structure", "bending_frequencies", s["bending_frequencies"], n,
                      lo=0.0, lo_open=True)
    pattern = "per-blade" if listed else _choice(
        f, "structure", "bending_pattern", s.get("bending_pattern", "tuned"), PATTERNS)
    factors = _pattern_factors(f, s, n, pattern, BENDING_PATTERN_KEYS, "bending_")
    if factors is not None:
        base = base * factors
    return BendingTorsionStructure(mass, r_alpha, freq, g, x_alpha, base, g_h)


def _scales(f, s) -> Scales:
    values = {key: _number(f, "scales", key, s[key], lo=0.0, lo_open=True) for key in s}
    return Scales(**values)


def _tip_timing(f, table) -> TipTimingConfig:
    """[tip_timing] through TipTimingConfig.from_dict; its probes are required here."""
    if "probes_deg" not in table:
        raise BadInput(f"{f.source}: missing [tip_timing] probes_deg: "
                       f"{SCHEMA['tip_timing']['probes_deg']}")
    try:
        return TipTimingConfig.from_dict(table, f"{f.source} [tip_timing]")
    except ConfigKeyError as exc:
        raise f.error("tip_timing", exc.key, exc.reason) from None


# ------------------------------------------------------------------------ writing

def _float(v: float) -> str:
    return repr(float(v))                  # shortest text that reads back the same float


def _value(a: np.ndarray) -> str:
    """One number if every blade has it, else the per-blade list."""
    if np.all(a == a[0]):
        return _float(a[0])
    return "[" + ", ".join(_float(v) for v in a) + "]"


def _string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def dumps(rotor: Rotor) -> str:
    """A rotor file of `rotor`; ``loads(dumps(r)) == r``."""
    c, st, n = rotor.cascade, rotor.structure, rotor.n_blades
    lines = [f"name = {_string(rotor.name)}", f"blades = {n}", "", "[flow]",
             f"mach = {_float(c.mach)}", "", "[cascade]",
             f"stagger_deg = {_float(c.stagger_deg)}", f"gap = {_float(c.gap)}",
             f"elastic_axis = {_float(c.x0)}",
             f"spacing_detuning = {_float(abs(c.spacing_detuning))}",
             f"narrow = \"{NARROW[0] if c.spacing_detuning >= 0 else NARROW[1]}\"", "",
             "[structure]", f"mass_ratio = {_value(st.mass_ratio)}",
             f"r_alpha = {_value(st.r_alpha)}", f"damping_g = {_value(st.damping)}"]
    lines += _frequency_lines(st.freq_ratio)
    if st.model == BENDING_TORSION:
        lines += [f'model = "{BENDING_TORSION}"', f"x_alpha = {_value(st.x_alpha)}",
                  *_bending_lines(st.bending_freq_ratio),
                  f"damping_g_bending = {_value(st.bending_damping)}"]
    scales = rotor.scales
    if scales != Scales():
        lines += ["", "[scales]", f"chord_m = {_float(scales.chord_m)}",
                  f"speed_m_s = {_float(scales.speed_m_s)}"]
        if scales.density_kg_m3 is not None:
            lines.append(f"density_kg_m3 = {_float(scales.density_kg_m3)}")
    if rotor.k is not None:
        lines += ["", "[operating]", f"k = {_float(rotor.k)}"]
    if rotor.tip_timing is not None:
        lines += ["", "[tip_timing]"] + [
            f"{key} = " + ("[" + ", ".join(_float(a) for a in value) + "]" if key == "probes_deg"
                           else str(value) if key == "seed" else _float(value))
            for key, value in rotor.tip_timing.as_dict().items() if value is not None]
    return "\n".join(lines) + "\n"


def _frequency_lines(freq: np.ndarray) -> list:
    """The shortest description that rebuilds freq exactly: tuned, alternate or the list."""
    n = freq.size
    if np.all(freq == 1.0):
        return ['pattern = "tuned"']
    if n % 2 == 0:
        for high in ("odd", "even"):
            hi = freq[1] if high == "odd" else freq[0]
            raw = float(2.0 * (hi - 1.0))
            for detuning in sorted({float(f"{raw:.{p}g}") for p in range(1, 18)} | {raw},
                                   key=lambda v: len(repr(v))):      # the shortest that fits
                if 0.0 <= detuning < 2.0 and np.array_equal(
                        RotorStructure.alternate(n, detuning, high).freq_ratio, freq):
                    return ['pattern = "alternate"', f"detuning = {_float(detuning)}",
                            f'high = "{high}"']
    return ["frequencies = [" + ", ".join(_float(v) for v in freq) + "]"]


def _shortest(x: float) -> list:
    """x and its shorter decimal renderings, shortest first."""
    return sorted({float(f"{x:.{p}g}") for p in range(1, 18)} | {float(x)},
                  key=lambda v: len(repr(v)))


def _bending_lines(freq: np.ndarray) -> list:
    """The shortest description that rebuilds the bending frequencies exactly: one value, one
    value with an alternate pattern, or the list."""
    n = freq.size
    if np.all(freq == freq[0]):
        return [f"bending_frequencies = {_float(freq[0])}"]
    if n % 2 == 0:
        for high in ("odd", "even"):
            hi, lo = (freq[1], freq[0]) if high == "odd" else (freq[0], freq[1])
            for base in _shortest(0.5 * (hi + lo)):
                for detuning in _shortest(2.0 * (hi / base - 1.0)):
                    if 0.0 <= detuning < 2.0 and np.array_equal(
                            base * RotorStructure.alternate(n, detuning, high).freq_ratio, freq):
                        return [f"bending_frequencies = {_float(base)}",
                                'bending_pattern = "alternate"',
                                f"bending_detuning = {_float(detuning)}",
                                f'bending_high = "{high}"']
    return [f"bending_frequencies = {_value(freq)}"]


# ------------------------------------------------------------------------ describing

K_RANGE = (0.5, 1.6)     # the usual range of k for the crossings `rotor check` lists


def describe(rotor: Rotor) -> dict:
    """What `detune-sim rotor check` prints: blades, interblade phases, spacing, structure,
    the acoustic-resonance crossings in K_RANGE and which paper case it is, if any."""
    from .aero.resonance import resonance_crossings
    from .identify import ibpa_deg
    c, st, n = rotor.cascade, rotor.structure, rotor.n_blades
    phases = sorted(float(x) for x in ibpa_deg(n))
    spacing = ("uniform" if c.period == 1 else
               f"alternate, d = {abs(c.spacing_detuning):g} (narrow passage "
               f"{'above the even' if c.spacing_detuning > 0 else 'above the odd'} blades)")
    f = st.freq_ratio
    freq = ("tuned (all omega_0)" if np.all(f == 1.0) else
            f"alternate: even blades {f[0]:.4g}, odd blades {f[1]:.4g}" if n % 2 == 0 and
            st.repeats(2) and not st.repeats(1) else
            f"per blade: {f.min():.4g}..{f.max():.4g} (mean {f.mean():.4g}, std {f.std():.3g})")
    crossings = resonance_crossings(c, n, *K_RANGE)
    case = rotor.paper_case()

    def spread(a):
        return f"{a[0]:.6g}" if np.all(a == a[0]) else f"{a.min():.6g}..{a.max():.6g} (per blade)"
    lines = [f"{rotor.source or '<rotor>'}: {rotor.name}",
             f"  blades {n}; interblade phases sigma = 360 m / {n}: "
             + ", ".join(f"{p:+.4g}" for p in phases) + " deg",
             f"  flow M = {c.mach:g} (axial {c.axial_mach:.4f}); stagger {c.stagger_deg:g} deg, "
             f"gap {c.gap:g}, elastic axis {c.x0:g} chords from the LE",
             f"  spacing {spacing}",
             f"  structure: mass ratio {spread(st.mass_ratio)}, r_alpha {spread(st.r_alpha)}, "
             f"g {spread(st.damping)}; frequencies {freq}",
             *([f"  bending: omega_h / omega_0 {spread(st.bending_freq_ratio)}, x_alpha "
                f"{spread(st.x_alpha)}, g_h {spread(st.bending_damping)} (model "
                f"bending-torsion: 2 degrees of freedom per blade)"]
               if st.model == BENDING_TORSION else []),
             f"  acoustic-resonance crossings at k = {K_RANGE[0]:g}..{K_RANGE[1]:g}: "
             + (", ".join(f"{k:.4g} ({'beta' if c.period == 2 else 'sigma'} {ph:+.4g} deg, {fam})"
                          for k, ph, fam in crossings)
                or "none"),
             f"  operating k = {rotor.k_operating:g}" + ("" if rotor.k is not None else
                                                         " (default; no [operating] k)"),
             f"  scales: chord {rotor.scales.chord_m:g} m, speed {rotor.scales.speed_m_s:g} m/s"
             + ("" if rotor.scales.density_kg_m3 is None else
                f", density {rotor.scales.density_kg_m3:g} kg/m^3"),
             f"  paper case: {case if case else 'none (not one of the five shipped cases)'}"]
    tip = None
    if rotor.tip_timing is not None:
        tip, line = describe_tip_timing(rotor)
        lines.append(line)
    return {"rotor": rotor.as_dict(), "ibpa_deg": phases, "spacing": spacing,
            "frequencies": freq, "crossings": [{"k": k, "phase_deg": ph, "family": fam}
                                               for k, ph, fam in crossings],
            "paper_case": case, "tip_timing": tip, "text": "\n".join(lines)}


def describe_tip_timing(rotor: Rotor) -> tuple:
    """([tip_timing] described at the rotor's k and rig scales, one line); BadInput if its
    probes cannot resolve the nodal diameter (the alias condition, tiptiming.analysis)."""
    from .tiptiming.config import rig_scales
    from .tiptiming.rig import Rig
    scales = rig_scales(rotor.scales)
    rig = Rig.of(rotor.tip_timing, rotor.k_operating, scales.seconds_per_tau)
    try:
        layout = rig.layout()
    except BadInput as exc:
        raise BadInput(f"{rotor.source or '<rotor>'}: [tip_timing] probes_deg: {exc}") from None
    own = "" if scales == rotor.scales else \
        f" (no [scales]: a rig's chord {scales.chord_m:g} m, {scales.speed_m_s:g} m/s)"
    line = (f"  tip timing: {rig.line()}; alias margin {layout.margin:.3g} (0: cannot resolve "
            f"the nodal diameter){own}")
    return {**rig.describe(), "layout_margin": layout.margin}, line
