"""Lockstep stage of the PMSM speed controller: FOC with ``i_d = 0`` (seed 003, classical).

Wraps :class:`drive_control.pmsm_foc.PMSMFOCController`. Inputs at step ``k``
(docs/architecture.md, lockstep):

* ``phase_currents`` stamped ``t_k``: ``x, y, z`` = measured ``i_a, i_b, i_c`` [A];
* ``shaft`` stamped ``t_k``: ``position`` = encoder angle ``theta_m`` [rad] (electrical angle
  ``p theta_m``), ``velocity`` = measured speed [rad/s] (the speed loop's feedback);
* ``speed_reference`` stamped ``t_k``: ``velocity`` [rad/s] (0 when absent);
* ``protection_limits`` stamped ``t_{k-1}`` (lag 1; ``use_protection`` false drops it):
  ``x`` = the current limit [A] applied to ``|i_q*|``, ``y`` = torque enable. While the
  enable is 0 the command is zero and the PIs are reset (no wind-up). At ``k = 0`` the
  controller's own ``i_max`` applies.

Outputs stamped ``t_k``:

* ``voltage_command``: ``x, y, z`` = ``v_a*, v_b*, v_c*`` [V] (no zero sequence);
* ``current_reference``: ``x`` = ``i_d*`` (0) [A], ``y`` = ``i_q*`` [A], ``z`` = the torque
  reference ``3/2 p psi_pm i_q*`` [N m] (the project's use of the spare field).

A non-finite current, angle, speed or reference (or a lost shaft message: the angle is
needed) is a fault (:attr:`PMSMFOCStage.faults`): the PIs are reset and the command is NaN,
which the plant refuses (gates blocked) and the supervisor trips on, as in the other
controller stages.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides, rated_current_amplitude
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping

from .pmsm_foc import PMSMFOCConfig, PMSMFOCController


class PMSMFOCStage(Stage):
    """Speed-controlled FOC (``i_d = 0``) of the PMSM, encoder angle and speed."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "grcar_pmac", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model (detuning)"),
        ParamSpec("gains", "", "JSON mapping: PMSMFOCConfig.for_machine design bandwidths "
                               "(current_bw, speed_bw [rad/s]) or PMSMFOCConfig fields"),
        ParamSpec("i_max", 0.0, "current limit of the speed loop [A peak] (0: 2 x rated)"),
        ParamSpec("use_protection", True, "take the current limit and enable from the supervisor"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("speed_reference"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("voltage_command", "current_reference")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        if self.spec.machine != "pmsm":
            raise ParameterError(f"controller.machine: the PMSM FOC needs a pmsm machine, "
                                 f"got {self.spec.machine!r}")
        gains = json_mapping(c["gains"], "controller.gains")
        if c["i_max"] > 0:
            i_max = c["i_max"]
        else:
            I_r = rated_current_amplitude(self.spec)
            if I_r is None:
                raise ParameterError("controller.i_max: > 0 required (the machine gives no rated current)")
            i_max = 2.0 * I_r
        try:
            self.foc_config = PMSMFOCConfig.for_machine(self.spec.parameters, V_dc=self.spec.converter.V_dc,
                                                        i_max=i_max, **gains)
        except TypeError as exc:
            raise ParameterError(f"controller.gains: {exc}") from None
        self.core = PMSMFOCController(self.spec.parameters, self.foc_config)
        self.enabled = True
        self.faults: list[str] = []
        self.last_output = None

    def active_inputs(self):
        if self.config["use_protection"]:
            return tuple(self.INPUTS)
        return tuple(i for i in self.INPUTS if i.key != "protection_limits")

    def step(self, k, t_ns, inputs):
        limits = inputs.get("protection_limits")
        i_q_limit = None
        enabled = True
        if limits is not None:
            i_q_limit, enabled = max(limits["x"], 0.0), limits["y"] >= 0.5
        if not enabled:
            if self.enabled:
                self.core.reset()
            self.enabled = False
            return {"voltage_command": {"x": 0.0, "y": 0.0, "z": 0.0},
                    "current_reference": {"x": 0.0, "y": 0.0, "z": 0.0}}
        self.enabled = True
        cur = inputs["phase_currents"]
        shaft = inputs.get("shaft")
        ref = inputs.get("speed_reference")
        omega_ref = ref["velocity"] if ref is not None and ref["velocity"] is not None else 0.0
        t = t_ns * 1e-9
        try:
            if shaft is None:
                raise InputError("pmsm_foc: shaft message lost (angle and speed needed)")
            out = self.core.compute_output(omega_ref, cur["x"], cur["y"], cur["z"],
                                           shaft["position"], shaft["velocity"], self.dt,
                                           i_q_limit=i_q_limit)
            self.core.update(self.dt)
        except InputError as exc:
            self.faults.append(f"t = {t:.6f} s: {exc}")
            self.core.reset()
            nan = math.nan
            return {"voltage_command": {"x": nan, "y": nan, "z": nan},
                    "current_reference": {"x": nan, "y": nan, "z": nan}}
        self.last_output = out
        return {"voltage_command": {"x": out.v_a, "y": out.v_b, "z": out.v_c},
                "current_reference": {"x": out.i_d_ref, "y": out.i_q_ref, "z": out.T_ref}}

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = {f: getattr(self.foc_config, f) for f in self.foc_config.__dataclass_fields__}
        d["current_reference_z"] = "torque reference 3/2 p psi_pm i_q* [N m]"
        return d
