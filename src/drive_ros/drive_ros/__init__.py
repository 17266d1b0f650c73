"""The thin ROS shell shared by the rig's nodes.

Everything here is transport: QoS profiles, conversion between rclpy messages and the
rig's flat values, the lockstep input store, a node base class that counts what it
publishes and reports health on ``/diagnostics``, and a uniform ``main``. No physics.
"""
