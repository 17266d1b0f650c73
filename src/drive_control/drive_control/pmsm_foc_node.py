"""ROS node ``pmsm_foc_controller``: speed-controlled FOC (i_d = 0) of the PMSM of seed 003
(see pmsm_foc_stage)."""

from drive_ros.main import stage_main

from .pmsm_foc_stage import PMSMFOCStage


def main(args=None):
    stage_main(PMSMFOCStage, args=args)


if __name__ == "__main__":
    main()
