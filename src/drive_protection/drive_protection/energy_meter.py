"""Energy-meter overcurrent protection (seed 000, section IV, "overcurrent protection").

The seed allows transient currents above the rated value and protects the machine with an
*energy meter*: it "starts to rise when the current is over the rated value, integrating
this current. When the energy meter is over a certain energy threshold, then the protection
acts by limiting the quadrature current to its rated value. [...] The integration for the
energy meter must be limited, and if the current is below the rated value, the integration
must continue with a negative value until the energy meter is set to zero. This means that
if a repetitive cycle occurs (Fig. 7), the protection finally acts, even if the energy of
each cycle is below the limit." Here, for the DC machine, the armature current plays the
role of :math:`i_q`.

Meter law (units A^2 s):

.. math::

    \\dot E = i^2 - I_r^2, \\qquad E \\in [0, E_{max}]

so the meter charges above the rated current and discharges below it (the "negative value"
of the seed is the same expression, negative for :math:`|i| < I_r`: it discharges fastest
at zero current, at the rate :math:`I_r^2`).

Why :math:`i^2 t` rather than :math:`\\int (|i| - I_r)\\,dt`: the quantity to protect is the
winding temperature, driven by the copper loss :math:`R i^2`; :math:`R(i^2 - I_r^2)` is the
excess over the dissipation the machine sustains continuously at rated current, so
:math:`E` is (up to :math:`R`) the excess heat stored in the winding, on an adiabatic
short-time basis. It reproduces the :math:`I^2 t` overload curves manufacturers give (time
allowed at overload :math:`\\propto 1/(i^2 - I_r^2)`) and the thermal meaning of the cool
down. Integrating :math:`|i| - I_r` would grow only linearly with the overcurrent and so
let large short overloads through: at :math:`2I_r` it counts :math:`I_r` where the heating
excess is :math:`3I_r^2`, at :math:`3I_r` :math:`2I_r` against :math:`8I_r^2`.

Trip logic: when :math:`E \\ge E_{threshold}` the protection acts and the current limit
drops from the transient limit :math:`i_{transient}` (e.g. :math:`2I_r`) to :math:`I_r`;
it is released (back to :math:`i_{transient}`) only when the meter has discharged to
``release`` (default 0, as in the seed: "until the energy meter is set to zero"). The
meter is never reset between overloads, so repeated short overloads each below the
threshold accumulate and trip when the rests are too short to discharge.

Integration: the current is taken as constant over each period (the sampled value), so
:math:`E_{k+1} = \\mathrm{clip}(E_k + (i_k^2 - I_r^2)T_s, 0, E_{max})`, and a sustained
current :math:`i` trips after :math:`\\lceil E_{threshold}/((i^2 - I_r^2)T_s)\\rceil`
periods, i.e. at :math:`t \\approx E_{threshold}/(i^2 - I_r^2)`. The law is compiled once,
:func:`drive_protection.protection_kernels.meter_step` (also called by the supervisor and
the fused composed run).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drive_core.errors import InputError, ParameterError

from .protection_kernels import meter_step

__all__ = ["EnergyMeter", "MeterState"]


@dataclass(frozen=True)
class MeterState:
    """Energy meter state after a step.

    Attributes
    ----------
    E : float
        Meter content [A^2 s].
    tripped : bool
        Protection acting (current limited to the rated current).
    i_limit : float
        Current limit to apply [A]: ``I_rated`` when tripped, else ``i_transient``.
    """

    E: float
    tripped: bool
    i_limit: float


def _positive(name: str, value, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"energy meter {name}: must be a finite number, got {value!r}")
    value = float(value)
    if value < 0.0 or (value == 0.0 and not allow_zero):
        raise ParameterError(f"energy meter {name}: must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return value


class EnergyMeter:
    """I^2 t energy meter with hysteresis (seed 000 section IV).

    Parameters
    ----------
    I_rated : float
        Rated current :math:`I_r` [A], > 0.
    E_threshold : float
        Trip level [A^2 s], > 0.
    i_transient : float
        Current limit while not tripped [A], >= ``I_rated`` (e.g. ``2 * I_rated``).
    E_max : float, optional
        Upper clamp of the meter [A^2 s], >= ``E_threshold``; default ``E_threshold`` (the
        smallest value that still trips: after any overload the machine is released as
        soon as possible; a larger value keeps it limited longer after long overloads).
    release : float
        Release level [A^2 s], 0 <= release < ``E_threshold``; default 0 (fully discharged).
    """

    __slots__ = ("I_rated", "E_threshold", "i_transient", "E_max", "release",
                 "_Ir2", "E", "tripped")

    def __init__(self, I_rated: float, E_threshold: float, i_transient: float,
                 E_max: float | None = None, release: float = 0.0):
        self.I_rated = _positive("I_rated", I_rated)
        self.E_threshold = _positive("E_threshold", E_threshold)
        self.i_transient = _positive("i_transient", i_transient)
        if self.i_transient < self.I_rated:
            raise ParameterError(
                f"energy meter i_transient: {i_transient!r} A must be >= I_rated {I_rated!r} A")
        self.E_max = self.E_threshold if E_max is None else _positive("E_max", E_max)
        if self.E_max < self.E_threshold:
            raise ParameterError(
                f"energy meter E_max: {E_max!r} A^2 s must be >= E_threshold {E_threshold!r} A^2 s "
                f"(otherwise it never trips)")
        self.release = _positive("release", release, allow_zero=True)
        if not self.release < self.E_threshold:
            raise ParameterError(
                f"energy meter release: {release!r} A^2 s must be < E_threshold {E_threshold!r} A^2 s")
        self._Ir2 = self.I_rated * self.I_rated
        self.reset()

    def reset(self) -> None:
        """Empty the meter and release the protection."""
        self.E = 0.0
        self.tripped = False

    @property
    def fraction(self) -> float:
        """Meter content relative to the trip level, ``E / E_threshold`` [-]."""
        return self.E / self.E_threshold

    @property
    def i_limit(self) -> float:
        """Current limit now in force [A]."""
        return self.I_rated if self.tripped else self.i_transient

    def trip_time(self, i: float) -> float:
        """Time [s] to trip from an empty meter at a sustained current ``i`` (inf if never)."""
        rate = i * i - self._Ir2
        return self.E_threshold / rate if rate > 0.0 else math.inf

    def step(self, dt: float, i: float) -> MeterState:
        """Integrate the meter over one period.

        Parameters
        ----------
        dt : float
            Period [s], > 0.
        i : float
            Measured current [A] (its magnitude matters), held over the period.

        Returns
        -------
        MeterState
            Meter content, trip state and current limit after the step.

        Raises
        ------
        InputError
            Non-finite ``i`` or non-positive ``dt`` (the state is left unchanged).
        """
        try:
            ok = 0.0 < dt < math.inf and math.isfinite(i)
        except TypeError:
            ok = False
        if not ok:
            try:
                dt_ok = 0.0 < dt < math.inf
            except TypeError:
                dt_ok = False
            if not dt_ok:
                raise InputError(f"energy meter dt: must be finite and > 0 s, got {dt!r}")
            raise InputError(f"energy meter input i: must be a finite number [A], got {i!r}")
        self.E, self.tripped = meter_step(self.E, self.tripped, float(i), float(dt), self._Ir2,
                                          self.E_max, self.E_threshold, self.release)
        E = self.E
        return MeterState(E=E, tripped=self.tripped,
                          i_limit=self.I_rated if self.tripped else self.i_transient)
