"""Command line: ``detune-sim <command>``.  Bad input exits with status 2 and a one-line message."""
import signal as _signal
import sys as _sys


def _starting_interrupted(signum, frame):        # a signal while the imports below load
    _sys.stderr.write("detune-sim: interrupted while starting (nothing done)\n")
    raise SystemExit(128 + signum)


for _sig in (_signal.SIGINT, _signal.SIGTERM):
    if _signal.getsignal(_sig) in (_signal.SIG_DFL, _signal.default_int_handler):
        _signal.signal(_sig, _starting_interrupted)

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from . import conventions
from .errors import EXIT_BAD_INPUT, EXIT_COMPUTATION, EXIT_IO, DetuneSimError
from .geometry import DEFAULT_GAP, DEFAULT_MACH, DEFAULT_STAGGER_DEG, DEFAULT_X0, Cascade, validate_k
from .ranges import parse_values


class UsageError(ValueError):
    """Bad command-line input (exit status 2)."""


def _pair(z):
    return [float(np.real(z)), float(np.imag(z))]


def _aero_parser(sub):
    p = sub.add_parser("aero", help="unsteady moment and lift coefficients of the cascade",
                       description="Cascade influence coefficients (conventions: README).")
    p.add_argument("--mach", type=float, default=DEFAULT_MACH, help="relative inlet Mach number (> 1)")
    p.add_argument("--stagger", type=float, default=DEFAULT_STAGGER_DEG, help="stagger angle, deg")
    p.add_argument("--gap", type=float, default=DEFAULT_GAP, help="gap / chord along the locus")
    p.add_argument("--x0", type=float, default=DEFAULT_X0, help="elastic axis, chords from the LE")
    p.add_argument("--k", type=float, default=1.0, help="reduced frequency omega c / U (full chord)")
    p.add_argument("--ibpa", default="-180:180:30", help="interblade phase angles, deg")
    p.add_argument("--spacing-detuning", type=float, default=0.0,
                   help="alternate spacing level d; gaps s(1-d) above even blades, s(1+d) above odd")
    p.add_argument("--narrow", choices=("above-even", "above-odd"), default="above-even",
                   help="which passage is the narrow one (with --spacing-detuning)")
    p.add_argument("--pair-phase", default=None,
                   help="pair phase angles beta, deg: the 2x2 pair matrices (alternate spacing; "
                        "at d = 0 by the two-blade formulation); default 0:300:60 with "
                        "--spacing-detuning")
    p.add_argument("--isolated", action="store_true", help="single flat plate, analytic")
    p.add_argument("--accuracy", choices=("fast", "default", "fine"), default="default",
                   help="discretisation preset (max |C_M| error at k = 0.3-2: fast <= 1e-2, "
                        "default <= 3e-4, fine <= 6e-5; docs/verification.md)")
    p.add_argument("--cells", type=int, default=None,
                   help="cells on the chord (overrides the preset; default preset: 100, and "
                        "120 k above k = 1)")
    p.add_argument("--periods", type=int, default=None,
                   help="periods summed before the far-field tail (overrides the preset; 80)")
    p.add_argument("--influence", type=int, metavar="N",
                   help="also give the influence coefficients of an N-blade rotor (eq. 4)")
    p.add_argument("--pressure", action="store_true",
                   help="also give the chordwise Cp on both surfaces of each reference blade")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_aero)


