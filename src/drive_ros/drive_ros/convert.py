"""Conversion between rclpy messages and the rig's flat values.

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


def from_msg(key: str, msg) -> tuple[int | None, dict]:
    """Stamp [ns] (None for String) and flat values of an rclpy message of topic ``key``."""
    msg_type = topic(key).msg_type
    if msg_type == "geometry_msgs/msg/Vector3Stamped":
        v = msg.vector
        return stamp_ns(msg.header.stamp), {"x": v.x, "y": v.y, "z": v.z}
    if msg_type == "sensor_msgs/msg/JointState":
        return stamp_ns(msg.header.stamp), {
            "position": msg.position[0] if len(msg.position) else None,
            "velocity": msg.velocity[0] if len(msg.velocity) else None,
            "effort": msg.effort[0] if len(msg.effort) else None,
        }
    if msg_type == "geometry_msgs/msg/WrenchStamped":
        return stamp_ns(msg.header.stamp), {"torque_z": msg.wrench.torque.z,
                                            "force_z": msg.wrench.force.z}
    if msg_type == "sensor_msgs/msg/Temperature":
        return stamp_ns(msg.header.stamp), {"temperature": msg.temperature,
                                            "variance": msg.variance}
    if msg_type == "rosgraph_msgs/msg/Clock":
        return stamp_ns(msg.clock), {}
    if msg_type == "std_msgs/msg/String":
        return None, {"data": msg.data}
    if msg_type == "diagnostic_msgs/msg/DiagnosticArray":
        status = [{"level": s.level[0] if isinstance(s.level, (bytes, bytearray)) else int(s.level),
                   "name": s.name, "message": s.message, "hardware_id": s.hardware_id,
                   "values": {kv.key: kv.value for kv in s.values}} for s in msg.status]
        return stamp_ns(msg.header.stamp), {"status": status}
    raise ValueError(f"no conversion for message type {msg_type}")


class Filler:
    """A reusable outgoing message of one topic: ``fill(t_ns, values)`` sets its fields.

    Building a message object costs more than the rest of a node's period (~20 us for a
    Vector3Stamped with its Header and Time); publishing serialises at once, so one
    instance per publisher can be refilled every period.
    """

    def __init__(self, key: str, frame_id: str = ""):
        self.key = key
        self.msg_type = topic(key).msg_type
        self.msg = to_msg(key, 0, {}, frame_id) if self.msg_type != "diagnostic_msgs/msg/DiagnosticArray" else None
        self._fill = {
            "geometry_msgs/msg/Vector3Stamped": self._vector3,
            "sensor_msgs/msg/JointState": self._joint,
            "geometry_msgs/msg/WrenchStamped": self._wrench,
            "rosgraph_msgs/msg/Clock": self._clock,
        }.get(self.msg_type)

    def fill(self, t_ns: int, values: dict):
        if self._fill is None:
            return to_msg(self.key, t_ns, values)
        return self._fill(int(t_ns), values)

    def _stamp(self, stamp, t_ns):
        stamp.sec = t_ns // NS_PER_S
        stamp.nanosec = t_ns % NS_PER_S

    def _vector3(self, t_ns, values):
        m = self.msg
        self._stamp(m.header.stamp, t_ns)
        v = m.vector
        v.x = float(values.get("x", 0.0))
        v.y = float(values.get("y", 0.0))
        v.z = float(values.get("z", 0.0))
        return m

    def _joint(self, t_ns, values):
        m = self.msg
        self._stamp(m.header.stamp, t_ns)
        p, w, e = values.get("position"), values.get("velocity"), values.get("effort")
        m.position = [float(p)] if p is not None else []
        m.velocity = [float(w)] if w is not None else []
        m.effort = [float(e)] if e is not None else []
        return m

    def _wrench(self, t_ns, values):
        m = self.msg
        self._stamp(m.header.stamp, t_ns)
        m.wrench.torque.z = float(values.get("torque_z", 0.0))
        m.wrench.force.z = float(values.get("force_z", 0.0))
        return m

    def _clock(self, t_ns, values):
        self._stamp(self.msg.clock, t_ns)
        return self.msg
