"""ROS node ``irfoc_controller``: sensorless IRFOC of the induction machine with the global
parameter estimator (seed 000 Figs. 2 and 5; see irfoc_stage)."""

from drive_ros.main import stage_main

from .irfoc_stage import IRFOCStage


def main(args=None):
    stage_main(IRFOCStage, args=args)


if __name__ == "__main__":
    main()
