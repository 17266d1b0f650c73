"""What every plant stage shares: the lockstep master's inputs, safe state and refusals.

A plant stage (DC, induction, PMSM) is the rig's master clock: it waits for the period's
voltage command and load-torque command and consults the supervisor's limits of the
previous period; with the torque enable at 0 (or no command) the converter's gates are
blocked; a non-finite command is refused by the plant core and logged here. Subclasses
say how a command maps to the core (one armature voltage or three phase voltages) and
turn the core's measurement into the contract's flat outputs.
"""

from __future__ import annotations

from drive_core.stage import InputSpec, ParamSpec, Stage


#: the flywheel schedule of :class:`drive_plant.load_machine.FlywheelCoupling` (seed 001 Fig. 9-24),
#: declared by the DC and PMSM plant stages
FLYWHEEL_PARAMS = (
    ParamSpec("J_extra_profile", "", "profile (JSON) of an extra flywheel inertia [kg m^2] the load side "
                                     "couples to the shaft (seed 001 Fig. 9-24); empty: none"),
    ParamSpec("J_extra_coupling", "speed", "speed (synchronised flywheel, speed continuous) or momentum "
                                           "(flywheel at rest, angular momentum conserved)"),
)


def plant_params(default_machine: str, *extra: ParamSpec) -> tuple:
    """The parameters every plant stage declares, then its own."""
    return (
        ParamSpec("machine", default_machine, "built-in machine name or path of a machine YAML file"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the machine (the truth plant)"),
        ParamSpec("seed", 0, "seed of the sensor-noise generator"),
        ParamSpec("substeps", 0, "integration substeps per control period (0: automatic)"),
        ParamSpec("omega0", 0.0, "initial speed [rad/s]"),
        ParamSpec("use_protection", True, "wait for the supervisor's limits each period (torque enable)"),
        ParamSpec("use_load", True, "wait for the load machine's torque command each period"),
    ) + tuple(extra)


class DrivePlantStage(Stage):
    """Base of the plant stages; subclasses set ``plant`` and implement :meth:`_outputs`."""

    name = "plant"
    master = True
    NODE_SHELL = "drive_plant.plant_node:PlantNode"
    leading = True
    # the supervisor's limits of the previous period: it works beside the controller, off
    # the loop's critical path (a DSP's protection interrupt acts one period later too)
    INPUTS = (InputSpec("voltage_command"), InputSpec("load_torque_command"),
              InputSpec("protection_limits", lag=1))
    phases = 1   # 1: the command is x (DC armature); 3: x, y, z = va*, vb*, vc*

    def __init__(self, config=None):
        super().__init__(config)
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
        raise NotImplementedError

    def initial_outputs(self):
        return self._outputs()

    def step(self, k, t_ns, inputs):
        cmd = inputs.get("voltage_command")
        limits = inputs.get("protection_limits")
        load = inputs.get("load_torque_command")
        enable = cmd is not None and (limits is None or limits["y"] >= 0.5)
        if self.phases == 1:
            v_ref = cmd["x"] if cmd is not None else 0.0
        else:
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


def three_phase_outputs(m, T_rotor: float) -> dict:
    """Contract outputs of a three-phase plant measurement (``T_rotor``: rotor or magnet [degC])."""
    ia, ib, ic = m.i_abc
    va, vb, vc = m.v_abc
    return {
        "clock": {},
        "phase_currents": {"x": ia, "y": ib, "z": ic},
        "phase_voltages": {"x": va, "y": vb, "z": vc},
        "shaft": {"position": m.theta_m, "velocity": m.omega_m, "effort": None},
        "temperature_stator": {"temperature": m.T_stator, "variance": 0.0},
        "temperature_rotor": {"temperature": T_rotor, "variance": 0.0},
    }
