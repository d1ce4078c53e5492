"""The live ROS 2 graph from the command line, without the ros2 CLI: ``detune-sim ros list``,
``echo TOPIC``, ``param get|set NODE NAME [VALUE]`` and ``call SERVICE [true|false]`` (also
``python -m ros_node.inspect ...``).

``list``: every topic on the domain (ROS_DOMAIN_ID) with its type, publishers, subscribers and the
publishers' QoS.  ``echo TOPIC``: its messages as readable tables: blade states (one row per
blade: angle, rate, moment), diagnostics (level, name, message, key values), modal damping (mode,
d, omega/omega_0, stable or not), /rotor_config (the parameters); any other type printed as
rclpy shows it.  The subscription adopts the publishers' reliability and durability (so latched
topics give their last message), ``--count N`` stops after N messages, ``--timeout S`` gives up
when nothing arrives for S seconds (error, exit status 2).

``param get NODE NAME`` prints the value and its type; ``param set NODE NAME VALUE`` reads
VALUE as the parameter's declared type (1 is 1.0 for a double) and prints the node's reason
when it rejects it (exit status 2).  ``call SERVICE`` calls a std_srvs Trigger, ``call SERVICE
true|false`` a SetBool, the type discovered from the graph; it prints the reply's message (exit
status 1 when the reply says it did not succeed).

rclpy is imported only when a command runs: ``add_parser`` works without ROS.
"""
import argparse
import json
import os
import sys
import time

DISCOVERY_S = 3.0           # graph discovery before listing
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``ros`` (subcommands ``list`` and ``echo TOPIC``) to an argparse subparsers object."""
    p = sub.add_parser("ros", help="the live ROS 2 graph: list, echo TOPIC, param get|set, call",
                       description="Inspect the live ROS 2 topics of the detune_sim nodes "
                       "(domain: ROS_DOMAIN_ID, default 0).")
    _fill(p)
    return p


def _fill(p):
    rs = p.add_subparsers(dest="ros_command", metavar="{list,echo,param,call}", required=True)
    ls = rs.add_parser("list", help="topics with type, publishers, subscribers and QoS")
    ls.add_argument("--timeout", type=float, default=DISCOVERY_S, metavar="S",
                    help=f"seconds of discovery before listing [{DISCOVERY_S:g}]")
    ls.set_defaults(func=cmd_list)
    echo = rs.add_parser("echo", help="print a topic's messages as tables",
                         description="Print TOPIC's messages as tables until --count messages, "
                         "Ctrl-C, or --timeout seconds without a message.")
    echo.add_argument("topic", metavar="TOPIC", help="e.g. /blade_states, /diagnostics, "
                      "/modal_damping_eig, /detune_monitor/modal_damping, /rotor_config")
    echo.add_argument("--count", type=int, default=None, metavar="N",
                      help="stop after N messages [until Ctrl-C]")
    echo.add_argument("--timeout", type=float, default=10.0, metavar="S",
                      help="error if no message for S seconds [10]")
    echo.set_defaults(func=cmd_echo)
    param = rs.add_parser("param", help="get or set a node's parameter",
                          description="Get or set a parameter of a live node (as `ros2 param "
                          "get|set`); a rejected value prints the node's reason, exit status 2.")
    ps = param.add_subparsers(dest="param_command", metavar="{get,set}", required=True)
    for name, text in (("get", "print NAME's value and type"),
                       ("set", "set NAME to VALUE (read as the parameter's type)")):
        q = ps.add_parser(name, help=text)
        q.add_argument("node", metavar="NODE", help="e.g. /detune_rotor")
        q.add_argument("name", metavar="NAME", help="e.g. k, real_time_factor")
        if name == "set":
            q.add_argument("value", metavar="VALUE", help="e.g. 1.1, true, pluck")
        q.add_argument("--timeout", type=float, default=10.0, metavar="S",
                       help="seconds to wait for the node [10]")
        q.set_defaults(func=cmd_param)
    call = rs.add_parser("call", help="call a std_srvs Trigger or SetBool service",
                         description="Call SERVICE (std_srvs/srv/Trigger: no argument; "
                         "std_srvs/srv/SetBool: true or false), the type found on the graph, "
                         "and print the reply.")
    call.add_argument("service", metavar="SERVICE", help="e.g. /detune_rotor/pause, "
                      "/detune_rotor/reset, /detune_rotor/kick")
    call.add_argument("data", metavar="true|false", nargs="?", help="SetBool's request data")
    call.add_argument("--timeout", type=float, default=10.0, metavar="S",
                      help="seconds to wait for the service and its reply [10]")
    call.set_defaults(func=cmd_call)


# ------------------------------------------------------------------ formatting (no rclpy)

def table(header, rows) -> str:
    """A plain-text table: columns padded to their widest cell, numbers right-aligned."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    numeric = [all(_is_number(r[i]) for r in cells[1:]) and len(cells) > 1
               for i in range(len(header))]

    def line(r):
        return "  ".join(c.rjust(w) if num else c.ljust(w)
                         for c, w, num in zip(r, widths, numeric)).rstrip()
    return "\n".join([line(cells[0]), "  ".join("-" * w for w in widths)]
                     + [line(r) for r in cells[1:]])


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _stamp(header) -> str:
    return f"{header.stamp.sec + 1e-9 * header.stamp.nanosec:.6f} s"


