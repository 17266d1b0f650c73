"""Lockstep stage of the load-torque observer: measured current and speed -> T_L estimate."""

from __future__ import annotations

import math

import numpy as np

from drive_core.errors import InputError
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage

from .load_torque_observer import LoadTorqueObserver


class LoadTorqueObserverStage(Stage):
    """Publishes the estimated load torque (torque.z) and observed speed (force.z)."""

    name = "load_torque_observer"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model"),
        ParamSpec("bandwidth", 2 * math.pi * 20.0, "observer bandwidth [rad/s]"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"))
    OUTPUTS = ("load_torque_estimate",)

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        self.core = LoadTorqueObserver(self.spec.parameters, self.dt, c["bandwidth"])
        self.faults: list[str] = []

    def step(self, k, t_ns, inputs):
        shaft = inputs.get("shaft")   # None: declared lost by the node
        omega = shaft["velocity"] if shaft is not None and shaft["velocity"] is not None else math.nan
        try:
            est = self.core.step(inputs["phase_currents"]["x"], omega)
        except InputError as exc:
            self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
            return {}   # no estimate for this period (nothing is published rather than a NaN)
        return {"load_torque_estimate": {"torque_z": est.T_L, "force_z": est.omega_m}}

    # -- the fused composed run (drive_rig.fused) -------------------------------------
    FUSED_ROLE = "load_torque_observer"

    def fused_params(self) -> np.ndarray:
        """Parameter vector of :func:`drive_estimators.load_torque_kernels.observer_step`."""
        return self.core.po

    def fused_state(self) -> np.ndarray:
        """``[omega_hat, T_L_hat, i_prev, omega_prev, started]``."""
        c = self.core
        return np.array([c._w, c._T, c._u_prev_i, c._w_prev, float(c._started)])

    def fused_restore(self, x: np.ndarray) -> None:
        """Take the state back from the fused loop."""
        c = self.core
        c._w, c._T, c._u_prev_i, c._w_prev, started = x.tolist()
        c._started = bool(started)
