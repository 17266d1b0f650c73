"""What the PMSM estimator stages share: the nominal machine, the sample checks, the abc -> dq
input handling, the winding-temperature resistance law and the fault convention.

The base of :class:`~drive_estimators.pmsm_flux_estimator_stage.PMSMFluxEstimatorStage`
(seed 003, eqs. (10)-(13), (26)), :class:`~drive_estimators.brushless_identifier_stage.BrushlessIdentifierStage`
(seed 001, eqs. (9.4)-(9.9)) and :class:`~drive_estimators.brushless_sensorless_stage.BrushlessSensorlessStage`
(seed 001, eqs. (9.16)-(9.23)). Their conventions (docs/architecture.md, lockstep), inputs
stamped ``t_k``:

* ``phase_currents``: ``x, y, z`` = measured ``i_a, i_b, i_c`` [A];
* ``phase_voltages``: ``x, y, z`` = applied ``v_a, v_b, v_c`` [V], the mean over the *previous*
  period ``[t_{k-1}, t_k]`` (the contract's meaning), so a stage advances its core over that
  period at step ``k``, with the current samples of ``t_{k-1}`` (held) and ``t_k``;
* ``shaft`` (the stages that use the encoder): ``position`` = ``theta_m`` [rad],
  ``velocity`` = ``omega_m`` [rad/s], ``theta_e = p theta_m``; the period's voltage is then
  turned into the rotor frame at the mid-period angle, the mean of the two measured angles
  (:meth:`PMSMEstimatorStage.mid_period_voltage`);
* ``temperature_stator`` (with ``resistance_from_temperature``): the model resistance
  ``R (1 + alpha_cu (T_s - T_ref))`` with copper's coefficient and reference temperature of
  :data:`drive_core.pmsm_params.GRCAR_PMAC_EXTRAS` (:meth:`PMSMEstimatorStage.winding_resistance`).

A non-finite or lost input is a fault: nothing is published for that period, the held sample
is dropped (the stage waits for the next complete pair of samples) and the fault is listed in
:attr:`PMSMEstimatorStage.faults` (:meth:`PMSMEstimatorStage.fault`).
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides
from drive_core.pmsm_params import grcar_pmac_extras
from drive_core.stage import ParamSpec, Stage
from drive_core.transforms import clarke, park

__all__ = ["MACHINE_PARAMS", "PMSMEstimatorStage", "abc_to_dq"]

#: the nominal machine of every PMSM estimator stage (the first of its PARAMS)
MACHINE_PARAMS = (
    ParamSpec("machine", "grcar_pmac", "nominal machine model (name or YAML path)"),
    ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model"),
)


def abc_to_dq(a: float, b: float, c: float, theta_e: float) -> tuple[float, float]:
    """Amplitude-invariant Clarke + Park (zero sequence discarded): ``(d, q)`` at ``theta_e``."""
    return park(*clarke(a, b, c), theta_e)


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


class PMSMEstimatorStage(Stage):
    """Base of the PMSM estimator stages (module docstring): subclasses start their ``PARAMS``
    with :data:`MACHINE_PARAMS` and call ``super().__init__`` first.

    Attributes
    ----------
    spec : drive_core.machines.MachineSpec
        The nominal machine (``machine`` with ``machine_overrides``), a ``pmsm``.
    p : int
        Pole pairs.
    faults : list of str
        The faults met, ``"t = ... s: <what>"``.
    """

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        if self.spec.machine != "pmsm":
            raise ParameterError(f"{self.name}.machine: needs a pmsm machine, got {self.spec.machine!r}")
        P = self.spec.parameters
        self.p = P.p
        th = grcar_pmac_extras().thermal
        self._R_law = (P.R, th.alpha_cu, th.T_ref)
        self._held = None            # what the stage keeps of t_{k-1}
        self.faults: list[str] = []

    def take_held(self):
        """The sample kept at ``t_{k-1}`` (None if none), cleared until the step succeeds."""
        held, self._held = self._held, None
        return held

    @staticmethod
    def check_samples(cur, volt, shaft=None, *, use_shaft: bool = True,
                      voltage: str = "phase voltages") -> None:
        """Raise :class:`InputError` naming a lost (None) or non-finite input: the currents,
        the period's voltage (named ``voltage``) and, with ``use_shaft``, the shaft."""
        given = [("phase currents", cur), (voltage, volt)] + ([("shaft", shaft)] if use_shaft else [])
        lost = [name for name, v in given if v is None]
        if lost:
            need = ", ".join(name for name, _ in given[:-1]) + " and " + given[-1][0]
            raise InputError(f"{need} are needed ({', '.join(lost)} lost)")
        vals = (cur["x"], cur["y"], cur["z"], volt["x"], volt["y"], volt["z"])
        names = "ia, ib, ic, va, vb, vc"
        if use_shaft:
            vals += (shaft["position"], shaft["velocity"])
            names += ", theta_m, omega_m"
        if not all(_finite(v) for v in vals):
            raise InputError(f"non-finite input ({names}) = {vals!r}")

    def winding_resistance(self, inputs) -> float:
        """Model resistance at the measured stator temperature, ``R (1 + alpha_cu (T_s - T_ref))``
        [ohm] (``inputs["temperature_stator"]``); :class:`InputError` if it is missing."""
        temp = inputs.get("temperature_stator")
        T_s = None if temp is None else temp["temperature"]
        if not _finite(T_s):
            raise InputError(f"stator temperature missing or non-finite: {T_s!r}")
        R0, a_cu, T_ref = self._R_law
        return R0 * (1.0 + a_cu * (T_s - T_ref))

    @staticmethod
    def mid_period_voltage(volt, theta_prev: float, theta: float) -> tuple[float, float]:
        """The period's mean voltage ``(u_d, u_q)`` [V] in the rotor frame at the mid-period
        angle ``(theta_prev + theta) / 2`` [rad, electrical]."""
        return abc_to_dq(volt["x"], volt["y"], volt["z"], 0.5 * (theta_prev + theta))

    def fault(self, t_ns: int, exc: InputError) -> dict:
        """List the fault of the period at ``t_ns``; nothing is published (``{}``)."""
        self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
        return {}
