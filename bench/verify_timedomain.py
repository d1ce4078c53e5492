"""Verification of the time-domain model against the exact continued roots (the acceptance table).

For each paper case (calibrated parameters), and with --rotors for the rotors outside the
paper (OFF_PAPER: a 24-blade fan, random mistuning, another geometry, another structure), at k_ref = 0.9, 1.0, 1.1, 1.2 (the acceptance) and
0.95, 1.05, 1.15 (between them) on the SWEEP_DISC tables: the per-group fit and its state space; every structural eigenvalue against the root of
the continued aerodynamics (continuation.py, independent of the fit), the least-stable mode,
the stability verdict against p-k, the largest real part of the non-structural eigenvalues, and
a 400-tau pluck identified from the blade angles alone (identify_decay) against the model's
eigenvalues and the exact root, also at other identification orders (IDENT_ORDERS).  Writes bench/results/timedomain_verification.json, from which
`python -m bench.readme` renders the README table.

    .venv/bin/python -m bench.verify_timedomain [--cases 1,2,3,4,5] [--k 0.9,0.95,1.0,1.05,1.1,1.15,1.2]
    .venv/bin/python -m bench.verify_timedomain --rotors      (-> rotor_verification.json)

With ``--bending F_H,X_ALPHA`` the cases get a bending mode (rotor.BendingTorsionStructure:
omega_h / omega_0 = F_H on every blade, x_alpha = X_ALPHA, g_h = 0) and the same criteria are
checked on the 2N x 2N model (2-DOF tables, 2 x 2 / 4 x 4 group fits), the pluck displacing
blade 0 by 0.01 rad and 0.01 sqrt(mu r_alpha^2 / (4 mu)) h/c (equal energies); results to
bench/results/timedomain_verification_bending.json (acceptance at k_ref 0.9, 1.0, 1.1):

    .venv/bin/python -m bench.verify_timedomain --bending 0.7,0.1 --cases 1,5 --k 0.9,1.0,1.1
"""
import argparse
import json
from pathlib import Path
import time

import detune_sim  # noqa: F401
import numpy as np

from detune_sim.aero.resonance import resonance_crossings
from detune_sim.aero.tables import RotorAero
from detune_sim.continuation import continued_roots
from detune_sim.geometry import Cascade
from detune_sim.rotor import BendingTorsionStructure, Rotor, RotorStructure, random_mistuning
from detune_sim import identify
from detune_sim.identify import (DECAY_EXTRA_ORDER, DECAY_HANKEL_COLUMNS, identify_decay,
                                 match_modes)
from detune_sim.run import mode_band
from detune_sim.run.online import modal_basis
from detune_sim.stability import k_method
from detune_sim.timedomain import Simulator, pluck

RESULTS = Path(__file__).parent / "results" / "timedomain_verification.json"
ROTOR_RESULTS = Path(__file__).parent / "results" / "rotor_verification.json"
RESULTS_BENDING = Path(__file__).parent / "results" / "timedomain_verification_bending.json"


def _case1(**structure):
    """Case 1's geometry with another structure (the calibrated set's)."""
    c1 = Rotor.paper(1)
    st = c1.structure
    values = {"mass_ratio": st.mass_ratio, "r_alpha": st.r_alpha, "freq_ratio": st.freq_ratio,
              "damping": st.damping, **structure}
    return c1.replace(structure=RotorStructure(**values))


# the rotors outside the paper of issue 18's acceptance: (builder, k_ref values)
OFF_PAPER = {
    "24-blade fan (M 1.3, stagger 60, gap 0.75, x0 0.4, mu 150, g 0.002)": (
        lambda: Rotor(Cascade(1.3, 60.0, 0.75, 0.4), RotorStructure.tuned(24, 150.0, 0.5774,
                                                                          0.002), name="fan24"),
        (1.0,)),
    "case-1 geometry, 12 random frequencies (std 0.02, seed 7)": (
        lambda: _case1(freq_ratio=random_mistuning(12, 0.02, 7).freq_ratio), (1.0,)),
    "case-1 geometry, 12 random frequencies (std 0.02, seed 8)": (
        lambda: _case1(freq_ratio=random_mistuning(12, 0.02, 8).freq_ratio), (1.0,)),
    # two modes astride the -30 deg crossing: the cut between them (plan.cut_leans)
    "case-1 geometry, 12 random frequencies (std 0.02, seed 9)": (
        lambda: _case1(freq_ratio=random_mistuning(12, 0.02, 9).freq_ratio), (1.0,)),
    "M 1.25, stagger 55, gap 0.9, x0 0.4 (case-1 structure)": (
        lambda: Rotor(Cascade(1.25, 55.0, 0.9, 0.4), Rotor.paper(1).structure, name="m125"),
        (0.8, 1.0)),
    "case-1 geometry, mu 100, g 0.002": (
        lambda: _case1(mass_ratio=np.full(12, 100.0), damping=np.full(12, 0.002)), (1.0,)),
}
IDENT_ORDERS = (24, 32, 48)         # identification orders compared with the default
ANOTHER_FIT_ORDERS = (64, 96, 128)  # extra poles of the other fits of a mode's record
                                    # (_another_fit keeps the closest)
