"""Lockstep stage of the experiment director: speed reference and load-torque command.

A pure function of time, run one period ahead: on ``/clock = t_k`` it publishes the values
for ``t_{k+1}`` (and those for ``t_0`` at start), so it is never on the critical path.
"""

from __future__ import annotations

from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage


class ScenarioStage(Stage):
    """Evaluates the speed-reference and load-torque profiles of an experiment."""

    name = "scenario"
    leading = True
    PARAMS = (
        ParamSpec("speed_profile", '{"kind": "constant", "value": 0.0}', "speed reference profile [rad/s] (JSON)"),
        ParamSpec("load_profile", '{"kind": "constant", "value": 0.0}', "load torque command profile [N m] (JSON)"),
    )
    INPUTS = (InputSpec("clock"),)
    OUTPUTS = ("speed_reference", "load_torque_command")

    def __init__(self, config=None):
        super().__init__(config)
        self.speed = Profile.parse(self.config["speed_profile"], "scenario.speed_profile")
        self.load = Profile.parse(self.config["load_profile"], "scenario.load_profile")

    def _at(self, t_ns: int) -> dict:
        t = t_ns * 1e-9
        return {"speed_reference": {"position": None, "velocity": self.speed.value(t), "effort": None},
                "load_torque_command": {"torque_z": self.load.value(t), "force_z": 0.0}}

    def initial_outputs(self):
        return self._at(0)

    def step(self, k, t_ns, inputs):
        return self._at(t_ns + self.dt_ns)
