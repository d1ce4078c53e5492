"""Study: what a bending mode does to the flutter margin of the paper's five cases and to the
benefit of detuning.

The paper's rotor (the shipped case files, calibrated elastic axis) with a bending degree of
freedom per blade (rotor.BendingTorsionStructure): omega_h / omega_alpha = F_H on every blade
(omega_alpha = omega_0, the mean torsion frequency; the torsion detuning of cases 2, 4, 5 is
kept, the bending frequencies are tuned), centre of gravity x_alpha b aft of the elastic axis,
g_h = 0, the same mu and r_alpha.  For each case, F_H in FREQS and x_alpha in X_ALPHAS, and for
the torsion-only rotor (today's model):

* p-k (stability.p_k_method, 2N x 2N; under-relaxed where the plain iteration cycles next
  to a cusp) on k_ref = K_MIN..K_MAX in steps of DK: the least-stable
  damping d(k_ref), its largest value d_max (the smallest margin; where, and the mode's label
  and participation), d at the design point k_ref = 1, the unstable intervals (edges linearly
  interpolated, resolution DK) and their total width;
* the benefit of detuning, case c against case 1 with the same bending mode:
  d_max(1) - d_max(c) and width(1) - width(c) (positive: detuning helps);
* at the p-k worst point of the rotors in EXACT_AT and the torsion-only ones, every mode by the
  exact continued root (analyses.point_stability on the cascade tables themselves): p-k's d is
  a decay rate to first order in d only, and strongly unstable coupled modes are far from d = 0.

A(k) is the cascade's 2N x 2N load matrix on the SWEEP_DISC tables (aero.tables.RotorAero(dofs=2),
both motions from one solve per phase) at the time-domain lattice (k multiples of 0.005, cached
and shared with the time-domain model), interpolated by a cubic spline in k (stability.
tabulated_aero); the torsion-only reference uses the same tables' C_M,alpha block (equal to the
torsion tables to rounding).  At g = 0 the p-k neutral points are the exact flutter boundary
(continuation.py); the spline smooths the acoustic-resonance cusps over +-0.005 in k.  Writes
bench/results/bending.json and docs/images/bending_study.png; `python -m bench.readme` renders
the table into docs/bending.md.

    .venv/bin/python -m bench.bending [--workers 2]
"""
import argparse
import json
from pathlib import Path
import time

import detune_sim  # noqa: F401
import numpy as np

from detune_sim.aero.tables import RotorAero
from detune_sim.analyses import interpolated_intervals, point_stability
from detune_sim.rotor import BendingTorsionStructure, Rotor
from detune_sim.stability import p_k_method, tabulated_aero
from detune_sim.timedomain.rfa import DK as LATTICE

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "bending.json"
FIGURE = ROOT / "docs" / "images" / "bending_study.png"
FREQS = (0.5, 0.6, 0.7, 0.8, 0.9)
X_ALPHAS = (0.0, 0.1, 0.2)
K_MIN, K_MAX, DK = 0.8, 1.4, 0.01
TABLE_K = (0.3, 1.9)           # the lowest coupled mode (0.45 k_ref at K_MIN) to the highest
                               # (omega_h / omega_alpha 0.9, x_alpha 0.2: 1.18 and more at K_MAX)
CASES = (1, 2, 3, 4, 5)
RELAXATION = (1.0, 0.5, 0.25, 0.1)   # p-k frequency updates tried in turn (stability.p_k_method)
EXACT_AT = ((0.7, 0.0), (0.7, 0.1), (0.7, 0.2))     # (F_H, x_alpha) checked by the exact roots
COMMAND = ".venv/bin/python -m bench.bending"


def tables_for(cascade, workers):
    """(k lattice, (n_k, 24, 24) matrices) of the cascade on TABLE_K."""
    ks = np.round(np.arange(round(TABLE_K[0] / LATTICE), round(TABLE_K[1] / LATTICE) + 1)
                  * LATTICE, 10)
    aero = RotorAero(cascade, 12, dofs=2)
    return ks, aero.many(ks, workers)


def scan(structure, aero):
    """p-k least-stable damping over the k_ref grid: (grid, d, labels)."""
    grid = np.round(np.arange(K_MIN, K_MAX + 0.5 * DK, DK), 10)
    d, labels = np.full(grid.size, np.nan), [None] * grid.size
    for i, k_ref in enumerate(grid):
        r = None
        for relax in RELAXATION:                    # next to a cusp the plain iteration cycles
            try:
                r = p_k_method(structure, aero, k_ref, tol=1e-9, max_iter=400,
                               relaxation=relax)
                break
            except RuntimeError:
                continue
            except ValueError as e:                 # a mode beyond the tables: a gap, said
                print(f"  k_ref {k_ref:g}: {e}", flush=True)
                break
        if r is None:
            continue                                # no relaxation converged: a gap
        m = r.least_stable()
        d[i], labels[i] = m.damping, m.label
    return grid, d, labels


def summary(grid, d, labels):
    ok = np.isfinite(d)
    i = int(np.nanargmax(d))
    iv = interpolated_intervals(grid[ok], d[ok])
    at1 = int(np.argmin(np.abs(grid - 1.0)))
    return {"d_max": float(d[i]), "d_max_at": float(grid[i]), "d_max_mode": labels[i],
            "d_design": float(d[at1]), "d_design_mode": labels[at1], "unstable": iv,
            "unstable_width": float(sum(b - a for a, b in iv)), "gaps": int((~ok).sum()),
            "d": [None if not np.isfinite(x) else float(x) for x in d]}


