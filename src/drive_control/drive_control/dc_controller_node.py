"""ROS node ``dc_controller``: the DC drive's speed/current controller (see dc_controller_stage)."""

from drive_ros.main import stage_main

from .dc_controller_stage import DCControllerStage


def main(args=None):
    stage_main(DCControllerStage, args=args)


if __name__ == "__main__":
    main()
