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
  estimator's deep-bar model).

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
