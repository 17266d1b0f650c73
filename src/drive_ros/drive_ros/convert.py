"""rclpy messages from the rig's flat values (the nodes' ``/diagnostics``).

The lockstep streams cross the topics as CDR bytes (:mod:`drive_core.cdr`); this module
builds rclpy message objects where a node needs one.

The flat values of each message type are the same as in ``drive_rig.bagio`` (the
composed run and the bag tools use them without rclpy):

========================  ===================================================
type                      flat values
========================  ===================================================
Vector3Stamped            ``x``, ``y``, ``z``
JointState (one joint)    ``position``, ``velocity``, ``effort`` (None: empty)
WrenchStamped             ``torque_z``, ``force_z``
Temperature               ``temperature``, ``variance``
Clock                     (none: the time is the stamp)
String                    ``data``
DiagnosticArray           ``status``: list of dicts (level, name, message,
                          hardware_id, values)
========================  ===================================================
"""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Temperature
from std_msgs.msg import String

from drive_core.topics import SHAFT_JOINT_NAME, topic

NS_PER_S = 1_000_000_000


def time_msg(t_ns: int) -> Time:
    """builtin_interfaces/Time for an integer nanosecond stamp (t >= 0)."""
    t_ns = int(t_ns)
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def to_msg(key: str, t_ns: int, values: dict | None = None, frame_id: str = ""):
    """Build the rclpy message of topic ``key`` stamped ``t_ns`` from flat ``values``."""
    values = values or {}
    msg_type = topic(key).msg_type
    if msg_type == "geometry_msgs/msg/Vector3Stamped":
        m = Vector3Stamped()
        m.header.stamp = time_msg(t_ns)
        m.header.frame_id = frame_id
        m.vector.x = float(values.get("x", 0.0))
        m.vector.y = float(values.get("y", 0.0))
        m.vector.z = float(values.get("z", 0.0))
        return m
    if msg_type == "sensor_msgs/msg/JointState":
        m = JointState()
        m.header.stamp = time_msg(t_ns)
        m.header.frame_id = frame_id
        m.name = [SHAFT_JOINT_NAME]
        m.position = [float(values["position"])] if values.get("position") is not None else []
        m.velocity = [float(values["velocity"])] if values.get("velocity") is not None else []
        m.effort = [float(values["effort"])] if values.get("effort") is not None else []
        return m
    if msg_type == "geometry_msgs/msg/WrenchStamped":
        m = WrenchStamped()
        m.header.stamp = time_msg(t_ns)
        m.header.frame_id = frame_id
        m.wrench.torque.z = float(values.get("torque_z", 0.0))
        m.wrench.force.z = float(values.get("force_z", 0.0))
        return m
    if msg_type == "sensor_msgs/msg/Temperature":
        m = Temperature()
        m.header.stamp = time_msg(t_ns)
        m.header.frame_id = frame_id
        m.temperature = float(values.get("temperature", 0.0))
        m.variance = float(values.get("variance", 0.0))
        return m
    if msg_type == "rosgraph_msgs/msg/Clock":
        return Clock(clock=time_msg(t_ns))
    if msg_type == "std_msgs/msg/String":
        return String(data=str(values.get("data", "")))
    if msg_type == "diagnostic_msgs/msg/DiagnosticArray":
        m = DiagnosticArray()
        m.header.stamp = time_msg(t_ns)
        for st in values.get("status", []):
            s = DiagnosticStatus()
            s.level = bytes([int(st.get("level", 0))])
            s.name = str(st.get("name", ""))
            s.message = str(st.get("message", ""))
            s.hardware_id = str(st.get("hardware_id", ""))
            s.values = [KeyValue(key=str(k), value=str(v)) for k, v in st.get("values", {}).items()]
            m.status.append(s)
        return m
    raise ValueError(f"no conversion for message type {msg_type}")
