"""``detune-sim study mistuning|map|optimise`` (registered by detune_sim/cli.py via add_parser).

Every fault ends in one line and the exit status of its class (errors.py; detune_sim/cli.py
prints it): bad input -- an option, --out that cannot be written, a --scheduler where no Dask
scheduler answers -- 2, checked before the cluster starts; a computation that failed 4; a write
that failed 5 and a lost scheduler 6, both saying how many results are kept and that --resume
continues; SIGINT / SIGTERM 130 / 143, the same.
"""
import json

import distributed  # noqa: F401  (the [studies] extra: an ImportError here disables 'study')

from ..aero.tables import SWEEP_DISC
from .common import disc_for, params_for


def _number(text, name, kind):
    try:
        v = kind(text)
    except (TypeError, ValueError):
        what = "an integer" if kind is int else "a number"
        raise ValueError(f"{name} must be {what}, got '{text}'") from None
    return v


def _common(p, k_default="0.9:1.3:0.01"):
    p.add_argument("--rotor", metavar="ROTOR.toml",
                   help="the rotor the study perturbs (a rotor file; default: --case)")
    p.add_argument("--case", default=None, help="paper case 1-5 (geometry, structure; default 1)")
    p.add_argument("--k", default=k_default, help="k range start:stop:step or list (paper's k); "
                   "the rotor's acoustic-resonance crossings are added")
    p.add_argument("--out", help="output folder (default logs/studies/<study>-case<N>...)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted study in --out (recomputes only what is missing)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="existing Dask scheduler, e.g. tcp://HOST:8786 (default: "
                        "$DASK_SCHEDULER_ADDRESS, else a new LocalCluster); 'synchronous': in-process")
    p.add_argument("--workers", help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--cells", default=str(SWEEP_DISC.cells), help="aerodynamic cells on the chord")
    p.add_argument("--periods", default=str(SWEEP_DISC.periods), help="periods summed before the tail")
    p.add_argument("--defaults", action="store_true",
                   help="documented defaults instead of the parameters calibrated on case 1")
    p.add_argument("--cache", default="default", metavar="DIR",
                   help="on-disk aerodynamic tables (default: $DETUNE_SIM_CACHE or ~/.cache/detune_sim);"
                        " 'none': memory only")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")


def _quiet_dask():
    """The command line says what went wrong in one line of its own (a lost scheduler: exit 6,
    errors.ClusterLost); distributed's log of the same is only noise there (a lost scheduler:
    80 lines of reconnect tracebacks; a study stopped mid-way: the local scheduler's CRITICAL
    'Closed comm ... while trying to write' for every pending task; tornado's 'Exception in
    callback' of an interrupted gather).  Silenced in this process and, through the
    environment, in the local cluster's worker processes -- unless the user set
    DASK_LOGGING__DISTRIBUTED to a level of their own."""
    import logging
    import os

    if os.environ.get("DASK_LOGGING__DISTRIBUTED", "critical").lower() != "critical":
        return
    os.environ["DASK_LOGGING__DISTRIBUTED"] = "critical"
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] == "distributed"]
    # tornado.application: the scheduler killed during a result's gather fails distributed's
    # as_completed callback (CommClosedError), which tornado logs with its traceback (measured)
    for name in ["distributed", "tornado.application"] + names:   # (distributed's config sets
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)    # some children's own level)


def _terminate_like_interrupt():
    """SIGTERM stops a study as Ctrl-C does (the cluster closed, what is kept said, exit 143):
    the default action killed the process with the local cluster's semaphores leaked.  Both
    signals are also recorded (cluster.note_signal): an exception raised while the main thread
    runs a gc callback (distributed's GCDiagnosis) is swallowed, and the study ran to its end
    with exit 0 (seen in the suite: SIGINT after the first block of 120); the study's loop
    raises it at its next turn."""
    import signal

    from ..errors import Interrupted
    from ..interrupts import after_imports, interrupts_by_default
    from .cluster import note_signal

    def handler(signum, frame):
        note_signal(signum)
        raise Interrupted(f"interrupted ({signal.Signals(signum).name})", signum)
    note_signal(None)
    for sig in (signal.SIGINT, signal.SIGTERM):
        if interrupts_by_default(signal.getsignal(sig)):
            signal.signal(sig, after_imports(handler))


def _run_kw(args):
    _quiet_dask()
    _terminate_like_interrupt()
    rotor = None
    if args.rotor is not None:
        from ..errors import BadInput
        from ..rotor import Rotor
        if args.case is not None or args.defaults:
            raise BadInput("--rotor: give a rotor file or --case N (with --defaults), not both")
        rotor = Rotor.from_toml(args.rotor)
    return dict(case="1" if args.case is None else args.case, rotor=rotor, k=args.k,
                out=args.out, resume=args.resume, scheduler=args.scheduler,
                workers=None if args.workers is None else _number(args.workers, "--workers", int),
                params=params_for(args.defaults),
                disc=disc_for(_number(args.cells, "--cells", int), _number(args.periods, "--periods", int)),
                plot=not args.no_plot, cache_dir=None if args.cache == "none" else args.cache,
                progress=None if not args.json else False)     # Dask's bar on a terminal, not in JSON


