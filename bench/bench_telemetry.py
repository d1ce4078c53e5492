"""Telemetry throughput: JointState messages/s into MCAP, and seconds to log a run to Rerun.

In the same run, per repeat: (a) the bare mcap Writer writing pre-encoded JointState bytes,
(b) TelemetryWriter.write_states on the raw arrays (CDR encoding included), same chunk size
and compression, both to real files.  Prints medians over the repeats, the ratio (b)/(a),
and the time of write_rrd for a run of the same length.

    .venv/bin/python bench/bench_telemetry.py [--steps 100000] [--repeats 5] [--compression zstd]
"""
import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mcap.writer import Writer  # noqa: E402

from detune_sim.record import SimulationRecord  # noqa: E402
from detune_sim.telemetry import TelemetryWriter, write_rrd  # noqa: E402
from detune_sim.telemetry.mcap_writer import (COMPRESSION, FRAME_ID, TOPICS,  # noqa: E402
                                              blade_names, to_ns)
from detune_sim.telemetry.ros2_schemas import JointStateEncoder  # noqa: E402

N_BLADES = 12
BLOCK = 10_000
TARGET = 100_000.0
COMMAND = ".venv/bin/python bench/bench_telemetry.py"


def synthetic(steps: int) -> SimulationRecord:
    t = np.arange(steps) * 1e-4
    phase = 2 * np.pi * (200.0 * t[:, None] + np.arange(N_BLADES) / N_BLADES)
    angle = 0.01 * np.exp(-2.0 * t)[:, None] * np.sin(phase)
    return SimulationRecord(time_s=t, tau=t, angle=angle, velocity=np.cos(phase),
                            moment=2.0 * np.cos(phase), moment_unit="N m/m",
                            params={"case": "bench"})


def bare(path: Path, t_ns, messages, compression: str) -> float:
    start = time.perf_counter()
    with open(path, "wb") as f:
        writer = Writer(f, compression=COMPRESSION[compression])
        writer.start(profile="ros2")
        topic = TOPICS["/blade_states"]
        schema = writer.register_schema(topic.schema.name, "ros2msg",
                                        topic.schema.definition.encode())
        channel = writer.register_channel(topic.name, "cdr", schema)
        for i, (t, data) in enumerate(zip(t_ns, messages)):
            writer.add_message(channel, t, data, t, i)
        writer.finish()
    return time.perf_counter() - start


def ours(path: Path, rec: SimulationRecord, compression: str) -> float:
    start = time.perf_counter()
    with TelemetryWriter(path, N_BLADES, moment_unit=rec.moment_unit, params=rec.params,
                         compression=compression) as writer:
        for i in range(0, rec.time_s.size, BLOCK):
            s = slice(i, i + BLOCK)
            writer.write_states(rec.time_s[s], rec.angle[s], rec.velocity[s], rec.moment[s])
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compression", choices=sorted(COMPRESSION), default="zstd")
    args = parser.parse_args()
    rec = synthetic(args.steps)
    t_ns = to_ns(rec.time_s)
    encoder = JointStateEncoder(blade_names(N_BLADES), FRAME_ID)
    blob = encoder.encode(t_ns, rec.angle, rec.velocity, rec.moment)
    messages = [blob[i * encoder.size:(i + 1) * encoder.size] for i in range(t_ns.size)]
    t_list = t_ns.tolist()
    rates = {"bare": [], "ours": []}
    rrd_seconds = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            order = ("bare", "ours") if k % 2 == 0 else ("ours", "bare")
            for name in order:
                path = Path(tmp) / f"{name}{k}.mcap"
                seconds = (bare(path, t_list, messages, args.compression) if name == "bare"
                           else ours(path, rec, args.compression))
                rates[name].append(args.steps / seconds)
        for k in range(min(3, args.repeats)):
            start = time.perf_counter()
            write_rrd(rec, Path(tmp) / f"run{k}.rrd")
            rrd_seconds.append(time.perf_counter() - start)
    bare_rate, our_rate = (statistics.median(rates[n]) for n in ("bare", "ours"))
    print(f"JointState ({N_BLADES} joints, {encoder.size} B), {args.steps} steps, "
          f"compression {args.compression}, medians of {args.repeats} repeats:")
    print(f"  bare mcap Writer, pre-encoded bytes : {bare_rate:12,.0f} msg/s")
    print(f"  TelemetryWriter incl. CDR encoding  : {our_rate:12,.0f} msg/s "
          f"(target >= {TARGET:,.0f}: {'met' if our_rate >= TARGET else 'NOT met'})")
    print(f"  ratio ours / bare                   : {our_rate / bare_rate:12.2f}")
    print(f"  Rerun write_rrd, {args.steps} steps     : {statistics.median(rrd_seconds):12.2f} s "
          f"(median of {len(rrd_seconds)})")
    print(f"reproduce: {COMMAND}")


if __name__ == "__main__":
    main()
