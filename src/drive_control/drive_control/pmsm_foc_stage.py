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

* with ``torque_control = feedback_linearising`` (seed 003 eqs. (17)-(18)):
  ``flux_coefficients_q`` and ``flux_coefficients_d`` of the ``pmsm_flux_estimator`` node
  stamped ``t_{k-1}`` (lag 1, like the protection limits: the estimator works beside the
  controller, off the loop's critical path): ``Psi^_q0, Psi^_q6, Psi^_q12`` and
  ``Psi^_d6, Psi^_d12, R^``. At ``k = 0`` the nominal ``psi_pm`` (no harmonics) and ``R``;
  a lost estimate keeps the last one received.

``angle_source`` = ``current_model`` or ``voltage_model`` closes the loop on the sensorless
estimate of the ``brushless_sensorless`` node (seed 001 §9.3.1, eqs. (9.16)-(9.23)) instead
of the encoder: ``sensorless_current_model`` / ``sensorless_voltage_model`` stamped
``t_{k-1}`` (lag 1, like the protection limits), ``x`` = ``theta_c`` [rad, electrical],
``y`` = ``omega^_m`` [rad/s]. The angle used at ``t_k`` is the estimate advanced over the
lag, ``theta_e = theta_c + p omega^_m dt``; the speed loop's feedback is ``omega^_m``. At
``k = 0`` the estimator's initial value: ``estimate_theta0`` (set equal to the node's
``theta0``) and zero speed. The ``shaft`` input is then not used at all (the encoder stays in
the graph for verification only). An estimate declared lost at ``k >= 1`` is a fault like a
lost shaft message (below): NaN command, gates blocked, the supervisor trips. The cogging
compensation needs the mechanical angle and is refused with a sensorless angle.

