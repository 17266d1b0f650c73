"""ROS node ``pmsm_plant``: the PMSM drive plant of seed 003 and the rig's clock (see pmsm_plant_stage)."""

from drive_ros.main import stage_main

from .pmsm_plant_stage import PMSMPlantStage


def main(args=None):
    stage_main(PMSMPlantStage, args=args)


if __name__ == "__main__":
    main()
