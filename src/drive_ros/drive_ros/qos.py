"""QoS profiles of the rig (see docs/architecture.md, "QoS").

Lockstep and recorded streams are reliable with a deep keep-last history: a recorder that
falls a few thousand samples behind still gets every one (``ros-on-pypi.md``: keep-last 10
loses samples at 1 kHz already). The experiment description is transient-local so a
recorder that joins late still receives it.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STREAM_DEPTH = 10000

STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=STREAM_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def qos_for(key: str) -> QoSProfile:
    """The profile of topic ``key`` (drive_core.topics)."""
    return LATCHED_QOS if key == "description" else STREAM_QOS
