"""Lockstep stage of the induction-motor controller: sensorless IRFOC + global estimator.

Seed 000 (Durán et al. 2006), Fig. 2 (the sensorless IRFOC with the simulated motor,
:mod:`drive_control.irfoc`) and Fig. 5 (the global estimator,
:mod:`drive_estimators.im_estimators`, which updates the simulated motor's ``Rs``, ``Rr``,
``Lr``). The estimator runs *inside* this stage: in the paper it is part of the control
program and its updates act on the simulated motor in the next period, with no transport
between them.

Inputs at step ``k`` (docs/architecture.md, lockstep):

* ``phase_currents`` stamped ``t_k``: ``x, y, z`` = measured ``i_a, i_b, i_c`` [A];
* ``shaft`` stamped ``t_k``: the measured speed ``velocity`` [rad/s] is for **logging only**
  (``IRFOCOutput.omega_meas``, :attr:`IRFOCStage.last_output`); the control law never uses
  it, and a lost, NaN or corrupted shaft message changes no output;
* ``speed_reference`` stamped ``t_k``: ``velocity`` [rad/s] (0 when absent);
* ``protection_limits`` stamped ``t_{k-1}`` (lag 1; ``use_protection`` false drops it):
  ``x`` = the ``i_q`` limit [A] (the energy meter's), ``y`` = torque enable (1/0). While
  the enable is 0 the command is zero and the controller is reset (PIs, simulated motor,
  load-torque estimate: no wind-up, and a clean restart from rest when re-enabled); the
  estimator's temperatures are kept and it keeps running with the (reset, zero-current)
  simulated motor's variables, i.e. the model cools down. At ``k = 0`` the nominal limit
  ``i_q_max`` of the controller's configuration applies.

Outputs stamped ``t_k``:

* ``voltage_command``: ``x, y, z`` = ``v_a*, v_b*, v_c*`` [V] (phase-to-neutral references,
  no zero sequence, so ``x + y + z = 0``);
* ``current_reference``: ``x`` = ``i_d*`` [A], ``y`` = ``i_q*`` [A], ``z`` = the estimated
  mechanical speed ``omega_est`` [rad/s] of the simulated motor (the project's use of the
  spare field; the contract fixes only the meaning of ``voltage_command``);
* ``load_torque_estimate``: ``torque_z`` = the simulated motor's ``T_L_est`` [N m],
  ``force_z`` = ``omega_est`` [rad/s];
* ``rfoc_currents``: ``x`` = measured ``i_q``, ``y`` = simulated ``i_q``, ``z`` = measured
  ``i_d`` [A] in the simulated rotor-flux frame (the paper's Fig. 13); NaN while disabled;
* ``im_parameter_estimate``: ``x``, ``y`` = the estimator's stator and rotor temperatures
  [degC], ``z`` = the ``Rr`` [ohm] given to the simulated motor.

``speed_source`` = ``mras`` closes the speed loop on seed 001's MRAS speed estimate (9.26)
(Fig. 9-15) of the ``im_observer`` node instead of the simulated motor's: ``mras_estimate``
stamped ``t_{k-1}`` (lag 1, like the protection limits), ``x`` = speed [rad/s]; at ``k = 0``
the MRAS's initial value, 0 (it starts at rest); an estimate declared lost at ``k >= 1`` is a
fault (below). The simulated motor (flux angle, field weakening, load adaptation) is unchanged.

``prbs_amplitude`` > 0 adds a pseudo-random binary component ``+-prbs_amplitude`` [A] to the
d-axis current reference, switching sign at random (``prbs_seed``) every ``prbs_period`` s:
the persistent excitation of seed 001 (9.27)-(9.31) that lets the MRAS adapt ``Rr``.

A non-finite current or reference is a fault (:attr:`IRFOCStage.faults`): the controller is
reset and the command is NaN, which the plant refuses (gates blocked) and the supervisor
trips on, as in the DC controller stage.

Estimator (``estimator`` parameter): ``global`` (thermal + deep bar, Fig. 5), ``thermal``
(no skin effect), ``deep_bar`` (no thermal model: the paper's Fig. 10 "without thermal model"
run) or ``none`` (constant nominal parameters). It is fed each period with the simulated
motor's RFOC variables at ``t_k`` (``i_d``, ``i_q``, ``|i_mr|``, ``omega_mr``, ``omega_est``);
its thermal model steps every ``estimator_period`` seconds on the inputs averaged over it,
the deep-bar model every period; the resulting ``Rs, Rr, Lr`` are given to the controller
(:meth:`IRFOCController.set_parameters`) for the next period. The latest
:class:`~drive_estimators.im_estimators.ParameterUpdate` is :attr:`IRFOCStage.estimate`;
``describe()["estimator_outputs"]`` documents these quantities and gives their initial
values.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.errors import InputError, ParameterError
from drive_core.im_params import ThermalParams
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping
from drive_estimators.im_estimators import ESTIMATOR_MODES, GlobalEstimator

from .irfoc import IRFOCConfig, IRFOCController

_SQRT2 = math.sqrt(2.0)
SPEED_SOURCES = ("simulated_motor", "mras")


class PRBS:
    """Pseudo-random binary sequence ``+-amplitude`` switching sign at random every ``period``
    [s] (seed 001 (9.27)-(9.31): a persistently exciting component); reproducible from
    ``seed``, a function of the time only (the bit of interval ``floor(t / period)``)."""

    def __init__(self, amplitude: float, period: float, seed: int, where: str = "prbs"):
        if not (math.isfinite(amplitude) and amplitude > 0):
            raise ParameterError(f"{where}_amplitude: must be a finite number > 0 A, got {amplitude!r}")
        if not (math.isfinite(period) and period > 0):
            raise ParameterError(f"{where}_period: must be > 0 s, got {period!r}")
        self.amplitude, self.period = float(amplitude), float(period)
        self._rng = np.random.default_rng(seed)
        self._bits: list[float] = []

    def value(self, t: float) -> float:
        """The sequence at time ``t`` [s] (>= 0) [A]."""
        n = int(math.floor(t / self.period + 1e-9))
        while len(self._bits) <= n:
            self._bits.append(1.0 if self._rng.random() < 0.5 else -1.0)
        return self.amplitude * self._bits[n]

#: what the estimator inside the stage produces (describe()["estimator_outputs"])
ESTIMATOR_OUTPUTS = {
    "Rs": "ohm, stator resistance from the stator temperature (copper law)",
    "Rr": "ohm, rotor resistance referred to the stator, deep-bar model at the slip "
          "frequency and the thermal model's rotor temperature",
    "Lr": "H, rotor self inductance Lm + Llr(f_slip) from the deep-bar model",
    "T_stator": "degC, stator representative temperature (thermal model)",
    "T_rotor": "degC, rotor representative temperature (thermal model)",
}


class IRFOCStage(Stage):
    """Sensorless IRFOC of the induction machine with the global parameter estimator."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "aeg_eam90sy4", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model (detuning)"),
        ParamSpec("gains", "", "JSON mapping: IRFOCConfig.for_machine design bandwidths "
                               "(speed_bw, flux_bw, current_bw, load_bw, load_kp) or IRFOCConfig fields"),
        ParamSpec("imr_rated", 2.2, "rated rotor magnetising current |i_mr| [A]"),
        ParamSpec("omega_base", 0.0, "base speed for field weakening [rad/s] (0: rated speed)"),
        ParamSpec("i_max", 0.0, "stator current vector limit [A peak] (0: 2 x rated, 2 sqrt(2) I_rated)"),
        ParamSpec("use_protection", True, "take the i_q limit and enable from the supervisor"),
        ParamSpec("estimator", "global", "parameter estimator: global (thermal + deep bar), "
                                         "thermal, deep_bar, or none"),
        ParamSpec("estimator_period", 1.0, "thermal-model step of the estimator [s] (inputs averaged)"),
        ParamSpec("thermal_params", "", "JSON mapping of ThermalParams overrides for the estimator's model"),
        ParamSpec("speed_source", "simulated_motor", "speed-loop feedback: 'simulated_motor' (seed 000) or "
                                                     "'mras' (the im_observer's mras_estimate at lag 1, seed 001)"),
        ParamSpec("prbs_amplitude", 0.0, "d-axis PRBS excitation amplitude [A] (0: none)"),
        ParamSpec("prbs_period", 0.02, "d-axis PRBS switching period [s]"),
        ParamSpec("prbs_seed", 1, "d-axis PRBS random seed"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("speed_reference"),
              InputSpec("protection_limits", lag=1), InputSpec("mras_estimate", lag=1))
    OUTPUTS = ("voltage_command", "current_reference", "load_torque_estimate", "rfoc_currents",
               "im_parameter_estimate")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        if self.spec.machine != "induction":
            raise ParameterError(f"controller.machine: the IRFOC needs an induction machine, "
                                 f"got {self.spec.machine!r}")
        params = self.spec.parameters
        gains = json_mapping(c["gains"], "controller.gains")
        rated_i = self.spec.rated.I or 2.5
        i_max = c["i_max"] if c["i_max"] > 0 else 2.0 * _SQRT2 * rated_i
        omega_base = c["omega_base"] if c["omega_base"] > 0 else (self.spec.rated.omega or 0.0)
        if not omega_base > 0:
            raise ParameterError("controller.omega_base: > 0 required (the machine gives no rated speed)")
        self.V_dc = self.spec.converter.V_dc
        try:
            self.irfoc_config = IRFOCConfig.for_machine(params, imr_rated=c["imr_rated"],
                                                        omega_base=omega_base, i_max=i_max,
                                                        V_dc=self.V_dc, **gains)
        except TypeError as exc:
            raise ParameterError(f"controller.gains: {exc}") from None
        self.core = IRFOCController(params, self.irfoc_config)
        if c["estimator"] not in ESTIMATOR_MODES:
            raise ParameterError(f"controller.estimator: must be one of {', '.join(ESTIMATOR_MODES)}, "
                                 f"got {c['estimator']!r}")
        if not c["estimator_period"] > 0:
            raise ParameterError(f"controller.estimator_period: must be > 0 s, got {c['estimator_period']!r}")
        thermal = ThermalParams.from_mapping(json_mapping(c["thermal_params"], "controller.thermal_params"),
                                             "controller.thermal_params")
        self.estimator = GlobalEstimator.from_mode(params, c["estimator"],
                                                   thermal_period=c["estimator_period"],
                                                   thermal_params=thermal)
        self.estimate = self.estimator.last
        self._apply(self.estimate)
        if c["speed_source"] not in SPEED_SOURCES:
            raise ParameterError(f"controller.speed_source: one of {', '.join(SPEED_SOURCES)}, "
                                 f"got {c['speed_source']!r}")
        self.use_mras = c["speed_source"] == "mras"
        self.prbs = None
        if c["prbs_amplitude"] != 0.0:
            self.prbs = PRBS(c["prbs_amplitude"], c["prbs_period"], c["prbs_seed"], "controller.prbs")
        self.enabled = True
        self.faults: list[str] = []
        self.last_output = None

    def _apply(self, upd) -> None:
        self.core.set_parameters(Rs=upd.Rs, Rr=upd.Rr, Lr=upd.Lr)

    def reset(self) -> None:
        """Restart the controller (PIs, simulated motor at rest) keeping the estimates."""
        self.core = IRFOCController(self.spec.parameters, self.irfoc_config)
        self._apply(self.estimate)

    def active_inputs(self):
        drop = set()
        if not self.config["use_protection"]:
            drop.add("protection_limits")
        if not self.use_mras:
            drop.add("mras_estimate")
        return tuple(i for i in self.INPUTS if i.key not in drop)

    def _estimate(self) -> None:
        s = self.core.motor.state
        self.estimate = self.estimator.step(self.dt, s.i_d, s.i_q, s.imr, self.core.motor.omega_mr(),
                                            s.omega_m)
        self._apply(self.estimate)

    def step(self, k, t_ns, inputs):
        cur = inputs["phase_currents"]
        shaft = inputs.get("shaft")   # logging only; None: declared lost by the node
        w_meas = None
        if shaft is not None:
            v = shaft.get("velocity")
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                w_meas = float(v)
        ref = inputs.get("speed_reference")
        omega_ref = ref["velocity"] if ref is not None and ref["velocity"] is not None else 0.0
        limits = inputs.get("protection_limits")
        i_s_limit = None
        enabled = True
        if limits is not None:
            # the supervisor limits the current-vector amplitude (what its meter integrates)
            i_s_limit, enabled = max(limits["x"], 0.0), limits["y"] >= 0.5
        if not enabled:
            if self.enabled:
                self.reset()   # no wind-up while the gates are blocked
            self.enabled = False
            self._estimate()
            return {"voltage_command": {"x": 0.0, "y": 0.0, "z": 0.0},
                    "current_reference": {"x": 0.0, "y": 0.0, "z": self.core.omega_est},
                    **self._estimates(math.nan, math.nan, math.nan)}
        self.enabled = True
        t = t_ns * 1e-9
        try:
            w_fb = self._mras_speed(k, inputs) if self.use_mras else None
            i_d_x = self.prbs.value(t) if self.prbs is not None else 0.0
            out = self.core.compute_output(t, omega_ref, cur["x"], cur["y"], cur["z"], self.dt,
                                           i_s_limit=i_s_limit, V_dc=self.V_dc, omega_meas=w_meas,
                                           omega_fb=w_fb, i_d_excitation=i_d_x)
            self.core.update(self.dt)
        except InputError as exc:
            self.faults.append(f"t = {t:.6f} s: {exc}")
            self.reset()
            nan = math.nan
            return {"voltage_command": {"x": nan, "y": nan, "z": nan},
                    "current_reference": {"x": nan, "y": nan, "z": nan},
                    **self._estimates(nan, nan, nan)}
        self.last_output = out
        self._estimate()
        return {"voltage_command": {"x": out.v_a, "y": out.v_b, "z": out.v_c},
                "current_reference": {"x": out.i_d_ref, "y": out.i_q_ref, "z": out.omega_est},
                **self._estimates(out.i_q_meas, out.i_q_sim, out.i_d_meas, out.T_L_est,
                                  out.omega_est)}

    @staticmethod
    def _mras_speed(k, inputs) -> float:
        """The MRAS speed of ``t_{k-1}`` [rad/s]; its initial value 0 at ``k = 0``."""
        m = inputs.get("mras_estimate")
        if m is None:
            if k > 0:
                raise InputError("irfoc: mras_estimate lost (the speed loop's feedback)")
            return 0.0
        if m["x"] is None:
            raise InputError("irfoc: mras_estimate has no speed")
        return m["x"]

    def _estimates(self, i_q_meas, i_q_sim, i_d_meas, T_L_est=None, omega_est=None) -> dict:
        """The estimator outputs of this period (seed 000 Figs. 2, 5 and 13)."""
        e = self.estimate
        T_L = self.core.motor.T_L_est if T_L_est is None else T_L_est
        w = self.core.omega_est if omega_est is None else omega_est
        return {"load_torque_estimate": {"torque_z": T_L, "force_z": w},
                "rfoc_currents": {"x": i_q_meas, "y": i_q_sim, "z": i_d_meas},
                "im_parameter_estimate": {"x": e.T_stator, "y": e.T_rotor, "z": e.Rr}}

    # -- the fused composed run (drive_rig.fused_im) ----------------------------------
    FUSED_ROLE = "im_controller"

    def fused_unsupported(self) -> str | None:
        """Why the fused IM loop cannot run this controller now (None: it can)."""
        if self.use_mras:
            return "speed_source mras (the im_observer's estimate)"
        if self.prbs is not None:
            return "d-axis PRBS excitation"
        if not self.enabled:
            return "the controller is disabled (gates blocked)"
        return None

    def fused_params(self) -> dict:
        """The compiled controller's and estimator's parameters
        (:func:`drive_control.irfoc_kernels.irfoc_output`,
        :func:`drive_plant.im_kernels.global_estimator_step`); ``sp`` is a copy the fused
        loop updates every period."""
        return {"cp": self.core.kernel_parameters(self.dt), "sp": self.core.motor._sp.copy(),
                "V_dc": float(self.V_dc), "estimator": self.estimator.kernel_parameters(),
                "use_protection": bool(self.config["use_protection"])}

    def fused_state(self):
        """``(xc, xe)``: :data:`drive_control.irfoc_kernels.CTRL_STATE` and
        :data:`drive_plant.im_kernels.ESTIMATOR_STATE`."""
        return self.core.kernel_state(), self.estimator.kernel_state()

    def fused_restore(self, xc, xe) -> None:
        """Take the state back; the simulated motor gets the estimate's parameters."""
        self.core.set_kernel_state(xc)
        self.estimator.set_kernel_state(xe)
        self.estimate = self.estimator.last
        self._apply(self.estimate)

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = {f: getattr(self.irfoc_config, f) for f in self.irfoc_config.__dataclass_fields__}
        d["estimator"] = self.estimator.describe()
        d["estimator_outputs"] = {"quantities": dict(ESTIMATOR_OUTPUTS),
                                  "initial": self.estimator.last.to_mapping(),
                                  "applied_to": "the simulated motor (IRFOCController.set_parameters), "
                                                "next period",
                                  "current_reference_z": "estimated speed omega_est [rad/s]"}
        return d
