"""How well flutter is identified from tip timing: probe count, noise and record length.

Two simulated runs of a tuned 12-blade rotor on demo_aero (chord 0.05 m, 400 m/s, k = 1:
omega_0 = 8000 rad/s; rotor at 7.3 cycles of omega_0 per revolution, 174 rev/s; tip radius
0.3 m, probes at 90 % chord): UNSTABLE (no structural damping, plucked with 0.2 mrad: sigma =
+30 deg flutters, growing from 1.6 to 84 um of tip deflection per wave over 120
revolutions, 430 um at 160) and STABLE (g = 0.003, plucked with 20 mrad: everything decays).  Each is
synthesised once with a given probe layout and noise (deflection noise in um plus 10 ns of
arrival jitter, 3.3 um at this tip speed) and analysed from the probes alone
(detune_sim.tiptiming.analysis.analyse) on its first R revolutions.  One factor at a time
around the base (4 probes at 0, 37, 95, 162 deg, 5 um, R = 120 unstable / 60 stable), SEEDS
noise seeds per point.  A point is right when the least-stable mode's interblade phase is the
model's (Simulator eigenvalues) and |d - d_eig| <= max(10 % |d_eig|, 2e-4).

    .venv/bin/python bench/bench_tiptiming.py [--seeds 3] [--json bench/results/tiptiming.json]
"""
import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import detune_sim  # noqa: F401  (before numpy: one BLAS thread)
import numpy as np

from detune_sim.errors import BadInput
from detune_sim.geometry import Cascade
from detune_sim.rotor import RotorStructure
from detune_sim.timedomain import Scales, pluck, simulate
from detune_sim.timedomain.synthetic import demo_aero
from detune_sim.tiptiming.analysis import analyse
from detune_sim.tiptiming.config import TipTimingConfig
from detune_sim.tiptiming.probes import BladeMotion, TipSection, synthesize

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ".venv/bin/python bench/bench_tiptiming.py"
N_BLADES = 12
REV_TAU = 7.3 * 2 * np.pi            # one revolution in tau at k = 1
LAYOUTS = {2: (0.0, 37.0), 3: (0.0, 37.0, 95.0), 4: (0.0, 37.0, 95.0, 162.0),
           5: (0.0, 37.0, 95.0, 162.0, 219.0), 6: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0),
           7: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0, 318.0),
           8: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0, 318.0, 343.0)}
CASES = {"unstable": dict(damping=0.0, pluck=2e-4, revolutions=120, lengths=(20, 40, 80, 160)),
         "stable": dict(damping=0.003, pluck=2e-2, revolutions=60, lengths=(15, 30, 60, 120))}
NOISES_UM = (0.0, 2.0, 5.0, 10.0, 20.0)
JITTER_US = 0.01


def _run(case):
    spec = CASES[case]
    record = simulate(RotorStructure.tuned(N_BLADES, damping=spec["damping"]),
                      demo_aero(N_BLADES), 1.0, 0.2, REV_TAU * (max(spec["lengths"]) + 1.5),
                      initial=pluck(N_BLADES, 0, spec["pluck"]), scales=Scales(0.05, 400.0))
    return record, max(record.modes_eig, key=lambda m: m.damping)


def _truncate(data, revolutions):
    r = min(revolutions, data.revolutions)
    return replace(data, once_per_rev_s=data.once_per_rev_s[:r + 1], toa_s=data.toa_s[:r],
                   deflection_um=data.deflection_um[:r], exact_um=None)


