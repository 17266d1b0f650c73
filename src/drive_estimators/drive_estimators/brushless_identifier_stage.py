"""Lockstep stage of seed 001's brushless-motor identifiers of L and K_e (§9.2.1): the STR-based
identifier (9.4) and the MRAS-based identifier (9.5)-(9.9), side by side on the same samples.

Wraps :class:`drive_estimators.brushless_identifiers.STRIdentifier` and
:class:`~drive_estimators.brushless_identifiers.MRASIdentifier`. Inputs at step ``k``, all
stamped ``t_k`` (the conventions of :mod:`drive_estimators.pmsm_flux_estimator_stage`):

* ``phase_currents``: measured ``i_a, i_b, i_c`` [A];
* ``phase_voltages``: applied ``v_a, v_b, v_c`` [V], the mean over ``[t_{k-1}, t_k]``;
* ``shaft``: encoder ``theta_m`` [rad] and measured ``omega_m`` [rad/s];
* ``temperature_stator`` (only with ``resistance_from_temperature``): the identifiers' model
  resistance ``R (1 + alpha_cu (T_s - T_ref))`` (the seed: "armature resistance is measured");
* ``voltage_command`` stamped ``t_{k-1}`` (lag 1; only with ``voltage: commanded``): the
  controller's reference ``v_a*, v_b*, v_c*`` for the period instead of the applied voltage,
  as a drive without voltage sensors must do (the seed: "the voltage calculation should be
  more precise by taking into account the turn-on and turn-off time of the switching
  devices"); with the plant's dead time on, the difference biases the estimates.

At step ``k`` both identifiers advance over the period ``[t_{k-1}, t_k]``: the currents of
``t_{k-1}`` and ``t_k`` in the rotor frame at their own measured angles, the voltage (held in
the stationary frame) rotated at the mean of the two angles, the electrical speed ``p`` times
the mean of the two measured speeds. What this and the trapezoidal rule of the regression
leave out is of order ``(omega_e T)^2`` (the held vector's mean in the turning rotor frame is
``sinc(omega_e T / 2)`` shorter, the currents curve within the period): K^_e -0.03 % at
2000 r/min; scaling the voltage by the sinc alone doubles it to -0.06 %. Outputs stamped ``t_k`` (at ``k = 0`` the initial values):

* ``ident_str``: ``x`` = L^ [H], ``y`` = K^_e [V s], ``z`` = the q-axis prediction error [A];
* ``ident_mras``: the same for the MRAS identifier.

``L0_factor``, ``Ke0_factor`` start both identifiers away from the machine file's values.
A non-finite or lost input: nothing is published for that period and the held sample is
dropped (:attr:`BrushlessIdentifierStage.faults`), as in the flux estimator stage.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.stage import InputSpec, ParamSpec

from .brushless_identifiers import MRASIdentifier, STRIdentifier
from .pmsm_estimator_stage import MACHINE_PARAMS, PMSMEstimatorStage, abc_to_dq


class BrushlessIdentifierStage(PMSMEstimatorStage):
    """STR and MRAS identifiers of the PMSM's armature inductance and EMF constant."""

    name = "brushless_identifier"
    PARAMS = MACHINE_PARAMS + (
        ParamSpec("L0_factor", 1.0, "initial L^ / the machine file's Lq [-]"),
        ParamSpec("Ke0_factor", 1.0, "initial K^_e / the machine file's psi_pm [-]"),
        ParamSpec("str_memory", 0.1, "STR: time constant of the least-squares forgetting [s]"),
        ParamSpec("mras_tau", 0.05, "MRAS: averaged time constant of (9.8) at the design point [s]"),
        ParamSpec("mras_kp", 0.02, "MRAS: proportional share K_P |A| of (9.8) at the design point [-]"),
        ParamSpec("design_speed", 100.0, "MRAS design point: mechanical speed [rad/s]"),
        ParamSpec("design_current", 8.0, "MRAS design point: i_q [A]"),
        ParamSpec("resistance_from_temperature", False, "model R from the measured stator temperature"),
        ParamSpec("voltage", "applied", "'applied' (the plant's phase_voltages) or 'commanded' (the "
                                        "controller's voltage_command of the period)"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"), InputSpec("shaft"),
              InputSpec("temperature_stator"), InputSpec("voltage_command", lag=1))
    OUTPUTS = ("ident_str", "ident_mras")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        P = self.spec.parameters
        for key in ("L0_factor", "Ke0_factor", "design_speed", "design_current"):
            if not (math.isfinite(c[key]) and c[key] > 0):
                raise ParameterError(f"{self.name}.{key}: must be a finite number > 0, got {c[key]!r}")
        L0, Ke0 = c["L0_factor"] * P.Lq, c["Ke0_factor"] * P.psi_pm
        self.str = STRIdentifier(P, self.dt, memory=c["str_memory"], L0=L0, Ke0=Ke0)
        self.mras = MRASIdentifier.design(P, self.dt, P.p * c["design_speed"], c["design_current"],
                                          tau=c["mras_tau"], kp=c["mras_kp"], L0=L0, Ke0=Ke0)
        if c["voltage"] not in ("applied", "commanded"):
            raise ParameterError(f"{self.name}.voltage: 'applied' or 'commanded', got {c['voltage']!r}")
        self.commanded = c["voltage"] == "commanded"
        # held: (i_dq, theta_e, omega_m) of t_{k-1}

    def active_inputs(self):
        drop = set()
        if not self.config["resistance_from_temperature"]:
            drop.add("temperature_stator")
        if not self.commanded:
            drop.add("voltage_command")
        return tuple(i for i in self.INPUTS if i.key not in drop)

    def _outputs(self) -> dict:
        return {"ident_str": {"x": self.str.L, "y": self.str.Ke, "z": self.str.error[1]},
                "ident_mras": {"x": self.mras.L, "y": self.mras.Ke, "z": self.mras.error[1]}}

    def step(self, k, t_ns, inputs):
        cur, volt, shaft = inputs.get("phase_currents"), inputs.get("phase_voltages"), inputs.get("shaft")
        if self.commanded:
            volt = inputs.get("voltage_command")
            if volt is None and self._held is None:
                volt = {"x": 0.0, "y": 0.0, "z": 0.0}     # k = 0: no period ended yet
        held = self.take_held()
        try:
            self.check_samples(cur, volt, shaft, voltage="voltage command" if self.commanded else "phase voltages")
            th = self.p * shaft["position"]
            i_dq = abc_to_dq(cur["x"], cur["y"], cur["z"], th)
            if self.config["resistance_from_temperature"]:
                R = self.winding_resistance(inputs)
                self.str.set_resistance(R)
                self.mras.set_resistance(R)
            if held is not None:
                h_i, h_th, h_w = held
                u_dq = self.mid_period_voltage(volt, h_th, th)
                w_e = self.p * 0.5 * (h_w + shaft["velocity"])
                self.str.step(h_i, i_dq, u_dq, w_e)
                self.mras.step(h_i, i_dq, u_dq, w_e)
        except InputError as exc:
            return self.fault(t_ns, exc)
        self._held = (i_dq, th, shaft["velocity"])
        return self._outputs()

    def describe(self):
        d = super().describe()
        d["mras_gains"] = {"K_I": list(self.mras.K_I), "K_P": list(self.mras.K_P)}
        d["str_forgetting"] = self.str.lam
        return d
