"""Lockstep stage of the DC drive controller: cascade PI, seed PID, or open-loop voltage.

Inputs at step ``k``: measured current and shaft at ``t_k``, the speed reference stamped
``t_k``, and the protection limits of ``t_{k-1}`` (one period of delay; the nominal limit
before the first). Outputs: the armature voltage command and the current reference.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError
from drive_core.machines import load_machine_with_overrides
from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping

from .dc_cascade import make_controller


class DCControllerStage(Stage):
    """Speed/current control of the DC machine on its nominal model."""

    name = "controller"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model (detuning)"),
        ParamSpec("controller", "cascade", "cascade (speed PI -> current PI), pid (seed 002 PID speed loop) or open_loop"),
        ParamSpec("gains", "", "JSON mapping of gain overrides for the chosen controller"),
        ParamSpec("voltage_profile", "", "open_loop: armature voltage profile (drive_core.profiles JSON)"),
        ParamSpec("i_max", 0.0, "current limit before the supervisor's first limit [A] (0: 2 x rated)"),
        ParamSpec("use_protection", True, "take the current limit and enable from the supervisor"),
        ParamSpec("inject_nan_at", -1.0, "fault injection: from this time [s] the command is NaN (-1: off)"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("speed_reference"),
              InputSpec("protection_limits", lag=1))
    OUTPUTS = ("voltage_command", "current_reference")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        gains = json_mapping(c["gains"], "controller.gains")
        self.kind = c["controller"]
        self.core = make_controller(self.kind, self.spec, self.dt, **gains)
        self.voltage_profile = Profile.parse(c["voltage_profile"], "controller.voltage_profile") \
            if self.kind == "open_loop" else None
        rated_i = self.spec.rated.I or 1.0
        self.i_max_nominal = c["i_max"] if c["i_max"] > 0 else 2.0 * rated_i
        self.V_dc = self.spec.converter.V_dc
        self.enabled = True
        self.nan_from_ns = int(round(c["inject_nan_at"] * 1e9)) if c["inject_nan_at"] >= 0 else None
        self.faults: list[str] = []

    def active_inputs(self):
        out = []
        for i in self.INPUTS:
            if i.key == "protection_limits" and not self.config["use_protection"]:
                continue
            if i.key == "speed_reference" and self.kind == "open_loop":
                i = InputSpec(i.key, optional=True)
            out.append(i)
        return tuple(out)

    def step(self, k, t_ns, inputs):
        i_a = inputs["phase_currents"]["x"]
        shaft = inputs.get("shaft")   # None: declared lost by the node
        omega_m = shaft["velocity"] if shaft is not None and shaft["velocity"] is not None else math.nan
        ref = inputs.get("speed_reference")
        omega_ref = ref["velocity"] if ref is not None and ref["velocity"] is not None else 0.0
        limits = inputs.get("protection_limits")
        i_max = self.i_max_nominal
        enabled = True
        if limits is not None:
            i_max, enabled = limits["x"], limits["y"] >= 0.5
        if not enabled:
            if self.enabled:
                self.core.reset()  # no integrator wind-up while the gates are blocked
            self.enabled = False
            out_v, out_i = 0.0, 0.0
        else:
            self.enabled = True
            try:
                if self.kind == "open_loop":
                    out = self.core.step(self.voltage_profile.value(t_ns * 1e-9))
                else:
                    out = self.core.step_values(omega_ref=omega_ref, omega_m=omega_m, i_a=i_a,
                                                i_max=i_max, V_dc=self.V_dc)
                out_v, out_i = out.v_ref, out.i_ref
            except InputError as exc:
                # no valid measurement, no valid command: the plant refuses a non-finite
                # command (gates blocked) and the supervisor trips on it -- the fail-safe path
                self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
                self.core.reset()
                out_v, out_i = math.nan, math.nan
        if self.nan_from_ns is not None and t_ns >= self.nan_from_ns:
            out_v = math.nan
        return {"voltage_command": {"x": out_v, "y": 0.0, "z": 0.0},
                "current_reference": {"x": out_i, "y": 0.0, "z": 0.0}}

    def describe(self):
        d = super().describe()
        d["nominal_machine"] = self.spec.to_mapping()
        d["gains"] = self.core.describe() if hasattr(self.core, "describe") else {}
        return d
