"""The thin ROS shell shared by the rig's nodes.

Everything here is transport: QoS profiles, conversion between rclpy messages and the
rig's flat values, the lockstep input store, a node base class that counts what it
publishes and reports health on ``/diagnostics``, and a uniform ``main``. No physics.
"""

from pathlib import Path as _Path

FASTDDS_PROFILE = _Path(__file__).with_name("fastdds_profile.xml")


def with_fastdds_profile(env: dict) -> dict:
    """``env`` with the rig's Fast DDS profile unless the user chose one (no rclpy import)."""
    env = dict(env)
    if not env.get("FASTRTPS_DEFAULT_PROFILES_FILE") and not env.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
    return env
