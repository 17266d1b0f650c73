"""ROS node ``load_torque_observer`` (see load_torque_observer_stage)."""

from drive_ros.main import stage_main

from .load_torque_observer_stage import LoadTorqueObserverStage


def main(args=None):
    stage_main(LoadTorqueObserverStage, args=args)


if __name__ == "__main__":
    main()