IDENT_COLUMNS = (200, 400)          # Hankel widths compared with the default
ROUNDING = 1e-15                    # relative perturbation of the record: identification's
                                    # sensitivity to rounding
ACCEPTANCE_K = (0.9, 1.0, 1.1, 1.2)  # the flow speeds of the acceptance; the others are checks
ACCEPTANCE_K_BENDING = (0.9, 1.0, 1.1)
COMMAND = ".venv/bin/python -m bench.verify_timedomain"


def verify(rotor, k_ref, tables, bending=None):
    """One rotor at one k_ref; bending: (omega_h / omega_0, x_alpha) for a bending mode."""
    cascade, structure, n_blades = rotor.cascade, rotor.structure, rotor.n_blades
    dofs = 1 if bending is None else 2
    if bending is not None:
        structure = BendingTorsionStructure.from_torsion(structure, *bending)
    aero = tables.setdefault((cascade, n_blades, dofs), RotorAero(cascade, n_blades, dofs=dofs))
    n = structure.n_dofs
    t0 = time.perf_counter()
    sim = Simulator(structure, aero, k_ref, 0.05, workers=2)
    modes, model = sim.modes, sim.model
    exact = continued_roots(structure, aero, k_ref, aero_many=aero.many,
                            branch_points=resonance_crossings(cascade, n_blades, 0.5 * k_ref,
                                                              1.6 * k_ref))
    km = k_method(structure, aero, k_ref)
    j = match_modes(modes.p, modes.shapes, exact.p, exact.shapes)
    jk = match_modes(modes.p, modes.shapes, km.p, km.shapes)
    h0 = None if bending is None else 0.01 * float(np.sqrt(structure.inertia[0]
                                                           / structure.dof_mass[0]))
    sim.reset(pluck(n_blades, 0, 0.01, bending=h0))
    angle = np.concatenate([[sim.output()[:n]], sim.step(8000).positions])
    basis = modal_basis(structure, model.period, modes.shapes, modes.labels)   # as `run`
    band = mode_band(structure)            # what `detune-sim run` identifies with
    ident = {m.label: m for m in identify_decay(angle, 0.05, k_ref, basis, band=band)}
    # convergence of the identification in its model order (extra poles beyond the structural)
    by_order = {}
    model_d = dict(zip(modes.labels, modes.p.real))
    for order in IDENT_ORDERS:
        found = identify_decay(angle, 0.05, k_ref, basis, extra_order=order, band=band)
        by_order[str(order)] = max(abs(m.damping - model_d[m.label]) for m in found)
    by_columns = {}
    for width in IDENT_COLUMNS:
        found = identify_decay(angle, 0.05, k_ref, basis, band=band, columns=width)
        by_columns[str(width)] = max(abs(m.damping - model_d[m.label]) for m in found)
    noisy = angle * (1 + ROUNDING * np.random.default_rng(n_blades).standard_normal(angle.shape))
    perturbed = {m.label: m for m in identify_decay(noisy, 0.05, k_ref, basis, band=band)}
    worst = max(modes.labels, key=lambda lab: abs(ident[lab].damping - model_d[lab]))
    unresolved = None
    if abs(ident[worst].damping - model_d[worst]) > 1e-5:
        unresolved = _another_fit(model, modes, basis, angle, k_ref, worst)
        # the control: the same fits for the mode with the fewest model eigenvalues near it
        lam = model.eigenvalues()
        isolated = min(modes.labels, key=lambda lab: np.sum(
            abs(lam - modes.s[list(modes.labels).index(lab)]) < 0.02 * k_ref))
        unresolved["control"] = _another_fit(model, modes, basis, angle, k_ref, isolated)
    structural = set(np.round(modes.s, 9))
    others = [s for s in model.eigenvalues() if s.imag >= 0 and np.round(s, 9) not in structural]
    rows = []
    for i, lab in enumerate(modes.labels):
        e = j[i]
        rows.append({"label": lab, "d_model": modes.p[i].real, "nu_model": modes.p[i].imag,
                     "d_exact": exact.p[e].real, "nu_exact": exact.p[e].imag,
                     "exact_converged": bool(exact.converged[e]),
                     "exact_estimate": float(exact.estimate[e]),
                     "exact_method": exact.methods[e],
                     "d_pk": exact.p_pk[e].real, "nu_pk": exact.p_pk[e].imag,
                     "d_k_method": km.p[jk[i]].real, "nu_k_method": km.p[jk[i]].imag,
                     "d_identified": ident[lab].damping, "nu_identified": ident[lab].frequency})
    least = max(rows, key=lambda r: r["d_exact"])
    conv = [r for r in rows if r["exact_converged"]]
    out = {
        "case": rotor.paper_case(), "rotor": rotor.name, "blades": n_blades, "k_ref": k_ref,
        "n_states": model.n_states,
        **({} if bending is None else {"bending": {"f_h": bending[0], "x_alpha": bending[1]}}),
        "mode_selection": modes.selection,
        "poles_per_group": [g.n_poles for g in sim.fit.groups],
        "fit_max_error": sim.fit.max_error, "fit_held_out_error": sim.fit.held_out_error,
        "max_dd_converged": max(abs(r["d_model"] - r["d_exact"]) for r in conv),
        "max_dnu_converged": max(abs(r["nu_model"] - r["nu_exact"]) for r in conv),
        "unconverged": [r["label"] for r in rows if not r["exact_converged"]],
        "least_label": least["label"], "least_d_exact": least["d_exact"],
        "least_d_model": max(r["d_model"] for r in rows), "least_d_pk": max(r["d_pk"] for r in rows),
        "least_d_k_method": max(r["d_k_method"] for r in rows),
        "least_d_identified": max(r["d_identified"] for r in rows),
        "max_dd_identified_vs_model": max(abs(r["d_identified"] - r["d_model"]) for r in rows),
        "identified_by_extra_order": by_order,
        "identified_by_columns": by_columns,
        "identified_rounding_shift": max(abs(perturbed[r["label"]].damping - r["d_identified"])
                                         for r in rows),
        "identified_worst": worst, "identified_unresolved": unresolved,
        "max_dd_pk_vs_exact": max(abs(r["d_pk"] - r["d_exact"]) for r in rows),
        "max_re_nonstructural": max(s.real for s in others) / k_ref,
        "seconds": time.perf_counter() - t0, "modes": rows}
    tol = max(0.05 * abs(out["least_d_exact"]), 2e-5)
    out["least_ok"] = abs(out["least_d_model"] - out["least_d_exact"]) <= tol
    out["verdict_ok"] = (out["least_d_model"] > 0) == (out["least_d_pk"] > 0)
    out["all_modes_ok"] = out["max_dd_converged"] <= 1e-4 and out["max_dnu_converged"] <= 1e-4
    out["ident_ok"] = out["max_dd_identified_vs_model"] <= 1e-5 and \
        abs(out["least_d_identified"] - out["least_d_exact"]) <= tol
    return out


