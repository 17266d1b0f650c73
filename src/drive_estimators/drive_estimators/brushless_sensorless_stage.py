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

The current model's corrections (9.22)-(9.23) are the type-2 design
:func:`~drive_estimators.brushless_sensorless.current_model_design` for the acceleration
``cm_design_acceleration`` (default: the FOC's default current limit, 2 x rated, at no load)
and the peak angle error ``cm_design_angle_error``; ``cm_gains`` (JSON ``K_theta``,
``K_omega``, ``K_omega_i``) overrides them (``K_omega_i`` = 0: the first-order speed loop).
``L_factor``, ``R_factor``, ``Ke_factor`` detune both models against the machine file (the
sensitivity to parameter errors); ``theta0`` is the estimators' initial angle (the rotor's
is unknown to them). A non-finite or lost input: nothing is published for that period and
the held sample is dropped (:attr:`BrushlessSensorlessStage.faults`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, fields, replace

from drive_core.errors import InputError, ParameterError
from drive_core.machines import rated_current_amplitude
from drive_core.pmsm_params import torque_constant
from drive_core.stage import InputSpec, ParamSpec, json_mapping
from drive_core.transforms import clarke

from .brushless_sensorless import (CurrentModelAngleEstimator, CurrentModelGains, VoltageModelAngleEstimator,
                                   current_model_design)
from .pmsm_estimator_stage import MACHINE_PARAMS, PMSMEstimatorStage


class BrushlessSensorlessStage(PMSMEstimatorStage):
    """Voltage-model and current-model angle/speed estimators of the PMSM (no shaft sensor)."""

    name = "brushless_sensorless"
    PARAMS = MACHINE_PARAMS + (
        ParamSpec("theta0", 0.0, "initial electrical angle estimate [rad]"),
        ParamSpec("direction", 1, "direction of rotation assumed by both estimators (+1 or -1)"),
        ParamSpec("omega_min", 20.0, "electrical speed below which the loop gains stop rising [rad/s]"),
        ParamSpec("vm_omega_n", 200.0, "voltage model: natural frequency of the angle loop [rad/s]"),
        ParamSpec("vm_zeta", 0.8, "voltage model: damping of the angle loop [-]"),
        ParamSpec("cm_gains", "", "current model: JSON mapping K_theta [1/s], K_omega [1/s], K_omega_i [1/s^2] "
                                  "of (9.22)-(9.23) over the designed ones (K_omega_i 0: first-order speed loop)"),
        ParamSpec("cm_design_acceleration", 0.0, "current model: mechanical acceleration the type-2 design follows "
                                                 "[rad/s^2] (0: k_t 2 I_rated / J, the FOC's default current "
                                                 "limit at no load)"),
        ParamSpec("cm_design_angle_error", 0.1, "current model: peak angle error of the design under that "
                                                "acceleration [rad el.]"),
        ParamSpec("L_factor", 1.0, "models' L / the machine file's Lq [-]"),
        ParamSpec("R_factor", 1.0, "models' R / the machine file's R [-]"),
        ParamSpec("Ke_factor", 1.0, "models' K_E / the machine file's psi_pm [-]"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"))
    OUTPUTS = ("sensorless_voltage_model", "sensorless_current_model")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        P = self.spec.parameters
        for key in ("L_factor", "R_factor", "Ke_factor"):
            if not (math.isfinite(c[key]) and c[key] > 0):
                raise ParameterError(f"{self.name}.{key}: must be a finite number > 0, got {c[key]!r}")
        model = {"L": c["L_factor"] * P.Lq, "R": c["R_factor"] * P.R, "Ke": c["Ke_factor"] * P.psi_pm,
                 "theta0": c["theta0"], "omega_min": c["omega_min"], "direction": c["direction"]}
        self.vm = VoltageModelAngleEstimator(P, self.dt, omega_n=c["vm_omega_n"], zeta=c["vm_zeta"], **model)
        self.cm_gains = self._current_model_gains(P)
        self.cm = CurrentModelAngleEstimator.with_gains(P, self.dt, self.cm_gains, **model)
        # held: (i_alpha, i_beta) of t_{k-1}

    def _current_model_gains(self, P) -> CurrentModelGains:
        """The type-2 design (:func:`current_model_design`) for ``cm_design_acceleration``
        (electrical: times ``p``), with the gains of ``cm_gains`` over it."""
        c = self.config
        a_m = c["cm_design_acceleration"]
        if not math.isfinite(a_m) or a_m < 0:
            raise ParameterError(f"{self.name}.cm_design_acceleration: must be a finite number >= 0 rad/s^2, "
                                 f"got {a_m!r}")
        if a_m == 0:
            I_r = rated_current_amplitude(self.spec)
            if I_r is None:
                raise ParameterError(f"{self.name}.cm_design_acceleration: > 0 required (the machine gives no "
                                     f"rated current)")
            a_m = torque_constant(P) * 2.0 * I_r / P.J
        gains = current_model_design(P.p * a_m, c["cm_design_angle_error"])
        given = json_mapping(c["cm_gains"], f"{self.name}.cm_gains")
        unknown = sorted(set(given) - {f.name for f in fields(CurrentModelGains)})
        if unknown:
            raise ParameterError(f"{self.name}.cm_gains: unknown gain(s) {', '.join(unknown)} "
                                 f"(K_theta, K_omega, K_omega_i)")
        return replace(gains, **given) if given else gains

    def describe(self):
        d = super().describe()
        d["current_model_gains"] = asdict(self.cm_gains)
        return d

    def _outputs(self) -> dict:
        return {"sensorless_voltage_model": {"x": self.vm.theta, "y": self.vm.omega_m, "z": self.vm.error[0]},
                "sensorless_current_model": {"x": self.cm.theta, "y": self.cm.omega_m, "z": self.cm.error[0]}}

    def step(self, k, t_ns, inputs):
        cur, volt = inputs.get("phase_currents"), inputs.get("phase_voltages")
        held = self.take_held()
        try:
            self.check_samples(cur, volt, use_shaft=False)
            i_ab = clarke(cur["x"], cur["y"], cur["z"])
            if held is not None:
                v_ab = clarke(volt["x"], volt["y"], volt["z"])
                self.vm.step(held, i_ab, v_ab)
                self.cm.step(held, i_ab, v_ab)
        except InputError as exc:
            return self.fault(t_ns, exc)
        self._held = i_ab
        return self._outputs()
