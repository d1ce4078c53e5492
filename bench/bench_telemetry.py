"""Telemetry throughput: JointState (12 joints) messages/s into MCAP per compression, and the
seconds to log a run to Rerun.

Every sample is a fresh process that builds the data first (not timed) and then times one
file written to a temporary directory: (a) the bare mcap Writer with pre-encoded JointState
bytes, one add_message per message (the per-message bound of mcap's Python writer), (b)
TelemetryWriter.write_states on the raw arrays in blocks of 10 000 (CDR encoding included,
numpy-built chunks) at mcap's zstd level (3: the same bytes as mcap's Writer), (c) the same at
the zstd level `detune-sim run` streams with (run.MCAP_ZSTD_LEVEL, 1: the same compression
ratio on these messages), and with ``--baseline REV`` (d) the TelemetryWriter of git revision
REV (extracted with ``git archive``) in the same run.  The zstd target is judged on (c), what
users' runs write.  Figures are medians over the samples
(wall clock, and per CPU second of the process, which a shared machine's load disturbs less);
rows are interleaved so that load changes hit every row alike.

    .venv/bin/python bench/bench_telemetry.py [--steps 100000] [--samples 5] [--baseline REV]
                                              [--compression zstd,lz4,none]
                                              [--json bench/results/telemetry.json]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import detune_sim  # noqa: F401  (before numpy: one BLAS thread)

ROOT = Path(__file__).resolve().parents[1]
COMMAND = ".venv/bin/python bench/bench_telemetry.py"
N_BLADES = 12
BLOCK = 10_000
TARGETS = {"zstd": 450_000.0, "lz4": 700_000.0, "none": 1_500_000.0}   # issue 11, msg/s


def _target(compression, writer):
    if compression == "zstd":
        return TARGETS["zstd"] if writer == "run" else None
    return TARGETS.get(compression) if writer == "ours" else None


# ---------------------------------------------------------------- worker (fresh process)
def _synthetic(steps: int):
    import numpy as np

    from detune_sim.record import SimulationRecord
    t = np.arange(steps) * 1e-4
    phase = 2 * np.pi * (200.0 * t[:, None] + np.arange(N_BLADES) / N_BLADES)
    angle = 0.01 * np.exp(-2.0 * t)[:, None] * np.sin(phase)
    return SimulationRecord(time_s=t, tau=t, angle=angle, velocity=np.cos(phase),
                            moment=2.0 * np.cos(phase), moment_unit="N m/m",
                            params={"case": "bench"})


def _worker(spec: dict) -> dict:
    import detune_sim  # noqa: F401
    rec = _synthetic(spec["steps"])
    path = Path(spec["dir"]) / f"{spec['writer']}-{os.getpid()}.mcap"
    if spec["writer"] == "bare":
        from mcap.writer import Writer

        from detune_sim.telemetry.mcap_writer import (COMPRESSION, FRAME_ID, TOPICS, blade_names,
                                                      to_ns)
        from detune_sim.telemetry.ros2_schemas import JointStateEncoder
        t_ns = to_ns(rec.time_s)
        encoder = JointStateEncoder(blade_names(N_BLADES), FRAME_ID)
        blob = encoder.encode(t_ns, rec.angle, rec.velocity, rec.moment)
        messages = [blob[i * encoder.size:(i + 1) * encoder.size] for i in range(t_ns.size)]
        t_list = t_ns.tolist()
        start, cpu = time.perf_counter(), time.process_time()
        with open(path, "wb") as f:
            writer = Writer(f, compression=COMPRESSION[spec["compression"]])
            writer.start(profile="ros2")
            topic = TOPICS["/blade_states"]
            schema = writer.register_schema(topic.schema.name, "ros2msg",
                                            topic.schema.definition.encode())
            channel = writer.register_channel(topic.name, "cdr", schema)
            for i, (t, data) in enumerate(zip(t_list, messages)):
                writer.add_message(channel, t, data, t, i)
            writer.finish()
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    elif spec["writer"] == "rrd":
        from detune_sim.telemetry import write_rrd
        start, cpu = time.perf_counter(), time.process_time()
        write_rrd(rec, path.with_suffix(".rrd"))
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
        path = path.with_suffix(".rrd")
    else:
        from detune_sim.telemetry import TelemetryWriter
        options = {}
        if spec["writer"] == "run":
            from detune_sim.run.sinks import MCAP_ZSTD_LEVEL
            options["compression_level"] = MCAP_ZSTD_LEVEL
        start, cpu = time.perf_counter(), time.process_time()
        with TelemetryWriter(path, N_BLADES, moment_unit=rec.moment_unit, params=rec.params,
                             compression=spec["compression"], **options) as writer:
            for i in range(0, rec.time_s.size, BLOCK):
                s = slice(i, i + BLOCK)
                writer.write_states(rec.time_s[s], rec.angle[s], rec.velocity[s], rec.moment[s])
        seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    size = path.stat().st_size
    path.unlink()
    return {"seconds": seconds, "rate": spec["steps"] / seconds, "bytes": size,
            "cpu_seconds": cpu, "cpu_rate": spec["steps"] / cpu,
            "module": detune_sim.__file__}


def _run_worker(spec, pythonpath=None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = str(pythonpath)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env,
                          cwd=str(pythonpath or ROOT), check=False)
    if done.returncode:
        raise RuntimeError(f"benchmark worker failed: {done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _extract(rev: str, where: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "detune_sim"],
                             capture_output=True, check=True).stdout
    where.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive, check=True)
    return where


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--samples", type=int, default=5, help="fresh processes per row (>= 5)")
    parser.add_argument("--compression", default="zstd,lz4,none")
    parser.add_argument("--baseline", metavar="REV", help="also measure detune_sim at REV")
    parser.add_argument("--no-rrd", action="store_true", help="skip the Rerun row")
    parser.add_argument("--json", type=Path, default=ROOT / "bench" / "results" / "telemetry.json")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_worker(json.loads(args.worker))))
        return
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_aero import machine_info  # noqa: E402  (same machine description)
    command = " ".join([COMMAND] + list(argv if argv is not None else sys.argv[1:]))
    info = machine_info()
    compressions = args.compression.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        old = _extract(args.baseline, Path(tmp) / "baseline") if args.baseline else None
        out_dir = Path(tmp) / "out"
        out_dir.mkdir()
        jobs = [(c, w) for c in compressions
                for w in ("bare", "ours") + (("run",) if c == "zstd" else ())
                + (("baseline",) if old else ())]
        if not args.no_rrd:
            jobs.append(("zstd", "rrd"))
        samples = {job: [] for job in jobs}
        for _ in range(args.samples):
            for c, w in jobs:
                spec = {"writer": "ours" if w == "baseline" else w, "compression": c,
                        "steps": args.steps, "dir": str(out_dir)}
                samples[(c, w)].append(_run_worker(spec, old if w == "baseline" else None))
        for (c, w), s in samples.items():
            if w == "baseline":
                assert all(x["module"].startswith(str(old)) for x in s), s[0]["module"]
            rows.append({"compression": c, "writer": w,
                         "code": args.baseline if w == "baseline" else "current",
                         "msg_per_s": statistics.median(x["rate"] for x in s),
                         "seconds": statistics.median(x["seconds"] for x in s),
                         "msg_per_s_samples": [x["rate"] for x in s],
                         "msg_per_cpu_s": statistics.median(x["cpu_rate"] for x in s),
                         "bytes": s[0]["bytes"],
                         "target_msg_per_s": _target(c, w)})
    info["loadavg_end"] = os.getloadavg()
    result = {"what": f"sensor_msgs/JointState, {N_BLADES} joints, {args.steps} messages per file",
              "samples": args.samples, "command": command, "machine": info, "rows": rows}
    print(f"JointState ({N_BLADES} joints), {args.steps} messages per file, medians of "
          f"{args.samples} fresh processes:")
    names = {"bare": "bare mcap Writer, pre-encoded bytes",
             "ours": "TelemetryWriter (numpy chunks)",
             "run": "TelemetryWriter, run's zstd level",
             "baseline": f"TelemetryWriter at {args.baseline}", "rrd": "Rerun write_rrd"}
    for r in rows:
        if r["writer"] == "rrd":
            print(f"  {names['rrd']:40s}        {r['seconds']:8.2f} s")
            continue
        target = r["target_msg_per_s"]
        verdict = "" if target is None else \
            f"  (target >= {target:,.0f}: {'met' if r['msg_per_s'] >= target else 'NOT met'})"
        print(f"  {names[r['writer']]:40s} {r['compression']:>5s} {r['msg_per_s']:12,.0f} msg/s"
              f" ({r['msg_per_cpu_s']:11,.0f} per CPU s){verdict}")
    print(f"load average {info['loadavg_start']} -> {info['loadavg_end']}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.json}")
    print(f"reproduce: {command}")


if __name__ == "__main__":
    main()
