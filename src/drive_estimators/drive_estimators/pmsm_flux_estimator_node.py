"""ROS node ``pmsm_flux_estimator`` (see pmsm_flux_estimator_stage)."""

from drive_ros.main import stage_main

from .pmsm_flux_estimator_stage import PMSMFluxEstimatorStage


def main(args=None):
    stage_main(PMSMFluxEstimatorStage, args=args)


if __name__ == "__main__":
    main()
