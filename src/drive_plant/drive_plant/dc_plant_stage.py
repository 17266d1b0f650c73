"""Lockstep stage of the DC drive plant (the rig's master clock).

Turns the period's flat inputs (voltage command, load-torque command, protection limits)
into a call of :meth:`drive_plant.dc_plant.DCDrivePlant.step` and the plant's
measurements into the contract's flat output values. No transport here.
"""

from __future__ import annotations

import numpy as np

from drive_core.machines import load_machine_with_overrides
from drive_core.stage import ParamSpec

from .dc_plant import DCDrivePlant
from .plant_stage import FLYWHEEL_PARAMS, DrivePlantStage, plant_params


class DCPlantStage(DrivePlantStage):
    """DC motor + converter + sensors + load machine; publishes ``t_{k+1}`` after step ``k``."""

    PARAMS = plant_params(
        "festo_emms_as_70", *FLYWHEEL_PARAMS,
        ParamSpec("thermal_speedup", 1.0, "divide the winding heat capacity C_w by this factor (>= 1; "
                                          "machines with the winding thermal network C_w, G_wa only)"))
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.plant = DCDrivePlant(self.spec, self.dt, seed=c["seed"],
                                  substeps=c["substeps"] or None, omega0=c["omega0"],
                                  J_extra_profile=c["J_extra_profile"] or None,
                                  J_extra_coupling=c["J_extra_coupling"],
                                  thermal_speedup=c["thermal_speedup"])

    def _outputs(self) -> dict:
        m = self.plant.measure()
        return {
            "clock": {},
            "phase_currents": {"x": m.i_a, "y": 0.0, "z": 0.0},
            "phase_voltages": {"x": m.v_a, "y": 0.0, "z": 0.0},
            "shaft": {"position": m.theta_m, "velocity": m.omega_m, "effort": m.torque_shaft},
        }

    # -- the fused composed run (drive_rig.fused) -------------------------------------
    FUSED_ROLE = "dc_plant"

    def fused_unsupported(self) -> str | None:
        """Why the fused loop cannot run this plant: the flywheel schedule changes ``pm``
        between periods in Python (:class:`~drive_plant.load_machine.FlywheelCoupling`),
        which the compiled loop does not mirror; the per-stage run honours it."""
        if self.plant.flywheel is not None:
            return "the plant's inertia schedule (J_extra_profile) runs per stage"
        return None

    def fused_params(self) -> dict:
        """Parameter vectors of :func:`drive_plant.plant_kernels.dc_plant_period`, the
        encoder's ring buffer (shared, advanced in place) and the ADC (noise source)."""
        p = self.plant
        return {"pm": p.motor.pm, "pp": p.pp, "pa": p.adc.pa, "pe": p.encoder.pe,
                "hist": p.encoder.hist, "ring": p.encoder.ring, "adc": p.adc,
                "use_protection": self.config["use_protection"], "use_load": self.config["use_load"]}

    def fused_state(self) -> np.ndarray:
        """``[i_a, omega_m, theta_m, T_L, T_cmd, v_avg, blocked, i_meas, theta_meas,
        omega_meas, n_events]`` (SI)."""
        p = self.plant
        m = p.motor
        return np.array([m.i_a, m.omega_m, m.theta_m, p.load.T_L, p.load.T_cmd, p._v_avg,
                         float(p._blocked), p._i_meas, p._theta_meas, p._omega_meas,
                         float(m.n_events)], dtype=np.float64)

    def fused_restore(self, x: np.ndarray, periods: int) -> None:
        """Take the state back after the fused loop has advanced ``periods`` periods."""
        p = self.plant
        m = p.motor
        v = x.tolist()
        m.i_a, m.omega_m, m.theta_m, p.load.T_L, p.load.T_cmd, p._v_avg = v[:6]
        p._blocked = bool(v[6])
        p._i_meas, p._theta_meas, p._omega_meas = v[7:10]
        m.n_events = int(v[10])
        p._k += periods
        p.t_ns = p._k * p.dt_ns
