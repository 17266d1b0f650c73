"""Protection supervisor core: energy meter, overspeed, non-finite inputs, watchdog.

Pure and time-explicit: every call gets the simulation time ``t`` of the measurements, the
period ``dt``, the measured armature current and shaft speed, the latest voltage command,
and, for the watchdog, the times at which each watched input was last seen together with
``now`` on the same clock (the node passes wall-clock times; the composed run passes
simulation time, where nothing falls silent).

Functions, in order of evaluation each period:

1. **Non-finite trip**: a NaN/inf current, speed or voltage command latches a trip naming
   the signal (``tripped_by = "nan:<signal>"``).
2. **Overspeed trip**: :math:`|\\omega_m| > \\omega_{max}` latches (``"overspeed"``).
3. **Watchdog**: every key of ``last_seen`` is watched; if ``now - last_seen[key]`` exceeds
   ``watchdog_timeout`` the supervisor latches (``"watchdog:<key>"``) with a message naming
   the silent source, e.g. ``"controller silent: no voltage_command for 0.52 s ..."``. A
   value ``None`` means "never seen": the silence counts from the supervisor's first call.
4. **Energy meter** (:mod:`drive_protection.energy_meter`, seed 000 section IV) on
   :math:`|i_a|`: the current limit is ``i_transient`` until the meter reaches its
   threshold, then ``I_rated`` until it has discharged (``tripped_by = "energy_meter"``,
   level WARN, the drive keeps running as in the seed). The meter keeps integrating during
   a latched trip (the machine cools while the gates are blocked).

A latched trip (1-3) gives the safe state: ``enable = False`` (gates blocked, zero torque),
``i_limit = 0``, level ERROR, the first trip's message, until :meth:`Supervisor.reset`.

Levels: 0 OK; 1 WARN when the meter is at or above ``warn_fraction`` of its threshold or
the meter's current limit is acting; 2 ERROR for a latched trip.

Checks 1-2 and 4 are compiled (:mod:`drive_protection.protection_kernels`, the same kernels
the fused composed run calls); the watchdog and the wording stay here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from drive_core.errors import InputError, ParameterError
from drive_core.machines import MachineSpec

from .energy_meter import EnergyMeter
from .protection_kernels import (OUT_LATCHED, OUT_METER, OUT_WARN, TRIP_NONE, TRIP_OVERSPEED,
                                 supervisor_checks, supervisor_decide)

__all__ = ["OK", "WARN", "ERROR", "SupervisorConfig", "SupervisorOutput", "Supervisor",
           "DEFAULT_SOURCES"]

OK, WARN, ERROR = 0, 1, 2

#: Which node produces each watched input (for the watchdog's message).
DEFAULT_SOURCES: tuple[tuple[str, str], ...] = (
    ("voltage_command", "controller"), ("phase_currents", "plant"), ("shaft", "plant"),
    ("protection_limits", "supervisor"), ("speed_reference", "scenario"),
    ("load_torque_command", "scenario"))

#: Measured/commanded signals checked for non-finite values, with their topics.
_SIGNALS = (("i_a", "phase_currents"), ("omega_m", "shaft velocity"), ("v_cmd", "voltage_command"))


@dataclass(frozen=True)
class SupervisorConfig:
    """Supervisor settings (SI units).

    Attributes
    ----------
    I_rated : float
        Rated current :math:`I_r` [A]: the meter's reference and the limit when tripped.
    i_transient : float
        Current limit while the meter is below its threshold [A], >= ``I_rated``.
    E_threshold : float
        Energy-meter trip level [A^2 s].
    omega_max : float
        Overspeed trip level [rad/s].
    watchdog_timeout : float
        Silence of a watched input that puts the rig in the safe state [s]; ``inf`` disables.
    release : float
        Meter level at which the current limit is released [A^2 s] (default 0).
    E_max : float or None
        Meter clamp [A^2 s]; default ``E_threshold``.
    warn_fraction : float
        Meter fraction from which the level is WARN (default 0.5).
    sources : tuple of (input, node) pairs
        Node named in the watchdog message for each input (a mapping is accepted).
    """

    I_rated: float
    i_transient: float
    E_threshold: float
    omega_max: float
    watchdog_timeout: float = 0.5
    release: float = 0.0
    E_max: float | None = None
    warn_fraction: float = 0.5
    sources: tuple[tuple[str, str], ...] = field(default=DEFAULT_SOURCES)

    def __post_init__(self):
        if isinstance(self.sources, Mapping):
            object.__setattr__(self, "sources", tuple((str(k), str(v)) for k, v in self.sources.items()))
        for name in ("I_rated", "i_transient", "E_threshold", "omega_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 < v < math.inf):
                raise ParameterError(f"supervisor.{name}: must be a finite number > 0, got {v!r}")
        w = self.watchdog_timeout
        if isinstance(w, bool) or not isinstance(w, (int, float)) or math.isnan(w) or not w > 0.0:
            raise ParameterError(f"supervisor.watchdog_timeout: must be > 0 s (inf: off), got {w!r}")
        if self.i_transient < self.I_rated:
            raise ParameterError(f"supervisor.i_transient: {self.i_transient!r} A must be >= "
                                 f"I_rated {self.I_rated!r} A")
        if not 0.0 < self.warn_fraction <= 1.0:
            raise ParameterError(f"supervisor.warn_fraction: must be in (0, 1], got {self.warn_fraction!r}")
        # the meter checks release and E_max and names them
        EnergyMeter(self.I_rated, self.E_threshold, self.i_transient, self.E_max, self.release)

    @classmethod
    def from_machine(cls, spec: MachineSpec, **overrides: Any) -> "SupervisorConfig":
        """Defaults from the machine's rated values, then ``overrides``.

        * ``I_rated = spec.rated.I``; ``i_transient = 2 I_rated``;
        * ``omega_max = 1.2 spec.rated.omega``;
        * ``E_threshold = (i_transient^2 - I_rated^2) * 0.5 s``: the meter trips after
          half a second at the transient limit (an acceleration at twice the rated
          current lasts a few tens of ms on this servo, so normal transients pass, while
          a stall or sustained overload is cut well within the winding's thermal time
          constant, minutes for a small servo). If ``i_transient == I_rated`` (a plain
          limiter) that would be 0, and ``I_rated^2 * 0.5 s`` is used.

        Raises
        ------
        ParameterError
            Missing rated value, unknown override (named), invalid value.
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ParameterError(f"supervisor: unknown setting(s) {', '.join(unknown)}; "
                                 f"known: {', '.join(sorted(known))}")
        values = dict(overrides)
        if "I_rated" not in values:
            if spec.rated.I is None:
                raise ParameterError(f"machine {spec.name or '?'}: rated.I is needed by the protection")
            values["I_rated"] = spec.rated.I
        if "omega_max" not in values:
            if spec.rated.omega is None:
                raise ParameterError(
                    f"machine {spec.name or '?'}: rated.omega is needed by the overspeed trip")
            values["omega_max"] = 1.2 * spec.rated.omega
        I_r = values["I_rated"]
        values.setdefault("i_transient", 2.0 * I_r)
        if "E_threshold" not in values:
            i_tr = values["i_transient"]
            e = (i_tr * i_tr - I_r * I_r) * 0.5
            values["E_threshold"] = e if e > 0.0 else I_r * I_r * 0.5
        return cls(**values)