def cmd_aero(args):
    from .aero.cascade import CascadeSolver, Discretisation
    from .aero.isolated import isolated_coefficients
    from .aero.resonance import resonance_phases, resonance_warnings

    from .checks import finite

    d = abs(args.spacing_detuning) * (1 if args.narrow == "above-even" else -1)
    k = validate_k(args.k)
    warnings = []
    if args.isolated:            # a single plate: no gap, stagger or axial Mach number limit
        cascade = None
        base = {"mach": finite("mach", args.mach), "x0": finite("x0", args.x0), "k": k}
        ibpa = parse_values(args.ibpa, "--ibpa")
        cl, cm = isolated_coefficients(args.mach, k, args.x0)
        results = [dict(base, ibpa_deg=float(a), cm=_pair(cm), cl=_pair(cl)) for a in ibpa]
        res_deg = []
        _print = lambda: _print_isolated(args, k, results)
        if args.json:
            print(json.dumps({"conventions": conventions.SUMMARY, "resonance_deg": res_deg,
                              "warnings": warnings, "results": results}, indent=1))
        else:
            _print()
        return 0
    cascade = Cascade(args.mach, args.stagger, args.gap, args.x0, d)
    base = {"mach": cascade.mach, "stagger_deg": cascade.stagger_deg, "gap": cascade.gap,
            "x0": cascade.x0, "k": k}
    pair = cascade.period == 2 or args.pair_phase is not None
    if not pair:
        ibpa = parse_values(args.ibpa, "--ibpa")
        solver = CascadeSolver(cascade, k, _aero_disc(args, k))
        r = solver.tuned(np.radians(ibpa))
        results = [dict(base, ibpa_deg=float(a), cm=_pair(m), cl=_pair(l),
                        wave=conventions.wave_direction(np.radians(a)))
                   for a, m, l in zip(ibpa, r.cm, r.cl)]
        warnings = resonance_warnings(cascade, k, np.radians(ibpa))
        res_deg = np.degrees(resonance_phases(cascade, k).as_array()).tolist()
    else:
        beta = parse_values(args.pair_phase or "0:300:60", "--pair-phase")
        solver = CascadeSolver(cascade, k, _aero_disc(args, k),
                               period=2)
        r = solver.pair(np.radians(beta))
        base["spacing_detuning"] = cascade.spacing_detuning
        results = [dict(base, pair_phase_deg=float(b),
                        cm_matrix=[[_pair(x) for x in row] for row in m],
                        cl_matrix=[[_pair(x) for x in row] for row in l])
                   for b, m, l in zip(beta, r.cm_matrix, r.cl_matrix)]
        warnings = resonance_warnings(cascade, k, np.radians(beta))
        res_deg = np.degrees(resonance_phases(cascade, k).as_array()).tolist()
    extra = {}
    if not args.isolated and args.influence is not None:
        extra["influence"] = _influence(solver, args.influence)
    if not args.isolated and args.pressure:
        phases = ibpa if cascade.period == 1 else beta
        extra["pressure"] = [_pressure_json(solver, float(a)) for a in phases]
    if args.json:
        print(json.dumps({"conventions": conventions.SUMMARY, "resonance_deg": res_deg,
                          "warnings": warnings, "results": results, **extra}, indent=1))
        return 0
    _print_aero_table(cascade, k, results, res_deg, warnings, args.isolated)
    if "influence" in extra:
        inf = extra["influence"]
        print(f"# influence coefficients of the {inf['n_blades']}-blade rotor "
              f"(moment on the reference blade due to unit motion of blade/pair m alone)")
        for m, c in zip(inf["offsets"], inf["cm"]):
            print(f"m = {m:+3d}  {c}")
    if "pressure" in extra:
        print("# surface pressures: use --json (chordwise cell averages per phase and blade)")
    return 0


def _print_isolated(args, k, results):
    print(f"# isolated flat plate (analytic): M = {args.mach}, x0 = {args.x0}, k = {k}")
    print("# C_M on 1/2 rho U^2 c^2 about x0, LE up, per rad; time factor exp(+i omega t); "
          "Im C_M > 0 destabilising")
    print(f"{'ibpa_deg':>9} {'Re C_M':>10} {'Im C_M':>10} {'Re C_L':>10} {'Im C_L':>10}")
    for r in results:
        print(f"{r['ibpa_deg']:9.2f} {r['cm'][0]:10.5f} {r['cm'][1]:10.5f} "
              f"{r['cl'][0]:10.5f} {r['cl'][1]:10.5f}")