``torque_profile`` (a :mod:`drive_core.profiles` JSON profile of the time) switches to torque
control: the speed loop is bypassed and ``i_q* = t*(t) / k_t`` with ``torque_constant`` =
``nominal`` (``3/2 p psi_pm``) or ``identified`` (``3/2 p Psi^_q0`` from the estimator's
``flux_coefficients_q`` of ``t_{k-1}``: seed 001's torque-sensorless torque control, Fig. 9-6).

``cogging_compensation`` adds the adaptive compensation (20)-(23) to the torque reference
(orders ``lcm(Ns, 2p)`` and twice that by default; gain designed for ``cogging_tau`` at
``cogging_design_speed`` unless ``cogging_gamma`` is given; weighting
``exp(-|omega_m| / cogging_omega_w)``); see :mod:`drive_control.pmsm_torque_control`.

Outputs stamped ``t_k``:

* ``voltage_command``: ``x, y, z`` = ``v_a*, v_b*, v_c*`` [V] (no zero sequence);
* ``current_reference``: ``x`` = ``i_d*`` (0) [A], ``y`` = ``i_q*`` [A] (feedback-linearising:
  the current ``t_ref / (c Psi^_q(theta_e))`` the law drives), ``z`` = the torque reference
  ``t_ref`` [N m] (speed PI ``3/2 p psi_pm i_q*`` plus the cogging compensation; the
  project's use of the spare field).

A non-finite current, angle, speed or reference (or a lost shaft message: the angle is
needed) is a fault (:attr:`PMSMFOCStage.faults`): the PIs are reset and the command is NaN,
which the plant refuses (gates blocked) and the supervisor trips on, as in the other
controller stages.
"""

from __future__ import annotations

import json
import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides, rated_current_amplitude
from drive_core.pmsm_params import EMFCoefficients, cogging_base_order, torque_constant
from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping

from .pmsm_foc import PMSMFOCConfig, PMSMFOCController
from .pmsm_torque_control import CoggingCompensator, FeedbackLinearisingTorqueControl

TORQUE_CONTROLS = ("classical", "feedback_linearising")
ANGLE_SOURCES = ("encoder", "current_model", "voltage_model")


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
        ParamSpec("torque_control", "classical", "q axis: 'classical' (current PI, i_q* = t_ref/k_t) or "
                                                 "'feedback_linearising' (seed 003 eqs. (17)-(18) on the "
                                                 "flux estimator's coefficients)"),
        ParamSpec("k_pq", 2000.0, "feedback-linearising law (18): proportional gain [1/s]"),
        ParamSpec("k_dq", 0.0, "feedback-linearising law (18): derivative gain [-]"),
        ParamSpec("torque_profile", "", "torque control: JSON profile of the torque reference [N m] "
                                        "(empty: speed control)"),
        ParamSpec("torque_constant", "nominal", "torque control: 'nominal' (3/2 p psi_pm) or 'identified' "
                                                "(3/2 p Psi^_q0 from the flux estimator)"),
        ParamSpec("angle_source", "encoder", "rotor angle and speed of the loop: 'encoder' (shaft), "
                                            "'current_model' or 'voltage_model' (the brushless_sensorless "
                                            "node's estimate at lag 1, seed 001 §9.3.1)"),
        ParamSpec("estimate_theta0", 0.0, "sensorless: the estimator's initial electrical angle theta0 [rad] "
                                          "(the angle used at k = 0)"),
        ParamSpec("cogging_compensation", False, "adaptive feed-forward cogging compensation (20)-(23)"),
        ParamSpec("cogging_orders", "", "JSON list of mechanical orders [per rev] (empty: lcm(Ns, 2p) x [1, 2])"),
        ParamSpec("cogging_gamma", 0.0, "adaptation gain of (23) [N m/rad] (0: designed from cogging_tau)"),
        ParamSpec("cogging_tau", 0.25, "averaged time constant of the first order's estimate [s]"),
        ParamSpec("cogging_design_speed", 5.0, "speed the adaptation gain is designed for [rad/s]"),
        ParamSpec("cogging_omega_w", 20.0, "speed scale of the weighting exp(-|omega_m|/omega_w) [rad/s] "
                                           "(0: no weighting)"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("speed_reference"),
              InputSpec("protection_limits", lag=1), InputSpec("flux_coefficients_q", lag=1),
              InputSpec("flux_coefficients_d", lag=1), InputSpec("sensorless_current_model", lag=1),
              InputSpec("sensorless_voltage_model", lag=1))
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
        P = self.spec.parameters
        if c["torque_control"] not in TORQUE_CONTROLS:
            raise ParameterError(f"controller.torque_control: one of {', '.join(TORQUE_CONTROLS)}, "
                                 f"got {c['torque_control']!r}")
        self.fl = c["torque_control"] == "feedback_linearising"
        self.torque_profile = Profile.parse(c["torque_profile"], "controller.torque_profile") \
            if c["torque_profile"].strip() else None
        if c["torque_constant"] not in ("nominal", "identified"):
            raise ParameterError(f"controller.torque_constant: 'nominal' or 'identified', got {c['torque_constant']!r}")
        self.kt_identified = c["torque_constant"] == "identified"
        if self.kt_identified and self.torque_profile is None:
            raise ParameterError("controller.torque_constant: 'identified' needs torque control (a torque_profile)")
        if self.torque_profile is not None and c["cogging_compensation"]:
            raise ParameterError("controller.cogging_compensation: adapts on the speed error, needs speed control "
                                 "(no torque_profile)")
        if c["angle_source"] not in ANGLE_SOURCES:
            raise ParameterError(f"controller.angle_source: one of {', '.join(ANGLE_SOURCES)}, "
                                 f"got {c['angle_source']!r}")
        self.angle_topic = None if c["angle_source"] == "encoder" else f"sensorless_{c['angle_source']}"
        if self.angle_topic is not None:
            if c["cogging_compensation"]:
                raise ParameterError("controller.cogging_compensation: needs the mechanical angle, "
                                     "not available with a sensorless angle_source")
            if not math.isfinite(c["estimate_theta0"]):
                raise ParameterError(f"controller.estimate_theta0: must be finite, got {c['estimate_theta0']!r}")
        fl = FeedbackLinearisingTorqueControl(P.p, P.Lq, k_pq=c["k_pq"], k_dq=c["k_dq"]) if self.fl else None
        cog = self._cogging(P) if c["cogging_compensation"] else None
        self.core = PMSMFOCController(P, self.foc_config, torque_control=fl, cogging=cog)
        self.flux = self.core.nominal_flux
        self.R_hat = P.R
        self.enabled = True
        self.faults: list[str] = []
        self.last_output = None

    def _cogging(self, P) -> CoggingCompensator:
        c = self.config
        if c["cogging_orders"].strip():
            try:
                orders = json.loads(c["cogging_orders"])
            except json.JSONDecodeError as exc:
                raise ParameterError(f"controller.cogging_orders: not valid JSON ({exc.msg})") from None
            if not isinstance(orders, list):
                raise ParameterError(f"controller.cogging_orders: a JSON list, got {c['cogging_orders']!r}")
        else:
            if P.Ns is None:
                raise ParameterError("controller.cogging_orders: needed (the machine gives no Ns)")
            n_c = cogging_base_order(P.Ns, P.p)
            orders = [n_c, 2 * n_c]
        w_w = c["cogging_omega_w"] if c["cogging_omega_w"] > 0 else math.inf
        if c["cogging_gamma"] > 0:
            return CoggingCompensator(orders, gamma=c["cogging_gamma"], omega_w=w_w)
        kt, f = torque_constant(P), self.foc_config
        return CoggingCompensator.design(P.J, kt * f.Kp_w, kt * f.Ki_w, c["cogging_design_speed"],
                                         c["cogging_tau"], orders=orders, omega_w=w_w)

    def active_inputs(self):
        drop = set()
        if not self.config["use_protection"]:
            drop.add("protection_limits")
        if not (self.fl or self.kt_identified):
            drop |= {"flux_coefficients_q", "flux_coefficients_d"}
        drop |= {"sensorless_current_model", "sensorless_voltage_model"} - {self.angle_topic}
        if self.angle_topic is not None:
            drop.add("shaft")
        return tuple(i for i in self.INPUTS if i.key not in drop)

    def step(self, k, t_ns, inputs):
        q, d = inputs.get("flux_coefficients_q"), inputs.get("flux_coefficients_d")
        if q is not None and d is not None:
            self.flux = EMFCoefficients(d["x"], d["y"], q["x"], q["y"], q["z"])
            self.R_hat = d["z"]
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
        P_pairs = self.spec.parameters.p
        try:
            theta_m, omega_m = self._angle_and_speed(k, shaft, inputs)
            out = self.core.compute_output(omega_ref, cur["x"], cur["y"], cur["z"],
                                           theta_m, omega_m, self.dt,
                                           i_q_limit=i_q_limit, flux=self.flux, R_hat=self.R_hat,
                                           torque_ref=None if self.torque_profile is None
                                           else self.torque_profile.value(t),
                                           k_t=1.5 * P_pairs * self.flux.Psi_q0 if self.kt_identified else None)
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

    def _angle_and_speed(self, k, shaft, inputs) -> tuple[float, float]:
        """Mechanical angle [rad] and speed [rad/s] of the loop at ``t_k``: the encoder, or the
        sensorless estimate of ``t_{k-1}`` advanced over the period (``theta_c + p omega^ dt``,
        then divided by ``p``); the estimator's initial value at ``k = 0``."""
        if self.angle_topic is None:
            if shaft is None:
                raise InputError("pmsm_foc: shaft message lost (angle and speed needed)")
            return shaft["position"], shaft["velocity"]
        p = self.spec.parameters.p
        est = inputs.get(self.angle_topic)
        if est is None:
            if k > 0:
                raise InputError(f"pmsm_foc: {self.angle_topic} estimate lost (angle and speed needed)")
            return self.config["estimate_theta0"] / p, 0.0
        theta_c, omega_m = est["x"], est["y"]
        if theta_c is None or omega_m is None:
            raise InputError(f"pmsm_foc: {self.angle_topic} estimate incomplete ({theta_c!r}, {omega_m!r})")
        return (theta_c + p * omega_m * self.dt) / p, omega_m

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = {f: getattr(self.foc_config, f) for f in self.foc_config.__dataclass_fields__}
        d["current_reference_z"] = "torque reference t_ref [N m] (speed PI + cogging compensation)"
        cog = self.core.cogging
        if cog is not None:
            d["cogging_compensator"] = {"orders": list(cog.orders), "gamma": cog.gamma,
                                        "omega_w": cog.omega_w if math.isfinite(cog.omega_w) else None}
        return d
