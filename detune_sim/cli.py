"""Command line: ``detune-sim <command>``.  Bad input exits with status 2 and a one-line message."""
import signal as _signal
import sys as _sys

from .interrupts import RUN_STARTING, after_imports as _after_imports


def _starting_interrupted(signum, frame):        # a signal while the imports below load
    _sys.stderr.write("detune-sim: interrupted while starting (nothing done)\n")
    raise SystemExit(128 + signum)


_STARTING = _after_imports(_starting_interrupted)
_INTERRUPT = _after_imports(_signal.default_int_handler)   # the command's, once it has started
for _sig in (_signal.SIGINT, _signal.SIGTERM):
    if _signal.getsignal(_sig) in (_signal.SIG_DFL, _signal.default_int_handler):
        _signal.signal(_sig, _STARTING)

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
    p.add_argument("--x0", type=float, default=DEFAULT_X0,
                   help="elastic axis (pitch) and moment centre, chords from the LE")
    p.add_argument("--k", type=float, default=1.0, help="reduced frequency omega c / U (full chord)")
    p.add_argument("--motion", choices=conventions.MOTIONS[::-1], default=conventions.PITCH,
                   help="pitch about x0 (coefficients per rad) or plunge normal to the chord, "
                        "positive +y towards blade n+1 (per unit h/c)")
    p.add_argument("--ibpa", default="-180:180:30", help="interblade phase angles, deg")
    p.add_argument("--spacing-detuning", type=float, default=0.0,
                   help="alternate spacing level d; gaps s(1-d) above even blades, s(1+d) above odd")
    p.add_argument("--narrow", choices=("above-even", "above-odd"), default="above-even",
                   help="which passage is the narrow one (with --spacing-detuning)")
    p.add_argument("--pair-phase", default=None,
                   help="pair phase angles beta, deg: the 2x2 pair matrices (alternate spacing; "
                        "at d = 0 by the two-blade formulation); default 0:300:60 with "
                        "--spacing-detuning")
    p.add_argument("--isolated", action="store_true",
                   help="single flat plate, analytic (independent of the interblade phase)")
    p.add_argument("--accuracy", choices=("fast", "default", "fine"), default="default",
                   help="discretisation preset (max |C_M| error at k = 0.1-2: fast <= 1e-2, "
                        "default <= 3e-4, fine <= 6e-5; docs/verification.md)")
    p.add_argument("--cells", type=int, default=None,
                   help="cells on the chord (overrides the preset; default preset: 100, and "
                        "120 k above k = 1)")
    p.add_argument("--periods", type=int, default=None,
                   help="periods summed before the far-field tail (overrides the preset; 80, "
                        "and 24 / k below k = 0.3)")
    p.add_argument("--influence", type=int, metavar="N",
                   help="also give the influence coefficients of an N-blade rotor (eq. 4)")
    p.add_argument("--pressure", action="store_true",
                   help="also give the chordwise Cp on both surfaces of each reference blade")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_aero)


def cmd_aero(args):
    """Coefficients per phase on stdout (table or JSON); warnings on stderr (and in the JSON)."""
    from .aero.cascade import CascadeSolver
    from .aero.resonance import resonance_phases, resonance_warnings

    d = abs(args.spacing_detuning) * (1 if args.narrow == "above-even" else -1)
    k = validate_k(args.k)
    motion = args.motion
    if args.isolated:            # a single plate: no gap, stagger or axial Mach number limit
        return _aero_isolated(args, k, motion)
    cascade = Cascade(args.mach, args.stagger, args.gap, args.x0, d)
    base = {"mach": cascade.mach, "stagger_deg": cascade.stagger_deg, "gap": cascade.gap,
            "x0": cascade.x0, "k": k}
    pair = cascade.period == 2 or args.pair_phase is not None
    if args.influence is not None:
        _check_influence(args.influence, 2 if pair else 1)
    phases = parse_values(args.pair_phase or "0:300:60", "--pair-phase") if pair else \
        parse_values(args.ibpa, "--ibpa")
    disc = _aero_disc(args, k)
    warnings = disc.resolution(cascade.mach, k).warnings()
    _print_warnings(warnings)               # before the solve, which can be long at high k
    if not pair:
        solver = CascadeSolver(cascade, k, disc)
        r = solver.tuned(np.radians(phases), motion=motion)
        results = [dict(base, ibpa_deg=float(a), cm=_pair(m), cl=_pair(l),
                        wave=conventions.wave_direction(np.radians(a)))
                   for a, m, l in zip(phases, r.cm, r.cl)]
    else:
        solver = CascadeSolver(cascade, k, disc, period=2)
        r = solver.pair(np.radians(phases), motion=motion)
        base["spacing_detuning"] = cascade.spacing_detuning
        results = [dict(base, pair_phase_deg=float(b),
                        cm_matrix=[[_pair(x) for x in row] for row in m],
                        cl_matrix=[[_pair(x) for x in row] for row in l])
                   for b, m, l in zip(phases, r.cm_matrix, r.cl_matrix)]
    resonance = resonance_warnings(cascade, k, np.radians(phases))
    warnings += resonance
    res_deg = np.degrees(resonance_phases(cascade, k).as_array()).tolist()
    extra = {}
    if args.influence is not None:
        extra["influence"] = _influence(solver, args.influence, motion)
    if args.pressure:
        extra["pressure"] = [_pressure_json(solver, float(a), motion) for a in phases]
    if args.json:
        print(json.dumps({"conventions": conventions.SUMMARY, "motion": motion,
                          "resonance_deg": res_deg, "warnings": warnings, "results": results,
                          **extra}, indent=1))
    else:
        _print_aero_table(cascade, k, results, res_deg, motion)
        if "influence" in extra:
            _print_influence(extra["influence"], motion)
        if "pressure" in extra:
            _print_pressure(extra["pressure"], motion)
    _print_warnings(resonance, after_output=True)
    return 0


