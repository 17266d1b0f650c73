"""Lockstep stage of the DC drive controller: cascade PI, seed PID, or open-loop voltage.

Inputs at step ``k``: measured current and shaft at ``t_k``, the speed reference stamped
``t_k``, and the protection limits of ``t_{k-1}`` (one period of delay; the nominal limit
before the first). Outputs: the armature voltage command and the current reference.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.errors import InputError
from drive_core.machines import load_machine_with_overrides
from drive_core.profiles import Profile
from drive_core.stage import InputSpec, ParamSpec, Stage, json_mapping

from . import control_kernels as ck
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

    # -- the fused composed run (drive_rig.fused) -------------------------------------
    FUSED_ROLE = "dc_controller"
    _KINDS = {"cascade": ck.KIND_CASCADE, "pid": ck.KIND_PID, "open_loop": ck.KIND_OPEN_LOOP}

    def fused_params(self) -> dict:
        """``cp = [dt, V_dc, i_max_nominal, nan_from_ns, ...]`` then, cascade: ``b_w, Ke_ff,
        Kp_w, Ki_w, aw_w, T_t_w, Kp_i, Ki_i, aw_i, T_t_i``; seed PID: ``Kp, Ki, Kd, T_f, aw,
        T_t, derivative on measurement``; and the open-loop voltage profile, encoded."""
        core = self.core
        cp = [self.dt, self.V_dc, self.i_max_nominal,
              float(self.nan_from_ns) if self.nan_from_ns is not None else -1.0]
        if self.kind == "cascade":
            s, c = core.speed_pi, core.current_pi
            cp += [core._b_w, core._Ke_ff, s.Kp, s.Ki, float(s.anti_windup), s.T_t,
                   c.Kp, c.Ki, float(c.anti_windup), c.T_t]
        elif self.kind == "pid":
            p = core.pid
            cp += [p.Kp, p.Ki, p.Kd, p.T_f, float(p.anti_windup), p.T_t, float(core._on_measurement)]
        cp += [0.0] * (14 - len(cp))
        vp = self.voltage_profile if self.voltage_profile is not None else Profile.parse(0.0)
        return {"cp": np.array(cp, dtype=np.float64), "kind": self._KINDS[self.kind],
                "use_protection": self.config["use_protection"],
                "nan_from_ns": -1 if self.nan_from_ns is None else self.nan_from_ns,
                "voltage_profile": vp.encoded()}

    def fused_state(self) -> np.ndarray:
        """Cascade ``[I_w, u_w_unsat, u_w, I_i, u_i_unsat, u_i, voltage_saturated, enabled]``;
        PID ``[I, u_unsat, u, x_lp, started, derivative, 0, enabled]``; open loop
        ``[0, ..., enabled]``."""
        x = np.zeros(8)
        core = self.core
        if self.kind == "cascade":
            s, c = core.speed_pi, core.current_pi
            x[:7] = [s.integral, s.last_unsaturated, s.last_output, c.integral,
                     c.last_unsaturated, c.last_output, float(core.voltage_saturated)]
        elif self.kind == "pid":
            p = core.pid
            x[:6] = [p.integral, p.last_unsaturated, p.last_output, p._x_lp, float(p._started),
                     p.last_derivative]
        x[7] = float(self.enabled)
        return x

    def fused_restore(self, x: np.ndarray) -> None:
        """Take the state back from the fused loop."""
        v = x.tolist()
        core = self.core
        if self.kind == "cascade":
            s, c = core.speed_pi, core.current_pi
            s.integral, s.last_unsaturated, s.last_output = v[0:3]
            c.integral, c.last_unsaturated, c.last_output = v[3:6]
            core.voltage_saturated = bool(v[6])
        elif self.kind == "pid":
            p = core.pid
            p.integral, p.last_unsaturated, p.last_output, p._x_lp = v[0:4]
            p._started = bool(v[4])
            p.last_derivative = v[5]
        self.enabled = bool(v[7])
