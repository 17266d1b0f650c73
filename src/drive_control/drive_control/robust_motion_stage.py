"""Lockstep stage of the robust motion controllers (seed 001 §9.4): DOB acceleration control or STR.

The motion cores (:mod:`drive_control.robust_motion`) act on torque current and speed only;
the machine the stage's ``machine`` names decides the inner current loop:

* **DC** (``machine: dc``): the rig's IMC current PI inside the core
  (:meth:`~drive_control.robust_motion.RobustAccelerationController.step_values`). Same
  inputs, lags and protection handling as the DC controller stage
  (:mod:`drive_control.dc_controller_stage`); outputs ``voltage_command`` x = armature
  voltage [V], ``current_reference`` x = armature current reference [A].
* **PMSM** (``machine: pmsm``): the motion core's torque-current reference is the q-axis
  current reference of the FOC in torque mode (:class:`drive_control.pmsm_foc.PMSMFOCController`,
  ``torque_ref = k_t i_ref`` with the nominal :math:`k_t = 3/2\\,p\\,\\psi_{pm}`, so
  :math:`i_q^* = i_{ref}`; :math:`i_d^* = 0`; current PIs with decoupling and back-EMF
  feed-forward on the motion core's speed feedback; gains ``foc_gains``). The measured torque
  current is :math:`i_q` of the measured phase currents at the encoder's electrical angle
  :math:`p\\theta_m`. Outputs as the FOC stage (:mod:`drive_control.pmsm_foc_stage`):
  ``voltage_command`` x, y, z = :math:`v_a^*, v_b^*, v_c^*` [V], ``current_reference`` x =
  :math:`i_d^*`, y = :math:`i_q^*` [A], z = the torque reference [N m].

Inputs at step ``k``: ``phase_currents`` and ``shaft`` stamped ``t_k``, ``speed_reference``
stamped ``t_k``, ``protection_limits`` of ``t_{k-1}`` (x = current limit [A], y = enable).
Estimates published beside the command:

* ``dob`` (:class:`~drive_control.robust_motion.RobustAccelerationController`):
  ``disturbance_estimate`` (torque.z = :math:`\\hat T_{dis}` [N m], force.z = acceleration
  reference [rad/s^2]); with ``settings.speed_source = observer`` it is fed the encoder
  *angle* and also publishes ``speed_estimate`` (x = the observer's speed [rad/s], y = its
  :math:`\\hat T_{dis}` [N m], z = its model inertia [kg m^2]);
* ``str`` (:class:`~drive_control.robust_motion.SelfTuningSpeedController`, fed with the
  encoder *angle*): ``speed_estimate`` (x = observed speed [rad/s], y = the observer's
  :math:`\\hat T_{dis}` [N m], z = identified inertia :math:`\\hat J` [kg m^2]).

A non-finite measurement or reference (or a lost shaft message) is a fault
(:attr:`RobustMotionStage.faults`): the cores are reset and the command is NaN, which the
plant refuses and the supervisor trips on, as in the other controller stages.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides, rated_current_amplitude
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping
from drive_core.transforms import clarke, park

from .robust_motion import make_motion_controller


class RobustMotionStage(Stage):
    """Robust speed control of the DC machine or the PMSM on its nominal model (DOB or STR)."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "nominal machine model (name or YAML path; dc or pmsm)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model (detuning)"),
        ParamSpec("controller", "dob", "dob (acceleration control with disturbance feedback, Figs. 9-19..9-21) "
                                       "or str (self-tuning speed control with inertia identification, Fig. 9-23)"),
        ParamSpec("settings", "", "JSON mapping of controller settings (K_v, g, dob_feedback, speed_source, ... / "
                                  "K, M, omega_s, ...)"),
        ParamSpec("foc_gains", "", "PMSM only: JSON mapping for PMSMFOCConfig.for_machine (current_bw [rad/s] "
                                   "or current-PI fields); the speed PI is not used"),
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
        if self.spec.machine not in ("dc", "pmsm"):
            raise ParameterError(f"controller.machine: robust motion control needs a dc or pmsm machine, "
                                 f"got {self.spec.machine!r}")
        self.pmsm = self.spec.machine == "pmsm"
        settings = json_mapping(c["settings"], "controller.settings")
        self.kind = c["controller"]
        self.uses_angle = self.kind == "str" or settings.get("speed_source") == "observer"
        if self.uses_angle and "angle_resolution" not in settings:
            settings["angle_resolution"] = 2.0 * math.pi / self.spec.sensors.encoder_cpr
        rated_i = rated_current_amplitude(self.spec)
        if c["i_max"] <= 0 and not rated_i:
            raise ParameterError(f"controller.i_max: machine {c['machine']!r} states no rated current, "
                                 f"so the default limit (2 x rated) is undefined; give i_max [A] > 0")
        self.i_max_nominal = c["i_max"] if c["i_max"] > 0 else 2.0 * rated_i
        self.V_dc = self.spec.converter.V_dc
        self.foc = None
        foc_gains = json_mapping(c["foc_gains"], "controller.foc_gains")
        if self.pmsm:
            from .pmsm_foc import PMSMFOCConfig, PMSMFOCController

            try:
                cfg = PMSMFOCConfig.for_machine(self.spec.parameters, V_dc=self.V_dc, i_max=self.i_max_nominal,
                                                **foc_gains)
            except TypeError as exc:
                raise ParameterError(f"controller.foc_gains: {exc}") from None
            self.foc = PMSMFOCController(self.spec.parameters, cfg)
            # the inner loop's bandwidth (the STR's omega_s < omega_c/2 check)
            settings.setdefault("omega_c", cfg.Kp_q / self.spec.parameters.Lq)
        elif foc_gains:
            raise ParameterError("controller.foc_gains: only for a pmsm machine")
        self.core = make_motion_controller(self.kind, self.spec, self.dt, **settings)
        self.OUTPUTS = ("voltage_command", "current_reference") + (
            ("disturbance_estimate",) if self.kind == "dob" else ()) + (
            ("speed_estimate",) if self.uses_angle else ())
        self.enabled = True
        self.faults: list[str] = []

    def active_inputs(self):
        return tuple(i for i in self.INPUTS
                     if not (i.key == "protection_limits" and not self.config["use_protection"]))

    def _reset(self) -> None:
        self.core.reset()
        if self.foc is not None:
            self.foc.reset()

    def _control(self, omega_ref: float, y: float, cur: dict, shaft, i_max: float) -> tuple[tuple, tuple]:
        """The period's (voltage command, current reference) for the machine's inner loop."""
        if not self.pmsm:
            out = self.core.step_values(omega_ref, y, cur["x"], i_max, self.V_dc)
            return (out.v_ref, 0.0, 0.0), (out.i_ref, 0.0, 0.0)
        if shaft is None or shaft["position"] is None:
            raise InputError("robust motion controller: shaft message lost (the PMSM's rotor angle is needed)")
        theta_m = shaft["position"]
        p = self.spec.parameters.p
        i_q = park(*clarke(cur["x"], cur["y"], cur["z"]), p * theta_m)[1]
        i_ref = self.core.current_reference(omega_ref, y, i_q, i_max)
        foc = self.foc
        out = foc.compute_output(0.0, cur["x"], cur["y"], cur["z"], theta_m, self.core_speed(), self.dt,
                                 i_q_limit=i_max, torque_ref=foc.kt * i_ref)
        foc.update(self.dt)
        return (out.v_a, out.v_b, out.v_c), (out.i_d_ref, out.i_q_ref, out.T_ref)

    def core_speed(self) -> float:
        """The motion core's speed feedback of the period [rad/s] (encoder speed or observer)."""
        c = self.core
        return c.feedback_speed()

    def step(self, k, t_ns, inputs):
        cur = inputs["phase_currents"]
        shaft = inputs.get("shaft")   # None: declared lost by the node
        field = "position" if self.uses_angle else "velocity"
        y = shaft[field] if shaft is not None and shaft[field] is not None else math.nan
        ref = inputs.get("speed_reference")
        omega_ref = ref["velocity"] if ref is not None and ref["velocity"] is not None else 0.0
        limits = inputs.get("protection_limits")
        i_max, enabled = self.i_max_nominal, True
        if limits is not None:
            i_max, enabled = max(limits["x"], 0.0), limits["y"] >= 0.5
        if not enabled:
            if self.enabled:
                self._reset()   # no integrator or observer wind-up while the gates are blocked
            self.enabled = False
            v, i = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            self.enabled = True
            try:
                v, i = self._control(omega_ref, y, cur, shaft, i_max)
            except InputError as exc:
                # no valid measurement, no valid command: the plant refuses it, the supervisor trips
                self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
                self._reset()
                nan = math.nan
                v = i = (nan, nan, nan) if self.pmsm else (nan, 0.0, 0.0)
        outputs = {"voltage_command": dict(zip("xyz", v)), "current_reference": dict(zip("xyz", i))}
        c = self.core
        if self.kind == "dob":
            outputs["disturbance_estimate"] = {"torque_z": c.T_dis, "force_z": c.accel_ref}
            if self.uses_angle:
                o = c.speed_observer
                outputs["speed_estimate"] = {"x": o.omega, "y": o.T_dis, "z": o.J_n}
        else:
            outputs["speed_estimate"] = {"x": c.omega_hat, "y": c.observer.T_dis, "z": c.J_hat}
        return outputs

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = self.core.describe()
        if self.foc is not None:
            f = self.foc.config
            d["foc_gains"] = {k: getattr(f, k) for k in ("Kp_d", "Ki_d", "Kp_q", "Ki_q", "i_max", "V_dc")}
            d["inner_loop"] = "PMSM FOC current control in torque mode, i_q* = i_ref, i_d* = 0"
        return d
