"""Lockstep stage of the DC drive plant (the rig's master clock).

Turns the period's flat inputs (voltage command, load-torque command, protection limits)
into a call of :meth:`drive_plant.dc_plant.DCDrivePlant.step` and the plant's
measurements into the contract's flat output values. No transport here.
"""

from __future__ import annotations

from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage

from .dc_plant import DCDrivePlant


class DCPlantStage(Stage):
    """DC motor + converter + sensors + load machine; publishes ``t_{k+1}`` after step ``k``."""

    name = "plant"
    master = True
    leading = True
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "built-in machine name or path of a machine YAML file"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the machine (the truth plant)"),
        ParamSpec("seed", 0, "seed of the sensor-noise generator"),
        ParamSpec("substeps", 0, "integration substeps per control period (0: automatic)"),
        ParamSpec("omega0", 0.0, "initial speed [rad/s]"),
        ParamSpec("use_protection", True, "wait for the supervisor's limits each period (torque enable)"),
        ParamSpec("use_load", True, "wait for the load machine's torque command each period"),
    )
    # the supervisor's limits of the previous period: it works beside the controller, off
    # the loop's critical path (a DSP's protection interrupt acts one period later too)
    INPUTS = (InputSpec("voltage_command"), InputSpec("load_torque_command"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.plant = DCDrivePlant(self.spec, self.dt, seed=c["seed"],
                                  substeps=c["substeps"] or None, omega0=c["omega0"])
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
        return {
            "clock": {},
            "phase_currents": {"x": m.i_a, "y": 0.0, "z": 0.0},
            "phase_voltages": {"x": m.v_a, "y": 0.0, "z": 0.0},
            "shaft": {"position": m.theta_m, "velocity": m.omega_m, "effort": m.torque_shaft},
        }

    def initial_outputs(self):
        return self._outputs()

    def step(self, k, t_ns, inputs):
        cmd = inputs.get("voltage_command")
        limits = inputs.get("protection_limits")
        load = inputs.get("load_torque_command")
        enable = cmd is not None and (limits is None or limits["y"] >= 0.5)
        v_ref = cmd["x"] if cmd is not None else 0.0
        T_load = load["torque_z"] if load is not None else 0.0
        refused = self.plant.step(v_ref, T_load, enable=enable)
        if refused:
            self.refusals.append(f"t = {t_ns * 1e-9:.6f} s: {refused}")
        return self._outputs()

    def describe(self):
        d = super().describe()
        d["machine"] = self.spec.to_mapping()
        return d
