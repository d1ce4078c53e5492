"""Render the generated tables of README.md and docs/*.md from the JSON files of bench/results/.

A table lives between ``<!-- BEGIN name -->`` and ``<!-- END name -->``; each name
has a renderer below reading one results file (written by the verification run or `make bench`).
A missing results file leaves its table as it is.  The paper comparison is rendered from
logs/reproduce.json (written by `make run`), copied to bench/results/reproduce.json so that the
rendered numbers stay traceable in the repository.

    .venv/bin/python -m bench.readme            # rewrite README.md in place
    .venv/bin/python -m bench.readme --check    # exit 1 if README.md is not up to date
"""
import argparse
import json
from pathlib import Path
import re
import sys

ROOT = Path(__file__).parent.parent
RESULTS = Path(__file__).parent / "results"


def _load(name):
    path = RESULTS / name
    return json.loads(path.read_text()) if path.exists() else None


def paper_comparison():
    logs = ROOT / "logs" / "reproduce.json"
    if logs.exists():
        RESULTS.mkdir(exist_ok=True)
        (RESULTS / "reproduce.json").write_text(logs.read_text())
    data = _load("reproduce.json")
    if data is None:
        return None
    out = []
    for run in data["runs"]:
        out += [f"**{run['parameters']['label']}**", "",
                "| the paper says | paper | model | verdict |", "|---|---|---|---|"]
        for r in run["comparison"]:
            out.append(f"| {r['claim']} | {r['paper']} | {r['model']} | {r['verdict']} |")
        out.append("")
    out.append("Generated from `logs/reproduce.json` (`make run`, i.e. `detune-sim reproduce "
               "--sensitivity`).")
    return "\n".join(out)


def timedomain_verification(name="timedomain_verification.json"):
    data = _load(name)
    if data is None:
        return None
    rows = ["| case | k_ref | states | fit error | max \\|dd\\|, \\|dnu\\| (all modes) | least-stable d: model / exact / p-k / k-method | identified (400 tau pluck) max \\|dd\\| vs model | ref. not converged | max Re s/k_ref, aerodynamic |",
            "|---|---|---|---|---|---|---|---|---|"]
    accept_k = data.get("acceptance_k")

    def in_acceptance(r):
        return accept_k is None or any(abs(r["k_ref"] - k) < 1e-9 for k in accept_k)

    def passed(r):
        return (r["least_ok"] and r["verdict_ok"] and r["all_modes_ok"] and r["ident_ok"]
                and r["max_re_nonstructural"] < 0)

    for r in data["results"]:
        rows.append(
            f"| {r['case']} | {r['k_ref']:.2f} | {r['n_states']} | {r['fit_max_error']:.1e} | "
            f"{r['max_dd_converged']:.1e}, {r['max_dnu_converged']:.1e} | "
            f"{r['least_d_model']:+.3e} / {r['least_d_exact']:+.3e} / {r['least_d_pk']:+.3e} / "
            f"{r['least_d_k_method']:+.3e} | {r['max_dd_identified_vs_model']:.1e} | "
            f"{', '.join(r['unconverged']) or '-'} | {r['max_re_nonstructural']:+.1e} |")
    ok = all(passed(r) for r in data["results"] if in_acceptance(r))
    between = [r for r in data["results"] if not in_acceptance(r)]
    DECAY_EXTRA_ORDER = data.get("identify_extra_order")
    orders = sorted({int(o) for r in data["results"]
                     for o in r.get("identified_by_extra_order", {})} | {DECAY_EXTRA_ORDER})
    if DECAY_EXTRA_ORDER is not None and len(orders) > 1:
        worst = {o: max(r["max_dd_identified_vs_model"] if o == DECAY_EXTRA_ORDER
                        else r["identified_by_extra_order"][str(o)] for r in data["results"])
                 for o in orders}
        hard = max(data["results"], key=lambda r: r["max_dd_identified_vs_model"])
        rows.append("")
        rows.append("Identification against its model order (extra poles beyond the structural "
                    f"ones; the default is {DECAY_EXTRA_ORDER}), max |dd| vs the model over the "
                    f"{len(data['results'])} runs, and for the hardest one (case {hard['case']}, "
                    f"k_ref {hard['k_ref']:.2f}):")
        rows.append("")
        rows.append("| extra order | " + " | ".join(str(o) for o in orders) + " |")
        rows.append("|---|" + "---|" * len(orders))
        rows.append("| all runs | " + " | ".join(f"{worst[o]:.1e}" for o in orders) + " |")
        rows.append(f"| case {hard['case']}, k_ref {hard['k_ref']:.2f} | " + " | ".join(
            f"{(hard['max_dd_identified_vs_model'] if o == DECAY_EXTRA_ORDER else hard['identified_by_extra_order'][str(o)]):.1e}"
            for o in orders) + " |")
    width = data.get("identify_columns")
    widths = sorted({int(w) for r in data["results"] for w in r.get("identified_by_columns", {})}
                    | ({width} if width else set()))
    if width and len(widths) > 1:
        def at(r, w):
            return (r["max_dd_identified_vs_model"] if w == width
                    else r["identified_by_columns"][str(w)])
        hard = max(data["results"], key=lambda r: r["max_dd_identified_vs_model"])
        shift = max(r["identified_rounding_shift"] for r in data["results"])
        rows += ["", f"Identification against the width of its Hankel matrix (the default is "
                 f"{width}), max |dd| vs the model; and how far the identified d move when the "
                 f"record is multiplied by 1 + {data['rounding']:g} x white noise (rounding): "
                 f"at most {shift:.1e} over the {len(data['results'])} runs.", "",
                 "| Hankel width | " + " | ".join(str(w) for w in widths) + " |",
                 "|---|" + "---|" * len(widths),
                 "| all runs | " + " | ".join(f"{max(at(r, w) for r in data['results']):.1e}"
                                             for w in widths) + " |",
                 f"| case {hard['case']}, k_ref {hard['k_ref']:.2f} | "
                 + " | ".join(f"{at(hard, w):.1e}" for w in widths) + " |"]
    rows.append("")
    where = ("" if accept_k is None else
             f" at k_ref = {', '.join(f'{k:g}' for k in accept_k)}")
    rows.append(f"Acceptance{where} (every converged mode within 1e-4, least-stable within "
                f"max(5 % |d|, 2e-5) of the exact root, the verdict of p-k, identification within "
                f"1e-5 of the model, no unstable aerodynamic eigenvalue): "
                f"**{'met' if ok else 'NOT met'}**.")
    if between:
        ks = sorted({r["k_ref"] for r in between})
        failed = [f"case {r['case']} at {r['k_ref']:g}" for r in between if not passed(r)]
        rows.append(f"Between them (k_ref = {', '.join(f'{k:g}' for k in ks)}): every mode within "
                    f"{max(r['max_dd_converged'] for r in between):.1e} in d and "
                    f"{max(r['max_dnu_converged'] for r in between):.1e} in nu, identification "
                    f"within {max(r['max_dd_identified_vs_model'] for r in between):.1e}; "
                    + (f"the same criteria fail for {', '.join(failed)}." if failed
                       else "the same criteria hold."))
    rows.append(f"Generated by `{data['command']}`.")
    return "\n".join(rows)