def _print_warnings(warnings, after_output=False):
    """Warnings on stderr; after the output, once stdout is flushed (into a closed pipe the
    command stops there, quietly, main())."""
    if warnings and after_output:
        sys.stdout.flush()
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)


def _units_line(motion):
    """The table's conventions line for one motion (conventions.py)."""
    unit = conventions.UNIT[motion]
    what = ("pitch alpha LE up about x0" if motion == conventions.PITCH
            else "plunge h normal to the chord, +y")
    sign = ("Im C_M > 0 destabilising" if motion == conventions.PITCH
            else "Im C_L > 0 destabilising")
    return (f"# {what}; C_M on 1/2 rho U^2 c^2 about x0, LE up; C_L on 1/2 rho U^2 c, +y; "
            f"{unit}; time factor exp(+i omega t); {sign}")


def _aero_isolated(args, k, motion):
    """The analytic plate: one row (it does not depend on the interblade phase)."""
    from .aero.isolated import isolated_coefficients
    from .checks import finite
    mach, x0 = finite("mach", args.mach), finite("x0", args.x0)
    cl, cm = isolated_coefficients(mach, k, x0, motion)
    result = {"mach": mach, "x0": x0, "k": k, "cm": _pair(cm), "cl": _pair(cl)}
    if args.json:
        print(json.dumps({"conventions": conventions.SUMMARY, "motion": motion,
                          "resonance_deg": [], "warnings": [], "results": [result]}, indent=1))
        return 0
    print(f"# isolated flat plate (analytic, independent of the interblade phase): M = {mach}, "
          f"x0 = {x0}, k = {k}")
    print(_units_line(motion))
    print(f"{'Re C_M':>10} {'Im C_M':>10} {'Re C_L':>10} {'Im C_L':>10}")
    print(f"{cm.real:10.5f} {cm.imag:10.5f} {cl.real:10.5f} {cl.imag:10.5f}")
    return 0


def _check_influence(n_blades, period):
    if n_blades < 2 or n_blades % period:
        raise ValueError(f"--influence: N must be >= 2 (even for alternate spacing), got {n_blades}")