def _influence(solver, n_blades):
    from .aero.influence import influence_coefficients
    if n_blades < 2 or n_blades % solver.types:
        raise ValueError(f"--influence: N must be >= 2 (even for alternate spacing), got {n_blades}")
    ic = influence_coefficients(solver, n_blades // solver.types)
    cm = ic.cm.tolist() if solver.types == 1 else ic.cm.tolist()
    to_pairs = lambda v: _pair(v) if np.isscalar(v) or isinstance(v, complex) else [to_pairs(x) for x in v]
    return {"n_blades": n_blades, "offsets": ic.offsets.tolist(), "cm": [to_pairs(c) for c in cm],
            "note": "offset m: blade m (uniform) or pair m (alternate, 2x2 rows odd/even blade, "
                    "columns odd/even set); C_M(phase) = sum_m cm[m] exp(i m phase) at the rotor's phases"}


def _pressure_json(solver, phase_deg):
    names = ["reference"] if solver.types == 1 else ["odd", "even"]
    out = {"phase_deg": phase_deg, "blades": []}
    for name, sp in zip(names, solver.surface_pressure(np.radians(phase_deg))):
        out["blades"].append({"blade": name, "x_edges": sp.x.round(6).tolist(),
                              "cp_upper": [_pair(v) for v in sp.cp_upper],
                              "cp_lower": [_pair(v) for v in sp.cp_lower]})
    return out


def _print_aero_table(cascade, k, results, res_deg, warnings, isolated):
    kind = "isolated flat plate (analytic)" if isolated else (
        f"alternate spacing d = {cascade.spacing_detuning:+.3f}" if cascade.period == 2 else
        "uniform cascade" if "cm" in results[0] else
        "uniform cascade as pairs (two-blade formulation, d = 0)")
    print(f"# {kind}: M = {cascade.mach}, stagger = {cascade.stagger_deg} deg, gap = {cascade.gap}, "
          f"x0 = {cascade.x0}, k = {k}")
    print("# C_M on 1/2 rho U^2 c^2 about x0, LE up, per rad; time factor exp(+i omega t); "
          "Im C_M > 0 destabilising")
    if res_deg:
        print("# acoustic resonance phases: " + ", ".join(f"{r:.2f}" for r in res_deg) + " deg")
    if "cm" in results[0]:
        print(f"{'ibpa_deg':>9} {'Re C_M':>10} {'Im C_M':>10} {'Re C_L':>10} {'Im C_L':>10}  wave")
        for r in results:
            print(f"{r['ibpa_deg']:9.2f} {r['cm'][0]:10.5f} {r['cm'][1]:10.5f} "
                  f"{r['cl'][0]:10.5f} {r['cl'][1]:10.5f}  {r.get('wave', '')}")
    else:
        print("# rows: odd, even reference blade; columns: odd, even set")
        for r in results:
            m = r["cm_matrix"]
            print(f"beta = {r['pair_phase_deg']:7.2f} deg  "
                  f"[{m[0][0][0]:+.5f}{m[0][0][1]:+.5f}i  {m[0][1][0]:+.5f}{m[0][1][1]:+.5f}i]")
            print(f"{'':19}[{m[1][0][0]:+.5f}{m[1][0][1]:+.5f}i  {m[1][1][0]:+.5f}{m[1][1][1]:+.5f}i]")
    for w in warnings:
        print(f"warning: {w}")


def _progress(label):
    """A progress bar on a terminal's stderr; None (silent) otherwise."""
    if not sys.stderr.isatty():
        return None

    def show(done, total):
        bar = "#" * int(30 * done / total)
        sys.stderr.write(f"\r{label} [{bar:<30}] {done}/{total}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def _check_folder(folder, option) -> Path:
    """An output folder that exists and is writable, or can be created; ValueError naming the
    option otherwise (nothing is created)."""
    from .run import writable_location
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option}: {folder} exists and is not a directory")
    writable_location(folder / "_", option)
    return folder


def _reproduce_parser(sub):
    p = sub.add_parser("reproduce", help="the paper's five cases: plots, tables, comparison")
    p.add_argument("--defaults", action="store_true", help="documented defaults only (no calibrated set)")
    p.add_argument("--out", default="logs", help="output folder (default logs/)")
    p.add_argument("--dk", type=float, default=0.01, help="k sweep step (paper's k)")
    p.add_argument("--k-range", default="0.5:1.6", help="k_min:k_max of the sweep (paper's k)")
    p.add_argument("--narrow", choices=("above-even", "above-odd"), help="narrow passage placement")
    p.add_argument("--mu", type=float, help="mass ratio override")
    p.add_argument("--r-alpha", type=float, help="radius of gyration override (semichords)")
    p.add_argument("--g", type=float, help="structural damping override")
    p.add_argument("--sensitivity", action="store_true",
                   help="also rerun the cases for mu, r_alpha and g variations (reuses the aerodynamics)")
    p.add_argument("--no-plots", action="store_true", help="tables and JSON only, no figures")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.set_defaults(func=cmd_reproduce)


def _k_range(text):
    parts = text.split(":")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise ValueError(f"--k-range: expected k_min:k_max, got '{text}'") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"--k-range: need 0 < k_min < k_max, got '{text}'")
    return lo, hi


