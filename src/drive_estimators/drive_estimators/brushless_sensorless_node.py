"""ROS node ``brushless_sensorless`` (see brushless_sensorless_stage)."""

from drive_ros.main import stage_main

from .brushless_sensorless_stage import BrushlessSensorlessStage


def main(args=None):
    stage_main(BrushlessSensorlessStage, args=args)


if __name__ == "__main__":
    main()