def _influence(solver, n_blades, motion=conventions.PITCH):
    from .aero.influence import influence_coefficients
    _check_influence(n_blades, solver.types)
    ic = influence_coefficients(solver, n_blades // solver.types, motion)
    to_pairs = lambda v: _pair(v) if np.isscalar(v) or isinstance(v, complex) else [to_pairs(x) for x in v]
    return {"n_blades": n_blades, "offsets": ic.offsets.tolist(),
            "cm": [to_pairs(c) for c in ic.cm.tolist()],
            "note": "offset m: blade m (uniform) or pair m (alternate, 2x2 rows odd/even blade, "
                    "columns odd/even set); C_M(phase) = sum_m cm[m] exp(i m phase) at the rotor's phases"}


def _print_influence(inf, motion):
    uniform = np.ndim(inf["cm"][0]) == 1                        # one value per offset m
    print()
    print(f"# influence coefficients of the {inf['n_blades']}-blade rotor (eq. 4): C_M on the "
          f"reference blade due to unit {motion} of {'blade' if uniform else 'pair'} m alone, "
          f"{conventions.UNIT[motion]}")
    if uniform:
        print(f"{'m':>4} {'Re C_M':>12} {'Im C_M':>12}")
        for m, (re, im) in zip(inf["offsets"], inf["cm"]):
            print(f"{m:+4d} {re:12.4e} {im:12.4e}")
        return
    print("# rows: odd, even reference blade; columns: odd, even moving set")
    print(f"{'m':>4} {'blade':>5} {'Re C_M odd':>12} {'Im C_M odd':>12} {'Re C_M even':>12} "
          f"{'Im C_M even':>12}")
    for m, mat in zip(inf["offsets"], inf["cm"]):
        for name, row in zip(("odd", "even"), mat):
            print(f"{m:+4d} {name:>5} {row[0][0]:12.4e} {row[0][1]:12.4e} {row[1][0]:12.4e} "
                  f"{row[1][1]:12.4e}")


def _pressure_json(solver, phase_deg, motion=conventions.PITCH):
    names = ["reference"] if solver.types == 1 else ["odd", "even"]
    out = {"phase_deg": phase_deg, "blades": []}
    # with the incident pressure's far-field tail: without it each surface's Cp is a sum over
    # the periods only, off by 3e-2 of max |Cp| at 80 periods (CascadeSolver.surface_pressure)
    cp = solver.surface_pressure(np.radians(phase_deg), motion=motion, incident_tail=True)
    for name, sp in zip(names, cp):
        out["blades"].append({"blade": name, "x_edges": sp.x.round(6).tolist(),
                              "cp_upper": [_pair(v) for v in sp.cp_upper],
                              "cp_lower": [_pair(v) for v in sp.cp_lower]})
    return out


def _print_pressure(pressure, motion):
    """Cp per cell (cell averages, x at the cell centre) for each phase and reference blade."""
    print()
    print(f"# surface pressures Cp = p / (1/2 rho U^2), {conventions.UNIT[motion]}: cell averages "
          f"over the solver's cells, x at the cell centre (chords from the LE); upper = +y side")
    if len(pressure[0]["blades"]) == 2:
        print("# alternate spacing: both sets move with unit amplitude, pair m as exp(i m beta)")
    for block in pressure:
        for blade in block["blades"]:
            x = np.array(blade["x_edges"])
            print(f"# phase {block['phase_deg']:.2f} deg, {blade['blade']} blade")
            print(f"{'x':>8} {'Re Cp_up':>10} {'Im Cp_up':>10} {'Re Cp_lo':>10} {'Im Cp_lo':>10}")
            for xc, up, lo in zip(0.5 * (x[1:] + x[:-1]), blade["cp_upper"], blade["cp_lower"]):
                print(f"{xc:8.5f} {up[0]:10.5f} {up[1]:10.5f} {lo[0]:10.5f} {lo[1]:10.5f}")


def _print_aero_table(cascade, k, results, res_deg, motion=conventions.PITCH):
    kind = (f"alternate spacing d = {cascade.spacing_detuning:+.3f}" if cascade.period == 2 else
            "uniform cascade" if "cm" in results[0] else
            "uniform cascade as pairs (two-blade formulation, d = 0)")
    print(f"# {kind}: M = {cascade.mach}, stagger = {cascade.stagger_deg} deg, gap = {cascade.gap}, "
          f"x0 = {cascade.x0}, k = {k}")
    if motion == conventions.PITCH:     # the pitch table as it always was
        print("# C_M on 1/2 rho U^2 c^2 about x0, LE up, per rad; time factor exp(+i omega t); "
              "Im C_M > 0 destabilising")
    else:
        print(_units_line(motion))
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


def _rotor_options(p, required=True):
    """ROTOR.toml (positional) or --case N, and --defaults for a paper case."""
    p.add_argument("rotor", nargs="?", metavar="ROTOR.toml",
                   help="rotor file (`detune-sim rotor new FILE` writes a commented one)")
    p.add_argument("--case", type=int, default=None,
                   help="the paper's case 1-5 instead of a rotor file (detune_sim/rotors/"
                        "caseN.toml)" + ("" if required else "; default 5"))
    p.add_argument("--defaults", action="store_true",
                   help="with --case: the documented defaults (elastic axis 0.5) instead of "
                        "the parameters calibrated on case 1")


def load_rotor(args, default_case=None):
    """The rotor of ROTOR.toml or --case N (BadInput naming the option if neither / both)."""
    from .errors import BadInput
    from .rotor import Rotor
    if args.rotor is not None and args.case is not None:
        raise BadInput("give a rotor file or --case N, not both")
    if args.rotor is not None:
        if args.defaults:
            raise BadInput("--defaults applies to --case N only (a rotor file states its "
                           "parameters)")
        return Rotor.from_toml(args.rotor)
    case = default_case if args.case is None else args.case
    if case is None:
        raise BadInput("give a rotor file (ROTOR.toml) or --case N (1-5)")
    try:
        if args.defaults:
            from . import cases
            cases.get_case(case)
            return cases.paper_rotor(case, cases.DEFAULTS)
        return Rotor.paper(case)
    except ValueError as exc:
        raise BadInput(f"--case: {exc}") from None


def _run_parser(sub):
    from .timedomain.excitation import EXCITATIONS
    p = sub.add_parser("run", help="time-domain simulation of a rotor, with telemetry",
                       description="Simulate a rotor (ROTOR.toml or --case N) in blocks and "
                       "write each block as it is produced: PREFIX.parts/ (numpy .npz parts "
                       "and meta.json; detune_sim.run.load_parts reads them), PREFIX.mcap "
                       "(ROS 2), PREFIX.rrd (Rerun).",
                       epilog="exit status: 0 done; 2 bad input (nothing written); 3 the "
                       "simulation and files are complete but an analysis step failed "
                       "(warnings[]); 4 a computation failed; 5 an I/O fault; 130 / 143 "
                       "stopped by SIGINT / SIGTERM (the files hold everything simulated so "
                       "far, metadata interrupted: true)")
    _rotor_options(p, required=False)
    p.add_argument("--k", type=float, default=None,
                   help="reference reduced frequency omega_0 c/U (default: the rotor's "
                        "[operating] k, else 1)")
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
    p.add_argument("--chord", type=float, help="chord, m (for seconds; overrides the rotor's "
                   "[scales])")
    p.add_argument("--speed", type=float, help="relative speed, m/s (for seconds; overrides the "
                   "rotor's [scales])")
    p.add_argument("--density", type=float, help="air density, kg/m^3 (moments in N m/m; "
                   "overrides the rotor's [scales])")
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
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--foxglove", metavar="[HOST:]PORT",
                   help="serve the run live to Foxglove (ws://HOST:PORT; HOST 127.0.0.1 unless "
                        "given, PORT 0: any free one): the MCAP's topics and bytes, every message")
    p.add_argument("--foxglove-rate", type=float, default=FOXGLOVE_RATE_HZ, metavar="HZ",
                   help="live messages per second at most (the run waits for the view)")
    p.add_argument("--foxglove-wait", type=float, default=FOXGLOVE_WAIT_S, metavar="S",
                   help="seconds to wait for a Foxglove client before simulating, and for it to "
                        "disconnect after the run ('inf': no limit, 0: none)")
    p.add_argument("--tip-timing", nargs="?", const="", metavar="DEG,DEG,...",
                   help="virtual blade tip timing: probes at these casing angles (deg, e.g. "
                        "0,37,95,162; the rest from the rotor file's [tip_timing] or the "
                        "defaults); alone: the rotor file's [tip_timing] (a rotor file with "
                        "[tip_timing] has it without the option). Writes /tip_timing/* to the "
                        "MCAP and the live view and identifies flutter from them alone. The "
                        "rotor speed is [tip_timing] per_rev (omega_0 cycles per revolution, "
                        "default 7.3: a revolution is 2 pi per_rev / k tau) or rev_per_s (in "
                        "the run's seconds, t = tau c / U: [scales] or --chord / --speed); a "
                        "rotor without [scales] runs at a 5 cm chord and 400 m/s (omega_0 = "
                        "8000 k rad/s: 174 rev/s, a revolution 5.7 ms at k = 1). Needs >= 8 "
                        "revolutions (d within 10 %% from ~120: --duration 5500 at k = 1)")
    _cache_option(p)
    p.set_defaults(func=cmd_run)


