"""Compiled per-period numerics of the DC controllers (numba ``@njit``, IEEE arithmetic).

The one implementation of the control laws of :mod:`drive_control.pi` (anti-windup PI/PID,
back-calculation) and :mod:`drive_control.dc_cascade` (speed/current cascade, the seed 002
PID speed loop, open loop). The Python classes validate, raise the named errors and keep
their attributes; the fused composed run (:mod:`drive_rig.fused`) calls these kernels in
its compiled loop. No ``fastmath`` (same IEEE operations in the same order as the
Python source), ``cache=True``.

A PI is described by ``(Kp, Ki, anti_windup, T_t)``; its state is the integrator ``I``
[output unit], already multiplied by ``Ki``.
"""

from __future__ import annotations

import math

import numba

jit = numba.njit(cache=True, error_model="numpy")

# controller kinds of the compiled stage (drive_control.dc_controller_stage)
KIND_CASCADE, KIND_PID, KIND_OPEN_LOOP = 0, 1, 2


@jit
def pi_output(Kp, integral, p_input, lo, hi):
    """PI proposal ``u = Kp p_input + I`` and its saturation to ``[lo, hi]`` (pi module
    docstring): returns ``(u_saturated, u_unsaturated)``."""
    u = Kp * p_input + integral
    u_unsat = u
    if u > hi:
        u = hi
    elif u < lo:
        u = lo
    return u, u_unsat


@jit
def pid_output(Kp, integral, d, error, lo, hi):
    """PID proposal ``u = Kp e + I + D`` and its saturation: ``(u_saturated, u_unsaturated)``."""
    u = Kp * error + integral + d
    u_unsat = u
    if u > hi:
        u = hi
    elif u < lo:
        u = lo
    return u, u_unsat


@jit
def pi_integral(integral, Ki, T_t, anti_windup, dt, error, u_applied, u_unsat, integrate):
    """Integrator after one period, back-calculation anti-windup (pi module docstring):
    ``I + Ki Ts e [integrate] + min(Ts/T_t, 1) (u_applied - u_unsat) [anti_windup]``."""
    i = integral
    if integrate:
        i += Ki * dt * error
    if anti_windup:
        gain = 1.0 if T_t <= dt else dt / T_t
        i += gain * (u_applied - u_unsat)
    return i


@jit
def pid_derivative(started, Kd, T_f, x, x_lp):
    """Filtered derivative ``Kd/T_f (x - x_lp)`` (0 before the first sample or with Kd = 0)."""
    if not started:
        return 0.0
    if Kd == 0.0:
        return 0.0
    return Kd / T_f * (x - x_lp)


@jit
def pid_filter(started, x_lp, x, dt, T_f):
    """Derivative low-pass ``x_lp += (1 - exp(-Ts/T_f)) (x - x_lp)`` (exact for a held
    ``x``; starts at the first sample): the new ``x_lp``."""
    if not started:
        return x
    if T_f > 0.0:
        return x_lp + -math.expm1(-dt / T_f) * (x - x_lp)
    return x


@jit
def cascade_step(omega_ref, omega_m, i_a, i_max, V_dc, dt, b_w, Ke_ff,
                 Kp_w, Ki_w, aw_w, Tt_w, I_w, Kp_i, Ki_i, aw_i, Tt_i, I_i):
    """One period of the DC speed/current cascade (dc_cascade module docstring).

    Speed PI (two degrees of freedom, limit ``+-i_max``) -> current reference; current PI
    + back-EMF feed-forward (limit ``+-V_dc``) -> voltage reference; both integrators
    updated with the saturated values, the speed integrator frozen while the voltage is
    saturated in the direction of the speed error.

    Returns
    -------
    tuple
        ``(v_ref, i_ref, I_w, u_w_unsat, I_i, u_i_unsat, u_i, voltage_saturated)``.
    """
    e_w = omega_ref - omega_m
    p_w = b_w * omega_ref - omega_m
    i_ref, u_w_unsat = pi_output(Kp_w, I_w, p_w, -i_max, i_max)

    e_i = i_ref - i_a
    ff = Ke_ff * omega_m
    u, u_i_unsat = pi_output(Kp_i, I_i, e_i, -V_dc - ff, V_dc - ff)
    v_ref = u + ff
    I_i_new = pi_integral(I_i, Ki_i, Tt_i, aw_i, dt, e_i, u, Kp_i * e_i + I_i, True)

    sat_hi = u_i_unsat > u
    sat_lo = u_i_unsat < u
    freeze = (sat_hi and e_w > 0.0) or (sat_lo and e_w < 0.0)
    I_w_new = pi_integral(I_w, Ki_w, Tt_w, aw_w, dt, e_w, i_ref, Kp_w * p_w + I_w, not freeze)
    return v_ref, i_ref, I_w_new, u_w_unsat, I_i_new, u_i_unsat, u, sat_hi or sat_lo


@jit
def pid_speed_step(omega_ref, omega_m, V_dc, dt, on_measurement, Kp, Ki, Kd, T_f, aw, T_t,
                   integral, x_lp, started):
    """One period of the seed 002 PID speed loop (DCPIDSpeedController): ``v = Kp e + I +
    D(x)``, ``x = -omega_m`` (or ``e``), limited to ``+-V_dc``, updated with the applied value.

    Returns
    -------
    tuple
        ``(v_ref, integral, x_lp, started, u_unsat, derivative)``.
    """
    e = omega_ref - omega_m
    x = -omega_m if on_measurement else e
    d = pid_derivative(started, Kd, T_f, x, x_lp)
    u, u_unsat = pid_output(Kp, integral, d, e, -V_dc, V_dc)
    new_i = pi_integral(integral, Ki, T_t, aw, dt, e, u, Kp * e + integral + d, True)
    new_lp = pid_filter(started, x_lp, x, dt, T_f)
    return u, new_i, new_lp, True, u_unsat, d


@jit
def open_loop_step(v_cmd, V_dc):
    """Open-loop armature voltage ``clip(v_cmd, -V_dc, V_dc)`` [V]."""
    return V_dc if v_cmd > V_dc else (-V_dc if v_cmd < -V_dc else v_cmd)
