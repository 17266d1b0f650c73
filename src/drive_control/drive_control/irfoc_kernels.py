"""Compiled numerics of the IRFOC's simulated motor (numba ``@njit``, IEEE arithmetic).

The one implementation of one RK4 substep of seed 000 eq. (1) in the simulated rotor-flux
frame -- electrical (1a)-(1d) and mechanical (1e) with the variable friction of Fig. 1
frozen over the substep -- used by :meth:`drive_control.irfoc.SimulatedMotor.update`
(:func:`sim_motor_substep`), and the inverter's hexagon limit of the controller's voltage
(:func:`limit_voltage_hexagon`, overmodulation with d-axis priority). As in :mod:`drive_plant.plant_kernels`: no ``fastmath`` (the
IEEE operations of the Python source, in the same order), ``error_model="numpy"``,
``cache=True``.

Parameter vector ``sp`` (:data:`SIM_FIELDS`; :meth:`SimulatedMotor.set_parameters`
rebuilds it with :func:`sim_motor_parameters`): ``[P, Tr, imr_min, Rs, sigma_Ls, Lm2_Lr, B,
T_c, T_s, omega_stribeck, Kt, J, Lls, Lm]``.

The controller's whole period (:func:`irfoc_output`, :func:`irfoc_update`; the load-torque
adaptation :func:`load_adaptation`, the simulated motor's period :func:`sim_motor_update`)
on the flat state :data:`CTRL_STATE` is called by :class:`drive_control.irfoc.IRFOCController`
(which validates) and by the fused composed run (:mod:`drive_rig.fused_im`).
"""

from __future__ import annotations

import math

import numba

from . import control_kernels as ck

jit = numba.njit(cache=True, error_model="numpy")

SIM_FIELDS = ("P", "Tr", "imr_min", "Rs", "sigma_Ls", "Lm2_Lr", "B", "T_c", "T_s",
              "omega_stribeck", "Kt", "J", "Lls", "Lm")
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


# ------------------------------------------------------------ the controller's period
#: state ``xc`` of :func:`irfoc_output` / :func:`irfoc_update`: the integrators of the
#: flux, speed, i_d, i_q PIs and of the load-torque adaptation, the simulated motor, the
#: lead filter's memory, the adaptation's input and estimate, the simulated torque
CTRL_STATE = ("I_flux", "I_speed", "I_d", "I_q", "I_load", "i_d", "i_q", "imr", "theta_mr",
              "omega_m", "stuck", "y_prev", "z_prev", "z", "e_iq", "T_L_est", "T_e")
#: configuration ``cp`` (:meth:`drive_control.irfoc.IRFOCController.kernel_parameters`)
CTRL_FIELDS = ("imr_rated", "omega_base", "i_max", "i_q_max", "load_feedforward",
               "angle_compensation", "overmodulation", "flux_Kp", "flux_Ki", "flux_Tt", "flux_aw",
               "i_d_max", "speed_Kp", "speed_Ki", "speed_Tt", "speed_aw", "current_Kp",
               "current_Ki", "current_Tt", "current_aw", "load_Kp", "load_Ki", "load_Tt",
               "load_aw", "T_L_max", "has_lead", "n_sub", "lead_b0", "lead_b1", "lead_a1")
#: what :func:`irfoc_output` writes into ``o`` (the period's output and what :func:`irfoc_update` needs)
CTRL_OUT = ("u_alpha", "u_beta", "v_a", "v_b", "v_c", "u_d", "u_q", "voltage_limited", "i_d_ref",
            "i_q_ref", "imr_ref", "imr", "omega_est", "T_L_est", "T_e_est", "theta_mr",
            "omega_mr", "i_d_meas", "i_q_meas", "i_d_sim", "i_q_sim", "i_q_limit", "e_flux",
            "i_d_pi", "e_speed", "i_q_ff", "e_d", "e_q", "u_d_ff", "u_q_ff", "theta_out")
N_CTRL_OUT = len(CTRL_OUT)
#: fault codes of the two kernels: the PI whose output (or applied value) is not finite
FAULT_NONE = 0
FAULT_NAMES = {1: "load_torque_PI", 2: "flux_PI", 3: "speed_PI", 4: "i_d_PI", 5: "i_q_PI"}


@jit
def sim_motor_parameters(Rs, Rr, Lr, sp):
    """The simulated motor's derived parameters for ``Rs, Rr, Lr`` [ohm, ohm, H] into ``sp``
    (:meth:`drive_control.irfoc.SimulatedMotor.set_parameters`): ``Rs``, ``sigma Ls``,
    ``Lm^2/Lr``, ``Tr = Lr/Rr``, ``Kt = 3/2 P Lm^2/Lr`` (seed 000 eq. (1))."""
    Lls, Lm = sp[12], sp[13]
    Ls = Lls + Lm
    sigma = 1.0 - Lm * Lm / (Ls * Lr)
    sp[3] = Rs
    sp[4] = sigma * Ls
    sp[5] = Lm * Lm / Lr
    sp[1] = Lr / Rr
    sp[10] = 1.5 * sp[0] * sp[5]