class _TorsionBlock:
    """The C_M,alpha block of the 2-DOF tables as torsion tables (call and many)."""

    def __init__(self, aero, n):
        self.aero, self.n = aero, n

    def __call__(self, k):
        return self.aero(k)[self.n:, self.n:]

    def many(self, ks, workers=1):
        return self.aero.many(ks, workers)[:, self.n:, self.n:]


def exact_check(rotor, tables, k_ref, workers):
    """The least-stable mode at k_ref by the exact continued root (and p-k beside it)."""
    p = point_stability(rotor, tables, k_ref, workers)
    m = p.least_stable
    return {"k_ref": k_ref, "d_exact": m.damping_exact, "d_pk": m.damping_pk,
            "converged": m.exact_converged, "mode": m.label}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-figure", action="store_true")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    aero_of, results = {}, []
    for case in CASES:
        rotor = Rotor.paper(case)
        if rotor.cascade not in aero_of:
            ks, mats = tables_for(rotor.cascade, args.workers)
            aero_of[rotor.cascade] = (tabulated_aero(ks, mats),
                                      tabulated_aero(ks, mats[:, 12:, 12:]))
            print(f"tables of case {case}'s cascade: {ks.size} k, "
                  f"{time.perf_counter() - t0:.0f} s", flush=True)
        both, torsion = aero_of[rotor.cascade]
        tables = RotorAero(rotor.cascade, 12, dofs=2)
        ref = summary(*scan(rotor.structure, torsion))
        ref["exact"] = exact_check(rotor, _TorsionBlock(tables, 12), ref["d_max_at"],
                                   args.workers)
        results.append({"case": case, "f_h": None, "x_alpha": None, **ref})
        print(f"case {case} torsion only: d_max {ref['d_max']:+.3e} at {ref['d_max_at']:.3f}, "
              f"unstable {ref['unstable']}", flush=True)
        for x_alpha in X_ALPHAS:
            for f_h in FREQS:
                st = BendingTorsionStructure.from_torsion(rotor.structure, f_h, x_alpha)
                s = summary(*scan(st, both))
                if (f_h, x_alpha) in EXACT_AT:
                    s["exact"] = exact_check(rotor.replace(structure=st), tables, s["d_max_at"],
                                             args.workers)
                results.append({"case": case, "f_h": f_h, "x_alpha": x_alpha, **s})
                print(f"case {case} f_h {f_h} x_alpha {x_alpha}: d_max {s['d_max']:+.3e} at "
                      f"{s['d_max_at']:.3f} ({s['d_max_mode']}), unstable {s['unstable']} "
                      f"[{time.perf_counter() - t0:.0f} s]", flush=True)
    base = {(r["f_h"], r["x_alpha"]): r for r in results if r["case"] == 1}
    for r in results:
        b = base[(r["f_h"], r["x_alpha"])]
        r["benefit_d_max"] = b["d_max"] - r["d_max"]
        r["benefit_width"] = b["unstable_width"] - r["unstable_width"]
    out = {"command": COMMAND, "freqs": FREQS, "x_alphas": X_ALPHAS,
           "k_ref": [K_MIN, K_MAX, DK], "table_k": TABLE_K, "results": results,
           "seconds": time.perf_counter() - t0,
           "grid": np.round(np.arange(K_MIN, K_MAX + 0.5 * DK, DK), 10).tolist()}
    RESULTS.parent.mkdir(exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1))
    if not args.no_figure:
        figure(out)
    print(f"written {RESULTS} ({out['seconds']:.0f} s)")


def figure(data, path=FIGURE):
    """Three rows (x_alpha), two columns: d_max and the benefit of detuning against F_H, one
    line per case, the torsion-only values as dotted levels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    res = data["results"]
    xs = data["x_alphas"]
    fig, axes = plt.subplots(len(xs), 2, figsize=(10, 3.0 * len(xs)), sharex=True,
                             squeeze=False)
    colours = {1: "k", 2: "tab:blue", 3: "tab:orange", 4: "tab:green", 5: "tab:red"}
    for row, x_alpha in enumerate(xs):
        for case in CASES:
            sel = sorted((r for r in res if r["case"] == case and r["x_alpha"] == x_alpha),
                         key=lambda r: r["f_h"])
            ref = next(r for r in res if r["case"] == case and r["f_h"] is None)
            f = [r["f_h"] for r in sel]
            axes[row, 0].plot(f, [r["d_max"] for r in sel], "o-", color=colours[case],
                              label=f"case {case}")
            axes[row, 0].axhline(ref["d_max"], color=colours[case], ls=":", lw=1)
            if case != 1:
                axes[row, 1].plot(f, [r["benefit_d_max"] for r in sel], "o-",
                                  color=colours[case], label=f"case {case}")
                axes[row, 1].axhline(ref["benefit_d_max"], color=colours[case], ls=":", lw=1)
        axes[row, 0].axhline(0.0, color="grey", lw=0.8)
        axes[row, 1].axhline(0.0, color="grey", lw=0.8)
        axes[row, 0].set_ylabel(f"x_alpha = {x_alpha:g}\nmax d over k_ref")
        axes[row, 1].set_ylabel("d_max(case 1) - d_max(case)")
    axes[0, 0].set_title(f"least-stable p-k damping, max over k_ref {data['k_ref'][0]:g}-"
                         f"{data['k_ref'][1]:g} (> 0: flutter)", fontsize=9)
    axes[0, 1].set_title("benefit of detuning (> 0: more stable than case 1)", fontsize=9)
    axes[0, 0].legend(fontsize=7, ncol=2)
    for ax in axes[-1]:
        ax.set_xlabel("omega_h / omega_alpha (dotted: torsion only)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
