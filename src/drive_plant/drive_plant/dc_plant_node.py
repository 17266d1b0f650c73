"""ROS node ``dc_plant``: the DC drive plant and the rig's clock (see dc_plant_stage)."""

from drive_ros.main import stage_main

from .dc_plant_stage import DCPlantStage


def main(args=None):
    stage_main(DCPlantStage, args=args)


if __name__ == "__main__":
    main()
