"""Time-domain rotor and modal identification: speed and accuracy on the model aerodynamics.

12 blades, Roger fit with 4 lag roots (72 states), dt = 0.05 tau, k_ref = 1 (~126 steps per
period).  Times are medians over --repeats runs (wall clock).  Targets: >= 1e6 blade-steps/s,
identification of a 1e5-sample record < 1 s.  BLAS threads: OPENBLAS_NUM_THREADS, which
detune_sim sets to 1 unless given (it is imported here before numpy so that the setting holds).

    .venv/bin/python -m bench.bench_timedomain [--repeats 7] [--steps 100000]
"""
import argparse
import os
import time

import detune_sim  # noqa: F401  (before numpy: one BLAS thread unless OPENBLAS_NUM_THREADS is set)
import numpy as np

from detune_sim.identify import ModalBasis, identify_decay, identify_noise
from detune_sim.rotor import RotorStructure
from detune_sim.timedomain import EngineOrderForcing, Simulator, fit_rational, pluck
from detune_sim.timedomain.synthetic import demo_aero

N, DT, K_REF, N_LAGS = 12, 0.05, 1.0, 4
TARGET = {"blade_steps_per_s": 1e6, "identify_s": 1.0}


def median_time(fun, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fun()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def worst_error(found, model):
    model = {m.label: m for m in model}
    return max(abs(m.damping - model[m.label].damping) for m in found)


def run(repeats, n_steps):
    rows = []
    aero = {1: demo_aero(N, 1), 2: demo_aero(N, 2)}
    structure = {1: RotorStructure.tuned(N, damping=0.003), 2: RotorStructure.alternate(N, 0.08)}

    fit = fit_rational(aero[1], (0.5, 1.5), n_lags=N_LAGS)
    rows.append(("Roger fit, 4 lags, 41+40 samples", median_time(
        lambda: fit_rational(aero[1], (0.5, 1.5), n_lags=N_LAGS), repeats), "s",
        f"max rel. Frobenius error {fit.max_rel_error:.1e} on [0.5, 1.5]"))
    rows.append(("Simulator set-up (fit, state space, expm)", median_time(
        lambda: Simulator(structure[1], aero[1], K_REF, DT, n_lags=N_LAGS), repeats), "s", ""))

    sim = Simulator(structure[1], fit, K_REF, DT)
    forced = Simulator(structure[1], fit, K_REF, DT, forcing=EngineOrderForcing(3, 0.01))
    for name, fun in (("free", lambda: sim.step(n_steps)),
                      ("white noise", lambda: sim.step(n_steps, noise_intensity=1e-4)),
                      ("engine-order forcing", lambda: forced.step(n_steps))):
        t = median_time(fun, repeats)
        rows.append((f"step {n_steps} steps, {name}", t, "s",
                     f"{N * n_steps / t:.2e} blade-steps/s"))
    t = median_time(lambda: [sim.step(10) for _ in range(1000)], repeats)
    rows.append(("stream 1000 x step(10)", t / 1000, "s/call",
                 f"{N * 10 * 1000 / t:.2e} blade-steps/s"))

    for period in (1, 2):
        s = Simulator(structure[period], aero[period], K_REF, DT, n_lags=N_LAGS, seed=period)
        basis = ModalBasis.travelling_waves(N, period)
        s.reset(pluck(N, 0, 0.01))
        angle = s.step(n_steps).angle
        found = identify_decay(angle, DT, K_REF, basis)
        rows.append((f"identify_decay {n_steps} samples, period {period}", median_time(
            lambda: identify_decay(angle, DT, K_REF, basis), repeats), "s",
            f"max |d - d_eig| {worst_error(found, s.eigen_modes()):.1e}"))
        s.reset()
        s.step(20_000, noise_intensity=1e-4)
        angle = s.step(2 * n_steps, noise_intensity=1e-4).angle
        found = identify_noise(angle, DT, K_REF, basis)
        model = {m.label: m for m in s.eigen_modes()}
        z = max(abs(m.damping - model[m.label].damping) / m.damping_std for m in found)
        rows.append((f"identify_noise {2 * n_steps} samples, period {period}", median_time(
            lambda: identify_noise(angle, DT, K_REF, basis), repeats), "s",
            f"max |d - d_eig| {worst_error(found, s.eigen_modes()):.1e}, max |z| {z:.2f}, "
            f"max std {max(m.damping_std for m in found):.1e}"))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--steps", type=int, default=100_000)
    args = ap.parse_args(argv)
    rows = run(args.repeats, args.steps)
    print(f"{N} blades, {N_LAGS} lag roots ({N * (2 + N_LAGS)} states), dt = {DT} tau, "
          f"k_ref = {K_REF}, medians of {args.repeats}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    for name, value, unit, note in rows:
        print(f"{name:<46} {value:>10.4g} {unit:<7} {note}")
    step = min(N * args.steps / v for name, v, _, _ in rows if name.startswith("step "))
    ident = max(v for name, v, _, _ in rows if name.startswith("identify_decay"))
    print(f"target >= {TARGET['blade_steps_per_s']:.0e} blade-steps/s: "
          f"{'met' if step >= TARGET['blade_steps_per_s'] else 'NOT met'} (slowest {step:.2e}); "
          f"identification of {args.steps} samples < {TARGET['identify_s']:g} s: "
          f"{'met' if ident < TARGET['identify_s'] else 'NOT met'} ({ident:.3g} s)")
    print(f"reproduce: .venv/bin/python -m bench.bench_timedomain --repeats {args.repeats} "
          f"--steps {args.steps}")
    return rows


if __name__ == "__main__":
    main()
