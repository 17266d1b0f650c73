"""Compiled per-period numerics of the DC drive plant (numba ``@njit``, IEEE arithmetic).

The one implementation of the equations of :mod:`drive_plant.dc_motor` (seed 002, eqs.
(1)-(2) with Coulomb/static friction, hybrid RK4 integrator with events),
:mod:`drive_plant.converter` (average H-bridge, DC-link limit, dead-time/device error),
:mod:`drive_plant.load_machine` (first-order torque lag, exact exponential),
:mod:`drive_plant.sensors` (current ADC, incremental encoder) and their composition in one
control period, :func:`dc_plant_period` (:class:`drive_plant.dc_plant.DCDrivePlant`).
The Python classes validate their inputs, build the error messages and call these kernels;
the fused composed run (:mod:`drive_rig.fused`) calls the same kernels inside its compiled
loop, so both give the same bits.

No ``fastmath``: every operation is the IEEE double operation of the Python source it
replaced, in the same order (no reassociation, no fused multiply-add), so results are
reproducible. ``error_model="numpy"``: a float division by zero gives inf/nan instead of
raising (the callers never divide by zero; this only drops the checks). ``cache=True``:
compiled once per machine into ``__pycache__``.

Parameter vectors (float64 arrays, built once by the classes):

* motor ``pm``: ``[R_w, 1/L, Ke, Kt, B, 1/J, T_coulomb, T_breakaway]`` and the winding
  thermal network ``[thermal, R, alpha_cu, 1/C_w, G_wa, theta_w]`` (:data:`MOTOR_FIELDS`;
  ``R_w`` the winding resistance now, ``theta_w`` the winding temperature rise [K], both
  advanced in place by :func:`winding_advance` when ``thermal`` is 1, like the encoder's
  ring buffer; with ``thermal`` 0 they stay ``R`` and 0 and no thermal arithmetic runs);
* ADC ``pa``: ``[gain, offset, noise, range, lsb, code_min, code_max]`` (:data:`ADC_FIELDS`);
* encoder ``pe``: ``[cpr / 2 pi, 2 pi / cpr, dt]`` (:data:`ENCODER_FIELDS`);
* plant ``pp``: ``[dt, substeps, V_dc, dv_error, tau_L, T_max]`` (:data:`PLANT_FIELDS`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

jit = numba.njit(cache=True, error_model="numpy")

MOTOR_FIELDS = ("R_w", "inv_L", "Ke", "Kt", "B", "inv_J", "T_coulomb", "T_breakaway",
                "thermal", "R", "alpha_cu", "inv_C_w", "G_wa", "theta_w")
ADC_FIELDS = ("gain", "offset", "noise", "range", "lsb", "code_min", "code_max")
ENCODER_FIELDS = ("counts_per_rad", "rad_per_count", "dt")
PLANT_FIELDS = ("dt", "substeps", "V_dc", "dv_error", "tau_L", "T_max")

# events handled in one substep before the remainder is integrated without event checks
MAX_EVENTS_PER_SUBSTEP = 8
# iterations of the event-time search (regula falsi, Illinois variant)
MAX_EVENT_ITER = 40

# event functions g(i, w, s): >= 0 before the event, < 0 after it
G_NONE, G_COND_POS, G_COND_NEG, G_OPEN, G_SLIDE_POS, G_SLIDE_NEG, G_STUCK = 0, 1, 2, 3, 4, 5, 6


# --------------------------------------------------------------------------- DC motor
@jit
def _rk4(i, w, th, s, h, v, tf, la, lb, lc, pm):
    """One RK4 step of length ``h`` from local time ``s`` of seed 002 eqs. (1)-(2):
    voltage ``v`` and friction ``tf`` held; load ``la + lb exp(-lc s)``."""
    R = pm[0]
    iL = pm[1]
    Ke = pm[2]
    Kt = pm[3]
    B = pm[4]
    iJ = pm[5]
    half = 0.5 * h
    if lb != 0.0:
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


@jit
def _rk4_open(w, th, s, h, tf, la, lb, lc, pm):
    """RK4 of the mechanics alone (seed 002 eq. (2)) with ``i_a = 0`` (open circuit)."""
    B = pm[4]
    iJ = pm[5]
    half = 0.5 * h
    if lb != 0.0:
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


@jit
def _segment(v, tf, i_open, stuck, i, w, th, s, h, la, lb, lc, pm):
    """Integrate ``h`` from local time ``s`` with the frozen mode ``(v, tf, i_open, stuck)``.

    Shaft at rest: exact solution of ``L di/dt = v - R i`` (seed 002 eq. (1), omega = 0)."""
    if stuck:
        if i_open:
            return 0.0, 0.0, th
        R = pm[0]
        i_inf = v / R
        return i_inf + (i - i_inf) * math.exp(-R * pm[1] * h), 0.0, th
    if i_open:
        return _rk4_open(w, th, s, h, tf, la, lb, lc, pm)
    return _rk4(i, w, th, s, h, v, tf, la, lb, lc, pm)


@jit
def _g(code, i, w, s, vdc, la, lb, lc, pm):
    """Event function ``code`` at ``(i, w, s)``: >= 0 before the event, < 0 after it."""
    if code == G_COND_POS:
        return i
    if code == G_COND_NEG:
        return -i
    if code == G_SLIDE_POS:
        return w
    if code == G_SLIDE_NEG:
        return -w
    if code == G_OPEN:
        return vdc - abs(pm[2] * w)
    # G_STUCK: |Kt i - T_L| reaches the breakaway torque
    tl = la + lb * math.exp(-lc * s) if lb != 0.0 else la
    return pm[7] - abs(pm[3] * i - tl)


@jit
def _mode(i, w, s, v_a, blocked, vdc, la, lb, lc, pm):
    """Frozen mode at a segment start and the (up to two) event functions to check.

    Returns ``(v, T_f, i_open, stuck, check_1, check_2)`` (``G_NONE`` for no check)."""
    c1 = G_NONE
    c2 = G_NONE
    # electrical
    if not blocked:
        v = v_a
        i_open = False
    elif i > 0.0:
        v, i_open = -vdc, False
        c1 = G_COND_POS
    elif i < 0.0:
        v, i_open = vdc, False
        c1 = G_COND_NEG
    else:
        e = pm[2] * w
        if e > vdc:       # diodes conduct, braking current i < 0
            v, i_open = vdc, False
            c1 = G_COND_NEG
        elif e < -vdc:
            v, i_open = -vdc, False
            c1 = G_COND_POS
        else:
            v, i_open = 0.0, True
            c1 = G_OPEN
    # mechanical
    stuck = False
    tf = 0.0
    Tc = pm[6]
    Tbr = pm[7]
    if Tbr > 0.0:
        if w > 0.0:
            tf = Tc
            cm = G_SLIDE_POS
        elif w < 0.0:
            tf = -Tc
            cm = G_SLIDE_NEG
        else:
            tl = la + lb * math.exp(-lc * s) if lb != 0.0 else la
            td = pm[3] * (0.0 if i_open else i) - tl
            if abs(td) <= Tbr:
                stuck = True
                cm = G_STUCK
            elif td > 0.0:
                tf = Tc
                cm = G_SLIDE_POS
            else:
                tf = -Tc
                cm = G_SLIDE_NEG
        if c1 == G_NONE:
            c1 = cm
        else:
            c2 = cm
    return v, tf, i_open, stuck, c1, c2


@jit
def _locate(v, tf, i_open, stuck, code, g0, g1, i, w, th, s, rem, vdc, la, lb, lc, pm):
    """Time after ``s`` of the first root of event ``code`` in ``(0, rem]`` and the state
    just after it (regula falsi, Illinois; returns the bracket end on the event side)."""
    lo, glo = 0.0, g0
    hi, ghi = rem, g1
    have = False
    xi = xw = xth = 0.0
    side = 0
    tol = 1e-12 * rem
    for _ in range(MAX_EVENT_ITER):
        if glo > 0.0 and ghi < 0.0:
            c = lo + glo * (hi - lo) / (glo - ghi)
        else:
            c = 0.5 * (lo + hi)
        if not lo < c < hi:
            c = 0.5 * (lo + hi)
        ci, cw, cth = _segment(v, tf, i_open, stuck, i, w, th, s, c, la, lb, lc, pm)
        gc = _g(code, ci, cw, s + c, vdc, la, lb, lc, pm)
        if gc < 0.0:
            hi, ghi = c, gc
            xi, xw, xth = ci, cw, cth
            have = True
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
    if not have:
        xi, xw, xth = _segment(v, tf, i_open, stuck, i, w, th, s, hi, la, lb, lc, pm)
    return hi, xi, xw, xth


@jit
def motor_advance(i, w, th, dt, v_a, n, blocked, vdc, la, lb, lc, pm):
    """Advance the DC machine by ``dt`` (seed 002 eqs. (1)-(2), friction and gate events).

    Parameters
    ----------
    i, w, th : float
        State at the start [A], [rad/s], [rad].
    dt : float
        Interval [s], > 0 (checked by the caller).
    v_a : float
        Terminal voltage held over the interval [V] (ignored when ``blocked``).
    n : int
        RK4 substeps, >= 1.
    blocked : bool
        Gates blocked on a DC link of ``vdc`` [V] (diode-bridge terminal law, zero-current
        clamp; :meth:`drive_plant.converter.HBridgeConverter.blocked_voltage`).
    la, lb, lc : float
        Load torque over the interval ``la + lb exp(-lc s)`` [N m] (``lb = 0``: constant).
    pm : ndarray
        Motor parameter vector (:data:`MOTOR_FIELDS`).

    Returns
    -------
    tuple
        ``(i, w, th, v_avg, n_events)``: the state at ``dt``, the average terminal voltage
        over the interval [V] and the number of mode events handled.
    """
    h = dt / n
    Tc = pm[6]
    if not blocked and not pm[7] > 0.0:
        # linear model, no events: plain RK4
        for k in range(n):
            i, w, th = _rk4(i, w, th, k * h, h, v_a, 0.0, la, lb, lc, pm)
        return i, w, th, v_a, 0
    n_events = 0
    vint = 0.0          # integral of the terminal voltage [V s]
    driven = not blocked
    for k in range(n):
        s = k * h
        s_end = (k + 1) * h if k + 1 < n else dt
        if driven and w != 0.0:
            # fast path (the common case): gates enabled, shaft sliding, no zero crossing
            pos = w > 0.0
            i1, w1, th1 = _rk4(i, w, th, s, s_end - s, v_a, Tc if pos else -Tc, la, lb, lc, pm)
            if (w1 > 0.0) if pos else (w1 < 0.0):
                i, w, th = i1, w1, th1
                continue
        events = 0
        while True:
            rem = s_end - s
            if rem <= 1e-12 * h:
                break
            v, tf, i_open, stuck, c1, c2 = _mode(i, w, s, v_a, blocked, vdc, la, lb, lc, pm)
            i1, w1, th1 = _segment(v, tf, i_open, stuck, i, w, th, s, rem, la, lb, lc, pm)
            has_checks = c1 != G_NONE
            if events < MAX_EVENTS_PER_SUBSTEP and has_checks:
                first = G_NONE
                f_frac = 0.0
                f_g0 = 0.0
                f_g1 = 0.0
                for j in range(2):
                    code = c1 if j == 0 else c2
                    if code == G_NONE:
                        break
                    g0 = _g(code, i, w, s, vdc, la, lb, lc, pm)
                    g1 = _g(code, i1, w1, s + rem, vdc, la, lb, lc, pm)
                    if g1 < 0.0:
                        frac = g0 / (g0 - g1) if g0 > 0.0 else 0.0
                        if first == G_NONE or frac < f_frac:
                            first, f_frac, f_g0, f_g1 = code, frac, g0, g1
                if first != G_NONE:
                    t_ev, i1, w1, th1 = _locate(v, tf, i_open, stuck, first, f_g0, f_g1, i, w, th,
                                                s, rem, vdc, la, lb, lc, pm)
                    if first == G_SLIDE_POS or first == G_SLIDE_NEG:
                        w1 = 0.0
                    elif first == G_COND_POS or first == G_COND_NEG:
                        i1 = 0.0
                    vint += pm[2] * (th1 - th) if i_open else v * t_ev
                    i, w, th = i1, w1, th1
                    s += t_ev
                    events += 1
                    n_events += 1
                    continue
            elif has_checks:
                # event budget spent (pathological input): keep the clamps at least
                for j in range(2):
                    code = c1 if j == 0 else c2
                    if code == G_NONE:
                        break
                    if _g(code, i1, w1, s + rem, vdc, la, lb, lc, pm) < 0.0:
                        if code == G_SLIDE_POS or code == G_SLIDE_NEG:
                            w1 = 0.0
                        elif code == G_COND_POS or code == G_COND_NEG:
                            i1 = 0.0
            vint += pm[2] * (th1 - th) if i_open else v * rem
            i, w, th = i1, w1, th1
            break
    return i, w, th, (vint / dt if blocked else v_a), n_events


# ------------------------------------------------------------ winding thermal network
@jit
def winding_advance(i0, i1, dt, pm):
    """Advance the winding temperature rise over one period, in place in ``pm``.

    First-order network (:class:`drive_core.machines.DCMachineParams`; seed 000 eq. (2),
    stator node, with its resistance law): ``C_w dtheta_w/dt = R_w i_a^2 - G_wa theta_w``,
    ``R_w = R (1 + alpha_cu theta_w)``. The mean square current of the period is the
    trapezoid ``(i0^2 + i1^2)/2`` [A^2]; with it held, the network is linear in ``theta_w``
    (the Joule loss is linear in the temperature): ``C_w dtheta/dt = P_0 - G_eff theta``,
    ``P_0 = R i2``, ``G_eff = G_wa - R alpha_cu i2``, solved exactly over ``dt``. The new
    ``R_w`` is written to ``pm[0]`` for the next period's electrical integration (the
    thermal time constant ``C_w/G_wa`` is many periods, so holding ``R_w`` over a period
    is the only approximation).
    """
    i2 = 0.5 * (i0 * i0 + i1 * i1)
    R = pm[9]
    a = pm[10]
    iC = pm[11]
    th = pm[13]
    P0 = R * i2
    Ge = pm[12] - R * a * i2
    x = Ge * iC * dt
    if abs(x) > 1e-9:
        th_inf = P0 / Ge
        th = th_inf + (th - th_inf) * math.exp(-x)
    else:
        th = th + (P0 - Ge * th) * iC * dt
    pm[13] = th
    pm[0] = R * (1.0 + a * th)


@jit
def winding_response(i, dt, pm):
    """Winding temperature rise [K] after each period of the sampled current ``i`` [A]
    (``i[k]`` at ``t_k``, one period ``dt`` [s] between samples): :func:`winding_advance`
    over the record, from the rise in ``pm[13]``, on a copy of ``pm`` (``out[0]`` = start)."""
    q = pm.copy()
    out = np.empty(i.shape[0])
    out[0] = q[13]
    for k in range(i.shape[0] - 1):
        winding_advance(i[k], i[k + 1], dt, q)
        out[k + 1] = q[13]
    return out


# ------------------------------------------------------------------------- converter
@jit
def voltage_error(i_a, dv_error):
    """Dead-time and device-drop error ``-sign(i_a) dv_error`` [V] (0 at ``i_a = 0``)."""
    if i_a > 0.0:
        return -dv_error
    if i_a < 0.0:
        return dv_error
    return 0.0


@jit
def applied_voltage(v_ref, i_a, vdc, dv_error):
    """Average armature voltage over a period, gates enabled (converter module docstring):
    ``clip(clip(v*, -V_dc, V_dc) - sign(i_a) dv_error, -V_dc, V_dc)`` [V]."""
    v = vdc if v_ref > vdc else (-vdc if v_ref < -vdc else v_ref)
    if dv_error != 0.0:
        v += voltage_error(i_a, dv_error)
        v = vdc if v > vdc else (-vdc if v < -vdc else v)
    return v


# ---------------------------------------------------------------------- load machine
@jit
def load_limit(T_cmd, T_max):
    """The load command limited to ``+-T_max`` [N m]."""
    return T_max if T_cmd > T_max else (-T_max if T_cmd < -T_max else T_cmd)


@jit
def load_advance(T_L, T_inf, dt, tau):
    """``tau dT_L/dt = T_inf - T_L`` held over ``dt``, exact: the new ``T_L`` [N m]."""
    if T_inf != T_L:
        return T_inf + (T_L - T_inf) * math.exp(-dt / tau)
    return T_L


# --------------------------------------------------------------------------- sensors
@jit
def adc_sample(i_a, z, pa):
    """Current ADC reading [A] of the true current ``i_a`` [A] with the standard normal
    ``z`` (sensors module docstring: gain, offset, noise, clip, bipolar quantisation)."""
    x = pa[0] * i_a + pa[1]
    if pa[2] != 0.0:
        x += pa[2] * z
    r = pa[3]
    x = r if x > r else (-r if x < -r else x)
    code = np.rint(x / pa[4])      # round half to even, as Python's round()
    if code > pa[6]:
        code = pa[6]
    elif code < pa[5]:
        code = pa[5]
    return code * pa[4]


@jit
def encoder_count(theta_m, counts_per_rad):
    """Counter value ``floor(theta cpr / 2 pi)`` for the true angle [rad]."""
    return math.floor(theta_m * counts_per_rad)


@jit
def encoder_sample(theta_m, hist, ring, pe):
    """One encoder sample: ``(counted angle [rad], windowed speed [rad/s])``.

    ``hist`` (int64, ``N + 1``) is the ring buffer of the last counts, ``ring = [filled,
    head]`` its fill level and oldest index (both updated in place)."""
    c = encoder_count(theta_m, pe[0])
    size = hist.shape[0]
    filled = ring[0]
    head = ring[1]
    if filled < size:
        hist[(head + filled) % size] = c
        filled += 1
        ring[0] = filled
    else:
        hist[head] = c
        head = (head + 1) % size
        ring[1] = head
    m = filled - 1
    if m:
        speed = (c - hist[head]) * pe[1] / (m * pe[2])
    else:
        speed = 0.0
    return c * pe[1], speed


# ----------------------------------------------------------------------- the DC plant
@jit
def dc_plant_period(i, w, th, T_L, v, T, enable, z, pm, pp, pa, hist, ring, pe):
    """One control period ``t_k -> t_{k+1}`` of the DC drive plant (dc_plant docstring).

    The (finite) voltage reference ``v`` [V] goes through the converter, or with
    ``enable`` false the gates are blocked; the limited load command ``T`` [N m] drives
    the load machine's exponential, the motor is integrated (with the winding resistance
    ``pm[0]`` of the period), the winding thermal network advanced if it is on
    (:func:`winding_advance`, in place in ``pm``), and the sensors sample the new state
    with the standard normal ``z``.

    Returns
    -------
    tuple
        ``(i, w, th, T_L, T_cmd, v_avg, n_events, i_meas, theta_meas, omega_meas)``.
    """
    dt = pp[0]
    n = int(pp[1])
    vdc = pp[2]
    tau = pp[4]
    T_inf = load_limit(T, pp[5])
    if T_inf == T_L:
        la, lb, lc = T_L, 0.0, 0.0
    else:
        la, lb, lc = T_inf, T_L - T_inf, 1.0 / tau
    i_start = i
    if enable:
        va = applied_voltage(v, i, vdc, pp[3])
        i, w, th, v_avg, nev = motor_advance(i, w, th, dt, va, n, False, vdc, la, lb, lc, pm)
    else:
        i, w, th, v_avg, nev = motor_advance(i, w, th, dt, 0.0, n, True, vdc, la, lb, lc, pm)
    if pm[8] != 0.0:
        winding_advance(i_start, i, dt, pm)
    T_L = load_advance(T_L, T_inf, dt, tau)
    i_meas = adc_sample(i, z, pa)
    theta_meas, omega_meas = encoder_sample(th, hist, ring, pe)
    return i, w, th, T_L, T_inf, v_avg, nev, i_meas, theta_meas, omega_meas


# ------------------------------------------------------- parameter vectors (Python side)
def motor_parameters(params, thermal_speedup: float = 1.0, theta_w0: float = 0.0) -> np.ndarray:
    """:data:`MOTOR_FIELDS` of a :class:`drive_core.machines.DCMachineParams`.

    ``thermal_speedup`` (>= 1, checked by the caller) divides the winding heat capacity
    ``C_w`` (the temperature follows the same curve against ``speedup x t``); ``theta_w0``
    is the initial winding temperature rise [K]. Both only matter with the thermal network.
    """
    on = params.thermal
    inv_C = thermal_speedup / params.C_w if on else 0.0
    theta = float(theta_w0) if on else 0.0
    alpha = params.alpha_w if on else 0.0
    R_w = params.R * (1.0 + alpha * theta) if on else params.R
    return np.array([R_w, 1.0 / params.L, params.Ke, params.Kt, params.B, 1.0 / params.J,
                     params.T_coulomb, params.T_breakaway, 1.0 if on else 0.0, params.R, alpha,
                     inv_C, params.G_wa if on else 0.0, theta], dtype=np.float64)
