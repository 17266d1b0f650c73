"""ROS node ``instantaneous_speed_observer`` (see instantaneous_speed_observer_stage)."""

from drive_ros.main import stage_main

from .instantaneous_speed_observer_stage import InstantaneousSpeedObserverStage


def main(args=None):
    stage_main(InstantaneousSpeedObserverStage, args=args)


if __name__ == "__main__":
    main()
