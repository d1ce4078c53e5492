"""Tip timing on a bending-torsion rotor: the identified d of the least-stable mode against the
model's, over noise seeds and record lengths (the tolerance of tests/test_tiptiming_bending.py).

Two rotors at k = 1 (paper case 5 with a bending mode, damping_g_bending 0.001), each simulated
once by the Simulator `detune-sim run` uses at the rig's scales (5 cm chord, 400 m/s; 7.3 cycles
of omega_0 per revolution), plucked on blade 0 in both motions (h/c = rad = the pluck):

* bending: x_alpha 0.1, omega_h / omega_0 0.9: the least-stable mode is a bending mode (84 % of
  its kinetic energy, 58 % of its tip deflection at the probes), unstable;
* torsion: x_alpha 0.1, omega_h / omega_0 0.7: the least-stable mode is a torsion mode, stable.

Synthesised with 4 probes (0, 37, 95, 162 deg), 5 um + 10 ns, per seed, and analysed from the
probes alone on the first R revolutions.

    .venv/bin/python -m bench.bench_tiptiming_bending [--seeds 8]

Writes bench/results/tiptiming_bending.json (docs/tiptiming.md renders it: `python -m
bench.readme`).
"""
import argparse
import json
import os
from pathlib import Path
import time

import detune_sim  # noqa: F401  (before numpy: one BLAS thread)
import numpy as np

from detune_sim.errors import BadInput, ComputationFailed
from detune_sim.rotor import Rotor
from detune_sim.run.config import RunConfig
from detune_sim.run.setup import prepare
from detune_sim.run.tip_timing import tip_bending_share
from detune_sim.timedomain import pluck
from detune_sim.tiptiming.analysis import analyse, model_mode
from detune_sim.tiptiming.config import DEFAULT_PER_REV, RIG_SCALES, TipTimingConfig
from detune_sim.tiptiming.probes import BladeMotion, TipSection, synthesize

K_REF = 1.0
ROTORS = {"bending": dict(x_alpha=0.1, omega_h=0.9, pluck=1e-4),
          "torsion": dict(x_alpha=0.1, omega_h=0.7, pluck=1e-3)}
LENGTHS = (60, 80, 120)
RESULTS = Path(__file__).resolve().parent / "results" / "tiptiming_bending.json"
COMMAND = ".venv/bin/python -m bench.bench_tiptiming_bending"


def bending_rotor(x_alpha: float, omega_h: float, case: int = 5) -> Rotor:
    """Paper case ``case`` with a bending mode (the text of a rotor file)."""
    text = Rotor.paper(case).to_toml().replace(
        "[structure]\n", f'[structure]\nmodel = "bending-torsion"\nx_alpha = {x_alpha}\n'
        f"bending_frequencies = {omega_h}\ndamping_g_bending = 0.001\n")
    return Rotor.from_text(text, f"case {case}, x_alpha {x_alpha}, omega_h {omega_h}")


def simulate(spec: dict, revolutions: int):
    """(BladeMotion with plunge, the model's modes, period, mode shapes, tip section)."""
    rotor = bending_rotor(spec["x_alpha"], spec["omega_h"])
    sim = prepare(RunConfig(rotor, k=K_REF, dt=0.2)).sim
    n = rotor.n_blades
    sim.reset(pluck(n, 0, spec["pluck"], spec["pluck"]))
    first = sim.output()
    rev_tau = 2 * np.pi * DEFAULT_PER_REV / K_REF
    b = sim.step(int(np.ceil(rev_tau * (revolutions + 1.5) / sim.dt_tau)))
    to_s = RIG_SCALES.seconds_per_tau
    cat = lambda y0, y: np.vstack([y0[None], y])        # noqa: E731
    motion = BladeMotion(np.concatenate([[0.0], b.tau]) * to_s, cat(first[n:2 * n], b.angle),
                         cat(first[3 * n:4 * n], b.velocity) / to_s, cat(first[:n], b.bending),
                         cat(first[2 * n:3 * n], b.bending_velocity) / to_s)
    section = TipSection.from_cascade(rotor.cascade, RIG_SCALES.chord_m)
    return motion, sim.eigen_modes(), int(sim.model.period), sim.modes.shapes, section


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args(argv)
    out, t0 = {}, time.perf_counter()
    for name, spec in ROTORS.items():
        start = time.perf_counter()
        motion, eig, period, shapes, section = simulate(spec, max(LENGTHS))
        labels = [m.label for m in eig]
        damping = np.array([m.damping for m in eig])
        frequency = np.array([m.frequency for m in eig])
        least = int(np.argmax(damping))
        share = tip_bending_share(section, 0.9, shapes[:, least])
        print(f"{name}: model least-stable {labels[least]} d = {damping[least]:+.4e}, nu = "
              f"{frequency[least]:.5f}; next d = {np.sort(damping)[-2]:+.4e}; tip deflection "
              f"{100 * share:.0f} % bending")
        m_dof = bending_rotor(spec["x_alpha"], spec["omega_h"]).structure.dof_mass
        energy = m_dof * np.abs(shapes[:, least]) ** 2          # kinetic energy per dof
        bending_energy = float(energy[:m_dof.size // 2].sum() / energy.sum())
        row = {**spec, "model": {"label": labels[least], "participation": bending_energy,
                                 "damping": float(damping[least]),
                                 "frequency": float(frequency[least]),
                                 "next_damping": float(np.sort(damping)[-2])},
               "tip_bending_share": float(share), "lengths": []}
        for r in LENGTHS:
            errors, stds, right = [], [], 0
            for seed in range(args.seeds):
                cfg = TipTimingConfig(noise_um=5.0, noise_us=0.01, seed=seed)
                data = synthesize(motion, section, cfg, K_REF / RIG_SCALES.seconds_per_tau)
                try:
                    result = analyse(data.head(r))
                except (BadInput, ComputationFailed):
                    continue
                if result.least_stable is None:
                    continue
                i, held = model_mode(result.least_stable, labels, damping, frequency, period)
                right += bool(held and i == least)
                if held and i == least:
                    errors.append(result.least_stable.damping - damping[least])
                    stds.append(result.least_stable.damping_std)
            e = np.abs(errors) if errors else np.array([np.nan])
            print(f"  R = {r:3d}: least-stable right {right}/{args.seeds}; |d - d_model| max "
                  f"{e.max():.2e}, rms {np.sqrt(np.mean(e ** 2)):.2e}; reported std median "
                  f"{np.median(stds) if stds else np.nan:.2e}")
            row["lengths"].append({
                "revolutions": r, "seeds": args.seeds, "right": right,
                "max_abs_error": None if not errors else float(e.max()),
                "rms_error": None if not errors else float(np.sqrt(np.mean(e ** 2))),
                "median_std": None if not stds else float(np.median(stds))})
        print(f"  ({time.perf_counter() - start:.0f} s)")
        out[name] = row
    RESULTS.parent.mkdir(exist_ok=True)
    command = COMMAND + ("" if args.seeds == 8 else f" --seeds {args.seeds}")
    RESULTS.write_text(json.dumps({"command": command, "k_ref": K_REF, "rotors": out,
                                   "seconds": time.perf_counter() - t0, "cpus": os.cpu_count()},
                                  indent=1))
    print(f"written {RESULTS}")


if __name__ == "__main__":
    main()
