"""``detune-sim btt analyse LOG.mcap [--json]`` (registered by detune_sim/cli.py via add_parser).

Exit status: 0 with a verdict; 2 (one line, nothing analysed) for a log without tip-timing data,
a probe layout that cannot resolve the nodal diameter, too few revolutions or a bad option;
4 when the verdict is undetermined (the estimates are printed first, the reason last).
"""
import json
import sys

from ..errors import BadInput, ComputationFailed
from ..ranges import parse_values


def add_parser(sub):
    btt = sub.add_parser("btt", help="blade tip timing: flutter from virtual probes",
                         description="Blade tip timing: the geometry and the method are in "
                                     "the docstrings of detune_sim/tiptiming/probes.py and "
                                     "analysis.py.")
    bsub = btt.add_subparsers(dest="btt", required=True)
    p = bsub.add_parser("analyse", help="flutter modes and verdict from a log's tip-timing data",
                        description="Asynchronous response frequency, interblade phase and "
                                    "damping d (i omega/omega_0 = d +- i nu, d > 0 unstable) "
                                    "from the /tip_timing topics of an MCAP log alone.")
    p.add_argument("log", help="MCAP log written with tip timing")
    p.add_argument("--band", default="0.5,1.5",
                   help="frequencies searched, omega/omega_0: lo,hi")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_analyse)


def _band(text):
    values = parse_values(text, "--band")
    if values.size != 2:
        raise BadInput(f"--band is lo,hi (omega/omega_0), got {text!r}")
    return float(values[0]), float(values[1])


def cmd_analyse(args):
    from ..telemetry.replay import TelemetryFileError, read_tip_timing
    from .analysis import analyse, check_record

    band = _band(args.band)
    try:
        data = read_tip_timing(args.log)
    except TelemetryFileError as exc:
        raise BadInput(str(exc)) from None
    check_record(data, band)                  # one-line errors before any fitting
    result = analyse(data, band)
    if args.json:
        print(json.dumps(result.as_json(), indent=1, allow_nan=False, default=_nan_to_none))
    else:
        _print(args.log, result)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if result.stable is None:
        sys.stdout.flush()
        raise ComputationFailed(f"no verdict: {result.reason}")
    return 0


def _nan_to_none(value):
    return None


def _print(path, r):
    print(f"# {path}: {r.revolutions} revolutions, {r.n_blades} blades, probes at "
          f"{', '.join(f'{a:g}' for a in r.probes_deg)} deg (layout margin "
          f"{r.layout_margin:.3g}), noise {r.noise_um:.3g} um")
    print("# d: i omega/omega_0 = d +- i nu, d > 0 unstable; ibpa > 0 forward; 1-sigma errors")
    print(f"{'ibpa_deg':>9} {'ND':>4} {'frequency':>11} {'+-':>8} {'damping':>11} {'+-':>8} "
          f"{'end_um':>9} {'snr':>9}")
    for m in r.modes:
        tag = "  (harmonic)" if m.harmonic else ""
        print(f"{m.ibpa_deg:9.2f} {m.nodal_diameter:4d} {m.frequency:11.6f} "
              f"{m.frequency_std:8.1e} {m.damping:+11.6f} {m.damping_std:8.1e} "
              f"{m.amplitude_end_um:9.3g} {m.snr:9.3g}{tag}")
    verdict = {True: "STABLE", False: "UNSTABLE (flutter)", None: "UNDETERMINED"}[r.stable]
    where = "" if r.least_stable is None else \
        f" least stable: ibpa {r.least_stable.ibpa_deg:+.4g} deg,"
    print(f"# verdict: {verdict};{where} {r.reason}")
