"""Play a detune_sim MCAP log onto ROS 2 topics with its original timing (like ``ros2 bag play``).

``republish(path, rate=1.0)`` publishes every message of the log's topics (/blade_states,
/modal_damping, /modal_damping_eig, /diagnostics, and /rotor_config and /tip_timing/* where the
log has them, as a run writes them) as recorded: the CDR bytes unchanged, spaced
by their log times divided by ``rate``, with the QoS recorded in the channel metadata.  A log
whose topics or schemas are not detune_sim's is rejected before anything is published
(ReplayError, logged).  Standalone: ``python -m ros_node.replay_ros LOG.mcap [--rate 2]``.
"""
import argparse
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field

import rclpy
from builtin_interfaces.msg import Time
from rclpy.signals import SignalHandlerOptions
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from detune_sim.telemetry.mcap_writer import (CONFIG_TOPIC, TIP_TIMING_TOPICS, TOPIC_BLADES,
                                              TOPIC_CONFIG, TOPIC_TT_TOA, TOPICS)
from detune_sim.telemetry.replay import TelemetryFileError, iter_replay, replay_summary

from .common import CLOCK_QOS, to_rclpy_qos

NODE_NAME = "detune_replay"
MESSAGE_TYPES = {"sensor_msgs/msg/JointState": JointState,
                 "std_msgs/msg/Float64MultiArray": Float64MultiArray,
                 "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
                 "std_msgs/msg/String": String}
REPLAYED = {**TOPICS, TOPIC_CONFIG: CONFIG_TOPIC,    # /rotor_config and tip timing too,
            **TIP_TIMING_TOPICS}                      # when the log has them
MAX_SLEEP_S = 0.1          # sleep in slices so a shutdown is noticed promptly


class ReplayError(ValueError):
    """The file is not a detune_sim MCAP log that can be replayed."""


@dataclass
class ReplayStats:
    published: dict = field(default_factory=dict)      # topic -> messages
    duration_s: float = 0.0                            # wall clock
    interrupted: bool = False
    signal: int | None = None                          # SIGINT / SIGTERM that stopped it
    problem: str | None = None                         # what a damaged file lost


class _Stop:
    """SIGINT / SIGTERM end the replay between two messages (rclpy's own handlers are off:
    they shut the context down under a publish, which then raised RCLError)."""

    def __init__(self, stats: ReplayStats):
        self.stats, self.previous = stats, {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.stats.interrupted = True
        self.stats.signal = self.stats.signal or signum

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)


def check_log(path):
    """The log's ReplaySummary; ReplayError (logged) if it is not a detune_sim log."""
    try:
        summary = replay_summary(path)
        problems = summary.layout_problems() + ([] if summary.message_count else ["no messages"])
        if problems:
            raise ReplayError(f"{path}: not a detune_sim log: {'; '.join(problems)}")
    except (TelemetryFileError, ReplayError) as exc:
        rclpy.logging.get_logger(NODE_NAME).error(f"replay rejected: {exc}")
        raise ReplayError(str(exc)) from None
    return summary


