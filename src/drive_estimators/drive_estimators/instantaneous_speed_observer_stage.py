"""Lockstep stage of the instantaneous speed observer: current + encoder angle -> speed every period.

The observer (seed 001 eqs. (9.41)-(9.47)) runs every control period ``T2 = dt`` and reads
the encoder angle (``shaft.position``) only every ``T1 = K dt``. It takes the measured
armature current (or, with ``use_current_reference``, the controller's current reference
of the previous period, as the seed's eq. (9.35) assumes). Output ``speed_estimate``:
x = observed speed [rad/s], y = its disturbance estimate [N m], z = the model inertia [kg m^2].

DC or PMSM (:class:`~drive_estimators.disturbance_observer.MotionModel`): on a DC machine the
torque current is the armature current (``phase_currents.x``, ``current_reference.x``), on a
PMSM it is :math:`i_q` of the measured phase currents at the encoder's electrical angle
:math:`p\\theta_m` (``current_reference.y`` = :math:`i_q^*`), with :math:`k_t = 3/2\\,p\\,\\psi_{pm}`.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError
from drive_core.machines import load_machine_with_overrides
from drive_core.stage import InputSpec, ParamSpec, Stage
from drive_core.transforms import clarke, park

from .disturbance_observer import MotionModel
from .instantaneous_speed_observer import InstantaneousSpeedObserver


class InstantaneousSpeedObserverStage(Stage):
    """Publishes the speed observed every period from an encoder read every ``K`` periods."""

    name = "instantaneous_speed_observer"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "nominal machine model (name or YAML path)"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the nominal model"),
        ParamSpec("K", 10, "control periods per encoder read-out (T1 = K dt)"),
        ParamSpec("pole", 0.6, "double pole of the error dynamics per read-out, [0, 1)"),
        ParamSpec("model_friction", True, "model the nominal viscous friction B (else all in T_dis)"),
        ParamSpec("use_current_reference", False, "torque from the current reference (t_{k-1}) "
                                                  "instead of the measured current"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"), InputSpec("current_reference", lag=1))
    OUTPUTS = ("speed_estimate",)

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        m = MotionModel.of(self.spec)
        self.pole_pairs = self.spec.parameters.p if self.spec.machine == "pmsm" else None
        self.core = InstantaneousSpeedObserver(m.J_n, m.K_tn, self.dt, c["K"], c["pole"],
                                               2.0 * math.pi / self.spec.sensors.encoder_cpr,
                                               B_n=m.B_n if c["model_friction"] else 0.0)
        self.faults: list[str] = []

    def _torque_current(self, cur: dict, theta_m: float) -> float:
        """Measured torque current [A]: the armature current, or the PMSM's ``i_q``."""
        if self.pole_pairs is None:
            return cur["x"]
        if not math.isfinite(theta_m):
            return math.nan
        return park(*clarke(cur["x"], cur["y"], cur["z"]), self.pole_pairs * theta_m)[1]

    def active_inputs(self):
        return tuple(i for i in self.INPUTS
                     if i.key != "current_reference" or self.config["use_current_reference"])

    def step(self, k, t_ns, inputs):
        shaft = inputs.get("shaft")   # None: declared lost by the node
        theta = shaft["position"] if shaft is not None and shaft["position"] is not None else math.nan
        ref = inputs.get("current_reference") if self.config["use_current_reference"] else None
        if ref is not None:
            i = ref["x"] if self.pole_pairs is None else ref["y"]
        else:
            i = self._torque_current(inputs["phase_currents"], theta)
        try:
            w = self.core.step(i, theta)
        except InputError as exc:
            self.faults.append(f"t = {t_ns * 1e-9:.6f} s: {exc}")
            return {}
        return {"speed_estimate": {"x": w, "y": self.core.T_dis, "z": self.core.J_n}}
