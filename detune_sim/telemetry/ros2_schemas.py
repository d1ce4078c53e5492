"""ROS 2 Jazzy message definitions, QoS profiles and hand-packed CDR encoders (no rclpy needed).

Schemas are stored the way rosbag2 writes them into MCAP (schema encoding ``ros2msg``): the
top-level ``.msg`` text, then each dependency preceded by a line of 80 ``=`` and ``MSG: pkg/Type``,
dependencies found by rosbag2's field-type regex, visited depth first in sorted order.
Messages are CDR little endian (XCDR1, as Fast DDS and rosbag2 write them): 4-byte encapsulation
header, then fields aligned to their size relative to the byte after that header.
"""
import re
import struct
from dataclasses import dataclass

import numpy as np

SEPARATOR = "=" * 80 + "\n"
CDR_LE_HEADER = b"\x00\x01\x00\x00"

# The .msg files of the ROS 2 Jazzy wheels (share/<pkg>/msg/<Type>.msg), byte for byte.
MSG_TEXT = {
    "builtin_interfaces/Time": """\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.\x20
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
""",
    "std_msgs/Header": """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
""",
    "sensor_msgs/JointState": """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
""",
    "std_msgs/MultiArrayDimension": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string label   # label of given dimension
uint32 size    # size of given dimension (in type units)
uint32 stride  # stride of given dimension
""",
    "std_msgs/MultiArrayLayout": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# The multiarray declares a generic multi-dimensional array of a
# particular data type.  Dimensions are ordered from outer most
# to inner most.
#
# Accessors should ALWAYS be written in terms of dimension stride
# and specified outer-most dimension first.
#
# multiarray(i,j,k) = data[data_offset + dim_stride[1]*i + dim_stride[2]*j + k]
#
# A standard, 3-channel 640x480 image with interleaved color channels
# would be specified as:
#
# dim[0].label  = "height"
# dim[0].size   = 480
# dim[0].stride = 3*640*480 = 921600  (note dim[0] stride is just size of image)
# dim[1].label  = "width"
# dim[1].size   = 640
# dim[1].stride = 3*640 = 1920
# dim[2].label  = "channel"
# dim[2].size   = 3
# dim[2].stride = 3
#
# multiarray(i,j,k) refers to the ith row, jth column, and kth channel.

MultiArrayDimension[] dim # Array of dimension properties
uint32 data_offset        # padding bytes at front of data
""",
    "std_msgs/Float64MultiArray": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

# Please look at the MultiArrayLayout message definition for
# documentation on all multiarrays.

MultiArrayLayout  layout        # specification of data layout
float64[]         data          # array of data
""",
    "diagnostic_msgs/KeyValue": """\
# What to label this value when viewing.
string key
# A value to track over time.
string value
""",
    "diagnostic_msgs/DiagnosticStatus": """\
# This message holds the status of an individual component of the robot.

# Possible levels of operations.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

# Level of operation enumerated above.
byte level
# A description of the test/component reporting.
string name
# A description of the status.
string message
# A hardware unique string.
string hardware_id
# An array of values associated with the status.
KeyValue[] values

""",
    "std_msgs/String": """\
# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
""",
    "diagnostic_msgs/DiagnosticArray": """\
# This message is used to send diagnostic information about the state of the robot.
std_msgs/Header header # for timestamp
DiagnosticStatus[] status # an array of components being reported on
""",
}

_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")   # rosbag2's regex
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string"}


def _short(type_name: str) -> str:
    """'pkg/msg/Type' -> 'pkg/Type' (the form .msg fields and rosbag2's MSG: lines use)."""
    parts = type_name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def _dependencies(text: str, package: str) -> list:
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name not in _PRIMITIVES:
            deps.add(name if "/" in name else f"{package}/{name}")
    return sorted(deps)


def full_definition(type_name: str, load=None) -> str:
    """Concatenated ros2msg text of ``type_name`` as rosbag2 stores it in MCAP schemas.

    ``load('pkg/Type') -> str`` reads one .msg file (default: the texts in ``MSG_TEXT``).
    """
    load = load or (lambda name: MSG_TEXT[name])
    seen = set()

    def expand(name: str) -> str:
        text = load(name)
        for dep in _dependencies(text, name.split("/")[0]):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + SEPARATOR + f"MSG: {dep}\n" + expand(dep)
        return text

    return expand(_short(type_name))


@dataclass(frozen=True)
class Ros2Schema:
    """An MCAP schema record: name 'pkg/msg/Type', ros2msg text, RIHS01 type hash (Jazzy)."""

    name: str
    type_hash: str

    @property
    def definition(self) -> str:
        return full_definition(self.name)


JOINT_STATE = Ros2Schema(
    "sensor_msgs/msg/JointState",
    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e")
FLOAT64_MULTI_ARRAY = Ros2Schema(
    "std_msgs/msg/Float64MultiArray",
    "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f")
DIAGNOSTIC_ARRAY = Ros2Schema(
    "diagnostic_msgs/msg/DiagnosticArray",
    "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e")
STRING = Ros2Schema(
    "std_msgs/msg/String",
    "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")


# ---------------------------------------------------------------- QoS (rosbag2 metadata v9)

INFINITE = (9223372036, 854775807)   # RMW_DURATION_INFINITE as rosbag2 writes it


@dataclass(frozen=True)
class QosProfile:
    """An offered QoS profile; policy names as rmw_qos_*_to_str (rosbag2 >= Jazzy)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple = INFINITE
    lifespan: tuple = INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple = INFINITE
    avoid_ros_namespace_conventions: bool = False

    def to_yaml(self) -> str:
        """One item of rosbag2's ``offered_qos_profiles`` sequence (yaml-cpp layout)."""
        lines = []
        for key, value in self.__dict__.items():
            if isinstance(value, tuple):
                lines += [f"{key}:", f"  sec: {value[0]}", f"  nsec: {value[1]}"]
            elif isinstance(value, bool):
                lines.append(f"{key}: {str(value).lower()}")
            else:
                lines.append(f"{key}: {value}")
        return "- " + "\n  ".join(lines)


def qos_yaml(profiles) -> str:
    """The ``offered_qos_profiles`` channel-metadata string (YAML::Dump: no final newline)."""
    return "\n".join(p.to_yaml() for p in profiles)


def parse_qos_yaml(text: str) -> list:
    """Parse an ``offered_qos_profiles`` string in the block layout rosbag2 writes."""
    items, item, nested = [], None, None
    for raw in text.splitlines():
        if not raw.strip():
            continue
        if raw.startswith("- "):
            item = {}
            items.append(item)
            raw = "  " + raw[2:]
        if item is None or ":" not in raw:
            raise ValueError(f"unexpected QoS YAML line {raw.strip()!r}")
        key, _, value = raw.strip().partition(":")
        value = value.strip()
        if len(raw) - len(raw.lstrip()) > 2:
            nested[key] = int(value)
        elif value:
            item[key] = value
        else:
            nested = item[key] = {}
    return [_qos_from_dict(d) for d in items]


def _qos_from_dict(d: dict) -> QosProfile:
    kwargs = {}
    for key, default in QosProfile().__dict__.items():
        if key not in d:
            continue
        value = d[key]
        if isinstance(default, tuple):
            kwargs[key] = (value["sec"], value["nsec"])
        elif isinstance(default, bool):
            kwargs[key] = value.lower() == "true"
        elif isinstance(default, int):
            kwargs[key] = int(value)
        else:
            kwargs[key] = value
    return QosProfile(**kwargs)


# ---------------------------------------------------------------- CDR encoding

class CdrWriter:
    """Minimal XCDR1 little-endian writer for the message types above."""

    def __init__(self):
        self.buf = bytearray(CDR_LE_HEADER)

    def _align(self, size: int):
        self.buf += b"\0" * (-(len(self.buf) - 4) % size)

    def u8(self, value: int):
        self.buf.append(value)

    def u32(self, value: int):
        self._align(4)
        self.buf += struct.pack("<I", value)

    def stamp(self, t_ns: int):
        sec, nanosec = divmod(int(t_ns), 1_000_000_000)
        self._align(4)
        self.buf += struct.pack("<iI", sec, nanosec)

    def string(self, text: str):
        data = text.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\0"

    def strings(self, texts):
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def float64s(self, values) -> int:
        """Write a float64 sequence; returns the byte offset of its first element."""
        values = np.ascontiguousarray(values, dtype="<f8")
        self.u32(values.size)
        if values.size:
            self._align(8)
        offset = len(self.buf)
        self.buf += values.tobytes()
        return offset

    def header(self, t_ns: int, frame_id: str):
        self.stamp(t_ns)
        self.string(frame_id)


class JointStateEncoder:
    """Vectorised sensor_msgs/msg/JointState CDR for a fixed joint list and frame.

    The layout is fixed by the names, so one template is packed once and each block only
    overwrites the stamp and the three float64 arrays with numpy.
    """

    def __init__(self, names, frame_id: str):
        self.n = len(names)
        cdr = CdrWriter()
        cdr.header(0, frame_id)
        cdr.strings(list(names))
        self.offsets = [cdr.float64s(np.zeros(self.n)) for _ in range(3)]
        self.template = np.frombuffer(bytes(cdr.buf), dtype=np.uint8)
        self.size = self.template.size

    def encode(self, t_ns, position, velocity, effort) -> bytes:
        """Messages of one block back to back: row i is ``[i * size, (i + 1) * size)``."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        m = t_ns.size
        buf = np.empty((m, self.size), dtype=np.uint8)
        buf[:] = self.template
        sec, nanosec = np.divmod(t_ns, 1_000_000_000)
        buf[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(m, 4)
        buf[:, 8:12] = nanosec.astype("<u4").view(np.uint8).reshape(m, 4)
        width = 8 * self.n
        for offset, values in zip(self.offsets, (position, velocity, effort)):
            column = np.ascontiguousarray(values, dtype="<f8").reshape(m, self.n)
            buf[:, offset:offset + width] = column.view(np.uint8)
        return buf.tobytes()


def decode_joint_states(datas, decode):
    """Blade states of a block of JointState CDR messages -> (t_ns, names, pos, vel, effort).

    Blocks of identical layout (same names and frame, what TelemetryWriter writes) are read
    with numpy at fixed offsets; anything else goes through ``decode`` (generic decoder).
    """
    first = decode(datas[0])
    names = list(first.name)
    layout = JointStateEncoder(names, first.header.frame_id)
    size, n = layout.size, len(names)
    if n and all(len(d) == size for d in datas):
        buf = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), size)
        fixed = np.ones(size, dtype=bool)        # everything but the stamp and the values
        fixed[4:12] = False
        for offset in layout.offsets:
            fixed[offset:offset + 8 * n] = False
        if np.array_equal(buf[:, fixed], np.broadcast_to(layout.template[fixed],
                                                         (len(datas), int(fixed.sum())))):
            sec = buf[:, 4:8].copy().view("<i4").ravel().astype(np.int64)
            nanosec = buf[:, 8:12].copy().view("<u4").ravel().astype(np.int64)
            arrays = [buf[:, o:o + 8 * n].copy().view("<f8") for o in layout.offsets]
            return (sec * 1_000_000_000 + nanosec, names, *arrays)
    t_ns, arrays = [], ([], [], [])
    for data in datas:
        msg = decode(data)
        t_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        for out, values in zip(arrays, (msg.position, msg.velocity, msg.effort)):
            out.append(values if len(values) == n else [np.nan] * n)
    return (np.asarray(t_ns, np.int64), names, *[np.asarray(a, float).reshape(-1, n)
                                                  for a in arrays])


def encode_string(text: str) -> bytes:
    """std_msgs/msg/String."""
    cdr = CdrWriter()
    cdr.string(text)
    return bytes(cdr.buf)


def encode_float64_multiarray(dims, data) -> bytes:
    """std_msgs/msg/Float64MultiArray; ``dims`` = [(label, size, stride), ...], data_offset 0."""
    cdr = CdrWriter()
    cdr.u32(len(dims))
    for label, size, stride in dims:
        cdr.string(label)
        cdr.u32(size)
        cdr.u32(stride)
    cdr.u32(0)
    cdr.float64s(data)
    return bytes(cdr.buf)


@dataclass(frozen=True)
class DiagnosticStatus:
    """diagnostic_msgs/msg/DiagnosticStatus; level OK=0, WARN=1, ERROR=2, STALE=3."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple = ()   # ((key, value), ...) strings


OK, WARN, ERROR, STALE = 0, 1, 2, 3


def encode_diagnostic_array(t_ns: int, frame_id: str, statuses) -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray with header stamp ``t_ns``."""
    cdr = CdrWriter()
    cdr.header(t_ns, frame_id)
    cdr.u32(len(statuses))
    for status in statuses:
        cdr.u8(status.level)
        cdr.string(status.name)
        cdr.string(status.message)
        cdr.string(status.hardware_id)
        cdr.u32(len(status.values))
        for key, value in status.values:
            cdr.string(key)
            cdr.string(value)
    return bytes(cdr.buf)


# ---------------------------------------------------------------- modal damping layout

MODE_PREFIX = "mode:"
QUANTITIES = "quantity:damping,frequency"


def modal_layout(labels) -> list:
    """MultiArrayLayout dims of a 2 x n_modes array: row 0 damping d, row 1 frequency.

    ``data[j]`` is the damping of mode j and ``data[n + j]`` its frequency; the mode labels
    ride in ``dim[1].label`` as ``mode:<l0>,<l1>,...`` (commas inside a label become ';').
    """
    n = len(labels)
    names = ",".join(str(label).replace(",", ";") for label in labels)
    return [(QUANTITIES, 2, 2 * n), (MODE_PREFIX + names, n, n)]


def modal_labels(dim_labels) -> list:
    """Mode labels back from the dim labels of a /modal_damping message (see modal_layout)."""
    if len(dim_labels) != 2 or not dim_labels[1].startswith(MODE_PREFIX):
        raise ValueError(f"not a detune_sim modal damping layout: {list(dim_labels)}")
    names = dim_labels[1][len(MODE_PREFIX):]
    return names.split(",") if names else []


# ---------------------------------------------------------------- tip-timing layouts

PROBE_PREFIX = "probe_deg:"
BLADE_PREFIX = "blade:"
ONCE_PER_REV_QUANTITIES = "quantity:start_s,end_s,revolution"


def tip_timing_layout(probes_deg, blade_names) -> list:
    """MultiArrayLayout dims of a P x N (probe, blade) array: ``data[p * N + j]`` is probe p,
    blade j; the probe angles (deg) ride in ``dim[0].label`` as ``probe_deg:<a0>,<a1>,...``,
    the blade names in ``dim[1].label`` as ``blade:<name0>,...``."""
    p, n = len(probes_deg), len(blade_names)
    angles = ",".join(f"{float(a):.12g}" for a in probes_deg)
    return [(PROBE_PREFIX + angles, p, p * n), (BLADE_PREFIX + ",".join(blade_names), n, n)]


def tip_timing_labels(dim_labels) -> tuple:
    """(probe angles in deg, blade names) from the dim labels of a tip-timing message."""
    if (len(dim_labels) != 2 or not dim_labels[0].startswith(PROBE_PREFIX)
            or not dim_labels[1].startswith(BLADE_PREFIX)):
        raise ValueError(f"not a detune_sim tip-timing layout: {list(dim_labels)}")
    angles = [float(a) for a in dim_labels[0][len(PROBE_PREFIX):].split(",")]
    return angles, dim_labels[1][len(BLADE_PREFIX):].split(",")


def once_per_rev_layout() -> list:
    """Dims of a once-per-revolution message: [start time s, end time s, revolution index]."""
    return [(ONCE_PER_REV_QUANTITIES, 3, 3)]


def decode_float64_multiarrays(datas, decode) -> tuple:
    """Float64MultiArray CDR messages of one layout -> (dim labels, data (n_messages, size)).

    Messages of identical length and layout bytes (what TelemetryWriter writes) are read with
    numpy at a fixed offset; anything else through ``decode`` (a generic decoder)."""
    first = decode(datas[0])
    labels = [d.label for d in first.layout.dim]
    size = len(first.data)
    head = len(datas[0]) - 8 * size
    if size and all(len(d) == len(datas[0]) and d[:head] == datas[0][:head] for d in datas):
        buf = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), -1)
        return labels, buf[:, head:].copy().view("<f8")
    rows = [np.asarray(decode(d).data, dtype=float) for d in datas]
    if any(r.size != size for r in rows):
        raise ValueError("tip-timing messages of different sizes in one topic")
    return labels, np.array(rows).reshape(len(datas), size)
