"""How well flutter is identified from tip timing: probe count, noise and record length, on the
paper's rotors with the real cascade aerodynamics (issue 22, item 3).

Two rotors at k = 1, each simulated once by the Simulator `detune-sim run` uses
(detune_sim.run.setup.prepare: the cached aerodynamic tables, the planned fit), at the rig's
scales (5 cm chord, 400 m/s: omega_0 = 8000 rad/s; 7.3 cycles of omega_0 per revolution,
174 rev/s; tip radius 0.3 m, probes at 90 % chord):

* UNSTABLE: paper case 5 (alternating frequencies and spacings), plucked on blade 0 with
  CASES["unstable"]["pluck"] rad: its least-stable mode grows out of the noise;
* STABLE: paper case 2 (alternating frequencies, regular spacing; stable at k = 1), plucked with
  CASES["stable"]["pluck"] rad: everything decays.

The model's modes are the Simulator's eigenvalues (within ~1e-5 of the exact continued roots:
docs/verification.md, "Time-domain model against the exact continued roots").  Each run is
synthesised per probe layout and noise (deflection noise in um plus JITTER_US of arrival jitter,
3.3 um at this tip speed) and analysed from the probes alone
(detune_sim.tiptiming.analysis.analyse, what `detune-sim btt analyse` does) on its first R
revolutions.  One factor at a time around the base (4 probes at 0, 37, 95, 162 deg, 5 um,
R = 120), --seeds noise seeds per point.  A point is right when the least-stable mode's
interblade phase is the model's (analysis.model_mode, as the run's report) and
|d - d_model| <= max(10 % |d_model|, 2e-4).

    .venv/bin/python -m bench.bench_tiptiming [--seeds 8] [--json bench/results/tiptiming.json]
    .venv/bin/python -m bench.bench_tiptiming --figure     # redraw docs/images/tiptiming.png
"""
import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import detune_sim  # noqa: F401  (before numpy: one BLAS thread)
import numpy as np

from detune_sim.errors import BadInput, ComputationFailed
from detune_sim.rotor import Rotor
from detune_sim.run.config import RunConfig
from detune_sim.run.setup import prepare
from detune_sim.timedomain import pluck
from detune_sim.tiptiming.analysis import analyse, model_mode
from detune_sim.tiptiming.config import DEFAULT_PER_REV, RIG_SCALES, TipTimingConfig
from detune_sim.tiptiming.probes import BladeMotion, TipSection, synthesize

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ".venv/bin/python -m bench.bench_tiptiming"
FIGURE = ROOT / "docs" / "images" / "tiptiming.png"
K_REF = 1.0
LAYOUTS = {2: (0.0, 37.0), 3: (0.0, 37.0, 95.0), 4: (0.0, 37.0, 95.0, 162.0),
           5: (0.0, 37.0, 95.0, 162.0, 219.0), 6: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0),
           7: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0, 318.0),
           8: (0.0, 37.0, 95.0, 162.0, 219.0, 271.0, 318.0, 343.0)}
CASES = {"unstable": dict(case=5, pluck=5e-5), "stable": dict(case=2, pluck=5e-3)}
BASE = dict(probes=4, noise_um=5.0, revolutions=120)
NOISES_UM = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)
LENGTHS = (10, 15, 20, 30, 40, 60, 80, 120, 160)
JITTER_US = 0.01
CRITERION = "least-stable ibpa = the model's and |d - d_model| <= max(10 % |d_model|, 2e-4)"


def tolerance(d_model: float) -> float:
    return max(0.1 * abs(d_model), 2e-4)


