"""The load-torque adaptation loop of the sensorless IRFOC, linearised (seed 000 §II, Fig. 2).

The real motor and the simulated motor receive the *same* voltage, so to first order the
voltage (and with it the speed and current PIs) cancels from their difference
``e = x_real - x_sim``: the mismatch obeys the linearised voltage-fed machine,

.. math:: \\dot e = A e + B (T_L - \\hat T_L), \\qquad y = i_q^{meas} - i_q^{sim} = C e,

with ``A`` the Jacobian of the T circuit plus mechanics (stator and rotor flux linkages in a
frame synchronous with the operating point's rotor flux, and the speed), ``B`` the load-torque
input and ``C`` the q current. The adaptation ``T_L_est = PI(y)`` closes the loop
``L(s) = PI(s) G(s)``, ``G = C (sI - A)^{-1} B``, independent of the speed loop. ``G`` has
the voltage-fed machine's electromechanical mode (on the AEG 1 kW set at 1000 r/min about
``-11 +- 95j`` rad/s, damping 0.1), where its gain peaks and its phase passes -90 deg; above
it the gain falls at 40 dB/decade. A PI cannot put the closed-loop poles beyond that mode
without undamping it, so the mismatch speed ``e_omega`` after a sudden load step peaks at
about 13-15 r/min per N m whatever PI gains (``docs/irfoc.md``). :func:`mismatch_step`
computes that peak for given gains with the control period's zero-order hold. A lead filter
ahead of the PI gives the phase to cross 2.5x above the mode: 3.3-4.2 r/min per N m
(``IRFOCConfig.for_machine``, ``load_design="lead"``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from drive_core.machines import InductionMachineParams


def _rhs(p: InductionMachineParams, x, u, T_L, w_e, Rs, Rr):
    psd, psq, prd, prq, w = x
    det = p.Ls * p.Lr - p.Lm ** 2
    isd, isq = (p.Lr * psd - p.Lm * prd) / det, (p.Lr * psq - p.Lm * prq) / det
    ird, irq = (p.Ls * prd - p.Lm * psd) / det, (p.Ls * prq - p.Lm * psq) / det
    w_s = w_e - p.p * w
    T_e = 1.5 * p.p * (psd * isq - psq * isd)
    return np.array([u[0] - Rs * isd + w_e * psq, u[1] - Rs * isq - w_e * psd,
                     -Rr * ird + w_s * prq, -Rr * irq - w_s * prd,
                     (T_e - p.B * w - p.T_coulomb - T_L) / p.J]), isq


def mismatch_dynamics(params: InductionMachineParams, omega_m: float, T_L: float, imr: float,
                      Rs: float | None = None, Rr: float | None = None):
    """``(A, B, C)`` of the real-minus-simulated motor mismatch at an RFOC operating point.

    Parameters
    ----------
    params : InductionMachineParams
        Machine (``Rs``, ``Rr`` overridable, e.g. hot).
    omega_m : float
        Speed [rad/s], > 0 (sliding friction).
    T_L : float
        Load torque [N m].
    imr : float
        ``|i_mr|`` [A] (rotor flux ``Lm |i_mr|``).

    Returns
    -------
    A : (5, 5) ndarray
        States ``(psi_sd, psi_sq, psi_rd, psi_rq, omega_m)`` [V s, rad/s].
    B : (5,) ndarray
        Input ``T_L - T_L_est`` [N m].
    C : (5,) ndarray
        Output ``i_q`` [A].
    """
    p = params
    Rs = p.Rs if Rs is None else Rs
    Rr = p.Rr if Rr is None else Rr
    Kt = 1.5 * p.p * p.Lm ** 2 / p.Lr
    i_q = (T_L + p.B * omega_m + p.T_coulomb) / (Kt * imr)
    w_e = p.p * omega_m + i_q * Rr / (p.Lr * imr)                     # (1d)
    psi_rd = p.Lm * imr
    i_rd, i_rq = 0.0, -p.Lm * i_q / p.Lr
    x0 = np.array([p.Ls * imr + p.Lm * i_rd, p.Ls * i_q + p.Lm * i_rq, psi_rd, 0.0, omega_m])
    u0 = np.array([Rs * imr - w_e * x0[1], Rs * i_q + w_e * x0[0]])
    h = 1e-6
    A, C = np.zeros((5, 5)), np.zeros(5)
    for j in range(5):
        dx = np.zeros(5)
        dx[j] = h
        fp, yp = _rhs(p, x0 + dx, u0, T_L, w_e, Rs, Rr)
        fm, ym = _rhs(p, x0 - dx, u0, T_L, w_e, Rs, Rr)
        A[:, j], C[j] = (fp - fm) / (2 * h), (yp - ym) / (2 * h)
    B = (_rhs(p, x0, u0, T_L + h, w_e, Rs, Rr)[0] - _rhs(p, x0, u0, T_L - h, w_e, Rs, Rr)[0]) / (2 * h)
    return A, B, C


def mismatch_step(A, B, C, Kp: float, Ki: float, dt: float, T: float = 0.3,
                  wz: float = 0.0, wp: float = 0.0):
    """Response to a unit load step of the mismatch under the adaptation controller.

    ``T_L_est = PI(lead(y))``, ``PI = Kp + Ki/s``, ``lead = (1 + s/wz)/(1 + s/wp)`` (none when
    ``wz`` = 0), discrete with the control period ``dt`` exactly as
    :class:`~drive_control.irfoc.SimulatedMotor` runs it (Tustin lead, forward-Euler integral,
    ``T_L_est`` computed from ``y(t_k)`` and held over the period).

    Returns
    -------
    dict
        ``peak_e_omega`` [rad/s per N m], ``T_L_est`` (array) and ``poles`` (closed loop,
        continuous-equivalent ``log(z)/dt`` [1/s], sorted by real part).
    """
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, B
    E = expm(M * dt)
    Ad, Bd = E[:n, :n], E[:n, n]
    if wz:
        cz, cp = 2.0 / (dt * wz), 2.0 / (dt * wp)
        b0, b1, a1 = (1 + cz) / (1 + cp), (1 - cz) / (1 + cp), (1 - cp) / (1 + cp)
    else:
        b0, b1, a1 = 1.0, 0.0, 0.0
    # closed loop on x = [e (n), z_int, y_prev, lead_prev]:
    #   lead = b0 C e + b1 y_prev - a1 lead_prev;  T = Kp lead + Ki z_int
    #   e+ = Ad e + Bd (T_L - T);  z_int+ = z_int + dt lead;  y_prev+ = C e;  lead_prev+ = lead
    lead_row = np.r_[b0 * C, 0.0, b1, -a1]
    T_row = Kp * lead_row + np.r_[np.zeros(n), Ki, 0.0, 0.0]
    Mc = np.zeros((n + 3, n + 3))
    Mc[:n, :] = -np.outer(Bd, T_row)
    Mc[:n, :n] += Ad
    Mc[n, :] = dt * lead_row
    Mc[n, n] += 1.0
    Mc[n + 1, :n] = C
    Mc[n + 2, :] = lead_row
    Bc = np.r_[Bd, 0.0, 0.0, 0.0]
    z = np.linalg.eigvals(Mc).astype(complex)
    z = z[np.abs(z) > math.exp(-0.9 * math.pi)]           # drop the z = 0 delay states
    poles = np.log(z) / dt
    x = np.zeros(n + 3)
    peak, T_est = 0.0, []
    for _ in range(int(round(T / dt))):
        T_est.append(T_row @ x)
        x = Mc @ x + Bc
        peak = max(peak, abs(x[4]))
    return {"peak_e_omega": peak, "T_L_est": np.array(T_est), "poles": poles[np.argsort(poles.real)]}
