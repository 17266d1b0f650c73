"""The node shell every plant shares: a StageNode that reports refused commands."""

from drive_ros.node import WARN, StageNode


class PlantNode(StageNode):
    """Hosts a plant stage (:class:`drive_plant.plant_stage.DrivePlantStage`); logs each
    refused (non-finite) command and counts them on ``/diagnostics``."""

    def __init__(self, stage_cls, **kwargs):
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