FOXGLOVE_RATE_HZ = 2000.0
FOXGLOVE_WAIT_S = 60.0


def _foxglove_view(args):
    """The live Foxglove view asked for (checked before any work), or None."""
    if args.foxglove is None:
        return None
    import importlib.util

    from .telemetry.foxglove_live import (INSTALL_HINT, LiveView, check_address,
                                          exposure_line, parse_address)
    from .telemetry.mcap_writer import TOPIC_CONFIG, TOPIC_DAMPING_EIG
    if not (np.isfinite(args.foxglove_rate) and args.foxglove_rate > 0):
        raise ValueError(f"--foxglove-rate must be > 0, got {args.foxglove_rate}")
    if not args.foxglove_wait >= 0:
        raise ValueError(f"--foxglove-wait must be >= 0 (inf: no limit), got {args.foxglove_wait}")
    host, port = parse_address(args.foxglove)
    if importlib.util.find_spec("foxglove") is None:
        raise ValueError(f"--foxglove {INSTALL_HINT}")
    check_address(host, port)
    line = exposure_line(host, port)
    if line:
        print(line, file=sys.stderr)

    def say(text):
        print(text, file=sys.stderr, flush=True)
    return LiveView(host, port, rate_hz=args.foxglove_rate, say=say,
                    latched=(TOPIC_CONFIG, TOPIC_DAMPING_EIG))


def _foxglove_done(live, args, guard, linger=True):
    """After the summary: say what was sent, serve until the client leaves, stop."""
    try:
        if live.server is None:
            return
        r = live.report()
        topics = ", ".join(f"{t} {n}" for t, n in r["messages"].items())
        lost = (f"; a client fell behind and lost messages ({r['lost_warnings']} warning(s) "
                "of the server, the MCAP has them all)" if r["lost_warnings"] else "")
        print(f"foxglove: {r['total']} messages sent live ({topics}){lost}", file=sys.stderr)
        if linger and live.subscribers() and args.foxglove_wait > 0:
            print(f"foxglove: run finished; serving {live.url} until the client disconnects "
                  f"(at most {args.foxglove_wait:g} s; Ctrl-C ends it)", file=sys.stderr,
                  flush=True)
            live.wait_until_alone(args.foxglove_wait, lambda: guard.stopped)
    finally:
        live.stop()


def _cache_option(p):
    p.add_argument("--cache", default="default", metavar="DIR",
                   help="directory of the on-disk aerodynamic tables (default: $DETUNE_SIM_CACHE "
                        "or ~/.cache/detune_sim); 'none' keeps them in memory only")


def _cache_dir(value):
    """--cache: 'default', 'none' (memory only) or a directory that is, or can be made,
    writable; BadInput naming --cache otherwise (a file, /proc/...: it ran without a cache)."""
    from .errors import BadInput
    from .run import writable_location
    if value in ("default", "none"):
        return None if value == "none" else value
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise BadInput(f"--cache: {path} is not a directory (a cache directory, 'default' or "
                       "'none')")
    try:
        writable_location(path / "aero.npz", "--cache")
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    return value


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
    # Rerun's file sink reports a full disk itself, in a log line of its own at the end; the
    # run says it once, with what the files hold (set before rerun is imported)
    os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")
    try:
        from .run import SignalGuard
    except KeyboardInterrupt:             # delivered when the run's modules have loaded
        raise KeyboardInterrupt(RUN_STARTING) from None
    with SignalGuard() as guard:          # first: a signal at any later moment is handled
        return _run(args, guard)


def _scales(rotor, args):
    """The rotor's scales with --chord / --speed / --density applied."""
    from dataclasses import replace

    from .conventions import Scales
    over = {k: v for k, v in (("chord_m", args.chord), ("speed_m_s", args.speed),
                              ("density_kg_m3", args.density)) if v is not None}
    return Scales(**{**vars(rotor.scales), **over}) if over else rotor.scales


def _tip_timing(rotor, args):
    """The rotor's tip-timing rig with --tip-timing applied (None: no tip timing)."""
    from .errors import BadInput
    from .tiptiming.config import with_probes
    text, own = args.tip_timing, rotor.tip_timing
    if text is None:
        return own
    if not text.strip():
        if own is None:
            where = args.rotor or f"--case {args.case or 5}"
            raise BadInput(f"--tip-timing: {where} has no [tip_timing] probes_deg; give the "
                           "probe angles (--tip-timing 0,37,95,162) or add [tip_timing] "
                           "probes_deg = [...] to a rotor file")
        return own
    return with_probes(own, text)


