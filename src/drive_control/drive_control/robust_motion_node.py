"""ROS node ``robust_motion_controller``: DOB acceleration control or STR speed control (see robust_motion_stage)."""

from drive_ros.main import stage_main

from .robust_motion_stage import RobustMotionStage


def main(args=None):
    stage_main(RobustMotionStage, args=args)


if __name__ == "__main__":
    main()
