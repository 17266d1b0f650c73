"""Lockstep stage of seed 001's sensorless angle estimators of the brushless motor (§9.3.1):
the voltage model (9.16)-(9.18) and the current model (9.19)-(9.23), side by side, open loop.

Wraps :class:`drive_estimators.brushless_sensorless.VoltageModelAngleEstimator` and
:class:`~drive_estimators.brushless_sensorless.CurrentModelAngleEstimator`. It uses **no
shaft sensor**: inputs at step ``k``, stamped ``t_k``, are the measured phase currents and
the applied phase voltages averaged over ``[t_{k-1}, t_k]``; both estimators advance over
that period (amplitude-invariant Clarke transform, stationary frame). The encoder stays in
the graph for the FOC and as the reference the recording compares the estimates with
(:mod:`drive_rig.brushless_analysis`): the estimators run beside the encoder-based
controller, or close its loop (``pmsm_foc_controller``'s ``angle_source``, which takes
these outputs at lag 1; scenario ``pmsm_sensorless_speed_step``).

Outputs stamped ``t_k`` (at ``k = 0`` the initial values):

* ``sensorless_voltage_model``: ``x`` = estimated electrical angle ``theta_c`` [rad]
  (unwrapped), ``y`` = estimated mechanical speed [rad/s], ``z`` = ``Delta v_gamma`` of
  (9.18) [V];
* ``sensorless_current_model``: ``x``, ``y`` the same, ``z`` = ``Delta i_gamma`` of (9.21) [A].

``L_factor``, ``R_factor``, ``Ke_factor`` detune both models against the machine file (the
sensitivity to parameter errors); ``theta0`` is the estimators' initial angle (the rotor's
is unknown to them). A non-finite or lost input: nothing is published for that period and
the held sample is dropped (:attr:`BrushlessSensorlessStage.faults`).
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage
from drive_core.transforms import clarke

from .brushless_sensorless import CurrentModelAngleEstimator, VoltageModelAngleEstimator


class BrushlessSensorlessStage(Stage):
    """Voltage-model and current-model angle/speed estimators of the PMSM (no shaft sensor)."""

    name = "brushless_sensorless"
    PARAMS = (
        ParamSpec("machine", "grcar_pmac", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model"),
        ParamSpec("theta0", 0.0, "initial electrical angle estimate [rad]"),
        ParamSpec("direction", 1, "direction of rotation assumed by both estimators (+1 or -1)"),
        ParamSpec("omega_min", 20.0, "electrical speed below which the loop gains stop rising [rad/s]"),
        ParamSpec("vm_omega_n", 200.0, "voltage model: natural frequency of the angle loop [rad/s]"),
        ParamSpec("vm_zeta", 0.8, "voltage model: damping of the angle loop [-]"),
        ParamSpec("cm_K_theta", 200.0, "current model: angle correction rate of (9.22) [1/s]"),
        ParamSpec("cm_K_omega", 100.0, "current model: speed correction rate of (9.23) [1/s]"),
        ParamSpec("L_factor", 1.0, "models' L / the machine file's Lq [-]"),
        ParamSpec("R_factor", 1.0, "models' R / the machine file's R [-]"),
        ParamSpec("Ke_factor", 1.0, "models' K_E / the machine file's psi_pm [-]"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"))
    OUTPUTS = ("sensorless_voltage_model", "sensorless_current_model")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        if self.spec.machine != "pmsm":
            raise ParameterError(f"{self.name}.machine: needs a pmsm machine, got {self.spec.machine!r}")
        P = self.spec.parameters
        for key in ("L_factor", "R_factor", "Ke_factor"):
            if not (math.isfinite(c[key]) and c[key] > 0):
                raise ParameterError(f"{self.name}.{key}: must be a finite number > 0, got {c[key]!r}")
        model = {"L": c["L_factor"] * P.Lq, "R": c["R_factor"] * P.R, "Ke": c["Ke_factor"] * P.psi_pm,
                 "theta0": c["theta0"], "omega_min": c["omega_min"], "direction": c["direction"]}
        self.vm = VoltageModelAngleEstimator(P, self.dt, omega_n=c["vm_omega_n"], zeta=c["vm_zeta"], **model)
        self.cm = CurrentModelAngleEstimator(P, self.dt, K_theta=c["cm_K_theta"], K_omega=c["cm_K_omega"],
                                             **model)
        self.p = P.p
        self._held = None            # (i_alpha, i_beta) of t_{k-1}
        self.faults: list[str] = []

    def _outputs(self) -> dict:
        return {"sensorless_voltage_model": {"x": self.vm.theta, "y": self.vm.omega_m, "z": self.vm.error[0]},
                "sensorless_current_model": {"x": self.cm.theta, "y": self.cm.omega_m, "z": self.cm.error[0]}}

    def step(self, k, t_ns, inputs):
        cur, volt = inputs.get("phase_currents"), inputs.get("phase_voltages")
        held, self._held = self._held, None
        try:
            if cur is None or volt is None:
                raise InputError("phase currents and phase voltages are needed (one is lost)")
            vals = (cur["x"], cur["y"], cur["z"], volt["x"], volt["y"], volt["z"])
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
                raise InputError(f"non-finite input (ia, ib, ic, va, vb, vc) = {vals!r}")
            i_ab = clarke(cur["x"], cur["y"], cur["z"])
            if held is not None:
                v_ab = clarke(volt["x"], volt["y"], volt["z"])
                self.vm.step(held, i_ab, v_ab)
                self.cm.step(held, i_ab, v_ab)
        except InputError as exc:
            self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
            return {}
        self._held = i_ab
        return self._outputs()