def _out_prefix(text):
    """--out: a file prefix (PREFIX.parts/, PREFIX.mcap, PREFIX.rrd are written beside it)."""
    from .errors import BadInput
    if not str(text).strip():
        raise BadInput("--out: expected a file prefix such as logs/run, got ''")
    path = Path(text)
    try:
        path.exists()
    except OSError as e:                       # e.g. a parent this user may not enter
        raise BadInput(f"--out: cannot reach {text} ({e.strerror}); choose a prefix in a "
                       "folder this user can write") from None
    if path.exists() and not (path.is_file() or path.is_dir()) or \
            Path(os.path.realpath(path.parent)) == Path("/dev"):
        raise BadInput(f"--out: {text} is a device, not a file prefix (the run writes "
                       f"{path.name}.parts/, .mcap and .rrd beside it)")


def _run(args, guard):
    try:
        from .errors import EXIT_ANALYSIS
        from .run import stream
        cfg, max_size = _run_config(args)
    except KeyboardInterrupt:             # checks and the rotor: nothing started or written yet
        raise KeyboardInterrupt(RUN_STARTING) from None
    live = None
    try:
        live = _foxglove_view(args)
        progress = _RunProgress(not args.quiet and sys.stderr.isatty(), cfg.rotor.n_blades,
                                args.dt)
        result = stream(cfg, args.out, overwrite=args.overwrite, guard=guard, progress=progress,
                        setup_progress=progress.setup, max_size=max_size, foxglove=live,
                        foxglove_wait=args.foxglove_wait)
    except BaseException:
        if live is not None:
            live.stop()
        raise
    out = result.as_json()
    if live is not None:
        out["foxglove"] = live.report()
    span = out["span_tau"]
    for w in out["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if out["interrupted"] and not out["io_fault"]:
        print(f"detune-sim run: interrupted ({out['signal'] or 'signal'}) at tau = {span[1]:.6g} "
              f"of {out['duration_tau_requested']:.6g}; files left, valid, tau {span[0]:g} to "
              f"{span[1]:.6g}: {', '.join(out['files'])}", file=sys.stderr)
    if out["io_fault"]:
        print(f"detune-sim run: error: {out['io_fault']}; the files hold what reached the "
              f"disk (`detune-sim repair {args.out}` indexes them): {', '.join(out['files'])}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(out, default=float))
    elif not out["io_fault"]:
        _print_run(cfg, result)
    if live is not None:
        _foxglove_done(live, args, guard, linger=not out["interrupted"])
    if out["io_fault"]:
        from .errors import EXIT_IO
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(EXIT_IO)
    if out["interrupted"]:
        # everything is closed and flushed: skip the interpreter's slow teardown (worker and
        # Rerun threads), so that the process ends well within a second of the signal
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(128 + (guard.signum or 2))
    return EXIT_ANALYSIS if out["analysis_failed"] else 0


def _run_config(args):
    """The run's checks and configuration (before anything is started or written):
    (RunConfig, --max-size in bytes or None)."""
    from .aero.cascade import Discretisation
    from .errors import BadInput
    from .run import RunConfig

    for name in ("cells", "periods"):
        if getattr(args, name) < 4:
            raise ValueError(f"--{name} must be an integer >= 4, got {getattr(args, name)}")
    max_size = None if args.max_size is None else _size(args.max_size)
    _out_prefix(args.out)
    if args.seed < 0:
        raise BadInput(f"--seed must be an integer >= 0, got {args.seed}")
    cache = _cache_dir(args.cache)
    rotor = load_rotor(args, default_case=5)
    rotor = rotor.replace(scales=_scales(rotor, args), tip_timing=_tip_timing(rotor, args))
    cfg = RunConfig(rotor, args.k, args.duration, args.dt, args.excitation, args.blade,
                    args.amplitude, args.ibpa, args.noise, args.engine_order, args.seed,
                    disc=Discretisation(cells=args.cells, periods=args.periods), cache=cache)
    return cfg, max_size




def _print_run(cfg, result):
    out = result.as_json()
    fit = out["fit"]
    span = out["span_tau"]
    print(f"{cfg.rotor.name}, k = {cfg.k_ref:g}, {cfg.excitation}: {out['samples']} samples "
          f"(tau {span[0]:g}..{span[1]:.6g}); aerodynamic fit on k = {fit['band'][0]:.3f}.."
          f"{fit['band'][1]:.3f}, {fit['n_states']} states, max in-band error "
          f"{fit['max_error']:.1e} of max |C_M|")
    w = max([14] + [len(m["label"]) for m in out["modes"]])   # bending: '(torsion 94 %)'
    print(f"{'mode':{w}} {'d (model)':>11} {'d (exact)':>11} {'d (p-k)':>11} {'d (k-meth.)':>11} "
          f"{'d (ident.)':>11} {'nu (model)':>10}")
    fmt = lambda v: f"{v:+11.3e}" if v is not None else f"{'-':>11}"

    def exact(m):                       # "?": the continued root did not converge
        v = m.get("damping_exact")
        if v is None or m.get("exact_converged") is not False:
            return fmt(v)
        return f"{v:+10.3e}?"

    for m in out["modes"]:
        print(f"{m['label']:{w}} {fmt(m['damping_eig'])} {exact(m)} "
              f"{fmt(m.get('damping_pk'))} {fmt(m.get('damping_k_method'))} "
              f"{fmt(m['damping_identified'])} {m['frequency_eig']:10.5f}")
    loose = [m for m in out["modes"] if m.get("damping_exact") is not None
             and m.get("exact_converged") is False]
    if loose:
        print("? exact root not converged (estimate " + ", ".join(
            f"{m['label']} {m.get('exact_estimate', float('nan')):.1e}" for m in loose) + ")")
    for p in out["files"]:
        print(f"written: {p}")
    if out.get("tip_timing"):
        print(_tip_timing_line(out["tip_timing"]))
    print(result.verdict_line())


def _tip_timing_line(tt: dict) -> str:
    """The run's tip-timing identification in one line (btt analyse gives the whole)."""
    rig = tt["rig"]
    head = (f"tip timing: {len(rig['probes_deg'])} probes, {tt['revolutions_written']} "
            f"revolutions of {rig['revolution_s'] * 1e3:.4g} ms")
    if "error" in tt:
        return f"{head}: no identification ({tt['error']})"
    least = tt["verdict"]["least_stable"]
    state = {True: "STABLE", False: "UNSTABLE", None: "UNDETERMINED"}[tt["verdict"]["stable"]]
    if least is None:
        return f"{head}: {state} ({tt['verdict']['reason']})"
    model = tt.get("model_mode")
    mode = "" if model is None else f" = model {model['label']} (d {model['damping_eig']:+.3e})"
    if model is not None and model.get("tip_bending_share", 0.0) > 0.5:
        mode += f", its tip deflection {100 * model['tip_bending_share']:.0f} % bending"
    return (f"{head}: {state}: least stable ibpa {least['ibpa_deg']:+.4g} deg at "
            f"{least['frequency']:.5g} omega_0, d = {least['damping']:+.3e} +- "
            f"{least['damping_std']:.1e}{mode}")


# ---------------------------------------------------------------- rotor files and stability

def _rotor_parser(sub):
    p = sub.add_parser("rotor", help="rotor files: a commented template, or check one",
                       description="A rotor file (TOML) describes one rotor: blades, flow, "
                       "cascade geometry, per-blade structure (README 'Your rotor').")
    rsub = p.add_subparsers(dest="action", required=True, parser_class=_Parser)
    new = rsub.add_parser("new", help="write a commented rotor file")
    new.add_argument("file", help="the rotor file to write")
    new.add_argument("--case", type=int, help="the paper's case 1-5 instead of the template")
    new.add_argument("--overwrite", action="store_true", help="replace an existing file")
    new.set_defaults(func=cmd_rotor_new)
    check = rsub.add_parser("check", help="validate a rotor file and describe the rotor")
    check.add_argument("file", help="the rotor file")
    check.add_argument("--json", action="store_true", help="the description as JSON")
    check.set_defaults(func=cmd_rotor_check)


def cmd_rotor_new(args):
    from .errors import BadInput
    from .rotor import ROTORS_DIR, paper_case_file
    from .run import writable_location
    out = Path(args.file)
    if args.case is not None:
        try:
            source = paper_case_file(args.case)
        except ValueError as exc:
            raise BadInput(f"--case: {exc}") from None
    else:
        source = ROTORS_DIR / "template.toml"
    writable_location(out, "FILE")
    if out.exists() and not args.overwrite:
        raise FileExistsError(f"FILE: {out} exists; pass --overwrite to replace it")
    out.write_text(source.read_text())
    print(f"written: {out} ({'paper case ' + str(args.case) if args.case else 'template'}); "
          f"edit it, then: detune-sim rotor check {out}")
    return 0


def cmd_rotor_check(args):
    from .rotor import Rotor
    from .rotorfile import describe
    rotor = Rotor.from_toml(args.file)
    info = describe(rotor)
    if args.json:
        print(json.dumps(info, default=float))
    else:
        print(info["text"])
    return 0


def _stability_parser(sub):
    p = sub.add_parser("stability", help="the stability of a rotor: k-method, p-k and the "
                       "exact continued root; flutter intervals over a k range",
                       description="Every mode at k by the k-method (paper eq. 8), p-k and the "
                       "exact root of the continued aerodynamics; over a k range, the "
                       "least-stable d of the three methods, the flutter intervals and figures.",
                       epilog="exit status: 0 done (STABLE or UNSTABLE is in the output); 2 bad "
                       "input; 4 a computation failed; 5 an I/O fault; 130 / 143 interrupted")
    _rotor_options(p)
    p.add_argument("--k", default=None,
                   help="k_ref = omega_0 c / U: one value, or a range start:stop:step (default: "
                        "the rotor's [operating] k)")
    p.add_argument("--dk-roots", type=float, default=0.05,
                   help="over a range: the step of the p-k and exact roots (the k-method uses "
                        "the range's own step plus every resonance crossing)")
    p.add_argument("--out", default=None, help="folder for stability.json and the figures "
                   "(default: none written)")
    p.add_argument("--no-plots", action="store_true", help="with --out: JSON only")
    p.add_argument("--cells", type=int, default=50, help="aerodynamic tables: cells on the chord")
    p.add_argument("--periods", type=int, default=40, help="aerodynamic tables: periods summed")
    p.add_argument("--json", action="store_true", help="the report as one JSON object")
    _cache_option(p)
    p.set_defaults(func=cmd_stability)


def _k_option(text):
    """--k: one positive number, or start:stop:step."""
    from .errors import BadInput
    if text is None:
        return None
    parts = str(text).split(":")
    try:
        values = [float(x) for x in parts]
    except ValueError:
        raise BadInput(f"--k: expected a number or start:stop:step, got '{text}'") from None
    if len(values) == 1:
        if not (np.isfinite(values[0]) and 0 < values[0] <= 10):
            raise BadInput(f"--k must be in (0, 10], got {text}")
        return values[0]
    if len(values) != 3:
        raise BadInput(f"--k: a range is start:stop:step, got '{text}'")
    lo, hi, step = values
    if not (np.all(np.isfinite(values)) and 0 < lo < hi <= 10 and 0 < step <= hi - lo):
        raise BadInput(f"--k: need 0 < start < stop <= 10 and 0 < step <= stop - start, got "
                       f"'{text}'")
    if (hi - lo) / step > 2000:
        raise BadInput(f"--k: at most 2000 steps, got {(hi - lo) / step:.0f}")
    return (lo, hi, step)


def cmd_stability(args):
    from .aero.cascade import Discretisation
    from .analyses import stability
    from .errors import BadInput
    k = _k_option(args.k)
    for name in ("cells", "periods"):
        if getattr(args, name) < 4:
            raise BadInput(f"--{name} must be an integer >= 4, got {getattr(args, name)}")
    if not (np.isfinite(args.dk_roots) and 0 < args.dk_roots <= 0.5):
        raise BadInput(f"--dk-roots must be in (0, 0.5], got {args.dk_roots}")
    rotor = load_rotor(args)
    out = _check_folder(args.out, "--out") if args.out else None
    report = stability(rotor, k, dk_roots=args.dk_roots, cache=_cache_dir(args.cache),
                       disc=Discretisation(cells=args.cells, periods=args.periods),
                       progress=_progress("stability: roots"))
    written = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / "stability.json"
        path.write_text(json.dumps(report.as_json(), indent=1, default=float))
        written.append(path)
        if not args.no_plots:
            from . import plots
            written += plots.stability_figures(report, out)
    if args.json:
        print(json.dumps(report.as_json(), default=float))
        return 0
    _print_stability(report)
    for path in written:
        print(f"written: {path}")
    print(report.verdict_line())
    return 0


def _print_stability(report):
    r = report.rotor
    print(f"# {r.name}: {r.n_blades} blades, M = {r.cascade.mach:g}, stagger "
          f"{r.cascade.stagger_deg:g} deg, gap {r.cascade.gap:g}, elastic axis {r.cascade.x0:g}")
    print("# d > 0 unstable (i omega / omega_0 = d + i nu); exact: the continued root the "
          "time-domain model converges to ('?': not converged)")
    for p in (report.points if report.sweep is None else ()):
        print(f"k = {p.k_ref:g}")
        width = max([14] + [len(m.label) for m in p.modes])    # bending-torsion labels are longer
        print(f"{'mode':{width}} {'d (exact)':>11} {'d (p-k)':>11} {'d (k-meth.)':>11} "
              f"{'nu (exact)':>10}")
        for m in p.modes:
            flag = " " if m.exact_converged else "?"
            print(f"{m.label:{width}} {m.damping_exact:+11.3e}{flag}{m.damping_pk:+11.3e} "
                  f"{m.damping_k_method:+11.3e} {m.frequency_exact:10.5f}")
    s = report.sweep
    if s is not None:
        print(f"{'k_ref':>7} {'d (exact)':>11} {'d (p-k)':>11}   least stable")
        for p, de, dp in zip(s.points, s.damping_exact, s.damping_pk):
            print(f"{p.k_ref:7.3f} {de:+11.3e} {dp:+11.3e}   {p.least_stable.label}")
        fmt = lambda ivs: ", ".join(f"{a:.4g}..{b:.4g}" for a, b in ivs) or "none"  # noqa: E731
        print(f"unstable k_ref (p-k): {fmt(s.intervals_pk)}; (exact): {fmt(s.intervals_exact)}")
        print(f"unstable k (k-method, the motion's k): {fmt(s.intervals_k_method)}; as k_ref: "
              f"{fmt(s.intervals_k_method_k_ref)}")


def _replay_parser(sub):
    p = sub.add_parser("replay", help="summarise an MCAP log and turn it into a Rerun recording")
    p.add_argument("log", help="a detune_sim .mcap file")
    p.add_argument("--rrd", help="write the log as this Rerun recording (.rrd); without --rrd, "
                   "--spawn or --connect only the summary is printed")
    p.add_argument("--spawn", action="store_true", help="stream to a newly spawned Rerun viewer")
    p.add_argument("--connect", help="stream to a running viewer at this address")
    p.add_argument("--ros", action="store_true", help="republish on ROS 2 topics with the original timing")
    p.add_argument("--rate", type=float, default=1.0, help="replay rate factor (with --ros)")
    p.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="with --ros: wait (up to 10 s) until /blade_states or /tip_timing/toa "
                        "has N subscribers (a monitor started first sees the whole log)")
    p.add_argument("--summary-only", action="store_true",
                   help="print the summary only (the default without --rrd/--spawn/--connect)")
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
    # a recording only when asked: by default the summary (a long log's .rrd is hundreds of MB)
    convert = not (args.ros or args.summary_only) and bool(rrd or args.spawn or args.connect)
    if convert:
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
            stats = republish(args.log, rate=args.rate,
                              wait_for_subscribers=args.wait_for_subscribers)
            if stats.signal:                # stopped by SIGINT / SIGTERM: 130 / 143
                print(f"detune-sim replay: stopped by {_signal.Signals(stats.signal).name} "
                      f"after {sum(stats.published.values())} messages", file=sys.stderr)
                return 128 + stats.signal
            return 0
        if not convert:
            return 0
        mcap_to_rerun(args.log, rrd, spawn=args.spawn, connect=args.connect, overwrite=args.overwrite)
        if rrd:
            print(f"written: {rrd}  (open with: rerun {rrd})")
    except TelemetryFileError as exc:
        raise ValueError(str(exc)) from None
    return 0


def _repair_parser(sub):
    p = sub.add_parser("repair", help="make an unfinished run's files whole (kill -9, power loss, "
                       "a full disk)",
                       description="PREFIX.parts/: meta.json gets the span its complete parts "
                       "hold; PREFIX.mcap without a summary is rewritten indexed (mcap recover); "
                       "PREFIX.rrd that does not verify is rewritten by `rerun rrd merge`. The "
                       "originals are kept as *.unrepaired; complete files are left as they are.",
                       epilog="exit status: 0 done; 2 no such run; 5 an I/O fault")
    p.add_argument("prefix", help="the run's output prefix (as `run --out PREFIX`)")
    p.set_defaults(func=cmd_repair)


def cmd_repair(args):
    from .run.repair import repair
    for line in repair(args.prefix):
        print(line)
    return 0


def _logs_parser(sub):
    p = sub.add_parser("logs", help="list the logs of a folder with the command that opens each")
    p.add_argument("folder", nargs="?", default="logs", help="folder to list")
    p.set_defaults(func=cmd_logs)


def _program(name):
    """How to reach a program from this shell: its name if PATH has it, else its path beside this
    interpreter (the .venv's bin/, relative when below the working directory), else None."""
    import shutil
    here = Path(sys.executable).parent / name
    found = shutil.which(name)
    if found and (not here.exists() or Path(found).resolve() == here.resolve()):
        return name
    if here.exists():
        try:
            return str(here.relative_to(Path.cwd()))
        except ValueError:
            return str(here)
    return name if found else None


def openers():
    """File suffix -> how to open it here (only programs found), and notes on the missing ones."""
    py, rerun, ros2 = _program("python"), _program("rerun"), _program("ros2")
    sim = _program("detune-sim") or "detune-sim"
    mcap = [f"{sim} replay {{p}}", "Foxglove / Lichtblick: open the file (layout: "
            "docs/foxglove/detune_sim.json, a bending-torsion rotor's detune_sim_bending.json)"]
    notes = []
    if ros2:
        mcap.insert(1, f"{ros2} bag play {{p}}")
    else:
        notes.append("ros2 bag play: no ros2 on PATH (a ROS 2 Jazzy install has it; "
                     f"`{sim} replay LOG --ros` republishes a log without it)")
    found = {".mcap": "; ".join(mcap), ".png": "any image viewer: {p}",
             ".md": "any Markdown viewer: {p}", ".json": f"{py} -m json.tool {{p}}",
             ".npz": f"{py} -c \"import numpy; print(dict(numpy.load('{{p}}')))\"",
             ".parts": f"{py} -c \"from detune_sim.run import load_parts; d = load_parts('{{p}}'); "
                       "print(d['meta']['status'] if 'status' in d['meta'] else d['meta'], "
                       "{{k: v.shape for k, v in d.items() if k != 'meta'}})\""}
    if rerun:
        found[".rrd"] = f"{rerun} {{p}}"
    else:
        found[".rrd"] = "Rerun's viewer (pip install rerun-sdk==0.41.0, then: rerun {p})"
    return found, notes


def cmd_logs(args):
    from pathlib import Path

    folder = Path(args.folder)
    if not folder.is_dir():
        raise ValueError(f"folder: {folder} is not a directory")
    found, notes = openers()
    files = sorted(p for p in folder.iterdir() if p.suffix in found)
    width = max([len(str(p)) for p in files] + [10]) + 2
    for p in files:
        print(f"{str(p):{width}s}{found[p.suffix].format(p=p)}")
    if not files:
        print(f"no logs in {folder}")
    elif any(p.suffix == ".mcap" for p in files):
        for note in notes:
            print(f"note: {note}")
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
    _rotor_parser(sub)
    _stability_parser(sub)
    _replay_parser(sub)
    _repair_parser(sub)
    _logs_parser(sub)
    _delegated_placeholders(sub)
    return parser


# subcommands whose modules are heavy or optional: parsed by their own parser (built only when
# the subcommand is used), listed in the main help by a light placeholder
DELEGATED = {
    "study": ("detune_sim.studies.cli", "studies",
              "distributed studies on Dask: mistuning, stability maps, detuning optimisation"),
    "ros": ("ros_node.inspect", "ros", "the live ROS 2 graph without the ros2 CLI: list, echo "
            "TOPIC, param get|set NODE NAME [VALUE], call SERVICE [true|false]"),
    "btt": ("detune_sim.tiptiming.cli", "btt", "blade tip timing: flutter from virtual probes"),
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
        _started(command=True)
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
        print(f"detune-sim {args.command}: {str(exc) or 'interrupted'}", file=sys.stderr)
        return getattr(exc, "exit_status", 130)


def _started(command=False):
    """Python's own handlers back in place of the start-up one; for the command, SIGINT's
    KeyboardInterrupt waits for an import under way to finish (interrupts.after_imports)."""
    if _signal.getsignal(_signal.SIGINT) is _STARTING:
        _signal.signal(_signal.SIGINT, _INTERRUPT if command else _signal.default_int_handler)
    if _signal.getsignal(_signal.SIGTERM) is _STARTING:
        _signal.signal(_signal.SIGTERM, _signal.SIG_DFL)


if __name__ == "__main__":
    sys.exit(main())
if os.path.basename(sys.argv[0] if sys.argv else "") != "detune-sim":
    _started()       # imported by a program of the user's: its signals are its own
