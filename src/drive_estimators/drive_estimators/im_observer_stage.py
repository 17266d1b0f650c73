"""Lockstep stage of seed 001's induction-motor observers: the Gopinath rotor-flux observer
(eqs. (9.10)-(9.15), measured speed) and the MRAS speed estimator (eq. (9.26), no speed).

Inputs per period ``t_k``: the measured phase currents at ``t_k``, the phase voltages
averaged over ``[t_{k-1}, t_k]`` (the plant's ``phase_voltages`` convention) and the
measured shaft speed (for the flux observer's rotor speed; the MRAS uses none). Outputs:

* ``rotor_flux_estimate``: x, y = ``psi_r^`` alpha, beta [V s]; z = ``|psi_r^|``;
* ``mras_estimate``: x = estimated mechanical speed [rad/s]; y = the MRAS's rotor
  resistance [ohm] (adapted with ``adapt_Rr``, else its nominal); z = the reference
  (voltage-model) flux magnitude [V s].

``Rr_factor`` detunes both observers' rotor resistance against the machine file (the
sensitivity experiments: the plant keeps the file's value and its own thermal drift).
``adapt_Rr_from`` [s] switches the Rr adaptation on only from that time (after the start-up
transient, whose excitation would otherwise identify Rr: seed 001 (9.27)-(9.31)).
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import InductionMachineParams, load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage
from drive_core.transforms import clarke

from .mras_speed_estimator import MRASSpeedEstimator
from .rotor_flux_observer import DESIGNS, RotorFluxObserver


class IMObserverStage(Stage):
    """Gopinath flux observer + MRAS speed estimator on the IM's measurements."""

    name = "im_observer"
    PARAMS = (
        ParamSpec("machine", "aeg_eam90sy4", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model"),
        ParamSpec("Rr_factor", 1.0, "observers' rotor resistance / the machine file's (detuning)"),
        ParamSpec("design", "skew", "flux observer pole placement: skew, proportional, current_model"),
        ParamSpec("W", 3.0, "flux observer weighting W (decay 1 + W times the rotor's)"),
        ParamSpec("mras_K_p", 2000.0, "MRAS proportional adaptation gain"),
        ParamSpec("mras_K_i", 2.0e5, "MRAS integral adaptation gain"),
        ParamSpec("mras_omega_c", 5.0, "MRAS high-pass corner on both models [rad/s]"),
        ParamSpec("adapt_Rr", False, "MRAS adapts the rotor resistance too (needs a rich flux)"),
        ParamSpec("mras_K_R", 300.0, "MRAS rotor-resistance adaptation gain"),
        ParamSpec("adapt_Rr_from", 0.0, "with adapt_Rr: time from which Rr is adapted [s]"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("phase_voltages"), InputSpec("shaft"))
    OUTPUTS = ("rotor_flux_estimate", "mras_estimate")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        p = self.spec.parameters
        if not isinstance(p, InductionMachineParams):
            raise ParameterError(f"{self.name}.machine: an induction machine is needed, got "
                                 f"{self.spec.machine!r}")
        if not (c["Rr_factor"] > 0 and math.isfinite(c["Rr_factor"])):
            raise ParameterError(f"{self.name}.Rr_factor: must be > 0, got {c['Rr_factor']!r}")
        if c["design"] not in DESIGNS:
            raise ParameterError(f"{self.name}.design: one of {', '.join(DESIGNS)}, got {c['design']!r}")
        nominal = p.replace(Rr=p.Rr * c["Rr_factor"])
        self.flux = RotorFluxObserver(nominal, self.dt, design=c["design"], W=c["W"])
        self.mras = MRASSpeedEstimator(nominal, self.dt, K_p=c["mras_K_p"], K_i=c["mras_K_i"],
                                       omega_c=c["mras_omega_c"], adapt_Rr=c["adapt_Rr"],
                                       K_R=c["mras_K_R"])
        if not (math.isfinite(c["adapt_Rr_from"]) and c["adapt_Rr_from"] >= 0):
            raise ParameterError(f"{self.name}.adapt_Rr_from: must be >= 0 s, got {c['adapt_Rr_from']!r}")
        self.adapt_from_ns = int(round(c["adapt_Rr_from"] * 1e9))
        self.p = p.p
        self.faults: list[str] = []

    def step(self, k, t_ns, inputs):
        cur, volt, shaft = inputs.get("phase_currents"), inputs.get("phase_voltages"), inputs.get("shaft")
        if cur is None or volt is None:
            return {}     # an input declared lost: no estimate rather than a wrong one
        i_s = complex(*clarke(cur["x"], cur["y"], cur["z"]))
        v_s = complex(*clarke(volt["x"], volt["y"], volt["z"]))
        omega_m = shaft["velocity"] if shaft is not None and shaft["velocity"] is not None else math.nan
        self.mras.adapt_Rr = self.config["adapt_Rr"] and t_ns >= self.adapt_from_ns
        try:
            w_hat = self.mras.step(i_s, v_s)
            psi = self.flux.step(i_s, v_s, self.p * omega_m) if math.isfinite(omega_m) else self.flux.psi
        except ParameterError as exc:   # a non-finite sample: say so, publish nothing
            self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
            return {}
        except InputError as exc:
            self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
            return {}
        return {"rotor_flux_estimate": {"x": psi.real, "y": psi.imag, "z": abs(psi)},
                "mras_estimate": {"x": w_hat / self.p, "y": self.mras.Rr, "z": abs(self.mras.psi_v)}}