def format_joint_state(msg) -> str:
    n = len(msg.name)
    col = lambda v, i: f"{v[i]:+.6e}" if i < len(v) else "-"  # noqa: E731
    rows = [(msg.name[i], col(msg.position, i), col(msg.velocity, i), col(msg.effort, i))
            for i in range(n)]
    head = ("joint", "position [rad]", "velocity [rad/s]", "effort (moment)")
    if any(str(x).endswith("/bending") for x in msg.name):     # a bending-torsion rotor
        head = ("joint", "position [h/c | rad]", "velocity [1/s | rad/s]",
                "effort (lift | moment)")
    return (f"stamp {_stamp(msg.header)}, frame {msg.header.frame_id or '-'}, {n} joints\n"
            + table(head, rows))


def format_diagnostics(msg) -> str:
    rows = []
    for s in msg.status:
        level = s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level)
        values = ", ".join(f"{kv.key}={kv.value}" for kv in s.values[:4])
        more = f" (+{len(s.values) - 4})" if len(s.values) > 4 else ""
        rows.append((LEVELS.get(level, level), s.name, s.message, values + more))
    return (f"stamp {_stamp(msg.header)}, {len(msg.status)} status(es)\n"
            + table(("level", "name", "message", "values"), rows))


def format_modal(msg) -> str:
    from detune_sim.telemetry.ros2_schemas import modal_labels
    dims = list(msg.layout.dim)
    try:
        labels = modal_labels([d.label for d in dims])
    except Exception:   # noqa: BLE001 - not a detune_sim layout
        labels = []
    data = list(msg.data)
    if not labels or len(data) != 2 * len(labels):
        return f"data ({len(data)}): " + " ".join(f"{x:.6g}" for x in data)
    n = len(labels)
    order = sorted(range(n), key=lambda i: -data[i])
    rows = [(labels[i], f"{data[i]:+.4e}", f"{data[n + i]:.5f}",
             "UNSTABLE" if data[i] > 0 else "stable") for i in order]
    return f"{n} modes, least stable first\n" + table(("mode", "d", "omega/omega_0", ""), rows)


def format_string(msg) -> str:
    try:
        value = json.loads(msg.data)
    except ValueError:
        return msg.data
    if isinstance(value, dict) and isinstance(value.get("params"), dict):
        rows = list(value["params"].items())
        model = value.get("model") or {}
        rows += [(f"model.{k}", v) for k, v in model.items()
                 if not isinstance(v, (dict, list))]
        return f"node {value.get('node', '-')}\n" + table(("parameter", "value"), rows)
    return json.dumps(value, indent=2)[:4000]


FORMATS = {"sensor_msgs/msg/JointState": format_joint_state,
           "diagnostic_msgs/msg/DiagnosticArray": format_diagnostics,
           "std_msgs/msg/Float64MultiArray": format_modal,
           "std_msgs/msg/String": format_string}


# ------------------------------------------------------------------ commands (rclpy)

def _message_class(type_name: str):
    import importlib
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _start(name):
    try:
        import rclpy
    except ImportError as exc:
        raise ValueError(f"needs rclpy (pip install -e '.[ros]'): {exc}") from None
    rclpy.init(args=[])
    node = rclpy.create_node(f"{name}_{os.getpid()}")
    return rclpy, node


