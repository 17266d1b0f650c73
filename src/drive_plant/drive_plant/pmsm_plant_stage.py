"""Lockstep stage of the PMSM drive plant of seed 003 (the rig's master clock).

Turns the period's flat inputs (voltage command ``x, y, z = va*, vb*, vc*``, load-torque
command, protection limits) into a call of :meth:`drive_plant.pmsm_plant.PMSMDrivePlant.step`,
and turns the plant's measurements into the contract's flat output values: phase currents
``x, y, z = ia, ib, ic``, applied phase-to-neutral voltages, shaft (no torque sensor: effort
empty), the stator temperature and, on ``temperature_rotor``, the **magnet** temperature (the
PMSM's rotor node is its magnets). No transport here. The counterpart of
:class:`drive_plant.im_plant_stage.IMPlantStage`.

Non-ideal effects: the thermal model is always on; ``harmonics`` and ``cogging`` switch the
6th/12th flux harmonics and the cogging torque of
:data:`drive_core.pmsm_params.GRCAR_PMAC_EXTRAS` (the rig's values for the Grčar machine,
docs/pmsm.md) on or off. They are applied to whichever PMSM ``machine`` names (cogging
needs its ``Ns``).
"""

from __future__ import annotations

from drive_core.machines import load_machine_with_overrides
from drive_core.pmsm_params import CoggingParams, FluxHarmonics, grcar_pmac_extras
from drive_core.stage import InputSpec, ParamSpec, Stage

from .pmsm_plant import PMSMDrivePlant


class PMSMPlantStage(Stage):
    """PMSM + inverter + thermal + sensors + DC load machine; publishes ``t_{k+1}`` after step ``k``."""

    name = "plant"
    master = True
    leading = True
    PARAMS = (
        ParamSpec("machine", "grcar_pmac", "built-in machine name or path of a machine YAML file"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the machine (the truth plant)"),
        ParamSpec("seed", 0, "seed of the sensor-noise generator"),
        ParamSpec("substeps", 0, "integration substeps per control period (0: automatic)"),
        ParamSpec("omega0", 0.0, "initial speed [rad/s]"),
        ParamSpec("use_protection", True, "wait for the supervisor's limits each period (torque enable)"),
        ParamSpec("use_load", True, "wait for the load machine's torque command each period"),
        ParamSpec("harmonics", True, "6th/12th flux-linkage harmonics (GRCAR_PMAC_EXTRAS)"),
        ParamSpec("cogging", True, "cogging torque (GRCAR_PMAC_EXTRAS)"),
    )
    INPUTS = (InputSpec("voltage_command"), InputSpec("load_torque_command"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft",
               "temperature_stator", "temperature_rotor")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        extras = grcar_pmac_extras()
        if not c["harmonics"]:
            extras = extras.replace(flux=FluxHarmonics())
        if not c["cogging"]:
            extras = extras.replace(cogging=CoggingParams())
        self.extras = extras
        self.plant = PMSMDrivePlant(self.spec, self.dt, seed=c["seed"],
                                    substeps=c["substeps"] or None, omega0=c["omega0"],
                                    extras=extras)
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
            "temperature_rotor": {"temperature": m.T_magnet, "variance": 0.0},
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
        d["extras"] = self.extras.to_mapping()
        d["temperature_rotor"] = "magnet temperature [degC]"
        return d
