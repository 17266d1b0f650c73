"""Pure shared definitions of the drive rig: machine parameters, topics, errors.

Nothing in this package imports rclpy: plant, controller, estimator and protection
cores, the composed (middleware-free) runner and the bag tools all use it.
"""

__version__ = "0.1.0"