def cmd_reproduce(args):
    from pathlib import Path

    from . import cases, report
    from .reproduce import design_pressures, prepare_tables, reproduce

    k_range = _k_range(args.k_range)
    if not 0 < args.dk <= 0.1:
        raise ValueError(f"--dk must be in (0, 0.1], got {args.dk}")
    over = dict(narrow=args.narrow, mass_ratio=args.mu, r_alpha=args.r_alpha, damping_g=args.g)
    sets = [cases.with_overrides(cases.DEFAULTS, **over)]
    if not args.defaults:
        sets.insert(0, cases.with_overrides(cases.CALIBRATED, **over))
    out = _check_folder(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    tables = prepare_tables(sets)
    reps = [reproduce(p, k_range, args.dk, progress=_progress(p.label), tables=tables) for p in sets]
    if args.defaults:
        header = "Documented defaults only (--defaults)."
    else:
        header = ("Using the parameters calibrated on case 1 (elastic axis x0 = 0.3275, where the "
                  "tuned rotor is neutral at k = 1; it reproduces the paper's unstable window but "
                  "not its critical wave, README); the documented defaults follow.")
    written = report.write(reps, out, header)
    if args.sensitivity:
        written += _sensitivity(reps[0].params, k_range, args.dk, tables, out)
    if not args.no_plots:
        from . import plots
        for rep in reps:
            tag = "calibrated" if rep.params.label.startswith("calibrated") else "defaults"
            written += plots.figures(rep, out, tag)
            written.append(plots.pressure_figure(
                {c.case: design_pressures(c, rep.params) for c in rep.cases if c.case <= 3}, out, tag,
                rep=rep))
    if args.json:
        print(json.dumps(reps[0].as_json(), default=float))
        return 0
    print(header)
    for rep in reps:
        print(report.text(rep))
        print()
    print("written: " + ", ".join(str(p) for p in written))
    return 0


def _sensitivity(base, k_range, dk, tables, out):
    """Cases 1-5 for mass ratio, radius of gyration and structural damping variations."""
    from . import cases
    from .reproduce import reproduce

    variants = [dict(mass_ratio=100.0), dict(mass_ratio=400.0), dict(r_alpha=0.45), dict(r_alpha=0.7),
                dict(damping_g=0.002), dict(damping_g=0.005)]
    rows = []
    for v in variants:
        p = cases.with_overrides(base, **v)
        rep = reproduce(p, k_range, dk, tables=tables, progress=_progress(str(v)))
        rows.append({"change": v, "cases": [c.as_json() for c in rep.cases],
                     "verdicts": {r["claim"]: r["verdict"] for r in rep.comparison}})
    path = out / "sensitivity.json"
    path.write_text(json.dumps({"base": base.as_dict(), "variants": rows}, indent=1, default=float))
    return [path]


def _calibrate_parser(sub):
    p = sub.add_parser("calibrate", help="scan the unknowns against the paper's case 1 (slow)")
    p.add_argument("--gaps", default="0.72,0.7889,0.86",
                   help="gap / chord values scanned (list a,b,c or range start:stop:step)")
    p.add_argument("--staggers", default="57.53,59.53,61.53",
                   help="stagger angles scanned, deg (list or range)")
    p.add_argument("--x0", default="0:1:0.1",
                   help="elastic axis positions scanned, chords from the LE (list or range)")
    p.add_argument("--k-scales", default="1,2", help="full chord (1) and/or semichord (2) reading of k")
    p.add_argument("--methods", default="infinite,stack:6",
                   help="'infinite' and/or 'stack:N' (N periods below, no tail)")
    p.add_argument("--dk", type=float, default=0.05, help="k sweep step, (0, 0.2]")
    p.add_argument("--out", default="logs", help="output folder (calibration.json)")
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args):
    from pathlib import Path

    from .calibration import scan

    methods = [m.strip() for m in args.methods.split(",")]
    for m in methods:
        if m != "infinite" and not (m.startswith("stack:") and m[6:].isdigit() and int(m[6:]) >= 4):
            raise ValueError(f"--methods: '{m}' is not 'infinite' or 'stack:N' with N >= 4")
    if not 0 < args.dk <= 0.2:
        raise ValueError(f"--dk must be in (0, 0.2], got {args.dk}")
    k_paper = np.round(np.arange(0.5, 1.6 + 1e-9, args.dk), 6)
    _check_folder(args.out, "--out")
    res = scan(parse_values(args.gaps, "--gaps"), parse_values(args.staggers, "--staggers"),
               parse_values(args.x0, "--x0"), parse_values(args.k_scales, "--k-scales"), methods,
               k_paper, progress=_progress("calibrate"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "calibration.json"
    path.write_text(json.dumps([r.summary() for r in res], indent=1, default=float))
    for r in res[:10]:
        print(f"score {r.score:6.3f}  {r.params}  unstable {r.unstable}")
    print(f"written: {path}")
    return 0


def _aero_disc(args, k: float):
    """The --accuracy preset at k with --cells / --periods overrides."""
    from dataclasses import replace

    from .aero.cascade import Discretisation
    disc = Discretisation.preset(args.accuracy, k)
    over = {f: getattr(args, f) for f in ("cells", "periods") if getattr(args, f) is not None}
    return replace(disc, **over)


def _run_parser(sub):
    from .timedomain.excitation import EXCITATIONS
    p = sub.add_parser("run", help="time-domain simulation of a paper case, with telemetry",
                       description="Simulate in blocks and write each block as it is produced: "
                       "PREFIX.parts/ (numpy .npz parts and meta.json; detune_sim.run."
                       "load_parts reads them), PREFIX.mcap (ROS 2), PREFIX.rrd (Rerun).",
                       epilog="exit status: 0 done; 2 bad input (nothing written); 3 the "
                       "simulation and files are complete but an analysis step failed "
                       "(warnings[]); 130 / 143 stopped by SIGINT / SIGTERM (the files hold "
                       "everything simulated so far, metadata interrupted: true)")
    p.add_argument("--case", type=int, default=5, help="paper case 1-5")
    p.add_argument("--k", type=float, default=1.0, help="reference reduced frequency omega_0 c/U")
    p.add_argument("--duration", type=float, default=400.0, help="length in tau = U t / c")
    p.add_argument("--dt", type=float, default=0.05, help="time step in tau")
    p.add_argument("--excitation", choices=EXCITATIONS, default="pluck",
                   help="pluck | wave | random (initial states), kick (impulse), noise (white-noise moments), eo (engine-order forcing)")
    p.add_argument("--blade", type=int, default=0, help="blade plucked or kicked")
    p.add_argument("--amplitude", type=float, default=0.01,
                   help="rad (pluck, wave, random), C_M tau (kick), C_M (eo)")
    p.add_argument("--ibpa", type=float, default=60.0, help="travelling wave phase, deg (wave)")
    p.add_argument("--noise", type=float, default=1e-6, help="white-noise moment intensity (noise)")
    p.add_argument("--engine-order", type=int, default=3, help="engine order of the forcing (eo)")
    p.add_argument("--seed", type=int, default=1, help="random seed (random, noise)")
    p.add_argument("--chord", type=float, default=1.0, help="chord, m (for seconds)")
    p.add_argument("--speed", type=float, default=1.0, help="relative speed, m/s (for seconds)")
    p.add_argument("--density", type=float, help="air density, kg/m^3 (moments in N m/m)")
    p.add_argument("--out", default="logs/run",
                   help="output prefix: PREFIX.parts/ (numpy parts), PREFIX.mcap, PREFIX.rrd")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--quiet", action="store_true",
                   help="no progress line (there is none when stderr is not a terminal)")
    p.add_argument("--max-size", metavar="SIZE",
                   help="refuse to start if the outputs would exceed SIZE (e.g. 500M, 2G); "
                        "the free disk space is always checked")
    p.add_argument("--cells", type=int, default=50,
                   help="aerodynamic tables: cells on the chord (20 is coarse and fast)")
    p.add_argument("--periods", type=int, default=40,
                   help="aerodynamic tables: periods summed before the far-field tail")
    p.add_argument("--defaults", action="store_true",
                   help="documented defaults instead of the parameters calibrated on case 1")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _cache_option(p)
    p.set_defaults(func=cmd_run)


def _cache_option(p):
    p.add_argument("--cache", default="default", metavar="DIR",
                   help="directory of the on-disk aerodynamic tables (default: $DETUNE_SIM_CACHE "
                        "or ~/.cache/detune_sim); 'none' keeps them in memory only")


def _cache_dir(value):
    return None if value == "none" else value


def _cache_parser(sub):
    p = sub.add_parser("cache", help="the on-disk aerodynamic tables and time-domain fits: where "
                       "they are, clear them")
    p.add_argument("action", choices=("info", "clear"), help="info: where and how large; clear: "
                   "remove the tables and the fits")
    p.add_argument("--cache", default=None, metavar="DIR", help="cache directory (default: the "
                   "default one)")
    p.set_defaults(func=cmd_cache)


def cmd_cache(args):
    from .aero.tables import cache_files, clear_cache, default_cache_dir
    from .timedomain.plan import FIT_FILES, clear_fits

    d = Path(args.cache) if args.cache else default_cache_dir()
    if args.action == "clear":
        tables, fits = clear_cache(d), clear_fits(d)
        print(f"removed {tables} table file(s) and {fits} time-domain fit(s) from {d}")
    else:
        tables, fits = cache_files(d), cache_files(d, FIT_FILES)
        size = sum(f.stat().st_size for f in tables + fits)
        print(f"{d}: {len(tables)} table file(s), {len(fits)} time-domain fit(s), "
              f"{size / 1e6:.1f} MB")
    return 0


def _size(text):
    """'500M', '2G', '123456' -> bytes."""
    units = {"": 1, "K": 1e3, "M": 1e6, "G": 1e9, "T": 1e12}
    t = str(text).strip().upper().removesuffix("B")
    unit = t[-1:] if t[-1:] in units else ""
    try:
        v = float(t[:len(t) - len(unit)]) * units[unit]
    except ValueError:
        raise ValueError(f"--max-size: expected a size like 500M or 2G, got '{text}'") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"--max-size: must be > 0, got '{text}'")
    return v