def _discover(rclpy, node, seconds, until=lambda: False):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        rclpy.spin_once(node, timeout_sec=0.05)


def _qos_text(info) -> str:
    q = info.qos_profile
    return f"{q.reliability.name.lower()}/{q.durability.name.lower()}"


def cmd_list(args) -> int:
    rclpy, node = _start("detune_inspect")
    try:
        _discover(rclpy, node, args.timeout)
        own = node.get_fully_qualified_name()
        rows = []
        for topic, types in sorted(node.get_topic_names_and_types()):
            pubs = [i for i in node.get_publishers_info_by_topic(topic)
                    if f"/{i.node_name}".replace("//", "/") != own]
            subs = [i for i in node.get_subscriptions_info_by_topic(topic)
                    if f"/{i.node_name}".replace("//", "/") != own]
            qos = sorted({_qos_text(i) for i in pubs})
            rows.append((topic, ",".join(types), len(pubs), len(subs), " ".join(qos) or "-"))
        print(f"domain {node.context.get_domain_id()}: {len(rows)} topic(s)")
        if rows:
            print(table(("topic", "type", "publishers", "subscribers", "publisher QoS"), rows))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def cmd_echo(args) -> int:
    if args.count is not None and args.count < 1:
        raise ValueError(f"--count must be >= 1, got {args.count}")
    if not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0, got {args.timeout}")
    rclpy, node = _start("detune_echo")
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    try:
        topic = node.resolve_topic_name(args.topic)
        types = lambda: dict(node.get_topic_names_and_types()).get(topic)  # noqa: E731
        _discover(rclpy, node, args.timeout, until=lambda: bool(types())
                  and node.get_publishers_info_by_topic(topic))
        if not types():
            raise ValueError(f"no topic {topic} on domain {node.context.get_domain_id()} within "
                             f"{args.timeout:g} s (see `detune-sim ros list`)")
        type_name = types()[0]
        pubs = node.get_publishers_info_by_topic(topic)
        reliable = pubs and all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                                for p in pubs)
        latched = pubs and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                               for p in pubs)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        fmt = FORMATS.get(type_name, str)
        got = []
        node.create_subscription(_message_class(type_name), topic, got.append, qos)
        print(f"domain {node.context.get_domain_id()}: {topic} ({type_name}, "
              f"{qos.reliability.name.lower()}/{qos.durability.name.lower()}, "
              f"{len(pubs)} publisher(s))", flush=True)
        shown, last = 0, time.monotonic()
        while args.count is None or shown < args.count:
            rclpy.spin_once(node, timeout_sec=0.1)
            if got:
                last = time.monotonic()
            while got and (args.count is None or shown < args.count):
                shown += 1
                print(f"--- {topic} #{shown}\n{fmt(got.pop(0))}", flush=True)
            if time.monotonic() - last > args.timeout:
                if shown:
                    break          # the topic went quiet: what was asked for is shown
                raise ValueError(f"no message on {topic} within {args.timeout:g} s")
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


# ------------------------------------------------------------------ param, call

TRIGGER, SET_BOOL = "std_srvs/srv/Trigger", "std_srvs/srv/SetBool"


def _check_timeout(args):
    if not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0, got {args.timeout}")


def _bool(text: str, what: str) -> bool:
    value = text.strip().lower()
    if value not in ("true", "false"):
        raise ValueError(f"{what} must be true or false, got '{text}'")
    return value == "true"


def parameter_value(text: str, type_name: str):
    """VALUE read as a parameter of ROS type `type_name` (rcl_interfaces ParameterType name)."""
    import json as _json
    try:
        if type_name == "PARAMETER_DOUBLE":
            return float(text)
        if type_name == "PARAMETER_INTEGER":
            return int(text)
        if type_name == "PARAMETER_BOOL":
            return _bool(text, "the value")
        if type_name == "PARAMETER_STRING":
            return text
        if type_name.endswith("_ARRAY"):
            values = _json.loads(text)
            if not isinstance(values, list):
                raise ValueError
            kind = {"PARAMETER_DOUBLE_ARRAY": float, "PARAMETER_INTEGER_ARRAY": int,
                    "PARAMETER_BOOL_ARRAY": bool, "PARAMETER_STRING_ARRAY": str}[type_name]
            return [kind(v) for v in values]
    except (ValueError, KeyError):
        pass
    kind = type_name.removeprefix("PARAMETER_").lower().replace("_", " ")
    raise ValueError(f"'{text}' is not a {kind}")


