"""What the nodes share: QoS from the telemetry profiles, and a main that shuts down cleanly."""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.exceptions import ParameterException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

from detune_sim.telemetry.mcap_writer import LATCHED_QOS, STREAM_QOS

SENSOR_QOS = qos_profile_sensor_data          # /blade_states live: best effort, keep last 5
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