def timedomain_summary():
    """README: the five cases at k_ref = 1 (least-stable d by each method) and the worst mode
    over the four flow speeds of the verification run."""
    data = _load("timedomain_verification.json")
    if data is None:
        return None
    rows = ["| case | least-stable d at k_ref = 1: time-domain model | exact continued root | p-k | k-method (eq. 8) | identified | k_ref 0.9-1.2 (steps of 0.05), every mode with a converged reference: max \\|d model - d exact\\| |",
            "|---|---|---|---|---|---|---|"]
    for case in sorted({r["case"] for r in data["results"]}):
        runs = [r for r in data["results"] if r["case"] == case]
        at1 = [r for r in runs if abs(r["k_ref"] - 1.0) < 1e-9]
        if not at1:
            continue
        r = at1[0]
        rows.append(f"| {case} | {r['least_d_model']:+.3e} | {r['least_d_exact']:+.3e} | "
                    f"{r['least_d_pk']:+.3e} | {r['least_d_k_method']:+.3e} | "
                    f"{r['least_d_identified']:+.3e} | "
                    f"{max(x['max_dd_converged'] for x in runs):.1e} |")
    rows.append("")
    rows.append(f"Generated by `{data['command']}` (the full table: "
                "[docs/verification.md](docs/verification.md)).")
    return "\n".join(rows)