def _point(record, eig, probes, noise_um, revolutions, seed):
    cfg = TipTimingConfig(probes_deg=probes, noise_um=noise_um, noise_us=JITTER_US, seed=seed)
    section = TipSection.from_cascade(Cascade(), 0.05)
    data = _truncate(synthesize(BladeMotion.from_record(record), section, cfg,
                                record.params["omega_0_rad_s"]), revolutions)
    out = {"probes": len(probes), "noise_um": noise_um, "revolutions": revolutions,
           "seed": seed}
    start = time.perf_counter()
    try:
        result = analyse(data)
    except BadInput as exc:
        return {**out, "refused": str(exc), "right": False}
    out["seconds"] = time.perf_counter() - start
    out["layout_margin"] = result.layout_margin
    least = result.least_stable
    if least is None:
        return {**out, "stable": None, "right": False, "reason": result.reason}
    tol = max(0.1 * abs(eig.damping), 2e-4)
    ibpa_right = f"sigma={least.ibpa_deg:+.4g}" == eig.label
    return {**out, "stable": result.stable, "ibpa_deg": least.ibpa_deg, "ibpa_right": ibpa_right,
            "damping": least.damping, "damping_std": least.damping_std,
            "frequency": least.frequency, "damping_error": least.damping - eig.damping,
            "right": bool(ibpa_right and abs(least.damping - eig.damping) <= tol),
            "ambiguous": bool(result.alternatives), "noise_est_um": result.noise_um}


def _sweeps(case, seeds):
    spec = CASES[case]
    record, eig = _run(case)
    base = dict(probes=LAYOUTS[4], noise_um=5.0, revolutions=spec["revolutions"])
    sweeps = {"probes": [dict(base, probes=LAYOUTS[p]) for p in LAYOUTS],
              "noise_um": [dict(base, noise_um=n) for n in NOISES_UM],
              "revolutions": [dict(base, revolutions=r) for r in spec["lengths"]]}
    out = {}
    for name, points in sweeps.items():
        rows = []
        for p in points:
            runs = [_point(record, eig, p["probes"], p["noise_um"], p["revolutions"], s)
                    for s in range(seeds)]
            rows.append(_summary(runs))
            err = rows[-1]["damping_error_rms"]
            print(f"{case:8s} {name:11s} P={len(p['probes'])} noise={p['noise_um']:4g} "
                  f"R={p['revolutions']:3d}: right {rows[-1]['right']}/{seeds}, d err "
                  f"{'-' if err is None else f'{err:.2g}'}, verdicts {rows[-1]['verdicts']}",
                  flush=True)
        out[name] = rows
    return {"eig": {"label": eig.label, "damping": eig.damping, "frequency": eig.frequency},
            "tolerance": max(0.1 * abs(eig.damping), 2e-4), "sweeps": out}


def _summary(runs):
    first = runs[0]
    errors = [r["damping_error"] for r in runs if "damping_error" in r]
    stds = [r["damping_std"] for r in runs if "damping_std" in r]
    return {"probes": first["probes"], "noise_um": first["noise_um"],
            "revolutions": first["revolutions"], "seeds": len(runs),
            "right": sum(r["right"] for r in runs),
            "ibpa_right": sum(bool(r.get("ibpa_right")) for r in runs),
            "verdicts": [r.get("stable") for r in runs],
            "refused": first.get("refused"),
            "layout_margin": first.get("layout_margin"),
            "damping_error_rms": float(np.sqrt(np.mean(np.square(errors)))) if errors else None,
            "damping_std_mean": float(np.mean(stds)) if stds else None,
            "seconds_mean": float(np.mean([r["seconds"] for r in runs if "seconds" in r]))
            if any("seconds" in r for r in runs) else None,
            "runs": runs}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--json", default=str(ROOT / "bench/results/tiptiming.json"))
    args = ap.parse_args()
    start = time.perf_counter()
    results = {case: _sweeps(case, args.seeds) for case in CASES}
    doc = {"command": f"{COMMAND} --seeds {args.seeds}", "machine": platform.machine(),
           "python": platform.python_version(), "seconds": time.perf_counter() - start,
           "setup": {"n_blades": N_BLADES, "per_rev": 7.3, "omega_0_rad_s": 8000.0,
                     "radius_m": 0.3, "station": 0.9, "chord_m": 0.05, "stagger_deg": 59.53,
                     "jitter_us": JITTER_US, "layouts_deg": {str(k): v for k, v in LAYOUTS.items()},
                     "criterion": "least-stable ibpa = the model's and |d - d_eig| <= "
                                  "max(10 % |d_eig|, 2e-4)"},
           "cases": results}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(doc, indent=1, allow_nan=False, default=str) + "\n")
    print(f"wrote {args.json} in {doc['seconds']:.0f} s")


if __name__ == "__main__":
    main()