class _RunProgress:
    """tau done, rate, ETA and bytes written on a terminal's stderr, at most twice a second."""

    def __init__(self, enabled, n_blades=12, dt=0.05):
        self.enabled, self.n_blades, self.dt = enabled, n_blades, dt
        self.start = self.last = None

    def setup(self, done, total):
        if self.enabled:
            sys.stderr.write(f"\rset-up: aerodynamic table samples {done}/{total}")
            if done == total:
                sys.stderr.write("\n")
            sys.stderr.flush()

    def __call__(self, tau, total, size):
        import time
        now = time.perf_counter()
        if self.start is None:
            self.start, self.last = now, now
        if not self.enabled or (now - self.last < 0.5 and tau < total):
            return
        self.last = now
        elapsed = max(now - self.start, 1e-9)
        rate = tau / elapsed
        eta = (total - tau) / rate if rate > 0 else float("inf")
        sys.stderr.write(f"\rrun: tau {tau:.6g}/{total:.6g} ({100 * tau / total:5.1f} %), "
                         f"{rate / self.dt * self.n_blades:.3g} blade-steps/s, ETA "
                         f"{eta:5.0f} s, {size / 1e6:.1f} MB written ")
        if tau >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def cmd_run(args):
    from .run import SignalGuard
    with SignalGuard() as guard:          # first: a signal at any later moment is handled
        return _run(args, guard)