@dataclass(frozen=True)
class SupervisorOutput:
    """Supervisor decision for one period.

    Attributes
    ----------
    i_limit : float
        Current limit for the controller [A] (0 in the safe state).
    enable : bool
        Torque enable; False = safe state (gates blocked).
    meter_fraction : float
        Energy meter / threshold [-].
    level : int
        0 OK, 1 WARN, 2 ERROR.
    message : str
        The state in words.
    tripped_by : str or None
        ``"energy_meter"``, ``"overspeed"``, ``"nan:<signal>"``, ``"watchdog:<input>"``.
    """

    i_limit: float
    enable: bool
    meter_fraction: float
    level: int
    message: str
    tripped_by: str | None


def _finite_time(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"supervisor {name}: must be a finite time [s], got {v!r}")
    return float(v)


class Supervisor:
    """Protection supervisor (see the module docstring).

    Parameters
    ----------
    config : SupervisorConfig
    """

    def __init__(self, config: SupervisorConfig):
        if not isinstance(config, SupervisorConfig):
            raise ParameterError(f"config: need SupervisorConfig, got {type(config).__name__}")
        self.config = config
        self._sources = dict(config.sources)
        self.meter = EnergyMeter(config.I_rated, config.E_threshold, config.i_transient,
                                 config.E_max, config.release)
        self.reset()

    def reset(self) -> None:
        """Empty the meter and clear a latched trip."""
        self.meter.reset()
        self.tripped_by: str | None = None
        self.trip_message = ""
        self._t_start: float | None = None

    @property
    def latched(self) -> bool:
        """A latched trip (overspeed, non-finite input, watchdog) is active."""
        return self.tripped_by is not None

    def _latch(self, by: str, message: str) -> None:
        if self.tripped_by is None:
            self.tripped_by, self.trip_message = by, message

    def step(self, t: float, dt: float, i_a: float, omega_m: float, v_cmd: float | None,
             last_seen: Mapping[str, float | None], now: float) -> SupervisorOutput:
        """One period of supervision.

        Parameters
        ----------
        t : float
            Time of the measurements [s] (for the messages).
        dt : float
            Period [s], >= 0; ``0`` re-evaluates the checks without moving the meter
            (a watchdog check between periods).
        i_a : float
            Measured armature current [A].
        omega_m : float
            Measured shaft speed [rad/s].
        v_cmd : float or None
            Latest voltage command [V] (``None``: none to check).
        last_seen : mapping of str to float or None
            For each watched input, the time it was last seen [s, on the clock of
            ``now``]; ``None`` = never seen.
        now : float
            Current time on the watchdog's clock [s].

        Returns
        -------
        SupervisorOutput

        Raises
        ------
        InputError
            Non-finite ``t``, ``now``, a ``last_seen`` time, or ``dt`` < 0 (caller errors,
            unlike non-finite measurements, which trip).
        """
        c = self.config
        t = _finite_time("t", t)
        now = _finite_time("now", now)
        dt = _finite_time("dt", dt)
        if dt < 0.0:
            raise InputError(f"supervisor dt: must be >= 0 s, got {dt!r}")
        if self._t_start is None:
            self._t_start = now

        i_ok = _is_finite(i_a)
        if self.tripped_by is None:
            code = supervisor_checks(TRIP_NONE, _as_float(i_a), _as_float(omega_m), _as_float(v_cmd),
                                     v_cmd is not None, c.omega_max)
            if code != TRIP_NONE:
                self._latch(*latch_words(code, c, t, i_a, omega_m, v_cmd))
        if self.tripped_by is None:
            timeout = c.watchdog_timeout
            for key, seen in last_seen.items():
                if seen is None:
                    seen = self._t_start
                else:
                    seen = _finite_time(f"last_seen[{key!r}]", seen)
                silence = now - seen
                if silence > timeout:
                    who = self._sources.get(key, key)
                    self._latch(f"watchdog:{key}",
                                f"{who} silent: no {key} for {silence:.2f} s (timeout {timeout:.2f} s) "
                                f"at t = {t:.6f} s: safe state")
                    break

        meter = self.meter
        (meter.E, meter.tripped, i_limit, enable, frac, level, kind) = supervisor_decide(
            int(self.tripped_by is not None), meter.E, meter.tripped,
            float(abs(i_a)) if i_ok else math.nan, dt, meter._Ir2, meter.E_max, c.E_threshold,
            meter.release, c.I_rated, c.i_transient, c.warn_fraction)
        return decision_output(c, kind, i_limit, enable, frac, level, self.trip_message,
                               self.tripped_by)