def _case(kw):
    kw["case"] = _number(kw["case"], "--case", float)
    if kw["case"] == int(kw["case"]):
        kw["case"] = int(kw["case"])
    return kw


EPILOG = ("exit status: 0 done; 2 bad input (an option, --out, --scheduler; nothing done); "
          "4 a computation failed; 5 a write failed; 6 the Dask scheduler was lost (5 and 6: the "
          "results written are kept, --resume continues); 130 / 143 stopped by SIGINT / SIGTERM "
          "(the same); 1 an unexpected error (a bug: the traceback is printed)")


def add_parser(sub):
    study = sub.add_parser("study", help="studies at scale on Dask: mistuning, map, optimise",
                           description="Random mistuning, stability maps and detuning optimisation "
                                       "on a Dask cluster (README 'Studies').", epilog=EPILOG)
    ssub = study.add_subparsers(dest="study", required=True)

    p = ssub.add_parser("mistuning",
                        help="Monte-Carlo random blade-frequency mistuning", epilog=EPILOG)
    _common(p)
    p.add_argument("--sigma", default="0.005,0.01,0.02,0.04",
                   help="frequency mistuning std(s), fractions of the reference frequency, in [0, 0.3)")
    p.add_argument("--samples", default="2000", help="samples per sigma")
    p.add_argument("--seed", default="1", help="random seed (samples' seeds derive from it)")
    p.add_argument("--block", help="samples per task (default: ~0.3 s of work)")
    p.add_argument("--perturb", default=None,
                   help="a bending-torsion rotor: 'both' (default: each blade's bending frequency "
                        "moves by its torsion frequency's factor) or 'torsion' (bending as the file)")
    p.set_defaults(func=cmd_mistuning)

    p = ssub.add_parser("map",
                        help="stability map over one or two parameters", epilog=EPILOG)
    _common(p)
    p.add_argument("--vary", default="mach=1.1:1.4:0.02,gap=0.7:0.9:0.02",
                   help="name=values[,name=values]: mach, stagger, gap, x0, spacing, freq, mu, g; "
                        "a bending-torsion rotor also bending_ratio (omega_h/omega_alpha), x_alpha")
    p.set_defaults(func=cmd_map)

    p = ssub.add_parser("optimise",
                        help="intentional detuning pattern that stabilises best", epilog=EPILOG)
    _common(p)
    p.add_argument("--pattern", default="alternate", help="alternate, abc or free")
    p.add_argument("--max-detuning", default="0.1", help="bound on the spread max f - min f, (0, 0.5]")
    p.add_argument("--robust", default="0", help="maximise the 5 %% quantile of the margin under "
                   "random mistuning of this std (0: deterministic)")
    p.add_argument("--robust-samples", default="100", help="mistuning samples per candidate (--robust)")
    p.add_argument("--spacing", help="spacing detuning levels to try, list (default: the case's own)")
    p.add_argument("--seed", default="1", help="seed of the search and of the --robust samples")
    p.add_argument("--popsize", default="15", help="differential evolution population per parameter")
    p.add_argument("--maxiter", default="60", help="differential evolution generations at most")
    p.set_defaults(func=cmd_optimise)
    return study


def _emit(args, result, printer):
    if args.json:
        print(json.dumps(result.as_json(), default=float))
    else:
        printer(result)
    return 0


def cmd_mistuning(args):
    from .mistuning import print_summary, study_mistuning

    kw = _case(_run_kw(args))
    r = study_mistuning(sigma=args.sigma, samples=_number(args.samples, "--samples", int),
                        seed=_number(args.seed, "--seed", int),
                        block=None if args.block is None else _number(args.block, "--block", int),
                        perturb=args.perturb, **kw)
    return _emit(args, r, print_summary)


def cmd_map(args):
    from .maps import print_summary, study_map

    r = study_map(vary=args.vary, **_case(_run_kw(args)))
    return _emit(args, r, print_summary)


def cmd_optimise(args):
    from .optimise import print_summary, study_optimise

    r = study_optimise(pattern=args.pattern,
                       max_detuning=_number(args.max_detuning, "--max-detuning", float),
                       robust=_number(args.robust, "--robust", float),
                       robust_samples=_number(args.robust_samples, "--robust-samples", int),
                       spacing=args.spacing, seed=_number(args.seed, "--seed", int),
                       popsize=_number(args.popsize, "--popsize", int),
                       maxiter=_number(args.maxiter, "--maxiter", int), **_case(_run_kw(args)))
    return _emit(args, r, print_summary)
