"""ROS node ``im_plant``: the induction-motor drive plant and the rig's clock (see im_plant_stage)."""

from drive_ros.main import stage_main

from .im_plant_stage import IMPlantStage


def main(args=None):
    stage_main(IMPlantStage, args=args)


if __name__ == "__main__":
    main()
