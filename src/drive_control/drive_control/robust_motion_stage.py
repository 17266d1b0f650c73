"""Lockstep stage of the robust motion controllers (seed 001 §9.4): DOB acceleration control or STR.

Same inputs, lags and protection handling as the DC controller stage
(:mod:`drive_control.dc_controller_stage`): measured current and shaft at ``t_k``, the speed
reference stamped ``t_k``, the protection limits of ``t_{k-1}``. Outputs the armature
voltage command and the current reference, plus

* ``dob`` (:class:`~drive_control.robust_motion.RobustAccelerationController`):
  ``disturbance_estimate`` (torque.z = :math:`\\hat T_{dis}` [N m], force.z = acceleration
  reference [rad/s^2]);
* ``str`` (:class:`~drive_control.robust_motion.SelfTuningSpeedController`, fed with the
  encoder *angle*): ``speed_estimate`` (x = observed speed [rad/s], y = the observer's
  :math:`\\hat T_{dis}` [N m], z = identified inertia :math:`\\hat J` [kg m^2]).
"""

from __future__ import annotations

import math

from drive_core.errors import InputError
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping

from .robust_motion import make_motion_controller


class RobustMotionStage(Stage):
    """Robust speed control of the DC machine on its nominal model (DOB or STR)."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model (detuning)"),
        ParamSpec("controller", "dob", "dob (acceleration control with disturbance feedback, Figs. 9-19..9-21) "
                                       "or str (self-tuning speed control with inertia identification, Fig. 9-23)"),
        ParamSpec("settings", "", "JSON mapping of controller settings (K_v, g, dob_feedback, ... / K, M, omega_s, ...)"),
        ParamSpec("i_max", 0.0, "current limit before the supervisor's first limit [A] (0: 2 x rated)"),
        ParamSpec("use_protection", True, "take the current limit and enable from the supervisor"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("speed_reference"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("voltage_command", "current_reference", "disturbance_estimate", "speed_estimate")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        settings = json_mapping(c["settings"], "controller.settings")
        self.kind = c["controller"]
        if self.kind == "str" and "angle_resolution" not in settings:
            settings["angle_resolution"] = 2.0 * math.pi / self.spec.sensors.encoder_cpr
        self.core = make_motion_controller(self.kind, self.spec, self.dt, **settings)
        self.OUTPUTS = ("voltage_command", "current_reference",
                        "disturbance_estimate" if self.kind == "dob" else "speed_estimate")
        rated_i = self.spec.rated.I or 1.0
        self.i_max_nominal = c["i_max"] if c["i_max"] > 0 else 2.0 * rated_i
        self.V_dc = self.spec.converter.V_dc
        self.enabled = True
        self.faults: list[str] = []

    def active_inputs(self):
        return tuple(i for i in self.INPUTS
                     if not (i.key == "protection_limits" and not self.config["use_protection"]))

    def step(self, k, t_ns, inputs):
        i_a = inputs["phase_currents"]["x"]
        shaft = inputs.get("shaft")   # None: declared lost by the node
        field = "position" if self.kind == "str" else "velocity"
        y = shaft[field] if shaft is not None and shaft[field] is not None else math.nan
        ref = inputs.get("speed_reference")
        omega_ref = ref["velocity"] if ref is not None and ref["velocity"] is not None else 0.0
        limits = inputs.get("protection_limits")
        i_max, enabled = self.i_max_nominal, True
        if limits is not None:
            i_max, enabled = limits["x"], limits["y"] >= 0.5
        if not enabled:
            if self.enabled:
                self.core.reset()   # no integrator or observer wind-up while the gates are blocked
            self.enabled = False
            out_v, out_i = 0.0, 0.0
        else:
            self.enabled = True
            try:
                out = self.core.step_values(omega_ref, y, i_a, i_max, self.V_dc)
                out_v, out_i = out.v_ref, out.i_ref
            except InputError as exc:
                # no valid measurement, no valid command: the plant refuses it, the supervisor trips
                self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
                self.core.reset()
                out_v, out_i = math.nan, math.nan
        outputs = {"voltage_command": {"x": out_v, "y": 0.0, "z": 0.0},
                   "current_reference": {"x": out_i, "y": 0.0, "z": 0.0}}
        c = self.core
        if self.kind == "dob":
            outputs["disturbance_estimate"] = {"torque_z": c.T_dis, "force_z": c.accel_ref}
        else:
            outputs["speed_estimate"] = {"x": c.omega_hat, "y": c.observer.T_dis, "z": c.J_hat}
        return outputs

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = self.core.describe()
        return d
