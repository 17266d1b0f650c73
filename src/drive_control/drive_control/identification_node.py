"""ROS node ``im_identification``: the induction motor's self-commissioning (see identification_stage)."""

from drive_ros.main import stage_main

from .identification_stage import IdentificationStage


def main(args=None):
    stage_main(IdentificationStage, args=args)


if __name__ == "__main__":
    main()
