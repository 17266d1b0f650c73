"""Lockstep stage of the induction motor's self-commissioning (seed 001 §9.2.2, Fig. 9-8).

The drive identifies its own motor before it runs it: the controller's place in the loop is
taken by the sequencer :class:`drive_estimators.equivalent_circuit_identification.EquivalentCircuitIdentification`
(DC chopper test, single-phase locked-rotor test, no-load test; Fourier fundamentals over
``n_per_period`` samples per period, averaged over ``repeats`` periods). Every period it reads

* ``phase_currents`` at ``t_k`` (x, y, z = i_a, i_b, i_c [A]),
* ``phase_voltages`` at ``t_k``: the inverter's average over ``(t_{k-1}, t_k)`` [V] (the rig
  measures the voltage it applies; the sequencer refers it to the interval centre),
* ``shaft`` at ``t_k``: the encoder angle [rad] (standstill check, no-load slip),
* the supervisor's ``protection_limits`` of ``t_{k-1}`` (as every controller),

and publishes ``voltage_command`` (x, y, z = v_a*, v_b*, v_c* [V]) for ``(t_k, t_{k+1})`` and,
at the start, at every change of test and at the end, ``im_identification``
(diagnostic_msgs/DiagnosticArray): the test in words, and at the end the identified
T-circuit ``Rs, Rr, Lls, Llr, Lm`` (exact inversion, and the textbook approximation beside
it) with the measured impedances. After the no-load test the stage ramps V/f back to
standstill over ``t_ramp``. A non-finite measurement or gates blocked by the supervisor abort
the sequence (ERROR status, zero voltage from then on).

Timing: the rig's period is an integer number of nanoseconds, ``dt_ns = round(1e9 /
(f_test n_per_period))`` (119 760 ns for 50 Hz and 167 samples); the tests then run at
``f = 1 / (n_per_period dt)`` (50.0002 Hz), so that every record is exactly ``n_per_period``
samples per period of the applied voltage.
"""

from __future__ import annotations

import dataclasses
import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping
from drive_estimators.equivalent_circuit_identification import (EquivalentCircuitIdentification,
                                                                IdentificationConfig)

#: the sequencer's phases in words (published on ``im_identification``)
PHASE_WORDS = {
    "dc1": "DC (chopper) test, first level",
    "dc2": "DC (chopper) test, second level",
    "locked_probe": "single-phase locked-rotor test: probing the current",
    "locked_settle": "single-phase locked-rotor test: settling",
    "locked_record": "single-phase locked-rotor test: recording",
    "noload_ramp": "no-load test: V/f ramp",
    "noload_settle": "no-load test: settling",
    "noload_record": "no-load test: recording",
    "done": "identification finished",
}
OK, WARN, ERROR = 0, 1, 2
#: the circuit's parameters, in the order they are reported
CIRCUIT = ("Rs", "Rr", "Lls", "Llr", "Lm")


def rig_identification_config(settings: dict, dt: float, V_rated: float, I_rated: float) -> IdentificationConfig:
    """The :class:`IdentificationConfig` of ``settings`` for a rig period ``dt`` [s].

    ``settings`` may set any field of :class:`IdentificationConfig`; ``V_noload`` and
    ``I_locked`` default to the rated phase-voltage amplitude ``V_rated`` [V] and the
    rated current amplitude ``I_rated`` [A]. The test frequency becomes
    ``1 / (n_per_period dt)`` (``f_locked`` scaled with it), which must be within 0.1 % of
    the requested ``f_test``.

    Raises
    ------
    ParameterError
        For an unknown setting, a bad value, or a ``dt`` that does not give ``n_per_period``
        samples per period of ``f_test``.
    """
    fields = {f.name for f in dataclasses.fields(IdentificationConfig)}
    unknown = sorted(set(settings) - fields)
    if unknown:
        raise ParameterError(f"identification.settings: unknown setting(s) {', '.join(unknown)}; "
                             f"known: {', '.join(sorted(fields))}")
    s = {"V_noload": V_rated, "I_locked": I_rated, **settings}
    if "V_dc_test" in s and isinstance(s["V_dc_test"], list):
        s["V_dc_test"] = tuple(s["V_dc_test"])
    cfg = IdentificationConfig(**s)
    f_rig = 1.0 / (cfg.n_per_period * dt)
    if not abs(f_rig / cfg.f_test - 1.0) < 1e-3:
        raise ParameterError(
            f"identification: the rig period dt = {dt!r} s gives {f_rig:.6g} Hz at {cfg.n_per_period} "
            f"samples per period, not f_test = {cfg.f_test:g} Hz; use dt = 1/(f_test n_per_period) = "
            f"{1.0 / (cfg.f_test * cfg.n_per_period):.9g} s")
    scale = f_rig / cfg.f_test
    return dataclasses.replace(cfg, f_test=f_rig,
                               f_locked=None if cfg.f_locked is None else cfg.f_locked * scale)