def _run(name):
    """(rotor, BladeMotion over max(LENGTHS) revolutions, the model's modes, its period)."""
    spec = CASES[name]
    rotor = Rotor.paper(spec["case"])
    sim = prepare(RunConfig(rotor, k=K_REF)).sim
    rev_tau = 2 * np.pi * DEFAULT_PER_REV / K_REF
    n = rotor.n_blades
    sim.reset(pluck(n, 0, spec["pluck"]))
    first = sim.output()
    block = sim.step(int(np.ceil(rev_tau * (max(LENGTHS) + 1.5) / sim.dt_tau)))
    to_s = RIG_SCALES.seconds_per_tau
    motion = BladeMotion(np.concatenate([[0.0], block.tau]) * to_s,
                         np.vstack([first[None, :n], block.angle]),
                         np.vstack([first[None, n:2 * n], block.velocity]) / to_s)
    return rotor, motion, sim.eigen_modes(), int(sim.model.period)


def _truncate(data, revolutions):
    r = min(revolutions, data.revolutions)
    return replace(data, once_per_rev_s=data.once_per_rev_s[:r + 1], toa_s=data.toa_s[:r],
                   deflection_um=data.deflection_um[:r], exact_um=None)


def _point(run, data, revolutions, seed):
    rotor, motion, eig, period = run
    labels = [m.label for m in eig]
    damping = np.array([m.damping for m in eig])
    frequency = np.array([m.frequency for m in eig])
    least_eig = int(np.argmax(damping))
    out = {"revolutions": revolutions, "seed": seed}
    start = time.perf_counter()
    try:
        result = analyse(_truncate(data, revolutions))
    except (BadInput, ComputationFailed) as exc:
        return {**out, "refused": str(exc), "right": False, "ibpa_right": False}
    out["seconds"] = time.perf_counter() - start
    out["layout_margin"] = result.layout_margin
    least = result.least_stable
    if least is None:
        return {**out, "stable": None, "right": False, "ibpa_right": False,
                "reason": result.reason}
    i, held = model_mode(least, labels, damping, frequency, period)
    ibpa_right = bool(held and i == least_eig)
    d_model = float(damping[least_eig])
    return {**out, "stable": result.stable, "ibpa_deg": least.ibpa_deg,
            "nodal_diameter": least.nodal_diameter, "model_mode": labels[i] if held else None,
            "ibpa_right": ibpa_right, "damping": least.damping,
            "damping_std": least.damping_std, "frequency": least.frequency,
            "damping_error": least.damping - d_model,
            "frequency_error": least.frequency - float(frequency[least_eig]),
            "right": bool(ibpa_right and abs(least.damping - d_model) <= tolerance(d_model)),
            "ambiguous": bool(result.alternatives), "noise_est_um": result.noise_um,
            "amplitude_start_um": least.amplitude_start_um,
            "amplitude_end_um": least.amplitude_end_um, "warnings": list(result.warnings)}


def _summary(runs, point):
    errors = [r["damping_error"] for r in runs if "damping_error" in r]
    ferrors = [r["frequency_error"] for r in runs if "frequency_error" in r]
    good = [r for r in runs if r.get("ibpa_right")]
    return {**point, "seeds": len(runs),
            "right": sum(r["right"] for r in runs),
            "ibpa_right": sum(bool(r.get("ibpa_right")) for r in runs),
            "identified": sum("damping" in r for r in runs),
            "refused": next((r["refused"] for r in runs if "refused" in r), None),
            "verdicts": [r.get("stable") for r in runs],
            "damping_mean": float(np.mean([r["damping"] for r in good])) if good else None,
            "frequency_mean": float(np.mean([r["frequency"] for r in good])) if good else None,
            "damping_error_rms": float(np.sqrt(np.mean(np.square(errors)))) if errors else None,
            "damping_error_max": float(np.max(np.abs(errors))) if errors else None,
            "frequency_error_max": float(np.max(np.abs(ferrors))) if ferrors else None,
            "runs": runs}


