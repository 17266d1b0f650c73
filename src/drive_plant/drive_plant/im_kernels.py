"""Compiled per-period numerics of the induction-motor plant (numba ``@njit``, IEEE arithmetic).

The one implementation of

* the stationary-frame flux-linkage model of :mod:`drive_plant.induction_motor` (seed 000
  eq. (1) with the stick/slip friction of its Fig. 1): RK4 substeps with the friction mode
  frozen per substep, the events (speed reaching zero, breakaway) located by regula falsi
  (Illinois) re-integrating from the substep start -- :func:`im_advance`, called by
  :meth:`drive_plant.induction_motor.InductionMotor.advance`;
* the deep-bar rotor's ladder (seed 000 Fig. 3, the three-section ladder of
  :mod:`drive_plant.deep_bar`) -- :func:`ladder_bar`, called by
  :class:`drive_plant.deep_bar.DeepBarRotor` (the plant's per-period update and the
  estimator's deep-bar model), and the rotor mapping around it (:func:`deep_bar_rotor`,
  called by :meth:`drive_plant.deep_bar.DeepBarRotor.__call__`);
* the two-node thermal network's exact step (seed 000 eq. (2), :func:`thermal_step`,
  called by :meth:`drive_plant.thermal.ThermalNetwork.step`) and the loss-equivalent
  frequency (:func:`equivalent_frequency`), for the plant and the thermal estimator;
* the plant's whole control period (:func:`im_plant_period`: inverter limit and dead time,
  gate blocking, load machine, motor, thermal bookkeeping, parameters of the next period,
  ADC and encoder samples), called by :meth:`drive_plant.im_plant.IMDrivePlant.step` and by
  the fused composed run (:mod:`drive_rig.fused_im`) on the flat state
  :data:`PLANT_STATE`.

The Python classes validate their inputs and call these kernels, so the classes and any
compiled composed loop give the same bits. As in :mod:`drive_plant.plant_kernels`: no
``fastmath`` (every operation is the IEEE double operation of the Python source it
replaced, in the same order), ``error_model="numpy"``, ``cache=True``.

Motor parameter vector ``mp`` (:data:`MOTOR_FIELDS`, built by
:func:`motor_parameters`): ``[p, B, 1/J, T_coulomb, T_breakaway, omega_stribeck,
has_stribeck, friction]`` (``omega_stribeck`` is 1.0 and ``has_stribeck`` 0 without a
Stribeck fall; ``friction`` 0 when ``T_breakaway`` is 0).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import plant_kernels as plk

jit = numba.njit(cache=True, error_model="numpy")

MOTOR_FIELDS = ("p", "B", "inv_J", "T_coulomb", "T_breakaway", "omega_stribeck",
                "has_stribeck", "friction")
#: events handled in one substep before the remainder is integrated without event checks
MAX_EVENTS_PER_SUBSTEP = 8
#: iterations of the event-time search (regula falsi, Illinois variant)
MAX_EVENT_ITER = 40
# event functions g(x, s): >= 0 before the event, < 0 after it
G_POS, G_NEG, G_STUCK = 0, 1, 2


def motor_parameters(params, omega_stribeck) -> np.ndarray:
    """:data:`MOTOR_FIELDS` of an :class:`~drive_core.machines.InductionMachineParams`."""
    has_ws = omega_stribeck is not None
    return np.array([float(params.p), params.B, 1.0 / params.J, params.T_coulomb,
                     params.T_breakaway, float(omega_stribeck) if has_ws else 1.0,
                     1.0 if has_ws else 0.0, 1.0 if params.T_breakaway > 0.0 else 0.0])


@jit
def _f(y0, y1, y2, y3, w, tl, va, vb, Rs, Rr, a, b, c, d, stuck, mp):
    """Right-hand side of the flux-linkage model with the frozen friction mode (module doc)."""
    p = mp[0]
    isa = a * y0 - b * y2
    isb = a * y1 - b * y3
    ira = c * y2 - b * y0
    irb = c * y3 - b * y1
    wr = p * w
    if stuck:
        dw = 0.0
    else:
        Te = 1.5 * p * (y0 * isb - y1 * isa)
        if mp[7] != 0.0:
            Tc = mp[3]
            if mp[6] != 0.0:
                tf = d * (Tc + (mp[4] - Tc) * math.exp(-abs(w) / mp[5]))
            else:
                tf = d * Tc
        else:
            tf = 0.0
        dw = (Te - mp[1] * w - tf - tl) * mp[2]
    return (va - Rs * isa, vb - Rs * isb, -Rr * ira - wr * y3, -Rr * irb + wr * y2, dw)


@jit
def im_rk4(y0, y1, y2, y3, w, th, s, h, va, vb, Rs, Rr, a, b, c, d, stuck, la, lb, lc, mp):
    """One RK4 step of length ``h`` from local time ``s``; friction direction ``d``
    (sliding) or ``stuck`` (omega held at 0); load ``la + lb exp(-lc s)``.

    Returns the state ``(psi_sa, psi_sb, psi_ra, psi_rb, omega_m, theta_m)``."""
    half = 0.5 * h
    if lb != 0.0:
        t1 = la + lb * math.exp(-lc * s)
        t2 = la + lb * math.exp(-lc * (s + half))
        t4 = la + lb * math.exp(-lc * (s + h))
    else:
        t1 = t2 = t4 = la
    a0, a1, a2, a3, a4 = _f(y0, y1, y2, y3, w, t1, va, vb, Rs, Rr, a, b, c, d, stuck, mp)
    w2 = w + half * a4
    b0, b1, b2, b3, b4 = _f(y0 + half * a0, y1 + half * a1, y2 + half * a2, y3 + half * a3, w2, t2,
                            va, vb, Rs, Rr, a, b, c, d, stuck, mp)
    w3 = w + half * b4
    c0, c1, c2, c3, c4 = _f(y0 + half * b0, y1 + half * b1, y2 + half * b2, y3 + half * b3, w3, t2,
                            va, vb, Rs, Rr, a, b, c, d, stuck, mp)
    w4 = w + h * c4
    d0, d1, d2, d3, d4 = _f(y0 + h * c0, y1 + h * c1, y2 + h * c2, y3 + h * c3, w4, t4,
                            va, vb, Rs, Rr, a, b, c, d, stuck, mp)
    h6 = h / 6.0
    return (y0 + h6 * (a0 + 2.0 * (b0 + c0) + d0),
            y1 + h6 * (a1 + 2.0 * (b1 + c1) + d1),
            y2 + h6 * (a2 + 2.0 * (b2 + c2) + d2),
            y3 + h6 * (a3 + 2.0 * (b3 + c3) + d3),
            0.0 if stuck else w + h6 * (a4 + 2.0 * (b4 + c4) + d4),
            th + h6 * (w + 2.0 * (w2 + w3) + w4))


@jit
def _torque(y0, y1, y2, y3, a, b, p):
    isa = a * y0 - b * y2
    isb = a * y1 - b * y3
    return 1.5 * p * (y0 * isb - y1 * isa)


@jit
def _g(code, x, s, a, b, la, lb, lc, mp):
    """Event function ``code`` at state ``x`` and local time ``s``."""
    if code == G_POS:
        return x[4]
    if code == G_NEG:
        return -x[4]
    tl = la + lb * math.exp(-lc * s) if lb != 0.0 else la
    return mp[4] - abs(_torque(x[0], x[1], x[2], x[3], a, b, mp[0]) - tl)


@jit
def _step(x, s, h, va, vb, Rs, Rr, a, b, c, d, stuck, la, lb, lc, mp):
    return im_rk4(x[0], x[1], x[2], x[3], x[4], x[5], s, h, va, vb, Rs, Rr, a, b, c, d, stuck,
                  la, lb, lc, mp)


@jit
def im_advance(y0, y1, y2, y3, w0, th0, dt, va, vb, Rs, Rr, a, b, c, n, la, lb, lc, mp):
    """Advance the flux-linkage model by ``dt`` with the stator voltage held
    (:meth:`drive_plant.induction_motor.InductionMotor.advance`, module docstring).

    ``(a, b, c)``: ``i_s = a psi_s - b psi_r``, ``i_r = c psi_r - b psi_s``; ``n`` RK4
    substeps; load ``la + lb exp(-lc s)``. Returns the new state ``(psi_sa, psi_sb, psi_ra,
    psi_rb, omega_m, theta_m)`` and the number of friction events handled.
    """
    h = dt / n
    x = (y0, y1, y2, y3, w0, th0)
    nev = 0
    if mp[7] == 0.0:
        for k in range(n):
            x = _step(x, k * h, h, va, vb, Rs, Rr, a, b, c, 0.0, False, la, lb, lc, mp)
        return x[0], x[1], x[2], x[3], x[4], x[5], nev
    Tbr = mp[4]
    for k in range(n):
        s = k * h
        s_end = (k + 1) * h if k + 1 < n else dt
        w = x[4]
        if w != 0.0:            # fast path: sliding without a zero crossing
            d = 1.0 if w > 0.0 else -1.0
            x1 = _step(x, s, s_end - s, va, vb, Rs, Rr, a, b, c, d, False, la, lb, lc, mp)
            if d * x1[4] > 0.0:
                x = x1
                continue
        events = 0
        while True:
            rem = s_end - s
            if rem <= 1e-12 * h:
                break
            # the frozen friction mode (direction, stuck, event function)
            w = x[4]
            stuck = False
            if w > 0.0:
                d, code = 1.0, G_POS
            elif w < 0.0:
                d, code = -1.0, G_NEG
            else:
                tl = la + lb * math.exp(-lc * s) if lb != 0.0 else la
                td = _torque(x[0], x[1], x[2], x[3], a, b, mp[0]) - tl
                if abs(td) <= Tbr:
                    d, code, stuck = 0.0, G_STUCK, True
                elif td > 0.0:
                    d, code = 1.0, G_POS
                else:
                    d, code = -1.0, G_NEG
            x1 = _step(x, s, rem, va, vb, Rs, Rr, a, b, c, d, stuck, la, lb, lc, mp)
            g1 = _g(code, x1, s + rem, a, b, la, lb, lc, mp)
            if g1 < 0.0 and events < MAX_EVENTS_PER_SUBSTEP:
                # first root of g in (0, rem] (regula falsi, Illinois), state on the event side
                lo, glo, hi, ghi = 0.0, _g(code, x, s, a, b, la, lb, lc, mp), rem, g1
                x_hi = x1
                have_hi = False
                side = 0
                tol = 1e-12 * rem
                for _ in range(MAX_EVENT_ITER):
                    cc = lo + glo * (hi - lo) / (glo - ghi) if glo > 0.0 > ghi else 0.5 * (lo + hi)
                    if not lo < cc < hi:
                        cc = 0.5 * (lo + hi)
                    y = _step(x, s, cc, va, vb, Rs, Rr, a, b, c, d, stuck, la, lb, lc, mp)
                    gc = _g(code, y, s + cc, a, b, la, lb, lc, mp)
                    if gc < 0.0:
                        hi, ghi, x_hi = cc, gc, y
                        have_hi = True
                        if side == -1:
                            glo *= 0.5
                        side = -1
                    else:
                        lo, glo = cc, gc
                        if side == 1:
                            ghi *= 0.5
                        side = 1
                    if hi - lo <= tol or gc == 0.0:
                        break
                if not have_hi:
                    x_hi = _step(x, s, hi, va, vb, Rs, Rr, a, b, c, d, stuck, la, lb, lc, mp)
                x1 = x_hi
                if not stuck:
                    x1 = (x1[0], x1[1], x1[2], x1[3], 0.0, x1[5])   # speed exactly zero
                x = x1
                s += hi
                events += 1
                nev += 1
                continue
            if g1 < 0.0 and not stuck:
                x1 = (x1[0], x1[1], x1[2], x1[3], 0.0, x1[5])
            x = x1
            break
    return x[0], x[1], x[2], x[3], x[4], x[5], nev


# --------------------------------------------------------------------------- deep bar
@jit
def ladder_bar(f, kt, R, L):
    """Ladder ``(R, L)`` per unit length at ``f`` [Hz] with resistances scaled by ``kt``
    (:meth:`drive_plant.deep_bar.DeepBarRotor._bar`; ``R`` has ``2 len(L) - 1`` entries,
    ``R[2k]`` in series after ``L[k]``, ``R[2k-1]`` the shunt before it)."""
    w = 2.0 * math.pi * max(abs(f), 1e-6)
    Z = complex(R[R.shape[0] - 1] * kt, 0.0)
    for k in range(L.shape[0] - 1, -1, -1):
        Z = complex(0.0, w * L[k]) + Z
        Ra = R[2 * k] * kt
        Z = Ra * Z / (Ra + Z)
        if k > 0:
            Rb = R[2 * k - 1] * kt
            Z = Rb * Z / (Rb + Z)
    return Z.real, Z.imag / w


# ------------------------------------------------------------------ thermal network
#: thermal parameter vector ``tq`` of :func:`thermal_step` (:func:`thermal_parameters`)
THERMAL_FIELDS = ("Rs_ref", "Rr_ref", "C_s", "C_r", "G_s0", "G_r0", "G_sr0", "b_s", "b_r", "b_sr",
                  "k_Hs", "k_Fs", "k_Hr", "k_Fr", "alpha_s", "alpha_r", "T_ref")


def thermal_parameters(tp, Rs_ref, Rr_ref) -> np.ndarray:
    """:data:`THERMAL_FIELDS` of a :class:`~drive_core.im_params.ThermalParams` and the
    resistances at its ``T_ref`` [ohm]."""
    return np.array([float(Rs_ref), float(Rr_ref)] + [float(getattr(tp, f)) for f in THERMAL_FIELDS[2:]])


@jit
def resistance(R_ref, alpha, theta, T_ref):
    """``R_ref (1 + alpha (theta - T_ref))`` [ohm] (:func:`drive_plant.thermal.resistance`)."""
    return R_ref * (1.0 + alpha * (theta - T_ref))


@jit
def equivalent_frequency(kH, kF, P):
    """``omega >= 0`` with ``kH omega + kF omega^2 = P`` [rad/s], the loss-averaging frequency
    of the plant's and the estimator's thermal steps (seed 000 eq. (2) iron losses)."""
    if P <= 0.0:
        return 0.0
    if kF > 0.0:
        return 2.0 * P / (kH + math.sqrt(kH * kH + 4.0 * kF * P))
    return P / kH if kH > 0.0 else 0.0


@jit
def expm2(a11, a12, a21, a22, h):
    """``exp(A h)`` of a real 2x2 matrix in closed form (real or complex eigenvalues).

    Distinct real eigenvalues ``l1 < l2`` (the thermal case, ``q h >= 1``): Sylvester's
    formula ``(e^{l2 h}(A - l1) - e^{l1 h}(A - l2)) / (l2 - l1)``, which cannot overflow for a
    stable network and any ``h``; otherwise ``e^{m h} (cosh(q h) + sinh(q h)/q (A - m))``
    (``m`` half the trace, ``q^2 = m^2 - det A``).
    """
    m = 0.5 * (a11 + a22)
    disc = m * m - (a11 * a22 - a12 * a21)
    if disc >= 0.0:
        q = math.sqrt(disc)
        qh = q * h
        if qh >= 1.0:
            l1, l2 = m - q, m + q
            e1, e2 = math.exp(l1 * h), math.exp(l2 * h)
            k = 1.0 / (2.0 * q)
            return (k * (e2 * (a11 - l1) - e1 * (a11 - l2)), k * (e2 - e1) * a12,
                    k * (e2 - e1) * a21, k * (e2 * (a22 - l1) - e1 * (a22 - l2)))
        c = math.cosh(qh)
        s = math.sinh(qh) / q if qh > 1e-12 else h * (1.0 + qh * qh / 6.0)
    else:
        q = math.sqrt(-disc)
        qh = q * h
        c = math.cos(qh)
        s = math.sin(qh) / q
    em = math.exp(m * h)
    return (em * (c + s * (a11 - m)), em * s * a12, em * s * a21, em * (c + s * (a22 - m)))


@jit
def thermal_step(theta_s, theta_r, h, is_sq, ir_sq, omega_s, omega_r, omega_m, theta_a, tq):
    """Exact step ``h`` [s] of the two-node network, seed 000 eq. (2), inputs held
    (called by :meth:`drive_plant.thermal.ThermalNetwork.step`, which validates the inputs):
    returns the new ``(theta_s, theta_r)`` [degC]; NaN for a singular network (the class
    raises)."""
    w = abs(omega_m)
    Gs = tq[4] * (1.0 + tq[7] * w)
    Gr = tq[5] * (1.0 + tq[8] * w)
    Gsr = tq[6] * (1.0 + tq[9] * w)
    ws, wr = abs(omega_s), abs(omega_r)
    Fs = tq[10] * ws + tq[11] * ws * ws
    Fr = tq[12] * wr + tq[13] * wr * wr
    js = 1.5 * tq[0] * is_sq
    jr = 1.5 * tq[1] * ir_sq
    C_s, C_r, a_s, a_r, T_ref = tq[2], tq[3], tq[14], tq[15], tq[16]
    a11 = (js * a_s - Gs - Gsr) / C_s
    a12 = Gsr / C_s
    a21 = Gsr / C_r
    a22 = (jr * a_r - Gr - Gsr) / C_r
    b1 = (js * (1.0 - a_s * T_ref) + Fs + Gs * theta_a) / C_s
    b2 = (jr * (1.0 - a_r * T_ref) + Fr + Gr * theta_a) / C_r
    det = a11 * a22 - a12 * a21
    if det == 0.0:
        return math.nan, math.nan
    ts = (-a22 * b1 + a12 * b2) / det
    tr = (a21 * b1 - a11 * b2) / det
    e11, e12, e21, e22 = expm2(a11, a12, a21, a22, h)
    x1, x2 = theta_s - ts, theta_r - tr
    return ts + e11 * x1 + e12 * x2, tr + e21 * x1 + e22 * x2


# ------------------------------------------------------------------ deep-bar rotor
#: deep-bar parameter vector ``dbp`` (:func:`deep_bar_parameters`)
DEEP_BAR_FIELDS = ("Rr_ref", "Llr_ref", "alpha", "T_ref", "T_lad", "share_R", "share_L", "R0", "L0")


def deep_bar_parameters(rotor) -> np.ndarray:
    """:data:`DEEP_BAR_FIELDS` of a :class:`drive_plant.deep_bar.DeepBarRotor` (its ladder
    arrays are ``rotor._R_arr``, ``rotor._L_arr``)."""
    return np.array([rotor.Rr_ref, rotor.Llr_ref, rotor.alpha, rotor.T_ref, rotor._T_lad,
                     rotor.rotor.share_R, rotor.rotor.share_L, rotor._R0, rotor._L0])


@jit
def deep_bar_rotor(f_slip, theta, dbp, R, L):
    """``(Rr [ohm], Llr [H])`` of the deep-bar rotor at the slip frequency ``f_slip`` [Hz]
    and rotor temperature ``theta`` [degC] (seed 000 §III.B, the fitted ladder of Fig. 3
    with the aluminium law; called by :meth:`drive_plant.deep_bar.DeepBarRotor.__call__`,
    which validates the inputs)."""
    alpha, T_ref = dbp[2], dbp[3]
    kt = 1.0 + alpha * (theta - T_ref)
    k_lad = 1.0 + alpha * (dbp[4] - T_ref)
    Rb, Lb = ladder_bar(f_slip, kt / k_lad, R, L)
    sR, sL = dbp[5], dbp[6]
    return (dbp[0] * ((1.0 - sR) * kt + sR * Rb * k_lad / dbp[7]),
            dbp[1] * ((1.0 - sL) + sL * Lb / dbp[8]))


# ------------------------------------------------------------------ the plant's period
#: state vector ``x`` of :func:`im_plant_period` (:class:`drive_plant.im_plant.IMDrivePlant`)
PLANT_STATE = ("psi_sa", "psi_sb", "psi_ra", "psi_rb", "omega_m", "theta_m", "n_events",
               "T_L", "T_cmd", "theta_s", "theta_r", "Rs", "Rr", "Llr", "w_slip", "f_slip",
               "n_acc", "acc_is", "acc_ir", "acc_Fs", "acc_Fr", "acc_w", "v_a", "v_b", "v_c",
               "blocked", "i_a_meas", "i_b_meas", "i_c_meas", "theta_meas", "omega_meas", "k")
N_PLANT_STATE = len(PLANT_STATE)
#: plant parameter vector ``qp`` (:meth:`drive_plant.im_plant.IMDrivePlant.kernel_parameters`)
PLANT_FIELDS = ("dt", "substeps", "V_dc", "overmodulation", "v_max", "dv_error", "Lm", "Lls", "p",
                "Rs_ref", "Rr_ref", "Llr_ref", "T_max", "tau_L", "thermal_steps", "use_thermal",
                "use_deep_bar", "ambient", "psi_min")
_SQRT3 = math.sqrt(3.0)
_S32 = 0.5 * _SQRT3
_TWO_PI = 2.0 * math.pi


@jit
def _coeffs(Lm, Lls, Llr):
    """``(a, b, c)``: ``i_s = a psi_s - b psi_r``, ``i_r = c psi_r - b psi_s``
    (:meth:`drive_plant.induction_motor.InductionMotor._coeffs`)."""
    Ls = Lls + Lm
    Lr = Llr + Lm
    D = Ls * Lr - Lm * Lm
    return Lr / D, Lm / D, Ls / D


@jit
def _inverter_limit(va, vb, qp):
    return inverter_limit(va, vb, qp[2], qp[3] != 0.0, qp[4])


@jit
def inverter_limit(va, vb, V_dc, overmodulation, v_max):
    """The two-level inverter's limit of the period-average vector at constant angle
    [V]: the hexagon (``overmodulation``: every line-to-line voltage within ``+-V_dc``)
    or the linear circle ``v_max`` (:class:`drive_plant.im_plant.ThreePhaseInverter`)."""
    if overmodulation:
        h = _S32 * vb
        span = abs(1.5 * va - h)
        s2 = abs(_SQRT3 * vb)
        if s2 > span:
            span = s2
        s3 = abs(1.5 * va + h)
        if s3 > span:
            span = s3
        if span > V_dc:
            k = V_dc / span
            return va * k, vb * k
        return va, vb
    m2 = va * va + vb * vb
    vm = v_max
    if m2 > vm * vm:
        k = vm / math.sqrt(m2)
        return va * k, vb * k
    return va, vb


@jit
def im_update_parameters(x, qp, tq, dbp, R, L):
    """``Rs, Rr, Llr`` for the next period from the temperatures and the slip frequency at
    ``t_k`` (:mod:`drive_plant.im_plant` step 1); the slip ``-Rr psi_r x i_r / |psi_r|^2``
    is computed with the parameters the state was computed with (previous value held
    below ``psi_min``)."""
    x[11] = resistance(qp[9], tq[14], x[9], tq[16])
    pra, prb = x[2], x[3]
    n2 = pra * pra + prb * prb
    if n2 < qp[18] * qp[18]:
        w_slip = _TWO_PI * x[15]
    else:
        a, b, c = _coeffs(qp[6], qp[7], x[13])
        ira = c * x[2] - b * x[0]
        irb = c * x[3] - b * x[1]
        w_slip = -x[12] * (pra * irb - prb * ira) / n2
    x[14] = w_slip
    x[15] = w_slip / _TWO_PI
    if qp[16] != 0.0:
        x[12], x[13] = deep_bar_rotor(x[15], x[10], dbp, R, L)
    else:
        x[12] = resistance(qp[10], tq[15], x[10], tq[16])
        x[13] = qp[11]


@jit
def im_sample(x, za, zb, zc, qp, pa, hist, ring, pe):
    """The sensor samples at ``t_k`` (:mod:`drive_plant.im_plant` step 7): three current
    ADCs with the standard normals ``za, zb, zc`` and the encoder."""
    a, b, c = _coeffs(qp[6], qp[7], x[13])
    isa = a * x[0] - b * x[2]
    isb = a * x[1] - b * x[3]
    h = _S32 * isb
    x[26] = plk.adc_sample(isa, za, pa)
    x[27] = plk.adc_sample(-0.5 * isa + h, zb, pa)
    x[28] = plk.adc_sample(-0.5 * isa - h, zc, pa)
    x[29], x[30] = plk.encoder_sample(x[5], hist, ring, pe)


@jit
def _open_stator(x, Lm, Llr):
    k = Lm / (Lm + Llr)
    x[0] = k * x[2]
    x[1] = k * x[3]


@jit
def _cexpm1(zr, zi):
    """``exp(z) - 1`` for complex ``z`` without cancellation (:func:`drive_plant.im_plant.cmath_expm1`)."""
    em1 = math.expm1(zr)
    s = math.sin(0.5 * zi)
    return complex(em1 * math.cos(zi) - 2.0 * s * s, (em1 + 1.0) * math.sin(zi))


@jit
def im_plant_period(x, v_a, v_b, v_c, T_cmd, enable, za, zb, zc, qp, mp, tq, dbp, R, L,
                    pa, hist, ring, pe):
    """One control period ``t_k -> t_{k+1}`` of the induction-motor drive plant on finite
    inputs (:meth:`drive_plant.im_plant.IMDrivePlant.step`, whose module docstring gives
    the steps: inverter, gate blocking, load machine, motor, thermal network, parameters,
    sensors); the state ``x`` (:data:`PLANT_STATE`) in place, ``za, zb, zc`` the ADCs'
    standard normals for the samples at ``t_{k+1}``."""
    dt = qp[0]
    Lm = qp[6]
    p = qp[8]
    T_L0 = x[7]
    T_inf = plk.load_limit(T_cmd, qp[12])
    Rs, Rr, Llr = x[11], x[12], x[13]
    a, b, c = _coeffs(Lm, qp[7], Llr)
    if T_inf == T_L0:
        la, lb, lc = T_L0, 0.0, 0.0
    else:
        la, lb, lc = T_inf, T_L0 - T_inf, 1.0 / qp[13]
    n = int(qp[1])
    if enable:
        va, vb = _inverter_limit((2.0 * v_a - v_b - v_c) / 3.0, (v_b - v_c) / _SQRT3, qp)
        e = qp[5]
        if e != 0.0:
            isa = a * x[0] - b * x[2]
            isb = a * x[1] - b * x[3]
            h = _S32 * isb
            ia, ib, ic = isa, -0.5 * isa + h, -0.5 * isa - h
            ea = -e if ia > 0.0 else (e if ia < 0.0 else 0.0)
            eb = -e if ib > 0.0 else (e if ib < 0.0 else 0.0)
            ec = -e if ic > 0.0 else (e if ic < 0.0 else 0.0)
            va, vb = _inverter_limit(va + (2.0 * ea - eb - ec) / 3.0, vb + (eb - ec) / _SQRT3, qp)
        (x[0], x[1], x[2], x[3], x[4], x[5], nev) = im_advance(
            x[0], x[1], x[2], x[3], x[4], x[5], dt, va, vb, Rs, Rr, a, b, c, n, la, lb, lc, mp)
    else:
        _open_stator(x, Lm, Llr)
        Lr = Lm + Llr
        lam = complex(-Rr / Lr, p * x[4])
        z = lam * dt
        if abs(z) > 1e-12:
            growth = _cexpm1(z.real, z.imag) / dt
        else:
            growth = lam
        emf = (Lm / Lr) * complex(x[2], x[3]) * growth
        va, vb = emf.real, emf.imag
        (x[0], x[1], x[2], x[3], x[4], x[5], nev) = im_advance(
            x[0], x[1], x[2], x[3], x[4], x[5], dt, va, vb, Rs, Rr, a, b, c, n, la, lb, lc, mp)
        _open_stator(x, Lm, Llr)
    x[6] += nev
    h = _S32 * vb
    x[22], x[23], x[24] = va, -0.5 * va + h, -0.5 * va - h
    x[8] = T_inf
    x[7] = plk.load_advance(T_L0, T_inf, dt, qp[13])
    x[25] = 0.0 if enable else 1.0
    x[31] += 1.0
    if qp[15] != 0.0:
        # this period's losses (state at t_{k+1}, parameters of the period)
        isa = a * x[0] - b * x[2]
        isb = a * x[1] - b * x[3]
        ira = c * x[2] - b * x[0]
        irb = c * x[3] - b * x[1]
        ws = abs(x[14] + p * x[4])
        wr = abs(x[14])
        x[17] += isa * isa + isb * isb
        Rr_dc = resistance(qp[10], tq[15], x[10], tq[16])
        x[18] += (ira * ira + irb * irb) * (Rr / Rr_dc)
        x[19] += tq[10] * ws + tq[11] * ws * ws
        x[20] += tq[12] * wr + tq[13] * wr * wr
        x[21] += abs(x[4])
        x[16] += 1.0
        if x[16] >= qp[14]:
            nn = x[16]
            x[9], x[10] = thermal_step(
                x[9], x[10], nn * dt, x[17] / nn, x[18] / nn,
                equivalent_frequency(tq[10], tq[11], x[19] / nn),
                equivalent_frequency(tq[12], tq[13], x[20] / nn), x[21] / nn, qp[17], tq)
            x[16] = 0.0
            x[17] = x[18] = x[19] = x[20] = x[21] = 0.0
    im_update_parameters(x, qp, tq, dbp, R, L)
    if not enable:
        _open_stator(x, Lm, x[13])          # i_s = 0 exactly with the new period's Llr
    im_sample(x, za, zb, zc, qp, pa, hist, ring, pe)


# ------------------------------------------------ the controller's parameter estimators
#: state ``xe`` of :func:`global_estimator_step` (:mod:`drive_estimators.im_estimators`):
#: the thermal model's sums over its period, temperatures, the parameters given to the
#: simulated motor, the thermal steps done and the deep-bar window's sums
ESTIMATOR_STATE = ("t", "acc_is", "acc_ir", "acc_Fs", "acc_Fr", "acc_wm", "theta_s", "theta_r",
                   "Rs", "Rr", "Lr", "steps", "db_t", "db_w")
#: parameters ``ep`` of the estimators
ESTIMATOR_FIELDS = ("use_thermal", "use_deep_bar", "period", "theta_a", "p", "Lm", "f_max",
                    "deep_bar_period")


@jit
def thermal_estimator_flush(xe, ep, tq):
    """Advance the estimator's network over the accumulated time with the averaged inputs
    (:meth:`drive_estimators.im_estimators.ThermalEstimator.flush`)."""
    h = xe[0]
    if h <= 0.0:
        return
    w_s = equivalent_frequency(tq[10], tq[11], xe[3] / h)
    w_r = equivalent_frequency(tq[12], tq[13], xe[4] / h)
    xe[6], xe[7] = thermal_step(xe[6], xe[7], h, xe[1] / h, xe[2] / h, w_s, w_r, xe[5] / h,
                                ep[3], tq)
    xe[11] += 1.0
    xe[0] = xe[1] = xe[2] = xe[3] = xe[4] = xe[5] = 0.0


@jit
def thermal_estimator_step(xe, ep, tq, dt, i_d, i_q, imr, omega_mr, omega_m, Lr):
    """One control period of the thermal estimator fed by the RFOC variables (seed 000 eq.
    (2); :meth:`drive_estimators.im_estimators.ThermalEstimator.step`): the losses
    ``|i_s|^2 = i_d^2 + i_q^2``, ``|i_r|^2 = (Lm/Lr)^2 ((|i_mr| - i_d)^2 + i_q^2)``, the iron
    losses at ``omega_mr`` and the slip ``omega_mr - P omega_m`` and ``|omega_m|`` summed;
    the network steps when its period is full. Returns True when it stepped."""
    k = ep[5] / Lr
    is_sq = i_d * i_d + i_q * i_q
    ird = imr - i_d
    ir_sq = k * k * (ird * ird + i_q * i_q)
    ws = abs(omega_mr)
    wr = abs(omega_mr - ep[4] * omega_m)
    xe[0] += dt
    xe[1] += is_sq * dt
    xe[2] += ir_sq * dt
    xe[3] += (tq[10] * ws + tq[11] * ws * ws) * dt
    xe[4] += (tq[12] * wr + tq[13] * wr * wr) * dt
    xe[5] += abs(omega_m) * dt
    if xe[0] < ep[2] * (1.0 - 1e-9):
        return False
    thermal_estimator_flush(xe, ep, tq)
    return True


@jit
def deep_bar_estimate(omega_r, theta_r, ep, dbp, R, L):
    """``(Rr [ohm], Lr [H])`` of the deep-bar estimator at the slip ``omega_r`` [rad/s]
    clipped to ``f_max`` (:class:`drive_estimators.im_estimators.DeepBarEstimator`)."""
    f = abs(omega_r) / _TWO_PI
    if ep[6] < f:
        f = ep[6]
    Rr, Llr = deep_bar_rotor(f, theta_r, dbp, R, L)
    return Rr, ep[5] + Llr


@jit
def global_estimator_step(xe, ep, tq, dbp, R, L, dt, i_d, i_q, imr, omega_mr, omega_m):
    """One control period of the global estimator of seed 000 Fig. 5
    (:meth:`drive_estimators.im_estimators.GlobalEstimator.step`): the thermal model
    (every ``period``) gives ``Rs(theta_s)`` and, without the deep-bar model, the DC
    ``Rr(theta_r)``; the deep-bar model gives ``Rr, Lr`` at the slip frequency and the
    rotor temperature (every period, or on the window mean with ``deep_bar_period``)."""
    if ep[0] != 0.0:
        if thermal_estimator_step(xe, ep, tq, dt, i_d, i_q, imr, omega_mr, omega_m, xe[10]):
            xe[8] = resistance(tq[0], tq[14], xe[6], tq[16])
            if ep[1] == 0.0:
                xe[9] = resistance(tq[1], tq[15], xe[7], tq[16])
    if ep[1] != 0.0:
        w_r = omega_mr - ep[4] * omega_m
        if ep[7] > 0.0:
            xe[12] += dt
            xe[13] += abs(w_r) * dt
            if xe[12] >= ep[7] * (1.0 - 1e-9):
                xe[9], xe[10] = deep_bar_estimate(xe[13] / xe[12], xe[7], ep, dbp, R, L)
                xe[12] = xe[13] = 0.0
        else:
            xe[9], xe[10] = deep_bar_estimate(w_r, xe[7], ep, dbp, R, L)
