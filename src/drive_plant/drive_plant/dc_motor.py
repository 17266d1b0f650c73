"""DC machine with Coulomb/static friction: ODE and a hybrid (event-aware) integrator.

States (SI): armature current ``i_a`` [A], mechanical speed ``omega_m`` [rad/s], mechanical
angle ``theta_m`` [rad] (unwrapped).

.. math::

    v_a &= R\\,i_a + L\\,\\frac{di_a}{dt} + K_e\\,\\omega_m
        && \\text{(seed 002, eq. (1), } e_b = K_e\\omega_m) \\\\
    J\\,\\frac{d\\omega_m}{dt} &= K_t\\,i_a - B\\,\\omega_m - T_f - T_L
        && \\text{(seed 002, eq. (2), } T_m = K_t i_a \\text{, plus friction and load)} \\\\
    \\frac{d\\theta_m}{dt} &= \\omega_m

Friction (Karnopp-type stick/slip). Sliding, ``omega_m != 0``:
``T_f = T_coulomb sign(omega_m)``. At rest, ``omega_m == 0``, with the driving torque
``T_d = Kt i_a - T_L``: if ``|T_d| <= T_breakaway`` the static friction balances it exactly
(``T_f = T_d``, the shaft stays at rest, ``omega_m`` stays exactly 0.0, no chattering);
otherwise the shaft breaks away with ``T_f = T_coulomb sign(T_d)``. With zero friction
parameters the model is the linear one of the seed, whose transfer function is eq. (3):
``Omega/V_a = Kt / (J L s^2 + (J R + B L) s + (B R + Ke Kt))``.

Load torque: positive ``T_L`` opposes positive rotation (rig contract). Over one call of
:meth:`DCMotor.advance` it may be constant or the exponential segment a first-order load
machine produces, ``T_L(s) = T_inf + (T_L0 - T_inf) exp(-s / tau_L)``.

Integrator (why RK4 with events, not exact discretisation). Between events the model is
linear with piecewise constant input, so a matrix exponential would be exact; but the
system matrix changes with the mode (sliding, stuck, open circuit), the events need the
state at arbitrary fractions of a substep, and the load input is time-varying, so an exact
scheme would need a matrix exponential per mode and per event time (slow for
scalars). Classic RK4 on scalars is cheap and, with the default substep
``h <= 0.05 / |lambda|_max`` (fastest eigenvalue of the electromechanical system, of the
stuck electrical circuit ``R/L`` and of the load lag ``1/tau_L``), its local error is of
order ``(h lambda)^5 / 120 ~ 3e-9`` relative, far below any sensor resolution. Each substep
is integrated with the *mode frozen* at its start (friction direction, conduction state),
so the right-hand side is smooth within it; the end state is then checked for events:

* sliding shaft: ``omega_m`` crosses zero -> located, clamped to exactly 0, then stick or
  reverse according to the breakaway rule;
* stuck shaft: ``|T_d|`` exceeds the breakaway torque -> located, then slide;
* gates blocked (``blocked_vdc``), conducting: ``i_a`` crosses zero -> located, clamped to
  exactly 0, then the circuit is open (``i_a`` stays 0, terminal voltage = back-EMF);
* gates blocked, open: ``|Ke omega_m|`` exceeds ``V_dc`` -> the diodes conduct (braking).

Events are located by regula falsi (Illinois) re-integrating from the substep start, and the
integration continues from the event with the new mode for the rest of the substep. While
the shaft is stuck, the electrical equation is the scalar ``L di/dt = v - R i`` and is
solved exactly. The integrator is compiled (:func:`drive_plant.plant_kernels.motor_advance`,
numba, IEEE arithmetic); :class:`DCMotor` validates and keeps the state.

Winding thermal network (optional, ``C_w`` and ``G_wa`` in the machine parameters; issue 5):
``C_w dtheta_w/dt = R_w i_a^2 - G_wa theta_w``, ``R_w = R (1 + alpha_cu theta_w)`` (seed 000
eq. (2), one node, with its copper resistance law), advanced once per call of
:meth:`DCMotor.advance` (or plant period) after the electromechanical integration, which uses
the ``R_w`` of the interval's start (:func:`drive_plant.plant_kernels.winding_advance`). Off,
the model and its arithmetic are exactly those without it.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams

from .plant_kernels import motor_advance, motor_parameters, winding_advance



def default_substeps(params: DCMachineParams, dt: float, tau_load: float | None = None,
                     h_lambda: float = 0.05) -> int:
    """Number of RK4 substeps so that ``h * |lambda|_max <= h_lambda``.

    Parameters
    ----------
    params : DCMachineParams
        Machine parameters.
    dt : float
        Interval to integrate [s].
    tau_load : float, optional
        Load-machine time constant [s]; its pole ``1/tau_load`` is included.
    h_lambda : float
        Target product of substep and fastest eigenvalue magnitude [-].

    Returns
    -------
    int
        ``max(1, ceil(dt * |lambda|_max / h_lambda))``.
    """
    p = params
    a = p.R / p.L + p.B / p.J                      # -trace
    d = (p.R * p.B + p.Ke * p.Kt) / (p.L * p.J)    # det
    disc = a * a - 4.0 * d
    lam = math.sqrt(d) if disc < 0.0 else 0.5 * (a + math.sqrt(disc))
    lam = max(lam, p.R / p.L, p.B / p.J)
    if tau_load:
        lam = max(lam, 1.0 / tau_load)
    return max(1, math.ceil(dt * lam / h_lambda - 1e-9))


class DCMotor:
    """DC machine state and its integrator (seed 002, eqs. (1)-(2), with friction).

    Parameters
    ----------
    params : DCMachineParams
        ``R`` [ohm], ``L`` [H], ``Ke`` [V s/rad], ``Kt`` [N m/A], ``J`` [kg m^2],
        ``B`` [N m s/rad], ``T_coulomb`` [N m], ``T_static`` [N m] (breakaway
        ``T_breakaway = max(T_static, T_coulomb)``).
    i_a, omega_m, theta_m : float
        Initial state [A], [rad/s], [rad].
    thermal_speedup : float
        Divide the winding heat capacity ``C_w`` by this factor (>= 1): the winding
        temperature follows the same curve against ``speedup x t`` (a short run shows the
        heating of a long one). Only with the thermal network.
    theta_w0 : float
        Initial winding temperature rise over ambient [K] (thermal network only).

    Attributes
    ----------
    i_a, omega_m, theta_m : float
        The state (plain floats, advanced in place by :meth:`advance`).
    n_events : int
        Number of mode events handled so far (zero crossings, breakaways; a diagnostic).
    """

    def __init__(self, params: DCMachineParams, i_a: float = 0.0, omega_m: float = 0.0,
                 theta_m: float = 0.0, thermal_speedup: float = 1.0, theta_w0: float = 0.0):
        if not isinstance(params, DCMachineParams):
            raise ParameterError(f"dc_motor: expected DCMachineParams, got {type(params).__name__}")
        for name, value, ok in (("thermal_speedup", thermal_speedup, lambda x: x >= 1.0),
                                ("theta_w0", theta_w0, lambda x: x > -1.0 / params.alpha_w)):
            if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                    or not ok(value)):
                raise ParameterError(f"dc_motor: {name} must be a finite number "
                                     f"{'>= 1' if name == 'thermal_speedup' else '[K] above -1/alpha_cu'}, "
                                     f"got {value!r}")
        self.params = params
        self._inv_L = 1.0 / params.L
        self._Ke = params.Ke
        self._Kt = params.Kt
        self._B = params.B
        self._inv_J = 1.0 / params.J
        self._Tc = params.T_coulomb
        self._Tbr = params.T_breakaway
        self._friction = self._Tbr > 0.0
        #: parameter vector of the compiled integrator (plant_kernels.MOTOR_FIELDS)
        self.pm = motor_parameters(params, float(thermal_speedup), float(theta_w0))
        self.n_events = 0
        self.i_a = self.omega_m = self.theta_m = 0.0
        self.set_state(i_a, omega_m, theta_m)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> tuple[float, float, float]:
        """``(i_a [A], omega_m [rad/s], theta_m [rad])``."""
        return (self.i_a, self.omega_m, self.theta_m)

    def set_state(self, i_a: float, omega_m: float, theta_m: float) -> None:
        """Set the state; raises :class:`ParameterError` naming a non-finite component."""
        for name, value in (("i_a", i_a), ("omega_m", omega_m), ("theta_m", theta_m)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"dc_motor: initial {name} must be a finite number, got {value!r}")
        self.i_a, self.omega_m, self.theta_m = float(i_a), float(omega_m), float(theta_m)

    @property
    def J(self) -> float:
        """Inertia on the shaft now [kg m^2] (the machine's ``J`` unless :meth:`set_inertia`
        changed it)."""
        return 1.0 / self._inv_J

    def set_inertia(self, J: float) -> None:
        """Change the inertia on the shaft to ``J`` [kg m^2] from now on (state unchanged).

        Used by :class:`drive_plant.load_machine.FlywheelCoupling`, which decides what the
        speed does at the coupling instant. The compiled integrator reads ``1/J`` from
        ``pm`` (``MOTOR_FIELDS[5]``), so the next :meth:`advance` integrates seed 002
        eq. (2) with the new ``J``.
        """
        if isinstance(J, bool) or not isinstance(J, (int, float)) or not math.isfinite(J) or not J > 0.0:
            raise InputError(f"dc_motor.set_inertia: J must be a finite number > 0 kg m^2, got {J!r}")
        self._inv_J = 1.0 / float(J)
        self.pm[5] = self._inv_J

    @property
    def theta_w(self) -> float:
        """Winding temperature rise over ambient [K] (0 without the thermal network)."""
        return float(self.pm[13])

    @property
    def R_w(self) -> float:
        """Winding resistance now, ``R (1 + alpha_cu theta_w)`` [ohm]."""
        return float(self.pm[0])

    def electromagnetic_torque(self) -> float:
        """``T_e = Kt i_a`` [N m] (seed 002, ``T_m = Kt I_a``)."""
        return self._Kt * self.i_a

    # ------------------------------------------------------------ derivatives
    def friction_torque(self, omega_m: float, T_drive: float) -> float:
        """Friction torque ``T_f`` [N m] besides viscous ``B omega_m``.

        Parameters
        ----------
        omega_m : float
            Speed [rad/s].
        T_drive : float
            Driving torque ``Kt i_a - T_L`` [N m] (used at rest only).
        """
        if omega_m > 0.0:
            return self._Tc
        if omega_m < 0.0:
            return -self._Tc
        if abs(T_drive) <= self._Tbr:
            return T_drive
        return self._Tc if T_drive > 0.0 else -self._Tc

    def derivatives(self, state, v_a: float, T_L: float) -> tuple[float, float, float]:
        """Right-hand side of seed 002 eqs. (1)-(2) with friction.

        Parameters
        ----------
        state : sequence of 3 floats
            ``(i_a [A], omega_m [rad/s], theta_m [rad])``.
        v_a : float
            Terminal voltage [V] (with blocked gates, see
            :meth:`drive_plant.converter.HBridgeConverter.blocked_voltage`).
        T_L : float
            Load torque [N m], positive opposes positive rotation.

        Returns
        -------
        tuple of float
            ``(di_a/dt [A/s], domega_m/dt [rad/s^2], dtheta_m/dt [rad/s])``.
        """
        i, w = float(state[0]), float(state[1])
        T_drive = self._Kt * i - T_L
        T_f = self.friction_torque(w, T_drive)
        di = (v_a - float(self.pm[0]) * i - self._Ke * w) * self._inv_L
        dw = (T_drive - self._B * w - T_f) * self._inv_J
        return (di, dw, w)

    def advance(self, dt: float, v_a: float, T_L: float = 0.0, *, substeps: int = 1,
                blocked_vdc: float | None = None, T_L_inf: float | None = None,
                tau_L: float | None = None) -> float:
        """Advance the state by ``dt`` (seed 002 eqs. (1)-(2), friction and gate events).

        Parameters
        ----------
        dt : float
            Interval [s], > 0.
        v_a : float
            Terminal voltage held over the interval [V] (ignored when ``blocked_vdc`` is given).
        T_L : float
            Load torque at the start of the interval [N m] (positive opposes positive rotation).
        substeps : int
            Number of RK4 substeps (see :func:`default_substeps`).
        blocked_vdc : float, optional
            Gates blocked on a DC link of this voltage [V]: the terminal follows
            :meth:`drive_plant.converter.HBridgeConverter.blocked_voltage` with the current
            clamped at zero once it reaches it.
        T_L_inf, tau_L : float, optional
            If given, the load torque over the interval is
            ``T_L_inf + (T_L - T_L_inf) exp(-s / tau_L)`` [N m] (a first-order load machine).

        Returns
        -------
        float
            Average terminal voltage over the interval [V] (``v_a`` when the gates are
            enabled; from the conduction times and the back-EMF when blocked).
        """
        if not dt > 0.0 or not math.isfinite(dt):
            raise InputError(f"dc_motor.advance: dt must be finite and > 0 s, got {dt!r}")
        if not math.isfinite(v_a) or not math.isfinite(T_L):
            raise InputError(f"dc_motor.advance: v_a ({v_a!r} V) and T_L ({T_L!r} N m) must be finite")
        n = int(substeps)
        if n < 1:
            raise InputError(f"dc_motor.advance: substeps must be >= 1, got {substeps!r}")
        if T_L_inf is None or T_L_inf == T_L:
            la, lb, lc = T_L, 0.0, 0.0
        else:
            if not tau_L or not tau_L > 0.0:
                raise InputError(f"dc_motor.advance: tau_L must be > 0 s with T_L_inf, got {tau_L!r}")
            la, lb, lc = T_L_inf, T_L - T_L_inf, 1.0 / tau_L
        blocked = blocked_vdc is not None
        i0 = self.i_a
        i, w, th, v_avg, n_ev = motor_advance(self.i_a, self.omega_m, self.theta_m, float(dt),
                                              float(v_a), n, blocked,
                                              float(blocked_vdc) if blocked else 0.0,
                                              float(la), float(lb), float(lc), self.pm)
        if self.pm[8] != 0.0:
            winding_advance(i0, i, float(dt), self.pm)
        self.i_a, self.omega_m, self.theta_m = i, w, th
        self.n_events += n_ev
        return v_avg
