"""Lockstep stage of the protection supervisor: limits every period, status in words.

Each period it feeds the measured current and speed (and the latest voltage command, for
the non-finite check) to :class:`drive_protection.supervisor.Supervisor` and publishes the
limits stamped ``t_k`` (current limit, torque enable, meter level). The status
(diagnostic_msgs) is published on every change of level or message and every
``status_period`` of simulated time. The watchdog is driven by the node (wall clock):
:meth:`watchdog` is called with the last-seen times of the watched inputs.
"""

from __future__ import annotations

import math

import numpy as np

from drive_core.errors import ParameterError
from drive_core.machines import load_machine_with_overrides, rated_current_amplitude
from drive_core.stage import InputSpec, ParamSpec, Stage

from .protection_kernels import TRIP_CODES, current_vector_amplitude, status_due
from .supervisor import Supervisor, SupervisorConfig, decision_output

LEVEL_WORDS = {0: "OK", 1: "WARN", 2: "ERROR"}


def current_magnitude(currents: dict, three_phase: bool) -> float:
    """The current the energy meter integrates [A]: the DC armature current (x), or the
    amplitude of the three-phase current vector, ``sqrt(2/3 (ia^2 + ib^2 + ic^2))``
    (amplitude-invariant: equals |i_dq|)."""
    if not three_phase:
        return currents["x"]
    return current_vector_amplitude(float(currents["x"]), float(currents["y"]), float(currents["z"]))


