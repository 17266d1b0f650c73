"""Torque-controlled load machine (dynamo) on the motor shaft.

The load machine's torque loop is a first-order lag on the limited command:

.. math::

    \\tau\\,\\frac{dT_L}{dt} = \\operatorname{clip}(T_L^*, -T_{max}, T_{max}) - T_L

With the command held over a period it is advanced exactly,
``T_L(t + s) = T_inf + (T_L(t) - T_inf) exp(-s / tau)``, and the same exponential segment is
handed to the motor integrator, so the shaft sees the load torque continuously inside the
period. Sign (rig contract): a positive load torque opposes positive rotation; it is an
active torque source (at standstill a positive load torque turns the shaft backwards once
it exceeds the breakaway torque). Its inertia is part of the machine's ``J``; an extra
flywheel coupled by a schedule is :class:`FlywheelCoupling` (seed 001 Fig. 9-24). The limit and
the exponential are compiled once (:func:`drive_plant.plant_kernels.load_limit`,
:func:`~drive_plant.plant_kernels.load_advance`).
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import LoadParams

from .plant_kernels import load_advance, load_limit


class LoadMachine:
    """First-order torque-controlled load machine.

    Parameters
    ----------
    params : LoadParams
        ``tau`` [s] torque-loop time constant, ``T_max`` [N m] torque limit.
    T_L0 : float
        Initial load torque [N m], within ``+-T_max``.

    Attributes
    ----------
    T_L : float
        Actual load torque [N m].
    T_cmd : float
        Last (limited) torque command [N m].
    """

    def __init__(self, params: LoadParams, T_L0: float = 0.0):
        if not isinstance(params, LoadParams):
            raise ParameterError(f"load_machine: expected LoadParams, got {type(params).__name__}")
        if not (isinstance(T_L0, (int, float)) and math.isfinite(T_L0) and abs(T_L0) <= params.T_max):
            raise ParameterError(
                f"load_machine: initial T_L0 must be finite and within +-T_max = {params.T_max} N m, got {T_L0!r}")
        self.params = params
        self.tau = params.tau
        self.T_max = params.T_max
        self.T_L = float(T_L0)
        self.T_cmd = float(T_L0)

    def limit(self, T_cmd: float) -> float:
        """The command limited to ``+-T_max`` [N m]."""
        if not math.isfinite(T_cmd):
            raise InputError(f"load_machine: torque command must be finite, got {T_cmd!r}")
        return load_limit(float(T_cmd), self.T_max)

    def torque_at(self, T_cmd: float, s: float) -> float:
        """Load torque [N m] ``s`` seconds after now with ``T_cmd`` [N m] held (no state change)."""
        return load_advance(self.T_L, self.limit(T_cmd), float(s), self.tau)

    def advance(self, T_cmd: float, dt: float) -> float:
        """Hold ``T_cmd`` [N m] for ``dt`` [s] (exact solution); returns the new ``T_L`` [N m]."""
        T_inf = self.limit(T_cmd)
        self.T_cmd = T_inf
        self.T_L = load_advance(self.T_L, T_inf, float(dt), self.tau)
        return self.T_L


class FlywheelCoupling:
    """An extra flywheel the load-machine side couples to the shaft by a schedule.

    The inertia on the shaft in period ``t_k -> t_{k+1}`` is ``J_m + J_extra(t_k)``
    (seed 001 Fig. 9-24: the plant's inertia switches between ``J_n`` and ``3 J_n`` during
    the run); ``J_extra`` is a :class:`drive_core.profiles.Profile` [kg m^2], read at the
    start of each period, so the inertia is piecewise constant over periods and seed 002
    eq. (2) is integrated with it unchanged inside a period.

    What the speed does when the inertia changes at ``t_k`` (``mode``):

    * ``"speed"`` (default): the speed is continuous. The flywheel is synchronised to the
      shaft speed before its clutch closes (by its own drive, as a synchro does), and a
      released flywheel leaves with its own momentum. Angular momentum of the *shaft* jumps
      by ``(J_1 - J_0) omega``, supplied or taken by the flywheel's synchroniser. This is the
      experiment of Fig. 9-24: the identifier is to see an inertia change, not a speed jerk.
    * ``"momentum"``: a flywheel at rest is clutched in (an inelastic coupling): the
      angular momentum ``J omega`` is conserved, ``omega_1 = J_0 omega_0 / J_1`` (the
      kinetic energy ``(1 - J_0/J_1)`` of it goes into the clutch); releasing inertia
      keeps the speed (the released part keeps its own momentum).

    Parameters
    ----------
    J_m : float
        The machine's own inertia [kg m^2] (``DCMachineParams.J``, includes the load machine).
    J_extra : str or mapping
        Profile of the extra inertia [kg m^2], values >= 0 (``drive_core.profiles`` syntax).
    mode : str
        ``"speed"`` or ``"momentum"`` (above).

    Raises
    ------
    ParameterError
        For a bad profile, a negative extra inertia or an unknown mode.
    """

    MODES = ("speed", "momentum")

    def __init__(self, J_m: float, J_extra, mode: str = "speed"):
        from drive_core.profiles import Profile

        if mode not in self.MODES:
            raise ParameterError(f"load_machine: J_extra_coupling must be one of {', '.join(self.MODES)}, "
                                 f"got {mode!r}")
        self.profile = Profile.parse(J_extra, "load_machine.J_extra_profile")
        values = _profile_levels(self.profile.data)
        if min(values) < 0.0:
            raise ParameterError(f"load_machine.J_extra_profile: a flywheel adds inertia, values must be "
                                 f">= 0 kg m^2, got {min(values)!r}")
        self.J_m = float(J_m)
        self.mode = mode
        self.J_max = self.J_m + max(values)
        #: inertia on the shaft now [kg m^2] (the motor starts with ``J_m``)
        self.J_now = self.J_m

    def inertia_at(self, t: float) -> float:
        """Inertia on the shaft over the period starting at ``t`` [s]: ``J_m + J_extra(t)`` [kg m^2]."""
        return self.J_m + max(0.0, self.profile.value(t))

    def apply(self, motor, t: float) -> bool:
        """Set ``motor``'s inertia for the period starting at ``t`` [s]; at a change of
        inertia the speed follows ``mode`` (class docstring). Returns True at a change."""
        J_1 = self.inertia_at(t)
        J_0 = self.J_now
        if J_1 == J_0:
            return False
        if self.mode == "momentum" and J_1 > J_0:
            motor.omega_m = motor.omega_m * (J_0 / J_1)
        motor.set_inertia(J_1)
        self.J_now = J_1
        return True


def _profile_levels(d: dict) -> list[float]:
    """Every level a profile mapping takes (its extremes are among them)."""
    kind = d["kind"]
    if kind in ("steps", "pwl"):
        return [float(v) for _, v in d["points"]]
    fields = {"constant": ("value",), "step": ("before", "after"), "ramp": ("v0", "v1"),
              "pulses": ("low", "high")}[kind]
    return [float(d[f]) for f in fields]