def _type_name(value_type: int) -> str:
    from rcl_interfaces.msg import ParameterType
    return next((n for n in dir(ParameterType) if n.startswith("PARAMETER_")
                 and getattr(ParameterType, n) == value_type), str(value_type))


def _wait(rclpy, node, future, timeout, what):
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise ValueError(f"{what}: no reply within {timeout:g} s")
        rclpy.spin_once(node, timeout_sec=0.05)
    return future.result()


def cmd_param(args) -> int:
    _check_timeout(args)
    rclpy, node = _start("detune_param")
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    try:
        target = args.node if args.node.startswith("/") else f"/{args.node}"
        client = AsyncParameterClient(node, target)
        if not client.wait_for_services(timeout_sec=args.timeout):
            raise ValueError(f"no node {target} on domain {node.context.get_domain_id()} "
                             f"(its parameter services did not answer within {args.timeout:g} "
                             "s; see `detune-sim ros list`)")
        got = _wait(rclpy, node, client.get_parameters([args.name]), args.timeout,
                    f"{target} get_parameters")
        value = got.values[0] if got.values else None
        if value is None or value.type == 0:                        # PARAMETER_NOT_SET
            names = _wait(rclpy, node, client.list_parameters(), args.timeout,
                          f"{target} list_parameters").result.names
            raise ValueError(f"{target} has no parameter '{args.name}' (its parameters: "
                             f"{', '.join(sorted(names))})")
        type_name = _type_name(value.type)
        if args.param_command == "get":
            print(f"{args.name} = {parameter_value_to_python(value)!r} "
                  f"({type_name.removeprefix('PARAMETER_').lower()})")
            return 0
        try:
            new = parameter_value(args.value, type_name)
        except ValueError as exc:
            raise ValueError(f"{args.name}: {exc}") from None
        result = _wait(rclpy, node, client.set_parameters([Parameter(args.name, value=new)]),
                       args.timeout, f"{target} set_parameters").results[0]
        if not result.successful:
            raise ValueError(f"{target} rejected {args.name} = {args.value}: "
                             f"{result.reason or 'no reason given'}")
        print(f"{args.name} = {new!r} (set on {target})")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def cmd_call(args) -> int:
    _check_timeout(args)
    rclpy, node = _start("detune_call")
    try:
        service = node.resolve_service_name(args.service) if hasattr(
            node, "resolve_service_name") else args.service
        types = lambda: dict(node.get_service_names_and_types()).get(service)  # noqa: E731
        _discover(rclpy, node, args.timeout, until=lambda: bool(types()))
        if not types():
            raise ValueError(f"no service {service} on domain {node.context.get_domain_id()} "
                             f"within {args.timeout:g} s")
        type_name = types()[0]
        if type_name == TRIGGER:
            if args.data is not None:
                raise ValueError(f"{service} is a {TRIGGER}: it takes no argument")
            from std_srvs.srv import Trigger as kind
            request = kind.Request()
        elif type_name == SET_BOOL:
            if args.data is None:
                raise ValueError(f"{service} is a {SET_BOOL}: give true or false")
            from std_srvs.srv import SetBool as kind
            request = kind.Request(data=_bool(args.data, "the request"))
        else:
            raise ValueError(f"{service} is a {type_name}; only {TRIGGER} and {SET_BOOL} "
                             "can be called from here")
        client = node.create_client(kind, service)
        if not client.wait_for_service(timeout_sec=args.timeout):
            raise ValueError(f"{service} did not become ready within {args.timeout:g} s")
        reply = _wait(rclpy, node, client.call_async(request), args.timeout, service)
        print(reply.message if reply.success else f"not done: {reply.message}")
        return 0 if reply.success else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv=None) -> int:
    """``python -m ros_node.inspect list | echo | param | call``: as ``detune-sim ros``."""
    parser = argparse.ArgumentParser(prog="detune-sim ros", description=(
        "Inspect the live ROS 2 topics of the detune_sim nodes (domain: ROS_DOMAIN_ID)."))
    _fill(parser)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"detune-sim ros: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
