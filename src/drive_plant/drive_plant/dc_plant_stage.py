"""Lockstep stage of the DC drive plant (the rig's master clock).

Turns the period's flat inputs (voltage command, load-torque command, protection limits)
into a call of :meth:`drive_plant.dc_plant.DCDrivePlant.step` and the plant's
measurements into the contract's flat output values. No transport here.
"""

from __future__ import annotations

from drive_core.machines import load_machine_with_overrides

from .dc_plant import DCDrivePlant
from .plant_stage import DrivePlantStage, plant_params


class DCPlantStage(DrivePlantStage):
    """DC motor + converter + sensors + load machine; publishes ``t_{k+1}`` after step ``k``."""

    PARAMS = plant_params("festo_emms_as_70")
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.plant = DCDrivePlant(self.spec, self.dt, seed=c["seed"],
                                  substeps=c["substeps"] or None, omega0=c["omega0"])

    def _outputs(self) -> dict:
        m = self.plant.measure()
        return {
            "clock": {},
            "phase_currents": {"x": m.i_a, "y": 0.0, "z": 0.0},
            "phase_voltages": {"x": m.v_a, "y": 0.0, "z": 0.0},
            "shaft": {"position": m.theta_m, "velocity": m.omega_m, "effort": m.torque_shaft},
        }
