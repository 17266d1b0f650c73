"""Lockstep stage of the induction-motor drive plant (the rig's master clock).

Turns the period's flat inputs (voltage command ``x, y, z = va*, vb*, vc*``, load-torque
command, protection limits) into a call of :meth:`drive_plant.im_plant.IMDrivePlant.step`,
and turns the plant's measurements into the contract's flat output values: phase currents
``x, y, z = ia, ib, ic``, applied phase-to-neutral voltages, shaft, and the stator and rotor
temperatures. No transport here. This is the counterpart of
:class:`drive_plant.dc_plant_stage.DCPlantStage`.
"""

from __future__ import annotations

from drive_core.im_params import DeepBarRotorParams, ThermalParams
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import ParamSpec, json_mapping

from .im_plant import IMDrivePlant
from .plant_stage import DrivePlantStage, plant_params, three_phase_outputs


def deep_bar_params(text: str) -> DeepBarRotorParams | None:
    """The stage's ``deep_bar_params`` (JSON mapping of
    :class:`~drive_core.im_params.DeepBarRotorParams` overrides, seed 000 §III.B: the bar
    shares of the DC ``Rr`` and ``Llr``) validated; "" is None, the plant's default shares.

    Raises
    ------
    ParameterError
        Unknown key, or a share not in ``(0, 1]``.
    """
    m = json_mapping(text, "plant.deep_bar_params")
    return DeepBarRotorParams.from_mapping(m, "plant.deep_bar_params") if m else None


class IMPlantStage(DrivePlantStage):
    """IM + inverter + thermal/deep-bar + sensors + load machine; publishes ``t_{k+1}`` after step ``k``."""

    phases = 3
    PARAMS = plant_params("aeg_eam90sy4",
        ParamSpec("thermal", True, "stator/rotor thermal network drives Rs and Rr"),
        ParamSpec("deep_bar", True, "rotor resistance and leakage follow the slip frequency"),
        ParamSpec("ambient", 20.0, "ambient and initial temperature [degC]"),
        ParamSpec("thermal_period", 0.1, "thermal network step [s] (losses averaged over it)"),
        ParamSpec("thermal_params", "", "JSON mapping of ThermalParams overrides for the plant's network"),
        ParamSpec("deep_bar_params", "", "JSON mapping of DeepBarRotorParams overrides (share_R, share_L: "
                                         "the bar shares of Rr and Llr) for the deep-bar rotor"),
    )
    OUTPUTS = ("clock", "phase_currents", "phase_voltages", "shaft",
               "temperature_stator", "temperature_rotor")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.plant = IMDrivePlant(self.spec, self.dt, seed=c["seed"],
                                  substeps=c["substeps"] or None, omega0=c["omega0"],
                                  thermal=c["thermal"], deep_bar=c["deep_bar"],
                                  ambient=c["ambient"], thermal_period=c["thermal_period"],
                                  thermal_params=ThermalParams.from_mapping(
                                      json_mapping(c["thermal_params"], "plant.thermal_params"),
                                      "plant.thermal_params"),
                                  rotor_params=deep_bar_params(c["deep_bar_params"]))

    def _outputs(self) -> dict:
        m = self.plant.measure()
        return three_phase_outputs(m, m.T_rotor)

    # -- the fused composed run (drive_rig.fused_im) ----------------------------------
    FUSED_ROLE = "im_plant"

    def fused_params(self) -> dict:
        """The compiled period's parameter vectors and arrays
        (:func:`drive_plant.im_kernels.im_plant_period`) and the stage's input flags."""
        p = self.plant
        e = p.encoder
        return {"qp": p.qp, "mp": p.motor._mp, "tq": p.tq, "dbp": p.dbp, "R": p.deep_bar._R_arr,
                "L": p.deep_bar._L_arr, "pa": p.adcs[0].pa, "hist": e.hist, "ring": e.ring,
                "pe": e.pe, "use_protection": bool(self.config["use_protection"]),
                "use_load": bool(self.config["use_load"])}

    def fused_state(self):
        """:data:`drive_plant.im_kernels.PLANT_STATE` (the encoder's ring buffer is shared in place)."""
        return self.plant.kernel_state()

    def fused_restore(self, x) -> None:
        """Take the state back after the fused periods."""
        self.plant.set_kernel_state(x)
