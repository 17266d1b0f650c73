"""Lockstep stage of the PMSM flux/torque estimator (seed 003, eqs. (10)-(13), (26)).

Wraps :class:`drive_estimators.pmsm_flux_estimator.FourierFluxEstimator` (optionally with
the online resistance estimate, :class:`~drive_estimators.pmsm_flux_estimator.FluxAndResistanceEstimator`).
Inputs at step ``k`` (docs/architecture.md, lockstep), all stamped ``t_k``:

* ``phase_currents``: ``x, y, z`` = measured ``i_a, i_b, i_c`` [A];
* ``phase_voltages``: ``x, y, z`` = applied ``v_a, v_b, v_c`` [V], the average over the
  *previous* period ``[t_{k-1}, t_k]`` (the contract's meaning);
* ``shaft``: ``position`` = encoder ``theta_m`` [rad], ``velocity`` = measured ``omega_m``
  [rad/s]; ``theta_e = p theta_m``, ``omega_e = p omega_m`` with ``omega_m`` low-passed
  (``speed_filter``): the encoder's windowed speed carries a quantisation pattern tied to the
  angle (1.5 rad/s per count at 4096 counts over 1 ms) that would otherwise alias into the
  6th/12th-harmonic estimates through the back-EMF term ``omega_e Psi``.

With ``resistance_from_temperature`` the stage also takes ``temperature_stator`` (stamped
``t_k``, the winding temperature the plant reports) and sets the current model's resistance
to ``R (1 + alpha_cu (T_s - T_ref))`` (copper's coefficient and reference temperature of
:data:`drive_core.pmsm_params.GRCAR_PMAC_EXTRAS`), so a heating winding does not bias
``Psi^_q0`` by ``Delta R i_q / omega_e`` (seed 001's torque-constant identification under
heating, Fig. 9-6; the alternative, (26), needs ``i_d != 0``).

Because the applied voltage of a period arrives with the samples at its end, the stage runs
the estimator one period behind: at step ``k`` it feeds the core the samples of ``t_{k-1}``
(amplitude-invariant Clarke/Park at ``theta_e,k-1``) and the voltage over
``[t_{k-1}, t_k]`` (rotated into dq at the mid-period angle, the mean of the two measured
angles), which advances the estimator to ``t_k``. The published estimate is the state at
``t_k`` (causal: it uses the samples up to ``t_k``); at ``k = 0`` the initial values.

Outputs stamped ``t_k`` (topics in :mod:`drive_core.topics`):

* ``flux_coefficients_q``: ``x, y, z`` = ``Psi^_q0, Psi^_q6, Psi^_q12`` [V s];
* ``flux_coefficients_d``: ``x, y`` = ``Psi^_d6, Psi^_d12`` [V s], ``z`` = resistance of the
  current model ``R^`` [ohm] (nominal, or the online estimate with ``estimate_resistance``);
* ``torque_estimate``: ``torque_z`` = estimated torque (13) ``3/2 p (Psi^_d i^_d + Psi^_q i^_q)``
  from the model currents at ``t_k``, ``force_z`` = the same with the measured currents [N m].

A non-finite input (or a lost shaft message) is a fault (:attr:`PMSMFluxEstimatorStage.faults`):
nothing is published for that period and the held sample is dropped (the estimator waits for
the next complete pair of samples), as in the load-torque observer stage.
"""

from __future__ import annotations

import json
import math

from drive_core.errors import InputError, ParameterError
from drive_core.stage import InputSpec, ParamSpec

from .pmsm_estimator_stage import MACHINE_PARAMS, PMSMEstimatorStage, abc_to_dq
from .pmsm_flux_estimator import FluxAndResistanceEstimator, FourierFluxEstimator, ResistanceEstimator

__all__ = ["PMSMFluxEstimatorStage", "abc_to_dq"]