@jit
def _pmin(a, b):
    """Python's ``min(a, b)`` for floats (``a`` unless ``b < a``)."""
    return b if b < a else a


@jit
def _limit_circle(u_d, u_q, u_max):
    """:func:`drive_control.irfoc.limit_voltage` (circle, d-axis priority)."""
    limited = False
    if u_d > u_max:
        u_d, limited = u_max, True
    elif u_d < -u_max:
        u_d, limited = -u_max, True
    uq_max = math.sqrt(_pmax(u_max * u_max - u_d * u_d, 0.0))
    if u_q > uq_max:
        u_q, limited = uq_max, True
    elif u_q < -uq_max:
        u_q, limited = -uq_max, True
    return u_d, u_q, limited


@jit
def _integrate(integral, Kp, Ki, T_t, aw, dt, e, u_applied):
    """A PI's integrator after the period (:func:`drive_control.control_kernels.pi_integral`,
    the proposal ``Kp e + I`` recomputed as :meth:`drive_control.pi.PI.update` does)."""
    return ck.pi_integral(integral, Ki, T_t, aw != 0.0, dt, e, u_applied, Kp * e + integral, True)


@jit
def load_adaptation(xc, cp, i_q_meas):
    """The simulated motor's load-torque estimate ``T_L = PI(lead(i_q_meas - i_q_sim))``
    [N m] (:meth:`drive_control.irfoc.SimulatedMotor.compute_output`); the mismatch, the
    filtered mismatch and the estimate go into ``xc``. Returns False when not finite."""
    e_iq = i_q_meas - xc[6]
    xc[14] = e_iq
    if cp[25] != 0.0:
        z = cp[27] * e_iq + cp[28] * xc[11] - cp[29] * xc[12]
    else:
        z = e_iq
    xc[13] = z
    T_L, un = ck.pi_output(cp[20], xc[4], z, -cp[24], cp[24])
    if not math.isfinite(un):
        return False
    xc[15] = T_L
    return True


@jit
def sim_motor_update(xc, cp, sp, dt, u_d, u_q):
    """Integrate the simulated motor (seed 000 eq. (1)) over the period with ``u_d, u_q``
    [V] and the estimate held, after the adaptation's PI and lead memory
    (:meth:`drive_control.irfoc.SimulatedMotor.update`)."""
    xc[4] = _integrate(xc[4], cp[20], cp[21], cp[22], cp[23], dt, xc[13], xc[15])
    xc[11] = xc[14]
    xc[12] = xc[13]
    n = int(cp[26])
    h = dt / n
    i_d, i_q, imr, th, w, stuck = xc[5], xc[6], xc[7], xc[8], xc[9], xc[10] != 0.0
    for _ in range(n):
        i_d, i_q, imr, th, w, stuck = sim_motor_substep(i_d, i_q, imr, th, w, stuck, h, u_d, u_q,
                                                        xc[15], sp)
    xc[5], xc[6], xc[7], xc[8], xc[9] = i_d, i_q, imr, th, w
    xc[10] = 1.0 if stuck else 0.0
    xc[16] = sp[10] * imr * i_q


