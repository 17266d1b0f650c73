"""Compiled numerics of the IRFOC's simulated motor (numba ``@njit``, IEEE arithmetic).

The one implementation of one RK4 substep of seed 000 eq. (1) in the simulated rotor-flux
frame -- electrical (1a)-(1d) and mechanical (1e) with the variable friction of Fig. 1
frozen over the substep -- used by :meth:`drive_control.irfoc.SimulatedMotor.update`
(:func:`sim_motor_substep`), and the inverter's hexagon limit of the controller's voltage
(:func:`limit_voltage_hexagon`, overmodulation with d-axis priority). As in :mod:`drive_plant.plant_kernels`: no ``fastmath`` (the
IEEE operations of the Python source, in the same order), ``error_model="numpy"``,
``cache=True``.

Parameter vector ``sp`` (:data:`SIM_FIELDS`; :meth:`SimulatedMotor.set_parameters`
rebuilds it): ``[P, Tr, imr_min, Rs, sigma_Ls, Lm2_Lr, B, T_c, T_s, omega_stribeck, Kt, J]``.
"""

from __future__ import annotations

import math

import numba

jit = numba.njit(cache=True, error_model="numpy")

SIM_FIELDS = ("P", "Tr", "imr_min", "Rs", "sigma_Ls", "Lm2_Lr", "B", "T_c", "T_s",
              "omega_stribeck", "Kt", "J")
_TWO_PI = 2.0 * math.pi
_SQRT3 = math.sqrt(3.0)


@jit
def _pmax(a, b):
    """Python's ``max(a, b)`` for floats (``a`` unless ``b > a``)."""
    return b if b > a else a


@jit
def wrap(theta):
    """Angle wrapped to [-pi, pi) [rad] (Python float ``%`` semantics)."""
    return (theta + math.pi) % _TWO_PI - math.pi


@jit
def _rhs(i_d, i_q, imr, w, u_d, u_q, T_L, direction, sp):
    """Time derivatives of ``(i_d, i_q, imr, theta_mr, omega_m)``, seed 000 eqs. (1a)-(1e)."""
    Tr = sp[1]
    Lm2_Lr = sp[5]
    sigma_Ls = sp[4]
    Rs = sp[3]
    w_mr = sp[0] * w + i_q / (Tr * _pmax(imr, sp[2]))                                  # (1d)
    dimr = (i_d - imr) / Tr                                                            # (1c)
    did = (u_d - Rs * i_d + w_mr * sigma_Ls * i_q - Lm2_Lr * dimr) / sigma_Ls           # (1a)
    diq = (u_q - Rs * i_q - w_mr * sigma_Ls * i_d - Lm2_Lr * w_mr * imr) / sigma_Ls     # (1b)
    if direction == 0.0:
        dw = 0.0
    else:
        T_c = sp[7]
        T_s = sp[8]
        ws = sp[9]
        T_f = sp[6] * w + direction * T_c
        if ws > 0.0 and T_s > T_c:
            T_f += direction * (T_s - T_c) * math.exp(-abs(w) / ws)
        dw = (sp[10] * imr * i_q - T_L - T_f) / sp[11]                                  # (1e)
    return did, diq, dimr, w_mr, dw


@jit
def sim_motor_substep(i_d, i_q, imr, theta_mr, omega_m, stuck, h, u_d, u_q, T_L, sp):
    """One RK4 substep ``h`` of the simulated motor with ``u_d, u_q`` [V] and ``T_L`` [N m]
    held (:meth:`drive_control.irfoc.SimulatedMotor.update`): the friction mode (sliding
    direction or stuck, breakaway when ``|T_e - T_L| > T_s`` at the start) frozen over it,
    the speed clamped to 0 (stuck) when it crosses zero.

    Returns ``(i_d, i_q, imr, theta_mr, omega_m, stuck)``.
    """
    if stuck:
        T_d = sp[10] * imr * i_q - T_L
        if abs(T_d) > sp[8]:
            stuck = False
            direction = math.copysign(1.0, T_d)
        else:
            direction = 0.0
    else:
        direction = math.copysign(1.0, omega_m) if omega_m != 0.0 else 0.0
    half = 0.5 * h
    a0, a1, a2, a3, a4 = _rhs(i_d, i_q, imr, omega_m, u_d, u_q, T_L, direction, sp)
    b0, b1, b2, b3, b4 = _rhs(i_d + half * a0, i_q + half * a1, imr + half * a2,
                              omega_m + half * a4, u_d, u_q, T_L, direction, sp)
    c0, c1, c2, c3, c4 = _rhs(i_d + half * b0, i_q + half * b1, imr + half * b2,
                              omega_m + half * b4, u_d, u_q, T_L, direction, sp)
    d0, d1, d2, d3, d4 = _rhs(i_d + h * c0, i_q + h * c1, imr + h * c2, omega_m + h * c4,
                              u_d, u_q, T_L, direction, sp)
    g = h / 6.0
    i_d += g * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
    i_q += g * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    imr = _pmax(imr + g * (a2 + 2.0 * b2 + 2.0 * c2 + d2), 0.0)
    theta_mr = wrap(theta_mr + g * (a3 + 2.0 * b3 + 2.0 * c3 + d3))
    w_new = omega_m + g * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
    if direction != 0.0 and w_new * direction <= 0.0:
        # the speed crossed zero inside the substep: stop, then stick or reverse next substep
        w_new = 0.0
        stuck = True
    return i_d, i_q, imr, theta_mr, w_new, stuck


@jit
def _line_voltages(x_alpha, x_beta):
    """``(v_ab, v_bc, v_ca)`` of an amplitude-invariant vector (:func:`irfoc.line_voltages`)."""
    h = 0.5 * _SQRT3 * x_beta
    return 1.5 * x_alpha - h, _SQRT3 * x_beta, -1.5 * x_alpha - h


@jit
def limit_voltage_hexagon(u_d, u_q, theta, V_dc):
    """The two-level inverter's hexagon limit of a dq voltage with d-axis priority
    (:func:`drive_control.irfoc.limit_voltage_hexagon`, which documents it): returns
    ``(u_d, u_q, limited)``."""
    c = math.cos(theta)
    s = math.sin(theta)
    a0, a1, a2 = _line_voltages(c, s)            # line voltages per volt of u_d
    b0, b1, b2 = _line_voltages(-s, c)           # ... per volt of u_q
    limited = False
    a_max = abs(a0)
    if abs(a1) > a_max:
        a_max = abs(a1)
    if abs(a2) > a_max:
        a_max = abs(a2)
    if abs(u_d) * a_max > V_dc:
        u_d = math.copysign(V_dc / a_max, u_d)
        limited = True
    lo = -math.inf
    hi = math.inf
    for j in range(3):
        ai = a0 if j == 0 else (a1 if j == 1 else a2)
        bi = b0 if j == 0 else (b1 if j == 1 else b2)
        if abs(bi) < 1e-12:
            continue
        s1 = (-V_dc - u_d * ai) / bi
        s2 = (V_dc - u_d * ai) / bi
        if s1 > s2:
            s1, s2 = s2, s1
        lo = _pmax(lo, s1)
        hi = s2 if s2 < hi else hi
    if u_q > hi:
        u_q = hi
        limited = True
    elif u_q < lo:
        u_q = lo
        limited = True
    return u_d, u_q, limited
