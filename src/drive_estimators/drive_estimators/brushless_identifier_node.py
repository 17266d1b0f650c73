"""ROS node ``brushless_identifier`` (see brushless_identifier_stage)."""

from drive_ros.main import stage_main

from .brushless_identifier_stage import BrushlessIdentifierStage


def main(args=None):
    stage_main(BrushlessIdentifierStage, args=args)


if __name__ == "__main__":
    main()