@jit
def irfoc_output(xc, cp, sp, omega_ref, i_a, i_b, i_c, dt, i_q_lim, V_dc, i_s_limit, has_i_s_limit,
                 omega_fb, has_omega_fb, i_d_excitation, o):
    """The controller's voltage reference for ``[t_k, t_k + dt)`` on finite inputs (seed 000
    Fig. 2; :meth:`drive_control.irfoc.IRFOCController.compute_output`, whose notes give
    the steps): measured currents in the simulated flux frame, the load-torque adaptation
    (lead + PI), field weakening, flux PI, speed PI with the load feed-forward and the
    protection's vector limit, target voltages from (1a)-(1b) plus the current PIs, the
    inverter's limit. Writes :data:`CTRL_OUT` into ``o`` and the adaptation's input and
    estimate into ``xc``; returns a fault code (:data:`FAULT_NAMES`) or 0."""
    theta = xc[8]
    i_al = (2.0 * i_a - i_b - i_c) / 3.0
    i_be = (i_b - i_c) / _SQRT3
    c = math.cos(theta)
    s = math.sin(theta)
    i_d_m = c * i_al + s * i_be
    i_q_m = -s * i_al + c * i_be
    if not load_adaptation(xc, cp, i_q_m):
        return 1
    T_L = xc[15]
    w_est = xc[9]
    imr = xc[7]
    w = abs(w_est)
    imr_ref = cp[0] if w <= cp[1] else cp[0] * cp[1] / w           # field weakening
    e_flux = imr_ref - imr
    i_d_pi, un = ck.pi_output(cp[7], xc[0], e_flux, 0.0, cp[11])
    if not math.isfinite(un):
        return 2
    i_d_ref = i_d_pi + i_d_excitation
    i_vec = cp[2] if not has_i_s_limit else _pmin(cp[2], _pmax(i_s_limit, 0.0))
    iq_cap = _pmin(i_q_lim, math.sqrt(_pmax(i_vec ** 2 - i_d_ref ** 2, 0.0)))
    e_speed = omega_ref - (omega_fb if has_omega_fb else w_est)
    Kt = sp[10]
    if cp[4] != 0.0:
        i_q_ff = T_L / (Kt * _pmax(imr, cp[0] * 0.2))
    else:
        i_q_ff = 0.0
    i_q_ff = _pmin(_pmax(i_q_ff, -iq_cap), iq_cap)
    u_sp, un = ck.pi_output(cp[12], xc[1], e_speed, -iq_cap - i_q_ff, iq_cap - i_q_ff)
    if not math.isfinite(un):
        return 3
    i_q_ref = i_q_ff + u_sp
    # target voltages from (1a)-(1b) in steady state
    Tr = sp[1]
    sigma_Ls = sp[4]
    Lm2_Lr = sp[5]
    Rs = sp[3]
    w_mr = sp[0] * w_est + xc[6] / (Tr * _pmax(imr, sp[2]))
    dimr = (i_d_ref - imr) / Tr
    u_d_ff = Rs * i_d_ref - w_mr * sigma_Ls * i_q_ref + Lm2_Lr * dimr
    u_q_ff = Rs * i_q_ref + w_mr * sigma_Ls * i_d_ref + Lm2_Lr * w_mr * imr
    e_d = i_d_ref - i_d_m
    e_q = i_q_ref - i_q_m
    ud_pi, un = ck.pi_output(cp[16], xc[2], e_d, -math.inf, math.inf)
    if not math.isfinite(un):
        return 4
    uq_pi, un = ck.pi_output(cp[16], xc[3], e_q, -math.inf, math.inf)
    if not math.isfinite(un):
        return 5
    u_d = u_d_ff + ud_pi
    u_q = u_q_ff + uq_pi
    theta_out = theta + 0.5 * w_mr * dt if cp[5] != 0.0 else theta
    if cp[6] != 0.0:
        u_d, u_q, limited = limit_voltage_hexagon(u_d, u_q, theta_out, V_dc)
    else:
        u_d, u_q, limited = _limit_circle(u_d, u_q, V_dc / _SQRT3)
    c = math.cos(theta_out)
    s = math.sin(theta_out)
    u_al = c * u_d - s * u_q
    u_be = s * u_d + c * u_q
    h = 0.5 * _SQRT3 * u_be
    o[0], o[1], o[2], o[3], o[4] = u_al, u_be, u_al, -0.5 * u_al + h, -0.5 * u_al - h
    o[5], o[6], o[7] = u_d, u_q, 1.0 if limited else 0.0
    o[8], o[9], o[10], o[11], o[12] = i_d_ref, i_q_ref, imr_ref, imr, w_est
    o[13], o[14], o[15], o[16] = T_L, Kt * imr * xc[6], theta, w_mr
    o[17], o[18], o[19], o[20], o[21] = i_d_m, i_q_m, xc[5], xc[6], iq_cap
    o[22], o[23], o[24], o[25] = e_flux, i_d_pi, e_speed, i_q_ff
    o[26], o[27], o[28], o[29], o[30] = e_d, e_q, u_d_ff, u_q_ff, theta_out
    return 0


@jit
def irfoc_update(xc, cp, sp, o, dt, u_d, u_q):
    """Advance the PIs (back-calculation with what was realised) and the simulated motor
    over the period with the applied ``u_d, u_q`` [V] (:meth:`drive_control.irfoc.
    IRFOCController.update` and :meth:`~drive_control.irfoc.SimulatedMotor.update`)."""
    xc[0] = _integrate(xc[0], cp[7], cp[8], cp[9], cp[10], dt, o[22], o[23])
    xc[1] = _integrate(xc[1], cp[12], cp[13], cp[14], cp[15], dt, o[24], o[9] - o[25])
    xc[2] = _integrate(xc[2], cp[16], cp[17], cp[18], cp[19], dt, o[26], u_d - o[28])
    xc[3] = _integrate(xc[3], cp[16], cp[17], cp[18], cp[19], dt, o[27], u_q - o[29])
    sim_motor_update(xc, cp, sp, dt, u_d, u_q)