def _another_fit(model, modes, basis, angle, k_ref, label):
    """Whether the record determines the mode `label` to 1e-5 at all: in its (decimated) modal
    coordinate, the record's own accuracy (the stepped record against the eigen-expansion of the
    same model from the same initial state, relative 2-norm) and the closest of the fits with
    ANOTHER_FIT_ORDERS + 2 exponentials (pencil and Levenberg-Marquardt, as identify_decay's):
    its relative residual, and how far its pole nearest the mode lies from the model's.  A
    residual of the order of the record's accuracy with the pole far more than 1e-5 off:
    another sum of exponentials is the record about as well as the model is."""
    lam, vec = np.linalg.eig(model.a)
    x0 = np.zeros(model.n_states)
    x0[:model.n_dofs] = angle[0]                          # the pluck: displaced, at rest
    t = np.arange(angle.shape[0]) * 0.05
    amp = (model.c[:model.n_dofs] @ vec) * np.linalg.solve(vec, x0)
    expansion = (np.exp(np.outer(t, lam)) @ amp.T).real
    i = list(modes.labels).index(label)
    q, dt, _ = identify._coordinates(angle, 0.05, k_ref, basis)
    q_exp, _, _ = identify._coordinates(expansion, 0.05, k_ref, basis)
    col = basis.groups[[j for j, g in enumerate(basis.labels) if label in g][0]]
    y = q[:, col] / np.abs(q[:, col]).max()
    y_exp = q_exp[:, col] / np.abs(q[:, col]).max()
    accuracy = float(np.linalg.norm(y - y_exp) / np.linalg.norm(y))
    s_mode, best = modes.s[i], None
    for extra in ANOTHER_FIT_ORDERS:
        order = 2 * len(col) + extra
        _, vh = identify._hankel_svd(y, order, DECAY_HANKEL_COLUMNS)
        w = vh[:order].T
        s = np.log(np.linalg.eigvals(identify._lstsq(w[:-len(col)], w[len(col):]))) / dt
        s = s[np.isfinite(s)]
        s, err, _ = identify._refine(y, np.arange(y.shape[0]) * dt, s,
                                     np.array([np.argmin(abs(s - s_mode))]))
        fit = {"fit_poles": int(s.size),
               "fit_residual": float(np.linalg.norm(err) / np.linalg.norm(y)),
               "fit_dd": float((s[np.argmin(abs(s - s_mode))] - s_mode).real / k_ref)}
        if best is None or fit["fit_residual"] < best["fit_residual"]:
            best = fit
    return {"label": label, "record_accuracy": accuracy, **best,
            "model_eigenvalues_within_0.02": int(np.sum(abs(lam - s_mode) < 0.02 * k_ref))}


