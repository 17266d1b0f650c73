"""Lockstep stage of the experiment director: speed reference and load-torque command.

Run one period ahead: on ``/clock = t_k`` it publishes the values for ``t_{k+1}`` (and
those for ``t_0`` at start), so it is off the critical path of the loop.

The load command is ``T_L* = load_profile(t) + load_speed_gain(t) * omega_m``: a time
profile (an active, torque-controlled load) plus an optional speed-proportional part,
which makes the torque-controlled load machine emulate a dynamo loaded by a resistor
bank (seed 000's rig: ``T = K^2 omega / R_bank``, a passive load that cannot drive the
shaft backwards; switching the bank is a step in the gain profile). The speed term uses
the measured speed of ``t_k`` for the command of ``t_{k+1}``, as a dynamometer
controller does.
"""

from __future__ import annotations

from drive_core.profile_kernels import load_command
from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage

_ZERO = '{"kind": "constant", "value": 0.0}'


class ScenarioStage(Stage):
    """Evaluates the speed-reference and load profiles of an experiment."""

    name = "scenario"
    leading = True
    PARAMS = (
        ParamSpec("speed_profile", _ZERO, "speed reference profile [rad/s] (JSON)"),
        ParamSpec("load_profile", _ZERO, "load torque command profile [N m] (JSON)"),
        ParamSpec("load_speed_gain", _ZERO,
                  "profile of the speed-proportional load [N m s/rad]: dynamo + resistor bank (JSON)"),
    )
    INPUTS = (InputSpec("clock"), InputSpec("shaft"))
    OUTPUTS = ("speed_reference", "load_torque_command")

    def __init__(self, config=None):
        super().__init__(config)
        self.speed = Profile.parse(self.config["speed_profile"], "scenario.speed_profile")
        self.load = Profile.parse(self.config["load_profile"], "scenario.load_profile")
        self.gain = Profile.parse(self.config["load_speed_gain"], "scenario.load_speed_gain")
        d = self.gain.data
        self.passive = not (d["kind"] == "constant" and d["value"] == 0.0)

    def active_inputs(self):
        return self.INPUTS if self.passive else (self.INPUTS[0],)

    def _at(self, t_ns: int, omega_m: float) -> dict:
        t = t_ns * 1e-9
        T_L = load_command(*self.load.encoded(), *self.gain.encoded(), self.passive, t, float(omega_m))
        return {"speed_reference": {"position": None, "velocity": self.speed.value(t), "effort": None},
                "load_torque_command": {"torque_z": T_L, "force_z": 0.0}}

    def initial_outputs(self):
        return self._at(0, 0.0)

    def step(self, k, t_ns, inputs):
        shaft = inputs.get("shaft")
        omega = shaft["velocity"] if shaft is not None and shaft["velocity"] is not None else 0.0
        return self._at(t_ns + self.dt_ns, omega)

    # -- the fused composed run (drive_rig.fused) -------------------------------------
    FUSED_ROLE = "scenario"

    def fused_params(self) -> dict:
        """The three profiles encoded for :func:`drive_core.profile_kernels.profile_value`."""
        return {"speed": self.speed.encoded(), "load": self.load.encoded(),
                "gain": self.gain.encoded(), "passive": self.passive}
