"""What the nodes share: QoS from the telemetry profiles, and a main that shuts down cleanly."""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.exceptions import ParameterException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

from detune_sim.telemetry.mcap_writer import LATCHED_QOS, STREAM_QOS

SENSOR_QOS = qos_profile_sensor_data          # /blade_states with qos:=sensor_data
SENSOR_QUEUE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)  # subscribers
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def to_rclpy_qos(profile) -> QoSProfile:
    """rclpy QoSProfile of a telemetry ros2_schemas.QosProfile (history, depth, reliability,
    durability; deadlines and lifespans stay at their infinite defaults)."""
    return QoSProfile(history=HistoryPolicy[profile.history.upper()], depth=profile.depth,
                      reliability=ReliabilityPolicy[profile.reliability.upper()],
                      durability=DurabilityPolicy[profile.durability.upper()])


STREAM = to_rclpy_qos(STREAM_QOS)             # reliable, volatile, keep last 10
LATCHED = to_rclpy_qos(LATCHED_QOS)           # reliable, transient local, keep last 1
BLADE_QOS = {"reliable": STREAM,              # default: as in the MCAP log; serves reliable
             "sensor_data": SENSOR_QOS}       # and best-effort subscribers alike
BLADE_QOS_HELP = ("QoS of /blade_states: reliable (default; keep last 10, as recorded in the "
                  "MCAP logs; reliable and best-effort subscribers both receive it) | "
                  "sensor_data (best effort, keep last 5: only best-effort subscribers, "
                  "e.g. ros2 topic echo --qos-profile sensor_data)")


def domain_id(node) -> int:
    """The ROS domain the node is on (ROS_DOMAIN_ID, 0 if unset)."""
    return node.context.get_domain_id()


def startup_line(node, topics, rate: str) -> None:
    """The one start-up line every node logs: domain, topics, rate."""
    node.get_logger().info(f"domain {domain_id(node)}: {', '.join(topics)}; {rate}")


def node_cli(prog: str, summary: str, params: dict, argv=None) -> int | None:
    """--help / --version of a node's command (before --ros-args), without starting ROS.

    params: {name: (default, description)}.  Returns the exit status when it handled the
    command line, None when the node should start."""
    import sys

    from detune_sim import __version__
    argv = list(sys.argv[1:] if argv is None else argv)
    own = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    if "--version" in own:
        print(f"{prog} (detune_sim {__version__})")
        return 0
    if "-h" in own or "--help" in own:
        width = max(len(n) for n in params)
        lines = [f"usage: {prog} [--help] [--version] [--ros-args -p NAME:=VALUE ...]", "",
                 summary, "", "ROS parameters (-p NAME:=VALUE; default in brackets):"]
        for name, (default, text) in params.items():
            lines.append(f"  {name:<{width}}  {text} [{default!r}]")
        lines += ["", f"example: {prog} --ros-args -p {next(iter(params))}:="
                      f"{next(iter(params.values()))[0]!r}",
                  "Ctrl-C or SIGTERM stops the node (exit status 0; 2 for bad start-up "
                  "parameters)."]
        print("\n".join(lines))
        return 0
    unknown = [a for a in own if a.startswith("-")]
    if unknown:
        print(f"{prog}: error: unknown option {unknown[0]} (ROS parameters go after --ros-args: "
              f"--ros-args -p name:=value; see --help)", file=sys.stderr)
        return 2
    return None


def run(make_node, args=None) -> int:
    """rclpy.init, spin make_node() until Ctrl-C / SIGTERM, tear down; 0 on a clean stop,
    2 (with the reason logged) if the node rejects its start-up parameters."""
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise
        # a signal shut the context down while the executor was building its wait set
    except (ValueError, ParameterException) as exc:
        rclpy.logging.get_logger("detune_sim").fatal(f"bad parameters: {exc}")
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
