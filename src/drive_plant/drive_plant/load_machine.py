"""Torque-controlled load machine (dynamo) on the motor shaft.

The load machine's torque loop is a first-order lag on the limited command:

.. math::

    \\tau\\,\\frac{dT_L}{dt} = \\operatorname{clip}(T_L^*, -T_{max}, T_{max}) - T_L

With the command held over a period it is advanced exactly,
``T_L(t + s) = T_inf + (T_L(t) - T_inf) exp(-s / tau)``, and the same exponential segment is
handed to the motor integrator, so the shaft sees the load torque continuously inside the
period. Sign (rig contract): a positive load torque opposes positive rotation; it is an
active torque source (at standstill a positive load torque turns the shaft backwards once
it exceeds the breakaway torque). Its inertia is part of the machine's ``J``. The limit and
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
