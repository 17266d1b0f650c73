"""ROS node ``pmsm_plant``: the PMSM drive plant of seed 003 and the rig's clock (see pmsm_plant_stage)."""

from drive_ros.main import stage_main
from drive_ros.node import WARN, StageNode

from .pmsm_plant_stage import PMSMPlantStage


class PMSMPlantNode(StageNode):
    """Hosts :class:`PMSMPlantStage`; reports refused (non-finite) commands."""

    def __init__(self, stage_cls=PMSMPlantStage, **kwargs):
        super().__init__(stage_cls, **kwargs)
        self._reported = 0

    def _do_step(self, t_k, inputs):
        super()._do_step(t_k, inputs)
        refusals = self.stage.refusals
        if len(refusals) > self._reported:
            for text in refusals[self._reported:]:
                self.get_logger().error(f"command refused, gates blocked: {text}")
            self._reported = len(refusals)
            self.health = (max(self.health[0], WARN), f"refused {len(refusals)} command(s): {refusals[-1]}")

    def extra_diagnostics(self):
        return {"refused_commands": str(len(self.stage.refusals))}


def main(args=None):
    stage_main(PMSMPlantStage, PMSMPlantNode, args)


if __name__ == "__main__":
    main()
