"""ROS node ``im_observer`` (see im_observer_stage)."""

from drive_ros.main import stage_main

from .im_observer_stage import IMObserverStage


def main(args=None):
    stage_main(IMObserverStage, args=args)


if __name__ == "__main__":
    main()