def _sweeps(name, seeds):
    start = time.perf_counter()
    run = _run(name)
    rotor, motion, eig, period = run
    simulated = time.perf_counter() - start
    least = max(eig, key=lambda m: m.damping)
    section = TipSection.from_cascade(rotor.cascade, RIG_SCALES.chord_m)
    omega_0 = K_REF / RIG_SCALES.seconds_per_tau
    points = {"probes": [dict(BASE, probes=p) for p in LAYOUTS],
              "noise_um": [dict(BASE, noise_um=x) for x in NOISES_UM],
              "revolutions": [dict(BASE, revolutions=r) for r in LENGTHS]}
    out = {}
    for factor, plist in points.items():
        rows = []
        for p in plist:
            runs = []
            for seed in range(seeds):
                cfg = TipTimingConfig(probes_deg=LAYOUTS[p["probes"]], noise_um=p["noise_um"],
                                      noise_us=JITTER_US, seed=seed)
                try:
                    data = synthesize(motion, section, cfg, omega_0)
                except BadInput as exc:
                    runs.append({"revolutions": p["revolutions"], "seed": seed,
                                 "refused": str(exc), "right": False, "ibpa_right": False})
                    continue
                runs.append(_point(run, data, p["revolutions"], seed))
            rows.append(_summary(runs, p))
            r = rows[-1]
            err = r["damping_error_max"]
            print(f"{name:8s} {factor:11s} P={p['probes']} noise={p['noise_um']:5g} "
                  f"R={p['revolutions']:3d}: right {r['right']}/{seeds}, ibpa {r['ibpa_right']}"
                  f"/{seeds}, max |d err| {'-' if err is None else f'{err:.2g}'}"
                  + (f", refused: {r['refused']}" if r["refused"] else ""), flush=True)
        out[factor] = rows
    modes = sorted(eig, key=lambda m: -m.damping)
    return {"case": CASES[name]["case"], "k_ref": K_REF, "pluck_rad": CASES[name]["pluck"],
            "period": period, "simulate_s": simulated, "seconds": time.perf_counter() - start,
            "model": {"label": least.label, "damping": least.damping,
                      "frequency": least.frequency,
                      "next": {"label": modes[1].label, "damping": modes[1].damping,
                               "frequency": modes[1].frequency}},
            "tolerance": tolerance(least.damping), "sweeps": out}


FACTORS = (("probes", "probes", "probe count"),
           ("noise_um", "noise_um", "deflection noise (um, plus 10 ns jitter)"),
           ("revolutions", "revolutions", "record length (revolutions)"))


