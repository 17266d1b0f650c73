"""Discrete PI and PID controllers with anti-windup, two-phase (compute, then update).

The controllers follow the rig's two-phase convention (``docs/architecture.md``, "Core
interfaces"): :meth:`PI.compute_output` proposes an output from the error and saturates it
to ``[u_min, u_max]``; :meth:`PI.update` then advances the integrator with what was *really*
applied (``u_applied``), which may be the saturated value or something else again (a limit
further down the chain, a protection that blocked the gates, ...).

Anti-windup: back-calculation
-----------------------------
The integrator state :math:`I` (already multiplied by :math:`K_i`, so in output units) is
advanced by forward Euler with a tracking term

.. math::

    I_{k+1} = I_k + K_i T_s e_k + \\min(T_s / T_t, 1)\\,(u_{applied,k} - u_{unsat,k})

where :math:`u_{unsat,k}` is the unsaturated proposal for the same error. Back-calculation
was chosen over conditional integration (clamping) because it works from the *realized*
value only: it needs no knowledge of why the output was limited (saturation here, the
converter's voltage limit, a current limit set by the protection one period late, gates
blocked), it bleeds the integrator back to the value consistent with the applied output in
about :math:`T_t`, and it is bumpless when the limits move. The default tracking time is
:math:`T_t = K_p/K_i` (the integral time, the choice of the "realized output" form of
motulator's PI); with ``T_t = 0`` (or :math:`T_t \\le T_s`) the integrator is set at once
to the value that reproduces the applied output. Conditional integration is still
available on top of it: ``update(..., integrate=False)`` applies only the tracking term,
which the cascade uses to freeze the outer loop while the inner loop is saturated.

``anti_windup=False`` gives the textbook PI without tracking (the integrator keeps
integrating the error whatever was applied); it exists to show the difference in tests.

All values are plain Python floats. The arithmetic is compiled once,
:mod:`drive_control.control_kernels` (``pi_output``, ``pi_integral``, ``pid_derivative``,
``pid_filter``), the same kernels the fused composed run calls; these classes validate and
keep the state.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError

from .control_kernels import pi_integral, pi_output, pid_derivative, pid_filter, pid_output

__all__ = ["PI", "PID"]


def _finite_param(name: str, value: float, rule: str = "any") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    if rule == ">=0" and value < 0.0:
        raise ParameterError(f"{name}: must be >= 0, got {value!r}")
    if rule == ">0" and not value > 0.0:
        raise ParameterError(f"{name}: must be > 0, got {value!r}")
    return value


def _limits(u_min: float, u_max: float, where: str) -> tuple[float, float]:
    """Check a limit pair (infinite limits allowed, NaN not)."""
    u_min = float(u_min)
    u_max = float(u_max)
    if math.isnan(u_min) or math.isnan(u_max):
        raise InputError(f"{where}: output limits must not be NaN (u_min={u_min}, u_max={u_max})")
    if u_min > u_max:
        raise InputError(f"{where}: u_min {u_min} > u_max {u_max}")
    return u_min, u_max


class PI:
    """Discrete PI controller with back-calculation anti-windup.

    .. math::  u = K_p e + K_i \\int e\\,dt, \\qquad u \\in [u_{min}, u_{max}]

    Parameters
    ----------
    Kp : float
        Proportional gain [output unit / error unit], >= 0.
    Ki : float
        Integral gain [output unit / (error unit s)], >= 0.
    u_min, u_max : float, optional
        Default output limits [output unit]; ``-inf``/``inf`` for none. Limits given to
        :meth:`compute_output` override them for that call.
    T_t : float, optional
        Back-calculation tracking time constant [s], >= 0. Default ``Kp/Ki`` (the integral
        time); ``0`` if ``Kp`` or ``Ki`` is zero.
    anti_windup : bool
        ``False`` disables the tracking term (plain PI; for comparison).
    name : str
        Used in error messages.
    """

    __slots__ = ("Kp", "Ki", "T_t", "anti_windup", "u_min", "u_max", "name",
                 "integral", "last_unsaturated", "last_output")

    def __init__(self, Kp: float, Ki: float, u_min: float = -math.inf, u_max: float = math.inf,
                 T_t: float | None = None, anti_windup: bool = True, name: str = "PI"):
        self.name = name
        self.Kp = _finite_param(f"{name}.Kp", Kp, ">=0")
        self.Ki = _finite_param(f"{name}.Ki", Ki, ">=0")
        if T_t is None:
            T_t = self.Kp / self.Ki if (self.Kp > 0.0 and self.Ki > 0.0) else 0.0
        self.T_t = _finite_param(f"{name}.T_t", T_t, ">=0")
        self.anti_windup = bool(anti_windup)
        self.u_min, self.u_max = _limits(u_min, u_max, name)
        self.integral = 0.0
        self.last_unsaturated = 0.0
        self.last_output = 0.0

    def set_limits(self, u_min: float, u_max: float) -> None:
        """Set the default output limits [output unit]."""
        self.u_min, self.u_max = _limits(u_min, u_max, self.name)

    def reset(self, integral: float = 0.0) -> None:
        """Clear the state; ``integral`` presets the integrator [output unit] (bumpless start)."""
        self.integral = float(integral)
        self.last_unsaturated = 0.0
        self.last_output = 0.0

    def unsaturated(self, error: float) -> float:
        """The unsaturated proposal ``Kp*error + I`` for ``error`` [output unit]."""
        return self.Kp * error + self.integral

    def compute_output(self, error: float, u_min: float | None = None,
                       u_max: float | None = None, p_input: float | None = None) -> float:
        """Saturated output for ``error``; does not change the integrator.

        Parameters
        ----------
        error : float
            Reference minus measurement [error unit] (integrated).
        u_min, u_max : float, optional
            Limits for this call (default: the ones set); must satisfy ``u_min <= u_max``.
        p_input : float, optional
            Input of the proportional term (default ``error``); ``b*reference -
            measurement`` gives a two-degree-of-freedom PI with reference weight ``b``.

        Returns
        -------
        float
            ``clip(Kp*p_input + I, u_min, u_max)`` [output unit].
        """
        lo = self.u_min if u_min is None else u_min
        hi = self.u_max if u_max is None else u_max
        if not lo <= hi:
            _limits(lo, hi, self.name)
        u, u_unsat = pi_output(self.Kp, self.integral, float(error if p_input is None else p_input),
                               float(lo), float(hi))
        if not math.isfinite(u_unsat):
            raise InputError(f"{self.name}: non-finite error {error!r}")
        self.last_unsaturated = u_unsat
        self.last_output = u
        return u

    def update(self, dt: float, error: float, u_applied: float, integrate: bool = True,
               p_input: float | None = None) -> None:
        """Advance the integrator over one period with what was really applied.

        Parameters
        ----------
        dt : float
            Period [s], > 0.
        error : float
            The error given to :meth:`compute_output` for this period [error unit].
        u_applied : float
            Output really applied during the period [output unit].
        integrate : bool
            ``False`` freezes the error integration (conditional integration) and applies
            only the tracking term.
        p_input : float, optional
            As given to :meth:`compute_output`.
        """
        if not dt > 0.0:
            raise InputError(f"{self.name}: dt must be > 0 s, got {dt!r}")
        if not math.isfinite(u_applied):
            raise InputError(f"{self.name}: non-finite u_applied {u_applied!r}")
        p = float(error if p_input is None else p_input)
        self.integral = pi_integral(self.integral, self.Ki, self.T_t, self.anti_windup, float(dt),
                                    float(error), float(u_applied), self.Kp * p + self.integral,
                                    bool(integrate))


class PID(PI):
    """Discrete PID with a first-order filtered derivative and back-calculation anti-windup.

    .. math::

        u = K_p e + K_i \\int e\\,dt + K_d \\frac{s}{T_f s + 1} x,
        \\qquad x = e \\text{ (default) or } x = -y \\text{ (derivative on measurement)}

    The derivative is :math:`K_d/T_f\\,(x - x_{lp})` with :math:`x_{lp}` the first-order
    low-pass of :math:`x` (time constant :math:`T_f`), discretised exactly for a signal
    held over the period: :math:`x_{lp} \\leftarrow x_{lp} + (1 - e^{-T_s/T_f})(x - x_{lp})`.
    The filter starts at the first sample (no derivative kick on the first call).

    Parameters
    ----------
    Kp, Ki : float
        As :class:`PI`.
    Kd : float
        Derivative gain [output unit s / error unit], >= 0.
    T_f : float
        Derivative filter time constant [s]; > 0 when ``Kd > 0``.
    u_min, u_max, T_t, anti_windup, name
        As :class:`PI`. The tracking term uses the full unsaturated PID output.

    Notes
    -----
    To take the derivative of the measurement instead of the error (no kick on reference
    steps), pass ``d_input = -measurement`` to :meth:`compute_output` and :meth:`update`.
    """

    __slots__ = ("Kd", "T_f", "_x_lp", "_started", "last_derivative")

    def __init__(self, Kp: float, Ki: float, Kd: float, T_f: float,
                 u_min: float = -math.inf, u_max: float = math.inf,
                 T_t: float | None = None, anti_windup: bool = True, name: str = "PID"):
        super().__init__(Kp, Ki, u_min, u_max, T_t, anti_windup, name)
        self.Kd = _finite_param(f"{name}.Kd", Kd, ">=0")
        self.T_f = _finite_param(f"{name}.T_f", T_f, ">=0")
        if self.Kd > 0.0 and not self.T_f > 0.0:
            raise ParameterError(f"{name}.T_f: must be > 0 s when Kd > 0, got {T_f!r}")
        self._x_lp = 0.0
        self._started = False
        self.last_derivative = 0.0

    def reset(self, integral: float = 0.0) -> None:
        super().reset(integral)
        self._x_lp = 0.0
        self._started = False
        self.last_derivative = 0.0

    def _derivative(self, x: float) -> float:
        return pid_derivative(self._started, self.Kd, self.T_f, float(x), self._x_lp)

    def unsaturated(self, error: float, d_input: float | None = None) -> float:
        x = error if d_input is None else d_input
        return self.Kp * error + self.integral + self._derivative(x)

    def compute_output(self, error: float, u_min: float | None = None,
                       u_max: float | None = None, d_input: float | None = None) -> float:
        """Saturated PID output; ``d_input`` is the derivative's input (default ``error``).

        Returns
        -------
        float
            ``clip(Kp*e + I + D, u_min, u_max)`` [output unit].
        """
        lo = self.u_min if u_min is None else u_min
        hi = self.u_max if u_max is None else u_max
        if not lo <= hi:
            _limits(lo, hi, self.name)
        x = error if d_input is None else d_input
        d = self._derivative(x)
        u, u_unsat = pid_output(self.Kp, self.integral, d, float(error), float(lo), float(hi))
        if not math.isfinite(u_unsat):
            raise InputError(f"{self.name}: non-finite error {error!r} or d_input {d_input!r}")
        self.last_derivative = d
        self.last_unsaturated = u_unsat
        self.last_output = u
        return u

    def update(self, dt: float, error: float, u_applied: float, integrate: bool = True,
               d_input: float | None = None) -> None:
        """Advance integrator and derivative filter over one period (see :meth:`PI.update`)."""
        if not dt > 0.0:
            raise InputError(f"{self.name}: dt must be > 0 s, got {dt!r}")
        if not math.isfinite(u_applied):
            raise InputError(f"{self.name}: non-finite u_applied {u_applied!r}")
        x = error if d_input is None else d_input
        u_unsat = self.Kp * error + self.integral + self._derivative(x)
        self.integral = pi_integral(self.integral, self.Ki, self.T_t, self.anti_windup, float(dt),
                                    float(error), float(u_applied), u_unsat, bool(integrate))
        self._x_lp = pid_filter(self._started, self._x_lp, float(x), float(dt), self.T_f)
        self._started = True
