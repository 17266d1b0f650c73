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
scheme would need a matrix exponential per mode and per event time (with numpy, slow for
scalars). Classic RK4 on plain Python floats is cheap and, with the default substep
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
solved exactly.
"""

from __future__ import annotations

import math

from drive_core.errors import InputError, ParameterError
from drive_core.machines import DCMachineParams

# events handled in one substep before the remainder is integrated without event checks
_MAX_EVENTS_PER_SUBSTEP = 8
# iterations of the event-time search (regula falsi, Illinois variant)
_MAX_EVENT_ITER = 40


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

    Attributes
    ----------
    i_a, omega_m, theta_m : float
        The state (plain floats, advanced in place by :meth:`advance`).
    n_events : int
        Number of mode events handled so far (zero crossings, breakaways; a diagnostic).
    """

    def __init__(self, params: DCMachineParams, i_a: float = 0.0, omega_m: float = 0.0,
                 theta_m: float = 0.0):
        if not isinstance(params, DCMachineParams):
            raise ParameterError(f"dc_motor: expected DCMachineParams, got {type(params).__name__}")
        self.params = params
        self._R = params.R
        self._inv_L = 1.0 / params.L
        self._Ke = params.Ke
        self._Kt = params.Kt
        self._B = params.B
        self._inv_J = 1.0 / params.J
        self._Tc = params.T_coulomb
        self._Tbr = params.T_breakaway
        self._friction = self._Tbr > 0.0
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
        di = (v_a - self._R * i - self._Ke * w) * self._inv_L
        dw = (T_drive - self._B * w - T_f) * self._inv_J
        return (di, dw, w)

    # ------------------------------------------------------------- integrator
    def _rk4(self, i, w, th, s, h, v, tf, la, lb, lc):
        """One RK4 step of length ``h`` from local time ``s``: electrical + mechanical,
        voltage ``v`` and friction ``tf`` held; load ``la + lb exp(-lc s)``."""
        R = self._R
        iL = self._inv_L
        Ke = self._Ke
        Kt = self._Kt
        B = self._B
        iJ = self._inv_J
        half = 0.5 * h
        if lb:
            tl1 = la + lb * math.exp(-lc * s)
            tl2 = la + lb * math.exp(-lc * (s + half))
            tl4 = la + lb * math.exp(-lc * (s + h))
        else:
            tl1 = tl2 = tl4 = la
        tf1 = tf + tl1
        tf2 = tf + tl2
        a1 = (v - R * i - Ke * w) * iL
        b1 = (Kt * i - B * w - tf1) * iJ
        i2 = i + half * a1
        w2 = w + half * b1
        a2 = (v - R * i2 - Ke * w2) * iL
        b2 = (Kt * i2 - B * w2 - tf2) * iJ
        i3 = i + half * a2
        w3 = w + half * b2
        a3 = (v - R * i3 - Ke * w3) * iL
        b3 = (Kt * i3 - B * w3 - tf2) * iJ
        i4 = i + h * a3
        w4 = w + h * b3
        a4 = (v - R * i4 - Ke * w4) * iL
        b4 = (Kt * i4 - B * w4 - tf - tl4) * iJ
        h6 = h / 6.0
        return (i + h6 * (a1 + 2.0 * (a2 + a3) + a4),
                w + h6 * (b1 + 2.0 * (b2 + b3) + b4),
                th + h6 * (w + 2.0 * (w2 + w3) + w4))

    def _rk4_open(self, w, th, s, h, tf, la, lb, lc):
        """RK4 of the mechanics alone with ``i_a = 0`` (open circuit, gates blocked)."""
        B = self._B
        iJ = self._inv_J
        half = 0.5 * h
        if lb:
            tl1 = la + lb * math.exp(-lc * s)
            tl2 = la + lb * math.exp(-lc * (s + half))
            tl4 = la + lb * math.exp(-lc * (s + h))
        else:
            tl1 = tl2 = tl4 = la
        b1 = (-B * w - tf - tl1) * iJ
        w2 = w + half * b1
        b2 = (-B * w2 - tf - tl2) * iJ
        w3 = w + half * b2
        b3 = (-B * w3 - tf - tl2) * iJ
        w4 = w + h * b3
        b4 = (-B * w4 - tf - tl4) * iJ
        h6 = h / 6.0
        return (0.0, w + h6 * (b1 + 2.0 * (b2 + b3) + b4),
                th + h6 * (w + 2.0 * (w2 + w3) + w4))

    def _stuck(self, i, h, v, i_open):
        """Shaft at rest: exact solution of ``L di/dt = v - R i`` over ``h``."""
        if i_open:
            return 0.0
        i_inf = v / self._R
        return i_inf + (i - i_inf) * math.exp(-self._R * self._inv_L * h)

    def _segment(self, mode, i, w, th, s, h, la, lb, lc):
        """Integrate ``h`` from local time ``s`` with the frozen ``mode``."""
        v, tf, i_open, stuck = mode
        if stuck:
            return self._stuck(i, h, v, i_open), 0.0, th
        if i_open:
            return self._rk4_open(w, th, s, h, tf, la, lb, lc)
        return self._rk4(i, w, th, s, h, v, tf, la, lb, lc)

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
        h = dt / n
        if T_L_inf is None or T_L_inf == T_L:
            la, lb, lc = T_L, 0.0, 0.0
        else:
            if not tau_L or not tau_L > 0.0:
                raise InputError(f"dc_motor.advance: tau_L must be > 0 s with T_L_inf, got {tau_L!r}")
            la, lb, lc = T_L_inf, T_L - T_L_inf, 1.0 / tau_L
        i, w, th = self.i_a, self.omega_m, self.theta_m

        if blocked_vdc is None and not self._friction:
            # linear model, no events: plain RK4
            rk4 = self._rk4
            for k in range(n):
                i, w, th = rk4(i, w, th, k * h, h, v_a, 0.0, la, lb, lc)
            self.i_a, self.omega_m, self.theta_m = i, w, th
            return v_a

        vint = 0.0          # integral of the terminal voltage [V s]
        driven = blocked_vdc is None
        Tc = self._Tc
        rk4 = self._rk4
        for k in range(n):
            s = k * h
            s_end = (k + 1) * h if k + 1 < n else dt
            if driven and w != 0.0:
                # fast path (the common case): gates enabled, shaft sliding, no zero crossing
                pos = w > 0.0
                i1, w1, th1 = rk4(i, w, th, s, s_end - s, v_a, Tc if pos else -Tc, la, lb, lc)
                if (w1 > 0.0) if pos else (w1 < 0.0):
                    i, w, th = i1, w1, th1
                    continue
            events = 0
            while True:
                rem = s_end - s
                if rem <= 1e-12 * h:
                    break
                mode, checks = self._mode(i, w, s, v_a, blocked_vdc, la, lb, lc)
                i1, w1, th1 = self._segment(mode, i, w, th, s, rem, la, lb, lc)
                if events < _MAX_EVENTS_PER_SUBSTEP and checks:
                    first = None
                    for g in checks:
                        g0 = g(i, w, s)
                        g1 = g(i1, w1, s + rem)
                        if g1 < 0.0:
                            frac = g0 / (g0 - g1) if g0 > 0.0 else 0.0
                            if first is None or frac < first[0]:
                                first = (frac, g, g0, g1)
                    if first is not None:
                        _, g, g0, g1 = first
                        t_ev, (i1, w1, th1) = self._locate(mode, g, g0, g1, i, w, th, s, rem,
                                                           la, lb, lc)
                        if g is _g_slide_pos or g is _g_slide_neg:
                            w1 = 0.0
                        elif g is _g_cond_pos or g is _g_cond_neg:
                            i1 = 0.0
                        vint += self._vint(mode, th, th1, t_ev)
                        i, w, th = i1, w1, th1
                        s += t_ev
                        events += 1
                        self.n_events += 1
                        continue
                elif checks:
                    # event budget spent (pathological input): keep the clamps at least
                    for g in checks:
                        if g(i1, w1, s + rem) < 0.0:
                            if g is _g_slide_pos or g is _g_slide_neg:
                                w1 = 0.0
                            elif g is _g_cond_pos or g is _g_cond_neg:
                                i1 = 0.0
                vint += self._vint(mode, th, th1, rem)
                i, w, th = i1, w1, th1
                break
        self.i_a, self.omega_m, self.theta_m = i, w, th
        return vint / dt if blocked_vdc is not None else v_a

    def _vint(self, mode, th0, th1, h):
        """Integral of the terminal voltage over a segment [V s]."""
        v, _, i_open, _ = mode
        if i_open:
            return self._Ke * (th1 - th0)   # open circuit: v = Ke omega
        return v * h

    def _mode(self, i, w, s, v_a, vdc, la, lb, lc):
        """Frozen mode at a segment start and the event functions to check at its end.

        Returns ``((v, T_f, i_open, stuck), checks)``; each check ``g(i, w, s)`` is >= 0
        before its event and < 0 after it.
        """
        checks = []
        # electrical
        if vdc is None:
            v = v_a
            i_open = False
        elif i > 0.0:
            v, i_open = -vdc, False
            checks.append(_g_cond_pos)
        elif i < 0.0:
            v, i_open = vdc, False
            checks.append(_g_cond_neg)
        else:
            e = self._Ke * w
            if e > vdc:       # diodes conduct, braking current i < 0
                v, i_open = vdc, False
                checks.append(_g_cond_neg)
            elif e < -vdc:
                v, i_open = -vdc, False
                checks.append(_g_cond_pos)
            else:
                v, i_open = 0.0, True
                checks.append(self._g_open(vdc))
        # mechanical
        stuck = False
        tf = 0.0
        if self._friction:
            if w > 0.0:
                tf = self._Tc
                checks.append(_g_slide_pos)
            elif w < 0.0:
                tf = -self._Tc
                checks.append(_g_slide_neg)
            else:
                tl = la + lb * math.exp(-lc * s) if lb else la
                td = self._Kt * (0.0 if i_open else i) - tl
                if abs(td) <= self._Tbr:
                    stuck = True
                    checks.append(self._g_stuck(la, lb, lc))
                elif td > 0.0:
                    tf = self._Tc
                    checks.append(_g_slide_pos)
                else:
                    tf = -self._Tc
                    checks.append(_g_slide_neg)
        return (v, tf, i_open, stuck), checks

    def _g_open(self, vdc):
        Ke = self._Ke

        def g(i, w, s):
            return vdc - abs(Ke * w)
        return g

    def _g_stuck(self, la, lb, lc):
        Kt = self._Kt
        Tbr = self._Tbr

        def g(i, w, s):
            tl = la + lb * math.exp(-lc * s) if lb else la
            return Tbr - abs(Kt * i - tl)
        return g

    def _locate(self, mode, g, g0, g1, i, w, th, s, rem, la, lb, lc):
        """Time after ``s`` of the first root of ``g`` in ``(0, rem]`` and the state just
        after it (regula falsi, Illinois; returns the bracket end on the event side)."""
        lo, glo = 0.0, g0
        hi, ghi = rem, g1
        x_hi = None
        side = 0
        tol = 1e-12 * rem
        for _ in range(_MAX_EVENT_ITER):
            if glo > 0.0 and ghi < 0.0:
                c = lo + glo * (hi - lo) / (glo - ghi)
            else:
                c = 0.5 * (lo + hi)
            if not lo < c < hi:
                c = 0.5 * (lo + hi)
            x = self._segment(mode, i, w, th, s, c, la, lb, lc)
            gc = g(x[0], x[1], s + c)
            if gc < 0.0:
                hi, ghi, x_hi = c, gc, x
                if side == -1:
                    glo *= 0.5
                side = -1
            else:
                lo, glo = c, gc
                if side == 1:
                    ghi *= 0.5
                side = 1
            if hi - lo <= tol or gc == 0.0:
                break
        if x_hi is None:
            x_hi = self._segment(mode, i, w, th, s, hi, la, lb, lc)
        return hi, x_hi


# Event functions that need no parameters (>= 0 before the event, < 0 after).
def _g_slide_pos(i, w, s):
    return w


def _g_slide_neg(i, w, s):
    return -w


def _g_cond_pos(i, w, s):
    return i


def _g_cond_neg(i, w, s):
    return -i