def timedomain_speed():
    data = _load("timedomain.json")
    if data is None:
        return None
    rows = ["| case | states | fit from cached tables (s) | planned model from the fit cache (s) | model build (s) | free, dense stepper (blade-steps/s) | free, block stepper | white noise | mistuned rotor (dense) | step(1) dense / block (us) | identify 8000 samples (s) |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["cases"]:
        cached = f"{r['plan_cached_s']:.3f}" if "plan_cached_s" in r else "-"
        rows.append(f"| {r['case']} | {r['states']} | {r['fit_s']:.3f} | {cached} | {r['build_s']:.3f} | "
                    f"{r['free_blade_steps_per_s']:.2e} | {r['block_blade_steps_per_s']:.2e} | "
                    f"{r['noise_blade_steps_per_s']:.2e} | "
                    f"{r['dense_blade_steps_per_s']:.2e} ({r['dense_states']} states) | "
                    f"{r['stream_step1_us']:.0f} / {r['block_step1_us']:.0f} | "
                    f"{r['identify_8000_s']:.2f} |")
    p, node = data["planner"], data.get("node", {})
    rows.append("")
    start = ("" if "cold" not in node else
             f"ROS node start to its first /blade_states message (case 5): "
             f"{node['cold']['seconds']:.1f} s cold, {node['warm']['seconds']:.2f} s cached. ")
    rows.append(f"ROS node model planning (case 1, fresh processes): {p['cold']['seconds']:.1f} s "
                f"with an empty cache, {p['warm']['seconds']:.2f} s with its tables and fit cached. "
                f"{start}"
                f"Generated by `{data['command']}` ({data['cpu_count']} cores).")
    return "\n".join(rows)


def aero_speed():
    data = _load("aero.json")
    if data is None:
        return None
    rows = ["| what | code | cold (ms) | warm (ms) | error (of max \\|C_M\\|) |", "|---|---|---|---|---|"]
    for r in data["rows"]:
        code = "this version" if r["code"] == "current" else f"before ({r['code']})"
        rows.append(f"| {r['label']} | {code} | {r['cold_ms']:.1f} | {r['warm_ms']:.1f} | "
                    f"{r['error']:.1e} |")
    for r in data.get("motion_cost_ratios", []):
        rows += ["", f"{r['label']}: **{r['warm']:.2f}x** the pitch solve warm, "
                 f"{r['cold']:.2f}x cold (CPU warm {r['warm_cpu']:.2f}x), measured in the same run."]
    ks = sorted({e["k"] for e in data.get("errors_by_k", [])})
    if ks:
        rows += ["", "| preset | motion | " + " | ".join(f"uniform, k = {k:g}" for k in ks) + " | "
                 + " | ".join(f"alternate, k = {k:g}" for k in ks) + " |",
                 "|---|---|" + "---|" * (2 * len(ks))]
        labels = {"default_fixed_100_cells": "default with 100 cells and 80 periods at every k "
                                             "(before)"}
        for motion, key in (("pitch", "errors"), ("plunge", "errors_plunge")):
            by = {(e["case"], e["k"]): e.get(key, {}) for e in data["errors_by_k"]}
            if not any(by.values()):
                continue
            for name in ("fast", "default", "fine", "default_fixed_100_cells"):
                cells = [f"{by[(c, k)][name]:.1e}" if name in by.get((c, k), {}) else "-"
                         for c in ("uniform", "pair") for k in ks]
                rows.append(f"| {labels.get(name, name)} | {motion} | " + " | ".join(cells) + " |")
        rows += ["", "Error across k (alternate: spacing detuning 13.3 %), no timing: max |C_M - "
                 "C_M(reference)| / max |C_M| of pitch (C_M,alpha) and plunge (C_M,h) from one "
                 "solve; every preset at k, whose cells grow as 1.2 k above k = 1 and whose "
                 "periods and tail window grow as 0.3 / k below k = 0.3, with the hydrodynamic "
                 "tail (`Discretisation.preset(name, k)`), and the default's 100 cells and 80 "
                 "periods kept at every k.  Reference below k = 0.3: 320 x 0.3 / k periods."]
    m = data["machine"]
    rows += ["", f"{data['what']}; error against {data['reference']['cells']} cells / "
             f"{data['reference']['periods']} periods; medians of {data['samples']} fresh "
             f"processes on {m['cpus']} cores (load {m['loadavg_start'][0]:.1f}). Generated by "
             f"`{data['command']}`."]
    return "\n".join(rows)


def plunge_verification():
    data = _load("plunge.json")
    if data is None:
        return None
    rows = ["Isolated plate: the solver with the neighbours switched off against the "
            "Garrick-Rubinow closed form (`aero/isolated.py`), errors of |C_L,h|:", "",
            "| M, k, x0 | " + " | ".join(f"{c} cells" for c in
                                         sorted({r["cells"] for r in data["isolated"]})) + " |",
            "|---|" + "---|" * len({r["cells"] for r in data["isolated"]})]
    cases = []
    for r in data["isolated"]:
        if (r["mach"], r["k"], r["x0"]) not in cases:
            cases.append((r["mach"], r["k"], r["x0"]))
    for case in cases:
        sel = [r for r in data["isolated"] if (r["mach"], r["k"], r["x0"]) == case]
        rows.append(f"| {case[0]:g}, {case[1]:g}, {case[2]:g} | " + " | ".join(
            f"C_L,h {r['cl_error']:.1e}, C_M,h {r['cm_error']:.1e}" for r in sel) + " |")
    lf = data["low_frequency"]
    rows += ["", "Closed form at low k: |C_L,h / (-4 i k / beta) - 1| = " + ", ".join(
        f"{r['relative_to_limit']:.1e} (M = {r['mach']:g}, k = {r['k']:g})" for r in lf)
        + "; with the correction -2 k^2 / beta^3: at most "
        f"{max(r['relative_to_limit_and_correction'] for r in lf if r['k'] <= 1e-3):.1e} "
        "for k <= 1e-3.", "",
        "Linearity, plunge = (pitch about 0.1 - pitch about 0.8) / (0.1 - 0.8) with the moments "
        "about x0 (exact for the discretised equation), max residual over the 12-blade rotor's "
        "phases / max |C_h|: " + ", ".join(
            f"{r['geometry']} k = {r['k']:g}: C_L {r['cl']:.0e}, C_M {r['cm']:.0e}"
            for r in data["linearity"]) + ".", ""]
    rows += ["| geometry | study | cells | periods | C_L,h | C_M,h | C_L,alpha | C_M,alpha |",
             "|---|---|---|---|---|---|---|---|"]
    for r in data["convergence"]:
        e = r["errors"]
        rows.append(f"| {r['geometry']} | {r['study']} | {r['cells']} | {r['periods']} | "
                    f"{e['cl_plunge']:.1e} | {e['cm_plunge']:.1e} | {e['cl_pitch']:.1e} | "
                    f"{e['cm_pitch']:.1e} |")
    cr, pr = data["cell_reference"], data["period_reference"]
    rows += ["", f"Convergence: max |dC| / max |C| over the 12 phases of a 12-blade rotor, M = "
             f"1.15, k = 1, default geometry (alternate: spacing detuning 13.3 %), plunge and "
             f"pitch from the same solves; cells against {cr['cells']} cells ({cr['periods']} "
             f"periods, whole jump closure, du = {cr['du']:g}), periods against "
             f"{pr['periods']} periods ({pr['cells']} cells). Generated by `{data['command']}`."]
    return "\n".join(rows)


def telemetry_speed():
    data = _load("telemetry.json")
    if data is None:
        return None
    rows = ["| compression | writer | msg/s (wall) | msg/s per CPU-second | x mcap's Writer (same run) | target |",
            "|---|---|---|---|---|---|"]
    bare = {r["compression"]: r["msg_per_s"] for r in data["rows"] if r["writer"] == "bare"}
    for r in data["rows"]:
        who = {"bare": "mcap's own Writer", "ours": ("detune_sim (this version, zstd at mcap's level 3: its bytes)" if r["compression"] == "zstd" else "detune_sim (this version)"),
               "run": "detune_sim at `detune-sim run`'s zstd level 1 (same ratio)",
               "baseline": f"detune_sim before ({r['code']})",
               "rrd": "Rerun .rrd (rerun-sdk), for comparison"}.get(r["writer"], r["writer"])
        target = f"{r['target_msg_per_s']:.3g}" if r.get("target_msg_per_s") else "-"
        ratio = (f"{r['msg_per_s'] / bare[r['compression']]:.2f}"
                 if r["writer"] not in ("rrd",) and r["compression"] in bare else "-")
        rows.append(f"| {r['compression']} | {who} | {r['msg_per_s']:.3g} | "
                    f"{r['msg_per_cpu_s']:.3g} | {ratio} | {target} |")
    m = data["machine"]
    rows += ["", f"{data['what']}; medians of {data['samples']} fresh processes on {m['cpus']} "
             f"cores (load {m['loadavg_start'][0]:.1f}). Generated by `{data['command']}`."]
    return "\n".join(rows)


def studies_speed():
    data = _load("studies.json")
    if data is None:
        return None
    s, setup, m = data["summary"], data["setup"], data["machine"]
    rows = ["| what | value | target |", "|---|---|---|",
            f"| serial numpy loop (samples/s) | {s['samples_per_s']['serial']:.0f} | - |",
            f"| Dask, 1 local worker (samples/s) | {s['samples_per_s']['dask1']:.0f} "
            f"({s['dask1_over_serial']:.2f} of serial) | within 10 % of serial |",
            f"| Dask, 2 local workers (samples/s) | {s['samples_per_s']['dask2']:.0f} "
            f"(scaling efficiency {s['scaling_efficiency_2_workers']:.2f}) | >= 0.85 |",
            f"| study map, 2 workers, cold table cache (points/min) | "
            f"{s['map_points_per_minute_2_workers']:.0f} | - |"]
    rows += ["", f"Case {setup['case']}, k {setup['k']}, sigma {setup['sigma']}, "
             f"{setup['samples_per_sigma']} samples each; medians of {setup['repeats']} fresh "
             f"processes on {m['cpus']} cores (load {m['loadavg_start'][0]:.1f} at the start). "
             f"Generated by `{setup['command']}`."]
    estimate = s.get("estimate_100_nodes", {}).get("text")
    if estimate:
        rows += ["", "Estimate for a large cluster, from these per-task costs: " + estimate]
    return "\n".join(rows)


def cli_speed():
    data = _load("cli.json")
    if data is None:
        return None
    rows = ["| command | seconds | target |", "|---|---|---|"]
    for r in data["rows"]:
        target = f"<= {r['target_s']:g} s" if r.get("target_s") else "-"
        rows.append(f"| {r['what']} | {r['seconds']:.3f} | {target} |")
    floor = [r for r in data["rows"] if r["what"].startswith("floor")]
    note = ""
    if floor:
        own = data["rows"][0]["seconds"] - floor[0]["seconds"]
        note = (f" `detune-sim aero` spends {1e3 * own:.0f} ms beyond the imports it cannot do "
                f"without (parsing, the solve, the output).")
    rows += ["", f"Medians of fresh processes on {data['cpus']} cores (load "
             f"{data['loadavg'][0]:.1f}).{note} Generated by `{data['command']}`."]
    return "\n".join(rows)


def run_setup():
    data = _load("setup.json")
    if data is None:
        return None
    by = {}
    for r in data["rows"]:
        by.setdefault(r["case"], {})[r["what"]] = r
    rows = ["| case | states | cold (s) | tables cached, fit planned (s) | tables and fit cached (s) "
            "| import of detune_sim.run (s) |", "|---|---|---|---|---|---|"]
    for case, r in sorted(by.items()):
        rows.append(f"| {case} | {r['cold']['states']} | {r['cold']['prepare_s']:.2f} | "
                    f"{r['tables cached']['prepare_s']:.2f} | {r['cached']['prepare_s']:.2f} | "
                    f"{r['cached']['import_s']:.2f} |")
    rows.append("| target | | <= 2 | - | <= 0.3 | - |")
    rows += ["", f"`run.prepare` (tables, planned fit with its stability check, model, "
             f"discretisation) in fresh processes at k = 1, medians, on {data['cpus']} cores "
             f"(load {data['loadavg'][0]:.1f}). Generated by `{data['command']}`."]
    return "\n".join(rows)


def rotor_verification():
    data = _load("rotor_verification.json")
    if data is None:
        return None
    rows = ["| rotor | blades | k_ref | states | max \\|dd\\|, \\|dnu\\| model vs exact (converged) "
            "| least-stable d: model / exact / p-k | identified (400 tau) max \\|dd\\| vs model "
            "| ref. not converged | criteria |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["results"]:
        ok = (r["least_ok"] and r["verdict_ok"] and r["all_modes_ok"] and r["ident_ok"]
              and r["max_re_nonstructural"] < 0)
        rows.append(
            f"| {r['description']} | {r['blades']} | {r['k_ref']:g} | {r['n_states']} | "
            f"{r['max_dd_converged']:.1e}, {r['max_dnu_converged']:.1e} | "
            f"{r['least_d_model']:+.3e} / {r['least_d_exact']:+.3e} / {r['least_d_pk']:+.3e} | "
            f"{r['max_dd_identified_vs_model']:.1e} | {', '.join(r['unconverged']) or '-'} | "
            f"{'met' if ok else 'NOT met'} |")
    rows += ["", "Criteria: every mode with a converged reference within 1e-4 in d and nu, the "
             "least stable within max(5 %, 2e-5), the verdict of p-k, the identification within "
             f"1e-5 of the model, no unstable aerodynamic eigenvalue. Generated by "
             f"`{data['command']}`."]
    doubts = [r for r in data["results"] if r.get("identified_unresolved")]
    if doubts:
        rows += ["", "Where the identification is not met: what the record determines. In the worst "
                 "mode's modal coordinate, the record's own accuracy (the stepped record against "
                 "the eigen-expansion of the same model, relative 2-norm) and the closest of "
                 "other fits of 66, 98 and 130 exponentials: its residual and how far its pole "
                 "lies from the model's. A fit about as close to the record as the model's own "
                 "expansion, with the pole that far off, means that no identification from "
                 "this record can separate the mode from the model's eigenvalues around it "
                 "(the poles of the branch cut at the acoustic-resonance crossing beside it). "
                 "The control: the same fits for the rotor's mode with the fewest model "
                 "eigenvalues near it, whose pole the record pins:",
                 "", "| rotor | k_ref | mode | model eigenvalues within 0.02 | record accuracy "
                 "| other fit: residual | its pole off in d | identified off in d |",
                 "|---|---|---|---|---|---|---|---|"]
        for r in doubts:
            for u in (r["identified_unresolved"], r["identified_unresolved"]["control"]):
                m = next(x for x in r["modes"] if x["label"] == u["label"])
                rows.append(f"| {r['description']} | {r['k_ref']:g} | {u['label']}"
                            f"{'' if 'control' in u else ' (control)'} | "
                            f"{u['model_eigenvalues_within_0.02']} | {u['record_accuracy']:.1e} | "
                            f"{u['fit_residual']:.1e} | {u['fit_dd']:.1e} | "
                            f"{m['d_identified'] - m['d_model']:.1e} |")
    return "\n".join(rows)


def rotors_speed():
    data = _load("rotors.json")
    if data is None:
        return None
    g = data["geometry"]
    rows = ["| what | measured | target |", "|---|---|---|"]
    for name, value in data["rows"].items():
        rows.append(f"| {name} | {value:.3g} | <= {data['targets'][name]:g} |")
    rows += ["", f"A geometry the cache has never seen (M {g['mach']}, stagger {g['stagger_deg']}, "
             f"gap {g['gap']}, x0 {g['x0']}; alternate: d = 0.1), 150 mass ratio, tuned; medians "
             f"of fresh processes on {data['cpus']} cores (load {data['loadavg_start'][0]:.1f} at "
             f"the start, {data['loadavg_end'][0]:.1f} at the end). Generated by "
             f"`{data['command']}`."]
    return "\n".join(rows)


def ros_node_speed():
    data = _load("ros.json")
    if data is None or not data.get("node"):
        return None
    rows = ["| requested real-time factor | achieved (median) | publish rate (Hz) | load "
            "(fraction of wall time in ticks) | keeps up |", "|---|---|---|---|---|"]
    for r in data["node"]:
        rows.append(f"| {r['requested_rtf']:g} | {r['rtf']:.4g} | {r['rate_hz']:.1f} / "
                    f"{r['requested_rate_hz']:g} | {r['load']:.3f} | "
                    f"{'yes' if r['keeps_up'] else 'no'} |")
    kept = [r["requested_rtf"] for r in data["node"] if r["keeps_up"]]
    rate = data["node"][0]["requested_rate_hz"]
    limit = data.get("rtf_limit")
    at_limit = (f", which is the parameter's upper limit" if kept and limit is not None
                and max(kept) >= limit else "")
    rows += ["", f"Sustainable real-time factor at {rate:g} Hz: {max(kept) if kept else 0:g} "
             f"(the largest tried that the node keeps to within {data['keep_up']:.0%}"
             f"{at_limit}); paper "
             f"case {data['node_case']}, {data['node'][0]['repeats']} fresh processes per row, "
             f"{data['cpus']} cores (load {data['loadavg'][0]:.1f}). Generated by "
             f"`{data['command']}`."]
    return "\n".join(rows)


def exit_statuses():
    """Rendered from detune_sim.errors (the exit statuses the commands return)."""
    sys.path.insert(0, str(ROOT))
    from detune_sim import errors
    return errors.markdown_table() + "\n\nGenerated from `detune_sim/errors.py` by `python -m bench.readme`."


def _fmt_intervals(iv):
    return ", ".join(f"{a:.3f}-{b:.3f}" for a, b in iv) or "stable"


def bending_verification():
    data = _load("bending_verification.json")
    if data is None:
        return None
    f_h = data["limits"][0]["f_h"]
    rows = ["omega_h -> infinity: max \\|p - p(torsion only)\\| of the torsion modes (k_ref = 1, "
            "g_h = 0):", "",
            "| aerodynamics | method | x_alpha | " + " | ".join(f"omega_h / omega_0 = {f:g}"
                                                          for f in f_h) + " |",
            "|---|---|---|" + "---|" * len(f_h)]
    for r in data["limits"]:
        rows.append(f"| {r['aero']} | {r['method']} | {r['x_alpha']:g} | "
                    + " | ".join(f"{e:.1e}" for e in r["error"]) + " |")
    dec = data["decoupling"]
    rows += ["", "Aerodynamic cross terms C_L,alpha and C_M,h removed, x_alpha = 0: every mode "
             "equals the torsion-only or the plunge-only problem's to "
             f"{max(r['max_relative'] for r in dec):.1e} (relative; "
             + ", ".join(f"{r['aero']} {r['method']}" for r in dec) + ").", "",
             f"Isolated plate ({data['isolated_structure']}): flutter boundary k_ref = "
             "omega_alpha c / U and frequency nu = omega / omega_alpha by the library (p-k on a "
             "one-blade BendingTorsionStructure with aero.isolated's Garrick-Rubinow "
             "coefficients), by the independent calculation (the potential integrated anew, "
             "the 2 x 2 frequency equation by the quadratic formula) and by first-order piston "
             "theory (exact quadratic eigenvalue problem):", "",
             "| M | mu | k_ref (library) | k_ref (independent) | rel. difference (k_ref, nu) | "
             "k_ref (piston theory) | library p-k on piston theory vs exact | GR / piston - 1 "
             "| (GR / piston - 1) M^2 |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["isolated"]:
        rows.append(f"| {r['mach']:g} | {r['mu']:.4g} | {r['k_ref']:.10f} | "
                    f"{r['k_ref_independent']:.10f} | {r['rel_k']:.1e}, {r['rel_nu']:.1e} | "
                    f"{r['k_ref_piston']:.10f} | {r['rel_piston_library']:.1e} | "
                    f"{r['gr_over_piston']:.3e} | {r['gr_over_piston_m2']:.4f} |")
    rows += ["", f"Generated by `{data['command']}` ({data['seconds']:.0f} s)."]
    return "\n".join(rows)


def bending_cost():
    data = _load("bending_cost.json")
    if data is None:
        return None
    rows = ["| case | model | states | planned fit from cached tables (s) | planned model from "
            "the fit cache (s) | Simulator (model + discretisation, s) | stepping (blade-steps/s) "
            "| identify 8000 samples (s) | table per k (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        for name in ("torsion", "bending"):
            m = r[name]
            rows.append(f"| {r['case']} | {name} | {m['states']} | {m['plan_s']:.2f} | "
                        f"{m['cached_s']:.3f} | {m['stepper_s']:.3f} | "
                        f"{m['blade_steps_per_s']:.2e} | {m['identify_s']:.2f} | "
                        f"{m['table_s_per_k']:.3f} |")
        q = r["ratio"]
        rows.append(f"| {r['case']} | **ratio** | {q['states']:.2f} | {q['plan_s']:.2f} | "
                    f"{q['cached_s']:.2f} | {q['stepper_s']:.2f} | {1 / q['steps_s']:.2f} | "
                    f"{q['identify_s']:.2f} | {q['table_s_per_k']:.2f} |")
    b = data["bending"]
    rows += ["", f"Bending mode omega_h / omega_0 = {b['f_h']:g}, x_alpha = {b['x_alpha']:g}, "
             f"k_ref = 1, SWEEP_DISC tables; medians of {len(data['rows'][0]['torsion']['samples'])} "
             f"fresh processes per model, torsion and bending alternating, ratios bending / "
             f"torsion from the same run (stepping: the rate's ratio); {data['steps']} steps; "
             f"{data['cpus']} cores, load {data['loadavg_start'][0]:.1f} at the start, "
             f"{data['loadavg_end'][0]:.1f} at the end. Generated by `{data['command']}`."]
    return "\n".join(rows)


def bending_study():
    data = _load("bending.json")
    if data is None:
        return None
    res, freqs, xs = data["results"], data["freqs"], data["x_alphas"]

    def get(case, f, x):
        return next(r for r in res if r["case"] == case and r["f_h"] == f and r["x_alpha"] == x)

    cases = sorted({r["case"] for r in res})
    k0, k1, dk = data["k_ref"]
    head = "| case | x_alpha | torsion only | " + " | ".join(
        f"omega_h / omega_alpha = {f:g}" for f in freqs) + " |"
    line = "|---|---|---|" + "---|" * len(freqs)
    rows = [f"Largest least-stable p-k damping d over k_ref = {k0:g}..{k1:g} (> 0: flutter at "
            "some flow speed; the smaller, the larger the margin), and where:", "", head, line]
    for case in cases:
        ref = get(case, None, None)
        for x in xs:
            rows.append(f"| {case} | {x:g} | {ref['d_max']:+.2e} ({ref['d_max_at']:.3f}) | "
                        + " | ".join(f"{get(case, f, x)['d_max']:+.2e} ({get(case, f, x)['d_max_at']:.3f})"
                                     for f in freqs) + " |")
    rows += ["", "Unstable ranges of k_ref = omega_0 c / U (p-k, edges interpolated on the "
             f"{dk:g} grid):", "", head, line]
    for case in cases:
        ref = get(case, None, None)
        for x in xs:
            rows.append(f"| {case} | {x:g} | {_fmt_intervals(ref['unstable'])} | "
                        + " | ".join(_fmt_intervals(get(case, f, x)["unstable"]) for f in freqs)
                        + " |")
    rows += ["", "Benefit of detuning, d_max(case 1) - d_max(case) with the same bending mode "
             "(> 0: the detuned rotor has the larger margin):", "", head, line]
    for case in cases[1:]:
        ref = get(case, None, None)
        for x in xs:
            rows.append(f"| {case} | {x:g} | {ref['benefit_d_max']:+.2e} | "
                        + " | ".join(f"{get(case, f, x)['benefit_d_max']:+.2e}" for f in freqs)
                        + " |")
    checked = [r for r in res if "exact" in r]
    if checked:
        rows += ["", "At the p-k worst point, the least-stable mode by the exact continued root "
                 "(the time-domain model's eigenvalue) beside p-k's:", "",
                 "| case | omega_h / omega_alpha, x_alpha | k_ref | mode (exact) | d exact | d p-k |",
                 "|---|---|---|---|---|---|"]
        for r in checked:
            e = r["exact"]
            what = "torsion only" if r["f_h"] is None else f"{r['f_h']:g}, {r['x_alpha']:g}"
            rows.append(f"| {r['case']} | {what} | {e['k_ref']:.3f} | {e['mode']} | "
                        f"{e['d_exact']:+.2e}{'' if e['converged'] else ' (not converged)'} | "
                        f"{e['d_pk']:+.2e} |")
    gaps = sum(r["gaps"] for r in res)
    rows += ["", f"Least-stable mode at d_max, x_alpha = {xs[-1]:g}: " + "; ".join(
        f"case {c}: " + ", ".join(f"{f:g} {get(c, f, xs[-1])['d_max_mode'].split(', ')[-1]}"
                                  for f in freqs) for c in cases) + ".",
             "", f"{len(res)} rotors, {gaps} grid points where p-k did not converge (left out). "
             f"Generated by `{data['command']}` ({data['seconds']:.0f} s); figure "
             "docs/images/bending_study.png."]
    return "\n".join(rows)


TIP_FACTORS = (("probes", "probes", lambda v: f"{v} probes"),
               ("noise_um", "noise", lambda v: f"{v:g} um"),
               ("revolutions", "record", lambda v: f"R = {v}"))
TIP_RANGES = {"probes": lambda a, b: f"{a}-{b} probes", "noise_um": lambda a, b: f"{a:g}-{b:g} um",
              "revolutions": lambda a, b: f"R = {a}-{b}"}


def _tip_holds(factor, fmt, rows):
    """The values of a sweep where every seed is right, consecutive ones as ranges."""
    groups, cur = [], []
    for r in rows:
        if r["right"] == r["seeds"]:
            cur.append(r[factor])
        elif cur:
            groups.append(cur)
            cur = []
    if cur:
        groups.append(cur)
    return ", ".join(fmt(g[0]) if len(g) == 1 else TIP_RANGES[factor](g[0], g[-1])
                     for g in groups) or "none"


def _tip_errors(row, key):
    """Largest |error| over the seeds whose least-stable interblade phase is the model's."""
    errors = [abs(r[key]) for r in row["runs"] if r.get("ibpa_right")]
    return max(errors) if errors else None


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def _tip_ibpas(row):
    """The identified least-stable interblade phases of a point: '+150 (ND 5) x7, ...'."""
    seen = {}
    for r in row["runs"]:
        if "ibpa_deg" in r:
            key = (r["ibpa_deg"], r["nodal_diameter"])
            seen[key] = seen.get(key, 0) + 1
    return ", ".join(f"{a:+g} (ND {nd}) x{n}" for (a, nd), n in
                     sorted(seen.items(), key=lambda kv: -kv[1])) or "-"


def _tip_failures(row):
    """Why the seeds of a point that are not right fail, in a few words."""
    runs, n = row["runs"], len(row["runs"])
    none = sum("damping" not in r for r in runs)
    wrong = sum("damping" in r and not r["ibpa_right"] for r in runs)
    outside = sum(r["ibpa_right"] and not r["right"] for r in runs)
    flagged = sum(bool(r.get("ambiguous")) and not r["right"] for r in runs)
    why = [f"no mode identified in {none}" if none else "",
           f"ibpa wrong in {wrong}" + (f" ({flagged} flagged ambiguous)" if flagged else "")
           if wrong else "",
           f"d outside the tolerance in {outside}" if outside else ""]
    return f"{row['right']} of {n} right: " + ", ".join(w for w in why if w)


def _tip_waves(label, n_blades):
    """The travelling waves sigma (deg) and nodal diameters a model's mode label holds:
    'sigma=S' one wave, 'beta=B/..' (a pair group of a rotor of period 2) B / 2 and B / 2 + 180."""
    kind, _, rest = label.partition("=")
    phase = float(rest.split("/")[0])
    waves = [phase] if kind == "sigma" else [phase / 2, phase / 2 + 180.0]
    waves = [(w + 180.0) % 360.0 - 180.0 if (w + 180.0) % 360.0 else 180.0 for w in waves]
    return " and ".join(f"sigma = {w:+g} deg (ND {round(w * n_blades / 360.0):d})"
                        for w in waves)


def tiptiming_study():
    data = _load("tiptiming.json")
    if data is None:
        return None
    setup = data["setup"]
    base = setup["base"]
    verified = {}
    td = _load("timedomain_verification.json")
    for r in (td or {}).get("results", []):
        verified[(r["case"], round(r["k_ref"], 6))] = r["max_dd_converged"]
    out = []
    summary = []
    for name, case in data["cases"].items():
        m, nxt = case["model"], case["model"]["next"]
        dd = verified.get((case["case"], round(case["k_ref"], 6)))
        base_run = next(r for r in case["sweeps"]["noise_um"] if r["noise_um"] == 0.0)["runs"][0]
        out += [f"**Case {case['case']} at k = {case['k_ref']:g} ({name})**: the model's "
                f"least-stable mode {m['label']} "
                f"({_tip_waves(m['label'], setup['n_blades'])}), d = {m['damping']:+.3e}, "
                "omega/omega_0 = "
                f"{m['frequency']:.5f}; the next {nxt['label']}, d = {nxt['damping']:+.3e}, "
                f"{nxt['frequency']:.5f}"
                + (f" (the model's modes are within {dd:.1e} in d of the exact continued "
                   "roots: [verification](verification.md#time-domain-model-against-the-exact-"
                   "continued-roots))" if dd is not None else "")
                + f".  Tolerance on d: {case['tolerance']:.1e}.  Plucked on blade 0 with "
                f"{case['pluck_rad']:g} rad: the least-stable wave's tip amplitude goes from "
                f"{base_run['amplitude_start_um']:.3g} um to {base_run['amplitude_end_um']:.3g} "
                f"um over the first {base_run['revolutions']} revolutions (noise-free fit).", "",
                "| factor | value | right | ibpa right | identified least-stable ibpa "
                "(deg, nodal diameter) x seeds | omega/omega_0 (mean, ibpa right) | "
                "max \\|nu - nu_model\\| (ibpa right) | d (mean, ibpa right) | "
                "max \\|d - d_model\\| (ibpa right) | "
                "verdicts stable / unstable / none |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for factor, label, fmt in TIP_FACTORS:
            for r in case["sweeps"][factor]:
                v = r["verdicts"]
                out.append(
                    f"| {label} | {fmt(r[factor])} | {r['right']}/{r['seeds']} | "
                    f"{r['ibpa_right']}/{r['seeds']} | {_tip_ibpas(r)} | "
                    f"{_fmt(r['frequency_mean'], '.5f')} | "
                    f"{_fmt(_tip_errors(r, 'frequency_error'), '.1e')} | "
                    f"{_fmt(r['damping_mean'], '+.3e')} | "
                    f"{_fmt(_tip_errors(r, 'damping_error'), '.1e')} | "
                    f"{v.count(True)} / {v.count(False)} / {v.count(None)} |")
        margins = {r["probes"]: r["runs"][0].get("layout_margin")
                   for r in case["sweeps"]["probes"]}
        out += ["", "Layout margin (1 - max mu over the aliasing shifts; 0: the nodal diameter "
                "cannot be told): " + ", ".join(f"{p} probes {_fmt(x, '.3g')}"
                                               for p, x in margins.items())
                + f".  Gap in d to the next mode: {m['damping'] - nxt['damping']:.2e}.", ""]
        holds, fails = [], []
        for factor, label, fmt in TIP_FACTORS:
            rows = case["sweeps"][factor]
            holds.append(_tip_holds(factor, fmt, rows))
            fails += [f"{fmt(r[factor])}: {_tip_failures(r)}" for r in rows
                      if r["right"] < r["seeds"]]
        summary.append(f"- **Case {case['case']} ({name})**: every seed right at "
                       + "; ".join(holds) + ".  Where it fails: "
                       + ("; ".join(fails) if fails else "nowhere in the ranges studied") + ".")
    seeds = setup["seeds"]
    return "\n".join(
        [f"Base: {base['probes']} probes "
         f"({', '.join(f'{a:g}' for a in setup['layouts_deg'][str(base['probes'])])} deg), "
         f"{base['noise_um']:g} um of deflection noise plus {setup['jitter_us'] * 1e3:g} ns of "
         f"arrival jitter, R = {base['revolutions']} revolutions; one factor varied at a time, "
         f"{seeds} noise seeds per point.  A point is right when: {setup['criterion']}.", ""]
        + summary + [""] + out
        + [f"Generated by `{data['command']}` ({data['seconds']:.0f} s on {data['machine']}, "
           "both rotors, figure docs/images/tiptiming.png)."])


def tiptiming_bending():
    data = _load("tiptiming_bending.json")
    if data is None:
        return None
    from detune_sim.stability import participation
    rotors = data["rotors"]
    lengths = [r["revolutions"] for r in next(iter(rotors.values()))["lengths"]]
    out = ["| rotor | model least-stable mode | its tip deflection | "
           + " | ".join(f"R = {r}" for r in lengths) + " |",
           "|---|---|---|" + "---|" * len(lengths)]
    for spec in rotors.values():
        m = spec["model"]
        cells = [f"{x['right']}/{x['seeds']} right, max \\|dd\\| {_fmt(x['max_abs_error'], '.1e')} "
                 f"(rms {_fmt(x['rms_error'], '.1e')}, std {_fmt(x['median_std'], '.1e')})"
                 for x in spec["lengths"]]
        out.append(f"| omega_h / omega_0 = {spec['omega_h']:g}, x_alpha {spec['x_alpha']:g}, "
                   f"pluck {spec['pluck']:g} | {m['label']} ({participation(m['participation'])}"
                   f"), d = {m['damping']:+.3e} (next {m['next_damping']:+.2e}) | "
                   f"{100 * spec['tip_bending_share']:.0f} % bending | " + " | ".join(cells) + " |")
    return "\n".join(out + ["", "\"Right\": the least-stable interblade phase is the model's; "
                            "max and rms of |d - d_model| over the seeds, and the median standard "
                            "error the analysis reports.  Generated by "
                            f"`{data['command']}` ({data['seconds']:.0f} s)."])


RENDERERS = {"paper-comparison": paper_comparison,
             "exit-statuses": exit_statuses,
             "rotor-verification": rotor_verification,
             "rotors-speed": rotors_speed,
             "ros-node-speed": ros_node_speed,
             "cli-speed": cli_speed,
             "run-setup": run_setup,
             "studies-speed": studies_speed,
             "timedomain-verification": timedomain_verification,
             "timedomain-summary": timedomain_summary,
             "timedomain-speed": timedomain_speed,
             "aero-speed": aero_speed,
             "plunge-verification": plunge_verification,
             "bending-verification": bending_verification,
             "bending-timedomain": lambda: timedomain_verification(
                 "timedomain_verification_bending.json"),
             "bending-cost": bending_cost,
             "bending-study": bending_study,
             "telemetry-speed": telemetry_speed,
             "tiptiming-study": tiptiming_study,
             "tiptiming-bending": tiptiming_bending}


def render(text: str) -> str:
    for name, fun in RENDERERS.items():
        body = fun()
        if body is None:
            continue
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n)(?:.*?\n)?(<!-- END {name} -->)", re.S)
        text = pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    stale = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        old = path.read_text()
        new = render(old)
        if new != old:
            stale.append(path.name)
            if not args.check:
                path.write_text(new)
    if args.check:
        sys.exit(1 if stale else 0)
    print(f"updated: {', '.join(stale) or 'nothing (up to date)'}")


if __name__ == "__main__":
    main()