def latch_words(code: int, c: SupervisorConfig, t: float, i_a, omega_m, v_cmd) -> tuple[str, str]:
    """``(tripped_by, message)`` of a latching trip found by
    :func:`~drive_protection.protection_kernels.supervisor_checks` at time ``t`` [s]."""
    if code == TRIP_OVERSPEED:
        return "overspeed", (f"overspeed: |omega_m| = {abs(omega_m):.1f} rad/s > omega_max "
                             f"{c.omega_max:.1f} rad/s at t = {t:.6f} s: safe state")
    name, topic = _SIGNALS[code - 3]
    v = (i_a, omega_m, v_cmd)[code - 3]
    return f"nan:{name}", f"non-finite {name} ({topic}) = {v!r} at t = {t:.6f} s: safe state"


def decision_output(c: SupervisorConfig, kind: int, i_limit: float, enable: bool, frac: float,
                    level: int, trip_message: str, tripped_by: str | None) -> SupervisorOutput:
    """The decision of :func:`~drive_protection.protection_kernels.supervisor_decide` in
    words (the message of each output kind)."""
    if kind == OUT_LATCHED:
        return SupervisorOutput(i_limit, enable, frac, level, trip_message, tripped_by)
    if kind == OUT_METER:
        return SupervisorOutput(
            i_limit, enable, frac, level,
            f"energy meter tripped: current limited to rated {c.I_rated:.4g} A until the meter "
            f"has discharged (meter {frac:.2f} of threshold)", "energy_meter")
    if kind == OUT_WARN:
        return SupervisorOutput(
            i_limit, enable, frac, level,
            f"overcurrent: energy meter at {frac:.2f} of threshold (limit {c.i_transient:.4g} A, "
            f"rated {c.I_rated:.4g} A)", None)
    return SupervisorOutput(i_limit, enable, frac, level, "ok", None)


def _as_float(v: Any) -> float:
    """``v`` as a float for the compiled checks; NaN for what is not a finite-able number."""
    return float(v) if _is_finite(v) or (isinstance(v, float)) else math.nan


def _is_finite(v: Any) -> bool:
    try:
        return not isinstance(v, bool) and math.isfinite(v)
    except TypeError:
        return False