def figure(doc, path=FIGURE):
    """One row per factor, one column per rotor: d identified (every seed) against the model's
    least-stable d with the tolerance band; crosses where the interblade phase is wrong."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = list(doc["cases"])
    any_clipped = False
    fig, axes = plt.subplots(len(FACTORS), len(names), figsize=(11, 10), squeeze=False)
    for col, name in enumerate(names):
        case = doc["cases"][name]
        d0, tol = case["model"]["damping"], case["tolerance"]
        lo, hi = d0 - 4 * tol, d0 + 4 * tol
        for row, (factor, key, label) in enumerate(FACTORS):
            ax = axes[row, col]
            rows = case["sweeps"][factor]
            xs = [r[key] for r in rows]
            ax.axhspan(d0 - tol, d0 + tol, color="tab:green", alpha=0.15, lw=0)
            ax.axhline(d0, color="tab:green", lw=1.2)
            ax.axhline(0.0, color="grey", lw=0.6, ls=":")
            if lo < case["model"]["next"]["damping"] < hi:
                ax.axhline(case["model"]["next"]["damping"], color="tab:purple", lw=1, ls="--")
            for i, r in enumerate(rows):
                n = len(r["runs"])
                for j, run in enumerate(r["runs"]):
                    off = (j - (n - 1) / 2) * 0.08
                    x = i + off
                    if "damping" not in run:
                        ax.plot(x, lo + 0.03 * (hi - lo), marker="s", ls="", color="grey",
                                mfc="none", ms=6)
                        continue
                    d = float(np.clip(run["damping"], lo + 0.03 * (hi - lo), hi - 0.03 * (hi - lo)))
                    clipped = d != run["damping"]
                    any_clipped |= clipped
                    if run["ibpa_right"]:
                        ax.plot(x, d, marker="^" if clipped and d > d0 else "v" if clipped
                                else "o", ls="", ms=5, mfc="tab:blue" if run["right"] else "none",
                                color="tab:blue")
                    else:
                        ax.plot(x, d, marker="x", ls="", ms=6, color="tab:red")
                ax.annotate(f"{r['right']}/{n}", (i, hi), xytext=(0, -10),
                            textcoords="offset points", ha="center", fontsize=7)
            ax.set_xticks(range(len(xs)))
            ax.set_xticklabels([f"{x:g}" for x in xs])
            ax.set_xlim(-0.6, len(xs) - 0.4)
            ax.set_ylim(lo, hi)
            ax.set_xlabel(label, fontsize=9)
            ax.set_ylabel("d identified (> 0: flutter)", fontsize=9)
            ax.tick_params(labelsize=8)
            base = ", ".join(f"{v}" for v in (
                f"{BASE['probes']} probes" if factor != "probes" else None,
                f"{BASE['noise_um']:g} um" if factor != "noise_um" else None,
                f"R = {BASE['revolutions']}" if factor != "revolutions" else None) if v)
            ax.set_title(f"case {case['case']} ({name}), k = {case['k_ref']:g}: {base}",
                         fontsize=9)
    handles = [Line2D([], [], color="tab:green", lw=1.2, label="model's least-stable d"),
               plt.Rectangle((0, 0), 1, 1, color="tab:green", alpha=0.15,
                             label="tolerance max(10 %, 2e-4)"),
               Line2D([], [], color="tab:purple", lw=1, ls="--",
                      label="model's next mode (another ibpa)"),
               Line2D([], [], marker="o", ls="", color="tab:blue", label="ibpa right, d in band"),
               Line2D([], [], marker="o", ls="", color="tab:blue", mfc="none",
                      label="ibpa right, d outside"),
               Line2D([], [], marker="x", ls="", color="tab:red", label="ibpa wrong"),
               Line2D([], [], marker="s", ls="", color="grey", mfc="none",
                      label="no mode identified")]
    if any_clipped:
        handles.append(Line2D([], [], marker="^", ls="", color="tab:blue", mfc="none",
                              label="beyond the axis (clipped)"))
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle("Tip timing against the model (one marker per noise seed; n/m: right of seeds)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--json", default=str(ROOT / "bench/results/tiptiming.json"))
    ap.add_argument("--figure", action="store_true", help="only redraw the figure from --json")
    args = ap.parse_args()
    if args.figure:
        figure(json.loads(Path(args.json).read_text()))
        print(f"wrote {FIGURE}")
        return
    start = time.perf_counter()
    results = {name: _sweeps(name, args.seeds) for name in CASES}
    doc = {"command": f"{COMMAND} --seeds {args.seeds}", "machine": platform.machine(),
           "python": platform.python_version(), "seconds": time.perf_counter() - start,
           "setup": {"n_blades": 12, "per_rev": DEFAULT_PER_REV,
                     "omega_0_rad_s": K_REF / RIG_SCALES.seconds_per_tau,
                     "chord_m": RIG_SCALES.chord_m, "speed_m_s": RIG_SCALES.speed_m_s,
                     "radius_m": TipTimingConfig().radius_m, "station": TipTimingConfig().station,
                     "jitter_us": JITTER_US, "base": BASE, "seeds": args.seeds,
                     "layouts_deg": {str(k): v for k, v in LAYOUTS.items()},
                     "criterion": CRITERION},
           "cases": results}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(doc, indent=1, allow_nan=False, default=str) + "\n")
    figure(doc)
    print(f"wrote {args.json} and {FIGURE} in {doc['seconds']:.0f} s")


if __name__ == "__main__":
    main()