def _run(args, guard):
    from . import cases
    from .aero.cascade import Discretisation
    from .errors import EXIT_ANALYSIS
    from .run import RunConfig, stream, verdict_line
    from .timedomain import Scales

    for name in ("cells", "periods"):
        if getattr(args, name) < 4:
            raise ValueError(f"--{name} must be an integer >= 4, got {getattr(args, name)}")
    max_size = None if args.max_size is None else _size(args.max_size)
    cfg = RunConfig(args.case, args.k, args.duration, args.dt, args.excitation, args.blade,
                    args.amplitude, args.ibpa, args.noise, args.engine_order, args.seed,
                    scales=Scales(args.chord, args.speed, args.density),
                    params=cases.DEFAULTS if args.defaults else cases.CALIBRATED,
                    disc=Discretisation(cells=args.cells, periods=args.periods),
                    cache=_cache_dir(args.cache))
    progress = _RunProgress(not args.quiet and sys.stderr.isatty(), dt=args.dt)
    out = stream(cfg, args.out, overwrite=args.overwrite, guard=guard, progress=progress,
                 setup_progress=progress.setup, max_size=max_size)
    span = out["span_tau"]
    for w in out["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if out["interrupted"]:
        print(f"detune-sim run: interrupted ({out['signal'] or 'signal'}) at tau = {span[1]:.6g} "
              f"of {out['duration_tau_requested']:.6g}; files left, valid, tau {span[0]:g} to "
              f"{span[1]:.6g}: {', '.join(out['files'])}", file=sys.stderr)
    if args.json:
        print(json.dumps(out, default=float))
    else:
        _print_run(args, out)
    if out["interrupted"]:
        # everything is closed and flushed: skip the interpreter's slow teardown (worker and
        # Rerun threads), so that the process ends well within a second of the signal
        import os
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(128 + (guard.signum or 2))
    return EXIT_ANALYSIS if out["analysis_failed"] else 0


def _print_run(args, out):
    from .run import verdict_line
    fit = out["fit"]
    span = out["span_tau"]
    print(f"case {args.case}, k = {args.k}, {args.excitation}: {out['samples']} samples "
          f"(tau {span[0]:g}..{span[1]:.6g}); aerodynamic fit on k = {fit['band'][0]:.3f}.."
          f"{fit['band'][1]:.3f}, {fit['n_states']} states, max in-band error "
          f"{fit['max_error']:.1e} of max |C_M|")
    print(f"{'mode':14} {'d (model)':>11} {'d (exact)':>11} {'d (p-k)':>11} {'d (k-meth.)':>11} "
          f"{'d (ident.)':>11} {'nu (model)':>10}")
    fmt = lambda v: f"{v:+11.3e}" if v is not None else f"{'-':>11}"

    def exact(m):                       # "?": the continued root did not converge
        v = m.get("damping_exact")
        if v is None or m.get("exact_converged", True):
            return fmt(v)
        return f"{v:+10.3e}?"

    for m in out["modes"]:
        print(f"{m['label']:14} {fmt(m['damping_eig'])} {exact(m)} "
              f"{fmt(m.get('damping_pk'))} {fmt(m.get('damping_k_method'))} "
              f"{fmt(m['damping_identified'])} {m['frequency_eig']:10.5f}")
    loose = [m for m in out["modes"] if m.get("damping_exact") is not None
             and not m.get("exact_converged", True)]
    if loose:
        print("? exact root not converged (estimate " + ", ".join(
            f"{m['label']} {m.get('exact_estimate', float('nan')):.1e}" for m in loose) + ")")
    for p in out["files"]:
        print(f"written: {p}")
    print(verdict_line(out))


def _replay_parser(sub):
    p = sub.add_parser("replay", help="summarise an MCAP log and turn it into a Rerun recording")
    p.add_argument("log", help="a detune_sim .mcap file")
    p.add_argument("--rrd", help="write this .rrd (default: LOG with .rrd, if it does not exist)")
    p.add_argument("--spawn", action="store_true", help="stream to a newly spawned Rerun viewer")
    p.add_argument("--connect", help="stream to a running viewer at this address")
    p.add_argument("--ros", action="store_true", help="republish on ROS 2 topics with the original timing")
    p.add_argument("--rate", type=float, default=1.0, help="replay rate factor (with --ros)")
    p.add_argument("--summary-only", action="store_true", help="print the summary, convert nothing")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --rrd")
    p.set_defaults(func=cmd_replay)


def check_connect(url, option="--connect", timeout=1.0):
    """A Rerun gRPC url: syntax (rerun[+http|+https]://host:port/proxy) and a viewer listening
    there; a one-line ValueError naming the option otherwise."""
    import socket
    from urllib.parse import urlsplit

    schemes = ("rerun", "rerun+http", "rerun+https")
    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        raise ValueError(f"{option}: '{url}' is not a url ({exc}); expected e.g. "
                         "rerun+http://127.0.0.1:9876/proxy") from None
    if parts.scheme not in schemes or not host or port is None:
        raise ValueError(f"{option}: '{url}' is not a Rerun address; expected "
                         "rerun+http://HOST:PORT/proxy (schemes rerun://, rerun+http://, "
                         "rerun+https://)")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise ValueError(f"{option}: no Rerun viewer at {host}:{port} ({reason}); start one "
                         "with `rerun`, or use --spawn") from None
    return url


def cmd_replay(args):
    from pathlib import Path

    from .run import describe_existing, writable_location
    from .telemetry.replay import TelemetryFileError, mcap_to_rerun, replay_summary

    if not (np.isfinite(args.rate) and args.rate > 0):
        raise ValueError(f"--rate must be > 0, got {args.rate}")
    if not Path(args.log).is_file():
        raise ValueError(f"log: {args.log}: no such file")
    rrd = args.rrd
    convert = not (args.ros or args.summary_only)
    if convert:
        if rrd is None and not (args.spawn or args.connect):
            rrd = str(Path(args.log).with_suffix(".replay.rrd"))
        if rrd is not None:
            writable_location(rrd, "--rrd")
            if Path(rrd).exists() and not args.overwrite:
                raise FileExistsError(f"--rrd: {describe_existing(rrd)} exists; pass "
                                      "--overwrite to replace it, or choose another --rrd")
        if args.connect:
            check_connect(args.connect)
    try:
        summ = replay_summary(args.log)
        print(summ)
        if args.ros:
            try:
                from ros_node.replay_ros import republish
            except ImportError as exc:
                raise ValueError(f"--ros needs rclpy (pip install -e '.[ros]'): {exc}") from None
            republish(args.log, rate=args.rate)
            return 0
        if not convert:
            return 0
        mcap_to_rerun(args.log, rrd, spawn=args.spawn, connect=args.connect, overwrite=args.overwrite)
        if rrd:
            print(f"written: {rrd}  (open with: rerun {rrd})")
    except TelemetryFileError as exc:
        raise ValueError(str(exc)) from None
    return 0


def _logs_parser(sub):
    p = sub.add_parser("logs", help="list the logs of a folder with the command that opens each")
    p.add_argument("folder", nargs="?", default="logs", help="folder to list")
    p.set_defaults(func=cmd_logs)


OPENERS = {".mcap": "foxglove-studio / lichtblick: open the file; ros2 bag play {p}; "
                    "detune-sim replay {p}",
           ".rrd": "rerun {p}", ".png": "any image viewer: {p}", ".md": "any Markdown viewer: {p}",
           ".json": "python -m json.tool {p}", ".npz": "python -c \"import numpy; "
                    "print(dict(numpy.load('{p}')))\"",
           ".parts": "python -c \"from detune_sim.run import load_parts; "
                     "d = load_parts('{p}'); print(d['meta']['status'] if 'status' in d['meta'] "
                     "else d['meta'], {{k: v.shape for k, v in d.items() if k != 'meta'}})\""}


def cmd_logs(args):
    from pathlib import Path

    folder = Path(args.folder)
    if not folder.is_dir():
        raise ValueError(f"folder: {folder} is not a directory")
    files = sorted(p for p in folder.iterdir() if p.suffix in OPENERS)
    for p in files:
        print(f"{str(p):42s} {OPENERS[p.suffix].format(p=p)}")
    if not files:
        print(f"no logs in {folder}")
    return 0


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser():
    from . import __version__
    parser = _Parser(prog="detune-sim", description=__doc__)
    parser.add_argument("--version", action="version", version=f"detune-sim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _aero_parser(sub)
    _reproduce_parser(sub)
    _cache_parser(sub)
    _calibrate_parser(sub)
    _run_parser(sub)
    _replay_parser(sub)
    _logs_parser(sub)
    _delegated_placeholders(sub)
    return parser


# subcommands whose modules are heavy or optional: parsed by their own parser (built only when
# the subcommand is used), listed in the main help by a light placeholder
DELEGATED = {
    "study": ("detune_sim.studies.cli", "studies",
              "distributed studies on Dask: mistuning, stability maps, detuning optimisation"),
    "ros": ("ros_node.inspect", "ros", "inspect live ROS 2 topics: list, echo TOPIC"),
}


def _delegated_placeholders(sub):
    for name, (_, _, text) in DELEGATED.items():
        sub.add_parser(name, help=text, add_help=False)


def _delegated_parser(name):
    """The top-level parser with only subcommand `name`, from its own module's add_parser."""
    import importlib

    module, extra, text = DELEGATED[name]
    parser = _Parser(prog="detune-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    try:
        importlib.import_module(module).add_parser(sub)
    except ImportError as e:
        message = f"{e}; install the [{extra}] extra"

        def missing(args):
            raise ValueError(message)
        p = sub.add_parser(name, help=text)
        p.set_defaults(func=missing)
    return parser


def _join_negative_values(argv):
    """'--ibpa -180:180:30' -> '--ibpa=-180:180:30': argparse takes a value that starts with '-'
    and is not a plain number for an option."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if (tok.startswith("--") and "=" not in tok and len(nxt) > 1 and nxt[0] == "-"
                and (nxt[1].isdigit() or nxt[1] == ".")):
            out.append(f"{tok}={nxt}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


def _one_line_warning(message, category, filename, lineno, line=None):
    return f"warning: {' '.join(str(message).split())}\n"


def main(argv=None):
    import warnings
    warnings.formatwarning = _one_line_warning       # one clean line on stderr, no source
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _delegated_parser(argv[0]) if argv and argv[0] in DELEGATED else build_parser()
    args = parser.parse_args(_join_negative_values(argv))
    try:
        if _signal.getsignal(_signal.SIGINT) is _starting_interrupted:
            _signal.signal(_signal.SIGINT, _signal.default_int_handler)
        if _signal.getsignal(_signal.SIGTERM) is _starting_interrupted:
            _signal.signal(_signal.SIGTERM, _signal.SIG_DFL)
        code = args.func(args)
        sys.stdout.flush()           # a closed pipe shows here, not at the interpreter's exit
        return code
    except BrokenPipeError:          # output piped into e.g. head, which has exited: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + _signal.SIGPIPE  # what a Unix tool killed by SIGPIPE reports
    except DetuneSimError as exc:     # its own class, its own exit status (errors.py)
        print(f"detune-sim {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except np.linalg.LinAlgError as exc:   # a ValueError in numpy, but no bad input: numerics
        print(f"detune-sim {args.command}: error: linear algebra failed: {exc}", file=sys.stderr)
        return EXIT_COMPUTATION
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        print(f"detune-sim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:
        from .run import RunInterrupted
        if isinstance(exc, RunInterrupted):
            print(f"detune-sim {args.command}: {exc}", file=sys.stderr)
            return 128 + (exc.signum or 2)
        if isinstance(exc, OSError):      # reading or writing failed: an I/O fault
            print(f"detune-sim {args.command}: error: {exc}", file=sys.stderr)
            return EXIT_IO
        raise
    except KeyboardInterrupt as exc:    # errors.Interrupted says what is kept, and its signal
        print(f"detune-sim {args.command}: {exc or 'interrupted'}", file=sys.stderr)
        return getattr(exc, "exit_status", 130)


if __name__ == "__main__":
    sys.exit(main())