def _line(name, r):
    return (f"{name} k_ref {r['k_ref']}: {r['n_states']} states, max |dd| "
            f"{r['max_dd_converged']:.1e} |dnu| {r['max_dnu_converged']:.1e}, least "
            f"{r['least_d_model']:+.3e} vs exact {r['least_d_exact']:+.3e} (p-k "
            f"{r['least_d_pk']:+.3e}), ident {r['max_dd_identified_vs_model']:.1e}, unconverged "
            f"{r['unconverged']}, max Re aero {r['max_re_nonstructural']:+.1e}, "
            f"{r['seconds']:.0f} s")


def _ok(r) -> bool:
    return (r["least_ok"] and r["verdict_ok"] and r["all_modes_ok"] and r["ident_ok"]
            and r["max_re_nonstructural"] < 0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="1,2,3,4,5")
    ap.add_argument("--k", default="0.9,0.95,1.0,1.05,1.1,1.15,1.2")
    ap.add_argument("--rotors", action="store_true",
                    help="the rotors outside the paper (OFF_PAPER) instead of the cases")
    ap.add_argument("--bending", default=None, metavar="F_H,X_ALPHA",
                    help="add a bending mode omega_h / omega_0 = F_H with x_alpha = X_ALPHA")
    args = ap.parse_args(argv)
    tables, results = {}, []
    if args.rotors:
        for name, (build, ks) in OFF_PAPER.items():
            for k_ref in ks:
                r = verify(build(), k_ref, tables)
                r["description"] = name
                results.append(r)
                print(_line(name, r), flush=True)
        ROTOR_RESULTS.parent.mkdir(exist_ok=True)
        ROTOR_RESULTS.write_text(json.dumps({"command": f"{COMMAND} --rotors",
                                             "results": results}, indent=1, default=float))
        print(f"acceptance: {'met' if all(_ok(r) for r in results) else 'NOT met'}; "
              f"written {ROTOR_RESULTS}")
        return
    bending = None if args.bending is None else tuple(float(x) for x in args.bending.split(","))
    results_path = RESULTS if bending is None else RESULTS_BENDING
    accept_k = ACCEPTANCE_K if bending is None else ACCEPTANCE_K_BENDING
    for case in (int(c) for c in args.cases.split(",")):
        for k_ref in (float(k) for k in args.k.split(",")):
            r = verify(Rotor.paper(case), k_ref, tables, bending)
            results.append(r)
            print(_line(f"case {case}", r), flush=True)
    extra = "" if bending is None else f" --bending {args.bending}"
    command = f"{COMMAND}{extra} --cases {args.cases} --k {args.k}"
    results_path.parent.mkdir(exist_ok=True)
    results_path.write_text(json.dumps({"command": command,
                                        "identify_extra_order": DECAY_EXTRA_ORDER,
                                        "identify_columns": DECAY_HANKEL_COLUMNS,
                                        "rounding": ROUNDING,
                                        "acceptance_k": list(accept_k),
                                        **({} if bending is None else
                                           {"bending": {"f_h": bending[0],
                                                        "x_alpha": bending[1]}}),
                                        "results": results}, indent=1, default=float))
    ok = all(_ok(r) for r in results if any(abs(r["k_ref"] - k) < 1e-9 for k in accept_k))
    print(f"acceptance (k_ref {', '.join(map(str, accept_k))}): "
          f"{'met' if ok else 'NOT met'}; written {results_path}")
    print(f"reproduce: {command}")


if __name__ == "__main__":
    main()
