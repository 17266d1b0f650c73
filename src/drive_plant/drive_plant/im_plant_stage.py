"""Lockstep stage of the induction-motor drive plant (the rig's master clock).

Turns the period's flat inputs (voltage command ``x, y, z = va*, vb*, vc*``, load-torque
command, protection limits) into a call of :meth:`drive_plant.im_plant.IMDrivePlant.step`,
and turns the plant's measurements into the contract's flat output values: phase currents
``x, y, z = ia, ib, ic``, applied phase-to-neutral voltages, shaft, and the stator and rotor
temperatures. No transport here. This is the counterpart of
:class:`drive_plant.dc_plant_stage.DCPlantStage`.
"""

from __future__ import annotations

from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage

from .im_plant import IMDrivePlant


class IMPlantStage(Stage):
    """IM + inverter + thermal/deep-bar + sensors + load machine; publishes ``t_{k+1}`` after step ``k``."""

    name = "plant"
    master = True
    leading = True
    PARAMS = (
        ParamSpec("machine", "aeg_eam90sy4", "built-in machine name or path of a machine YAML file"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the machine (the truth plant)"),
        ParamSpec("seed", 0, "seed of the sensor-noise generator"),
        ParamSpec("substeps", 0, "integration substeps per control period (0: automatic)"),
        ParamSpec("omega0", 0.0, "initial speed [rad/s]"),
        ParamSpec("use_protection", True, "wait for the supervisor's limits each period (torque enable)"),
        ParamSpec("use_load", True, "wait for the load machine's torque command each period"),
        ParamSpec("thermal", True, "stator/rotor thermal network drives Rs and Rr"),
        ParamSpec("deep_bar", True, "rotor resistance and leakage follow the slip frequency"),
        ParamSpec("ambient", 20.0, "ambient and initial temperature [degC]"),
        ParamSpec("thermal_period", 0.1, "thermal network step [s] (losses averaged over it)"),
    )
    # the supervisor's limits of the previous period (as the DC plant: off the critical path)
    INPUTS = (InputSpec("voltage_command"), InputSpec("load_torque_command"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft",
               "temperature_stator", "temperature_rotor")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.plant = IMDrivePlant(self.spec, self.dt, seed=c["seed"],
                                  substeps=c["substeps"] or None, omega0=c["omega0"],
                                  thermal=c["thermal"], deep_bar=c["deep_bar"],
                                  ambient=c["ambient"], thermal_period=c["thermal_period"])
        self.refusals: list[str] = []

    def active_inputs(self):
        drop = set()
        if not self.config["use_protection"]:
            drop.add("protection_limits")
        if not self.config["use_load"]:
            drop.add("load_torque_command")
        return tuple(i for i in self.INPUTS if i.key not in drop)

    def missing(self, k, available):
        missing = super().missing(k, available)
        limits = available.get("protection_limits")
        if limits is not None and limits["y"] < 0.5 and "voltage_command" in missing:
            missing.remove("voltage_command")  # safe state: gates blocked, no command needed
        return missing

    def _outputs(self) -> dict:
        m = self.plant.measure()
        ia, ib, ic = m.i_abc
        va, vb, vc = m.v_abc
        return {
            "clock": {},
            "phase_currents": {"x": ia, "y": ib, "z": ic},
            "phase_voltages": {"x": va, "y": vb, "z": vc},
            "shaft": {"position": m.theta_m, "velocity": m.omega_m, "effort": None},
            "temperature_stator": {"temperature": m.T_stator, "variance": 0.0},
            "temperature_rotor": {"temperature": m.T_rotor, "variance": 0.0},
        }

    def initial_outputs(self):
        return self._outputs()

    def step(self, k, t_ns, inputs):
        cmd = inputs.get("voltage_command")
        limits = inputs.get("protection_limits")
        load = inputs.get("load_torque_command")
        enable = cmd is not None and (limits is None or limits["y"] >= 0.5)
        v_ref = (cmd["x"], cmd["y"], cmd["z"]) if cmd is not None else (0.0, 0.0, 0.0)
        T_load = load["torque_z"] if load is not None else 0.0
        refused = self.plant.step(v_ref, T_load, enable=enable)
        if refused:
            self.refusals.append(f"t = {t_ns * 1e-9:.6f} s: {refused}")
        return self._outputs()

    def describe(self):
        d = super().describe()
        d["machine"] = self.spec.to_mapping()
        return d