class PMSMFluxEstimatorStage(PMSMEstimatorStage):
    """Fourier-coefficient flux estimator (+ optional resistance estimator) of the PMSM."""

    name = "pmsm_flux_estimator"
    PARAMS = MACHINE_PARAMS + (
        ParamSpec("design_speed", 50.0, "mechanical speed [rad/s] the adaptation gain is designed for"),
        ParamSpec("tau", 0.1, "time constant of the 12th-harmonic coefficients at design_speed [s]"),
        ParamSpec("k", 1000.0, "current-model correction gain k_d = k_q [1/s]"),
        ParamSpec("p0", "", "JSON list of the 5 initial [Psi_d6, Psi_d12, Psi_q0, Psi_q6, Psi_q12] "
                            "[V s] (empty: [0, 0, psi_pm, 0, 0])"),
        ParamSpec("estimate_resistance", False, "run the online resistance estimator (26) for R^"),
        ParamSpec("k_R", 0.5, "resistance adaptation gain [ohm/(A^2 s)]"),
        ParamSpec("speed_filter", 0.02, "time constant of the first-order low-pass on the measured "
                                        "speed the estimator uses [s] (0: unfiltered)"),
        ParamSpec("resistance_from_temperature", False, "model R from the measured stator temperature "
                                                        "(R (1 + alpha_cu (T_s - T_ref)))"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"), InputSpec("shaft"),
              InputSpec("temperature_stator"))
    OUTPUTS = ("flux_coefficients_q", "flux_coefficients_d", "torque_estimate")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        P = self.spec.parameters
        p0 = None
        if c["p0"].strip():
            try:
                p0 = json.loads(c["p0"])
            except json.JSONDecodeError as exc:
                raise ParameterError(f"{self.name}.p0: not valid JSON ({exc.msg})") from None
            if (not isinstance(p0, list) or len(p0) != 5
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               and math.isfinite(v) for v in p0)):
                raise ParameterError(f"{self.name}.p0: a list of 5 finite numbers [V s], got {c['p0']!r}")
        if not c["design_speed"] > 0.0:
            raise ParameterError(f"{self.name}.design_speed: must be > 0 rad/s, got {c['design_speed']!r}")
        self.flux = FourierFluxEstimator.design(P, P.p * c["design_speed"], tau=c["tau"], k=c["k"], p0=p0)
        self.resistance = ResistanceEstimator(P, k_R=c["k_R"]) if c["estimate_resistance"] else None
        self.core = (FluxAndResistanceEstimator(self.flux, self.resistance)
                     if self.resistance is not None else self.flux)
        if c["resistance_from_temperature"] and c["estimate_resistance"]:
            raise ParameterError(f"{self.name}: resistance_from_temperature and estimate_resistance "
                                 f"exclude each other")
        if not c["speed_filter"] >= 0.0:
            raise ParameterError(f"{self.name}.speed_filter: must be >= 0 s, got {c['speed_filter']!r}")
        self._alpha = 1.0 - math.exp(-self.dt / c["speed_filter"]) if c["speed_filter"] > 0 else 1.0
        self._w_f = None             # filtered omega_m [rad/s]; held: (i_d, i_q, omega_e, theta_e) of t_{k-1}

    def active_inputs(self):
        if self.config["resistance_from_temperature"]:
            return tuple(self.INPUTS)
        return tuple(i for i in self.INPUTS if i.key != "temperature_stator")

    def _outputs(self, i_d: float, i_q: float, theta_e: float) -> dict:
        est = self.flux
        pd6, pd12, pq0, pq6, pq12 = est.p_hat
        Pd, Pq = est.emf_flux(theta_e)
        c = est.c
        return {"flux_coefficients_q": {"x": pq0, "y": pq6, "z": pq12},
                "flux_coefficients_d": {"x": pd6, "y": pd12, "z": est.R},
                "torque_estimate": {"torque_z": c * (Pd * est.i_d_hat + Pq * est.i_q_hat),
                                    "force_z": c * (Pd * i_d + Pq * i_q)}}

    def step(self, k, t_ns, inputs):
        cur, volt, shaft = inputs.get("phase_currents"), inputs.get("phase_voltages"), inputs.get("shaft")
        held = self.take_held()
        try:
            self.check_samples(cur, volt, shaft)
            th = self.p * shaft["position"]
            w_f = shaft["velocity"] if self._w_f is None else \
                self._w_f + self._alpha * (shaft["velocity"] - self._w_f)
            we = self.p * w_f
            i_d, i_q = abc_to_dq(cur["x"], cur["y"], cur["z"], th)
            if self.config["resistance_from_temperature"]:
                self.flux.set_resistance(self.winding_resistance(inputs))
            if held is not None:
                hd, hq, hwe, hth = held
                self.core.step(self.dt, self.mid_period_voltage(volt, hth, th), (hd, hq), hwe, hth)
        except InputError as exc:
            return self.fault(t_ns, exc)   # nothing published for this period (rather than a NaN)
        self._held = (i_d, i_q, we, th)
        self._w_f = w_f
        return self._outputs(i_d, i_q, th)

    def describe(self):
        d = super().describe()
        d["gamma"] = self.flux.gamma
        return d