class SupervisorStage(Stage):
    """Energy-meter overcurrent protection, overspeed trip, NaN trip and watchdog."""

    name = "supervisor"
    NODE_SHELL = "drive_protection.supervisor_node:SupervisorNode"
    PARAMS = (
        ParamSpec("machine", "festo_emms_as_70", "machine whose rated values set the limits"),
        ParamSpec("machine_overrides", "", "JSON/YAML sections overlaid on the machine"),
        ParamSpec("energy_meter", True, "true: energy-meter protection; false: plain limiter at rated current"),
        ParamSpec("i_transient", 0.0, "transient current limit before the meter trips [A] (0: 2 x rated)"),
        ParamSpec("E_threshold", 0.0, "energy-meter threshold [A^2 s] (0: default from rated values)"),
        ParamSpec("omega_max", 0.0, "overspeed trip level [rad/s] (0: 1.2 x rated speed)"),
        ParamSpec("watchdog_timeout", 1.0, "silence of a watched input that puts the rig in safe state [s]"),
        ParamSpec("status_period", 0.1, "simulated seconds between periodic status messages"),
    )
    INPUTS = (InputSpec("phase_currents"), InputSpec("shaft"),
              InputSpec("voltage_command", lag=1, optional=True))
    OUTPUTS = ("protection_limits", "protection_status")
    WATCHED = ("voltage_command", "phase_currents")

    def __init__(self, config=None):
        super().__init__(config)
        c = self.config
        self.spec = load_machine_with_overrides(c["machine"], c["machine_overrides"])
        I_r = rated_current_amplitude(self.spec)
        if I_r is None:
            raise ParameterError(f"supervisor: machine {self.spec.name} has no rated current "
                                 f"(rated.I, rated.I_rms or rated.I_peak)")
        self.three_phase = self.spec.machine != "dc"
        overrides = {"watchdog_timeout": c["watchdog_timeout"], "I_rated": I_r}
        if c["i_transient"] > 0:
            overrides["i_transient"] = c["i_transient"]
        if c["E_threshold"] > 0:
            overrides["E_threshold"] = c["E_threshold"]
        if c["omega_max"] > 0:
            overrides["omega_max"] = c["omega_max"]
        if not c["energy_meter"]:
            overrides["i_transient"] = I_r  # plain limiter: never above rated
        self.core_config = SupervisorConfig.from_machine(self.spec, **overrides)
        self.core = Supervisor(self.core_config)
        self.last_status = None        # (level, trip code) last published
        self._codes = dict(TRIP_CODES)
        self.next_status_ns = 0
        self.status_period_ns = int(round(c["status_period"] * 1e9))
        self.last_measurement = None
        self.pending_nan: str | None = None

    def note_command(self, values: dict) -> None:
        """Check a voltage command as it arrives (any time): non-finite trips at the next step."""
        if not all(math.isfinite(values[a]) for a in ("x", "y", "z")):
            self.pending_nan = "voltage_command"

    def trip_code(self, tripped_by: str | None) -> int:
        """Integer code of a ``tripped_by`` value (protection_kernels.TRIP_CODES; watchdog keys
        get the next free codes)."""
        code = self._codes.get(tripped_by)
        if code is None:
            code = self._codes[tripped_by] = max(self._codes.values()) + 1
        return code

    def _outputs(self, t_ns: int, out, force_status: bool = False) -> dict:
        outputs = {"protection_limits": {"x": out.i_limit, "y": 1.0 if out.enable else 0.0,
                                         "z": out.meter_fraction}}
        # (level, tripped_by), not the message: it carries the changing meter level
        code = self.trip_code(out.tripped_by)
        last_level, last_code = self.last_status if self.last_status is not None else (-1, -1)
        if force_status or status_due(out.level, code, last_level, last_code, t_ns,
                                      self.next_status_ns):
            self.last_status = (out.level, code)
            self.next_status_ns = t_ns + self.status_period_ns
            outputs["protection_status"] = self.status_values(out)
        return outputs

    def status_values(self, out) -> dict:
        """The ``protection_status`` flat values of a :class:`SupervisorOutput`."""
        return {"status": [{
            "level": out.level, "name": "supervisor", "message": out.message,
            "hardware_id": self.spec.name,
            "values": {"state": LEVEL_WORDS.get(out.level, str(out.level)),
                       "i_limit_A": f"{out.i_limit:.6g}", "enable": str(bool(out.enable)).lower(),
                       "meter_fraction": f"{out.meter_fraction:.6g}",
                       "tripped_by": out.tripped_by or ""}}]}

    def step(self, k, t_ns, inputs, last_seen=None, now=None):
        i_a = current_magnitude(inputs["phase_currents"], self.three_phase)
        shaft = inputs.get("shaft")   # None: declared lost by the node -> non-finite trip
        omega_m = shaft["velocity"] if shaft is not None and shaft["velocity"] is not None else math.nan
        cmd = inputs.get("voltage_command")
        v_cmd = cmd["x"] if cmd is not None else None
        if self.pending_nan is not None:
            v_cmd = math.nan
            self.pending_nan = None
        t = t_ns * 1e-9
        seen = last_seen if last_seen is not None else {w: t for w in self.WATCHED}
        out = self.core.step(t=t, dt=self.dt, i_a=i_a, omega_m=omega_m, v_cmd=v_cmd,
                             last_seen=seen, now=now if now is not None else t)
        self.last_measurement = (t_ns, i_a, omega_m)
        return self._outputs(t_ns, out)

    def watchdog(self, last_seen: dict, now: float) -> dict | None:
        """Re-evaluate the watchdog without a new period; outputs if the state changed to a trip."""
        if self.last_measurement is None:
            return None
        t_ns, i_a, omega_m = self.last_measurement
        before = self.core.tripped_by if hasattr(self.core, "tripped_by") else None
        out = self.core.step(t=t_ns * 1e-9, dt=0.0, i_a=i_a, omega_m=omega_m, v_cmd=None,
                             last_seen=last_seen, now=now)
        if out.enable or out.tripped_by == before:
            return None
        return self._outputs(t_ns, out, force_status=True)

    # -- the fused composed run (drive_rig.fused) -------------------------------------
    FUSED_ROLE = "supervisor"

    def fused_unsupported(self) -> str | None:
        """Why the fused loop cannot run this supervisor now (None: it can); the loop takes
        the DC armature current or, with :attr:`three_phase`, the current-vector amplitude."""
        if self.core.latched or self.pending_nan is not None:
            return "a trip is latched or pending"
        return None

    def fused_params(self) -> np.ndarray:
        """``[dt, I_r^2, E_max, E_threshold, release, I_rated, i_transient, warn_fraction,
        omega_max, status_period_ns]`` for :mod:`drive_protection.protection_kernels`."""
        c, m = self.core_config, self.core.meter
        return np.array([self.dt, m._Ir2, m.E_max, c.E_threshold, m.release, c.I_rated,
                         c.i_transient, c.warn_fraction, c.omega_max, float(self.status_period_ns)])

    def fused_state(self) -> np.ndarray:
        """``[E, meter tripped, last level, last trip code, next status t_ns, last t_ns,
        last i_a, last omega_m]``."""
        m = self.core.meter
        last = self.last_status if self.last_status is not None else (-1, -1)
        lm = self.last_measurement or (0, 0.0, 0.0)
        return np.array([m.E, float(m.tripped), last[0], last[1], float(self.next_status_ns),
                         float(lm[0]), lm[1], lm[2]])

    def fused_restore(self, x: np.ndarray, periods: int) -> None:
        """Take the state back after ``periods`` fused periods from ``t = 0``."""
        v = x.tolist()
        m = self.core.meter
        m.E, m.tripped = v[0], bool(v[1])
        if v[2] >= 0:
            self.last_status = (int(v[2]), int(v[3]))
        self.next_status_ns = int(v[4])
        if periods > 0:
            self.last_measurement = (int(v[5]), v[6], v[7])
            if self.core._t_start is None:
                self.core._t_start = 0.0

    def fused_status(self, kind: int, i_limit: float, enable: bool, frac: float, level: int) -> dict:
        """The ``protection_status`` values of a decision taken in the fused loop."""
        out = decision_output(self.core_config, kind, i_limit, enable, frac, level,
                              self.core.trip_message, self.core.tripped_by)
        return self.status_values(out)