def republish(path, rate: float = 1.0, *, clock: bool = False, wait_for_subscribers: int = 0,
              wait_timeout_s: float = 10.0) -> ReplayStats:
    """Publish the log at `path` at `rate` times its recorded speed; returns what was sent.

    clock: also publish the log time on /clock.  wait_for_subscribers: before starting, wait
    (up to wait_timeout_s) until one of the topics (/blade_states, or /tip_timing/toa for a
    tip-timing monitor) has that many subscribers.  Ctrl-C stops the
    replay (stats.interrupted).  Uses the default rclpy context, initialising it if needed.
    Topics other than detune_sim's are not played.
    """
    if not 0 < rate < float("inf"):
        raise ReplayError(f"rate must be finite and > 0, got {rate}")
    summary = check_log(path)
    own_context = not rclpy.ok()
    if own_context:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(NODE_NAME)
    stats = ReplayStats()
    stop = _Stop(stats) if own_context else None
    if stop is not None:
        stop.__enter__()
    try:
        pubs = {}
        for topic, info in summary.topics.items():
            if topic in REPLAYED and info.schema_name == REPLAYED[topic].schema.name:
                qos = to_rclpy_qos(info.qos[0] if info.qos else REPLAYED[topic].qos)
                pubs[topic] = node.create_publisher(MESSAGE_TYPES[info.schema_name], topic, qos)
        from .common import startup_line
        startup_line(node, [f"{t} ({_qos_name(info.qos[0] if info.qos else REPLAYED[t].qos)})"
                            for t, info in summary.topics.items() if t in pubs]
                     + (["/clock"] if clock else []),
                     f"replaying {path} at {rate:g}x its recorded speed")
        _wait_for(node, [pubs[t] for t in (TOPIC_BLADES, TOPIC_TT_TOA) if t in pubs],
                  wait_for_subscribers, wait_timeout_s, stats)
        pub_clock = node.create_publisher(Clock, "/clock", CLOCK_QOS) if clock else None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            _play(iter_replay(path, topics=list(pubs)), pubs, pub_clock, rate, stats)
        stats.problem = "; ".join(str(w.message) for w in caught) or None
    except KeyboardInterrupt:
        stats.interrupted = True
    finally:
        if stop is not None:
            stop.__exit__()
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown()
    logger = rclpy.logging.get_logger(NODE_NAME)
    logger.info(f"replayed {sum(stats.published.values())} messages from {path} in "
                f"{stats.duration_s:.2f} s" + (" (interrupted)" if stats.interrupted else ""))
    if stats.problem:
        logger.warn(stats.problem)
    return stats


def _qos_name(profile) -> str:
    return (f"{profile.reliability}, {profile.durability}, {profile.history} "
            f"{profile.depth}").replace("_", " ")


def _wait_for(node, pubs, count, timeout_s, stats):
    deadline = time.monotonic() + timeout_s

    def most():
        return max(p.get_subscription_count() for p in pubs)
    while most() < count and rclpy.ok() and not stats.interrupted:
        if time.monotonic() > deadline:
            node.get_logger().warn(f"{most()} of {count} subscribers after {timeout_s:g} s; "
                                   "replaying anyway")
            return
        time.sleep(MAX_SLEEP_S)


def _play(messages, pubs, pub_clock, rate, stats):
    start, first = time.monotonic(), None
    for m in messages:
        first = m.log_time_ns if first is None else first
        due = start + (m.log_time_ns - first) * 1e-9 / rate
        while (wait := due - time.monotonic()) > 0:
            if not rclpy.ok() or stats.interrupted:
                stats.interrupted = True
                return
            time.sleep(min(wait, MAX_SLEEP_S))
        if stats.interrupted:
            return
        pubs[m.topic].publish(m.data)
        if pub_clock is not None:
            sec, nanosec = divmod(m.log_time_ns, 1_000_000_000)
            pub_clock.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        stats.published[m.topic] = stats.published.get(m.topic, 0) + 1
        stats.duration_s = time.monotonic() - start


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Play a detune_sim MCAP log onto ROS 2 topics.")
    ap.add_argument("log", help="MCAP file written by detune-sim")
    ap.add_argument("--rate", type=float, default=1.0, help="speed factor (2 = twice as fast)")
    ap.add_argument("--clock", action="store_true", help="publish the log time on /clock")
    ap.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                    help="wait (up to 10 s) for N subscribers of /blade_states (or "
                         "/tip_timing/toa) before playing")
    args = ap.parse_args(argv)
    try:
        stats = republish(args.log, args.rate, clock=args.clock,
                          wait_for_subscribers=args.wait_for_subscribers)
    except ReplayError:
        return 2
    return 128 + stats.signal if stats.signal else 0


if __name__ == "__main__":
    raise SystemExit(main())
