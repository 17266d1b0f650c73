"""ROS node ``scenario``: publishes an experiment's speed reference and load command."""

from drive_ros.main import stage_main

from .scenario_stage import ScenarioStage


def main(args=None):
    stage_main(ScenarioStage, args=args)


if __name__ == "__main__":
    main()