class IdentificationStage(Stage):
    """Self-commissioning of the induction motor: the three tests of Fig. 9-8 in the controller's place."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "aeg_eam90sy4", "nominal machine (name or YAML path): pole pairs, rated voltage "
                                             "and current of the tests"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal machine"),
        ParamSpec("settings", "", "JSON mapping of IdentificationConfig fields (repeats, n_per_period, "
                                  "t_settle_locked, f_locked, ...)"),
        ParamSpec("use_protection", True, "take the torque enable from the supervisor (blocked gates abort)"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"), InputSpec("shaft"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("voltage_command", "im_identification")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        if self.spec.machine != "induction":
            raise ParameterError(f"identification: needs an induction machine, got {self.spec.machine!r} "
                                 f"({c['machine']})")
        V_rated = self.spec.rated.V * math.sqrt(2.0 / 3.0)
        I_rated = (self.spec.rated.I_rms or self.spec.rated.I) * math.sqrt(2.0)
        self.ident_config = rig_identification_config(json_mapping(c["settings"], "identification.settings"),
                                                      self.dt_ns * 1e-9, V_rated, I_rated)
        self.core = EquivalentCircuitIdentification(self.spec.parameters.p, self.ident_config)
        self.aborted: str | None = None
        self._reported: str | None = None
        self._angle = 0.0          # electrical angle of the last no-load reference [rad]
        self._n_stop = 0           # periods of the stop ramp so far

    def active_inputs(self):
        return tuple(i for i in self.INPUTS
                     if not (i.key == "protection_limits" and not self.config["use_protection"]))

    # ---------------------------------------------------------------------- status
    def _status(self, level: int, message: str, values: dict) -> dict:
        return {"status": [{"level": level, "name": "identification", "message": message,
                            "hardware_id": self.spec.name,
                            "values": {"phase": self.core.phase if self.aborted is None else "aborted",
                                       **values}}]}

    def result_values(self) -> dict:
        """The finished identification as the status' key/values (SI: ohm, H, rad/s)."""
        r = self.core.result()
        # repr: the exact doubles cross the topic and the bag as text
        num = {**{k: getattr(r.circuit, k) for k in CIRCUIT},
               **{f"{k}_classical": getattr(r.classical, k) for k in CIRCUIT},
               "R_dc": r.R_dc, "Z_nl_re": r.Z_nl.real, "Z_nl_im": r.Z_nl.imag, "Z_lr_re": r.Z_lr.real,
               "Z_lr_im": r.Z_lr.imag, "slip_nl": r.slip_nl, "omega_m_nl": r.omega_m_nl,
               "omega_m_lr_max": r.omega_m_lr_max, "V_locked": r.V_locked,
               "f_test": self.ident_config.f_test, "f_locked": r.f_locked}
        out = {k: repr(float(x)) for k, x in num.items()}
        out.update({"repeats": str(self.ident_config.repeats), "n_per_period": str(self.ident_config.n_per_period)})
        return out

    def _abort(self, t_ns: int, why: str) -> dict:
        self.aborted = f"t = {t_ns * 1e-9:.6f} s in {PHASE_WORDS.get(self.core.phase, self.core.phase)}: {why}"
        return self._status(ERROR, f"identification aborted at {self.aborted}", {})

    # ------------------------------------------------------------------------ step
    def _stop_ramp(self) -> dict:
        """After the no-load test: V/f back to standstill over ``t_ramp`` (the reverse of the
        ramp up), continuing the phase of the last reference, then zero voltage. A drive
        that dropped the voltage to zero at 1500 r/min would short the magnetised motor
        through the inverter (a braking current spike)."""
        c = self.ident_config
        f = c.f_test * (1.0 - self._n_stop * self.dt / c.t_ramp)
        self._n_stop += 1
        if f <= 0.0:
            return {"x": 0.0, "y": 0.0, "z": 0.0}
        self._angle += 2.0 * math.pi * f * self.dt
        V = c.V_noload * f / c.f_test
        a = self._angle
        return {"x": V * math.cos(a), "y": V * math.cos(a - 2.0 * math.pi / 3.0),
                "z": V * math.cos(a + 2.0 * math.pi / 3.0)}

    def step(self, k, t_ns, inputs):
        zero = {"x": 0.0, "y": 0.0, "z": 0.0}
        if self.aborted is not None:
            return {"voltage_command": zero}
        if self.core.done:
            return {"voltage_command": self._stop_ramp()}
        limits = inputs.get("protection_limits")
        if limits is not None and limits["y"] < 0.5:
            return {"voltage_command": zero,
                    "im_identification": self._abort(t_ns, "gates blocked by the supervisor")}
        i, v, shaft = inputs.get("phase_currents"), inputs.get("phase_voltages"), inputs.get("shaft")
        theta = shaft["position"] if shaft is not None and shaft["position"] is not None else math.nan
        try:
            if i is None or v is None:
                raise InputError("identification.step: phase currents or voltages lost")
            v_ref = self.core.step((i["x"], i["y"], i["z"]), (v["x"], v["y"], v["z"]), theta)
        except InputError as exc:
            return {"voltage_command": zero, "im_identification": self._abort(t_ns, str(exc))}
        phase = self.core.phase
        if phase == "noload_record":
            # the reference's angle (space vector), where the stop ramp continues from
            self._angle = math.atan2((v_ref[1] - v_ref[2]) / math.sqrt(3.0),
                                     (2.0 * v_ref[0] - v_ref[1] - v_ref[2]) / 3.0)
        if self.core.done:
            v_ref = tuple(self._stop_ramp().values())
        out = {"voltage_command": {"x": v_ref[0], "y": v_ref[1], "z": v_ref[2]}}
        if phase != self._reported:
            self._reported = phase
            if self.core.done:
                out["im_identification"] = self._status(OK, PHASE_WORDS["done"], self.result_values())
            else:
                out["im_identification"] = self._status(OK, PHASE_WORDS.get(phase, phase), {})
        return out

    def describe(self):
        d = super().describe()
        d["identification"] = {f.name: getattr(self.ident_config, f.name)
                               for f in dataclasses.fields(IdentificationConfig)}
        return d
