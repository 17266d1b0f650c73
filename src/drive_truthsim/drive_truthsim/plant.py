"""Continuous machine models of the truth simulator, integrated by a fixed-step RK4.

All three models are written on plain Python floats (a 10-20 state ODE is faster that way
than with numpy), as closures over their parameters; ``plant.u`` holds the inputs that are
constant over one integration sub-interval (the PWM-average phase-voltage references and the
load-machine torque command).  Every model carries, besides its physical states, the
quadratures of the input power, copper loss, friction loss, load power, cogging power and of
the applied phase voltages, so that energy balances and interval-average voltages come out
of the same RK4 weights as the states.

Equations
---------
DC machine (Krishnan, *Electric Motor Drives*, eqs. 3.1-3.3)::

    v = R(T_w) i + d(L(i) i)/dt + Ke w,      J dw/dt = Kt i - B w - T_f(w) - T_L

PMSM in the rotor frame, amplitude-invariant Park, d on the magnet, ``w_e = p w``
(Krishnan, *PMSM and BLDC Drives*, ch. 3, extended by position-dependent magnet flux)::

    u_d = R i_d + Ld di_d/dt + w_e dpsi_md/dtheta_e - w_e psi_q
    u_q = R i_q + dpsi_q/dt + w_e dpsi_mq/dtheta_e + w_e psi_d
    psi_d = Ld i_d + psi_md(theta_e),  psi_q = Lq(i_q) i_q + psi_mq(theta_e)
    T_e = 1.5 p (psi_d i_q - psi_q i_d + i_d dpsi_md/dtheta_e + i_q dpsi_mq/dtheta_e)

(the torque is the derivative of the co-energy at constant phase currents).

Induction machine in the stator frame, flux linkages as states, main-flux form (Boldea &
Nasar, *The Induction Machine Handbook*, ch. 13; Vas, *Vector Control of AC Machines*)::

    dpsi_s/dt = u_s - Rs i_s,   dpsi_rk/dt = -R_k i_rk + j w_e psi_rk   (k = 1 [, 2])
    i_s = (psi_s - psi_m)/Lls,  i_rk = (psi_rk - psi_m)/L_k,  i_s + sum_k i_rk = psi_m / Lm(psi_m)
    T_e = 1.5 p (psi_s x i_s)

Mechanics: ``J dw/dt = T_e + T_cog(theta) - B w - T_f(w) - T_L`` with the load machine's
torque ``tau_L dT_L/dt = T_L* - T_L``.  Thermal nodes: see ``effects``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

SQ3 = math.sqrt(3.0)
SQ3_2 = SQ3 / 2.0


def rk4(rhs, x, h):
    """One classical Runge-Kutta step of size ``h`` [s] on the list state ``x``."""
    k1 = rhs(x)
    h2 = 0.5 * h
    k2 = rhs([a + h2 * b for a, b in zip(x, k1)])
    k3 = rhs([a + h2 * b for a, b in zip(x, k2)])
    k4 = rhs([a + h * b for a, b in zip(x, k3)])
    h6 = h / 6.0
    return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def _advance(rhs):
    def advance(x, h, n=1):
        for _ in range(n):
            x = rk4(rhs, x, h)
        return x
    return advance


def _common(tp, laws):
    fr = laws.get("coulomb_friction")
    dt = laws.get("dead_time")
    th = laws.get("thermal_resistance")
    return fr, dt, th


# ----------------------------------------------------------------------------- DC

def make_dc(tp: dict, laws: dict, tau_L: float, T0: float):
    """DC machine with H-bridge average voltage, friction, saturation and thermal network.

    Parameters
    ----------
    tp : dict
        True parameters ``R`` [ohm], ``L`` [H], ``Ke`` [V s/rad], ``Kt`` [N m/A],
        ``J`` [kg m^2], ``B`` [N m s/rad].
    laws : dict
        Effect laws (``simulate.build_laws``); absent keys are off.
    tau_L : float
        Load machine torque time constant [s].
    T0 : float
        Start (= ambient) temperature [degC] at which ``R`` holds.

    Returns
    -------
    types.SimpleNamespace
        ``rhs``, ``advance(x, h, n)``, ``x0``, ``u`` ([v*, T_L*]), indices ``I_W, I_TH, I_TW,
        I_V``, ``phase_currents(x)``, ``torque(x)``, ``n_phase = 1``.

    Notes
    -----
    State: ``[i, w, theta, T_L, T_w, T_fe, E_in, E_cu, E_fr, E_L, int v dt]``.
    """
    R0, L0, Ke, Kt, J, B = tp["R"], tp["L"], tp["Ke"], tp["Kt"], tp["J"], tp["B"]
    fr, dtl, th = _common(tp, laws)
    sat = laws.get("saturation")
    has_fr, has_dt, has_th, has_sat = fr is not None, dtl is not None, th is not None, sat is not None
    if has_fr:
        Tc, dTs, inv_vs, inv_weps = fr["T_c"], fr["T_s"] - fr["T_c"], 1 / fr["v_s"], 1 / fr["w_eps"]
    if has_dt:
        Ve, inv_i0 = dtl["V_e"], 1 / dtl["i0"]
    if has_th:
        alpha, Cw, Gwi, Ci, Gia, Tamb = (th["alpha"], th["C_w"], th["G_wi"], th["C_fe"],
                                         th["G_fa"], th["T_ambient"])
        pfe_h, pfe_e = th["pfe_h"], th["pfe_e"]
    if has_sat:
        a, inv_is2 = sat["a"], 1 / sat["i_s"] ** 2
    invJ, inv_tau = 1 / J, 1 / tau_L
    u = [0.0, 0.0]
    aux = [0.0]

    def rhs(x):
        i = x[0]
        w = x[1]
        TL = x[3]
        v = u[0]
        if has_dt:
            v -= Ve * math.tanh(i * inv_i0)
        R = R0 * (1.0 + alpha * (x[4] - T0)) if has_th else R0
        if has_sat:
            q = i * i * inv_is2
            den = 1.0 + q
            Linc = L0 * (1.0 - a + a * (1.0 - q) / (den * den))
        else:
            Linc = L0
        di = (v - R * i - Ke * w) / Linc
        Tf = B * w
        if has_fr:
            Tf += math.tanh(w * inv_weps) * (Tc + dTs * math.exp(-abs(w) * inv_vs))
        Te = Kt * i
        aux[0] = Te
        dw = (Te - Tf - TL) * invJ
        Pcu = R * i * i
        if has_th:
            q1 = Gwi * (x[4] - x[5])
            dTw = (Pcu - q1) / Cw
            dTf = (q1 + pfe_h * abs(w) + pfe_e * w * w - Gia * (x[5] - Tamb)) / Ci
        else:
            dTw = dTf = 0.0
        return [di, dw, w, (u[1] - TL) * inv_tau, dTw, dTf, v * i, Pcu, Tf * w, TL * w, v]

    def torque(x):
        """Electromagnetic torque [N m]."""
        rhs(x)
        return aux[0]

    return SimpleNamespace(
        rhs=rhs, advance=_advance(rhs), u=u, x0=[0.0, 0.0, 0.0, 0.0, T0, T0, 0, 0, 0, 0, 0.0],
        I_W=1, I_TH=2, I_TW=4, I_V=10, I_E=6, n_phase=1,
        phase_currents=lambda x: (x[0],), torque=torque,
        stored_energy=lambda x: 0.5 * J * x[1] ** 2 + 0.5 * L0 * x[0] ** 2,
        lam_max=(R0 + (Ve / dtl["i0"] if has_dt else 0.0)) / (L0 * (1 - (a if has_sat else 0) * 1.125)),
    )


# --------------------------------------------------------------------------- PMSM

def make_pmsm(tp: dict, laws: dict, tau_L: float, T0: float):
    """PMSM (rotor frame) with magnet flux harmonics, q-axis saturation, cogging, friction,
    inverter dead time and thermal network.

    Parameters
    ----------
    tp : dict
        True ``R`` [ohm], ``Ld``, ``Lq`` [H], ``psi_pm`` [Wb], ``p``, ``J`` [kg m^2],
        ``B`` [N m s/rad].
    laws, tau_L, T0
        As for ``make_dc``.

    Returns
    -------
    types.SimpleNamespace
        As ``make_dc``; ``u = [va*, vb*, vc*, T_L*]`` phase-to-neutral average references.

    Notes
    -----
    State: ``[i_d, i_q, w, theta_m, T_L, T_w, T_fe, E_in, E_cu, E_fr, E_L, E_cog,
    int va dt, int vb dt, int vc dt]``.
    """
    R0, Ld, Lq0, psi, p, J, B = (tp["R"], tp["Ld"], tp["Lq"], tp["psi_pm"], int(tp["p"]),
                                 tp["J"], tp["B"])
    fr, dtl, th = _common(tp, laws)
    sat = laws.get("saturation")
    fh = laws.get("flux_harmonics")
    cog = laws.get("cogging")
    has_fr, has_dt, has_th = fr is not None, dtl is not None, th is not None
    has_sat, has_fh, has_cog = sat is not None, fh is not None, cog is not None
    if has_fr:
        Tc, dTs, inv_vs, inv_weps = fr["T_c"], fr["T_s"] - fr["T_c"], 1 / fr["v_s"], 1 / fr["w_eps"]
    if has_dt:
        Ve, inv_i0 = dtl["V_e"], 1 / dtl["i0"]
    if has_th:
        alpha, Cw, Gwi, Ci, Gia, Tamb = (th["alpha"], th["C_w"], th["G_wi"], th["C_fe"],
                                         th["G_fa"], th["T_ambient"])
        pfe_h, pfe_e = th["pfe_h"], th["pfe_e"]
    if has_sat:
        a, inv_is2 = sat["a"], 1 / sat["i_s"] ** 2
    if has_fh:
        p5, p7, ph5, ph7 = fh["psi5"], fh["psi7"], fh["phi5"], fh["phi7"]
    if has_cog:
        cg = list(zip(cog["orders"], cog["amplitudes_Nm"], cog["phases_rad"]))
    invJ, inv_tau = 1 / J, 1 / tau_L
    u = [0.0, 0.0, 0.0, 0.0]
    k15p = 1.5 * p
    aux = [0.0, 0.0]

    def rhs(x):
        id_ = x[0]
        iq = x[1]
        w = x[2]
        thm = x[3]
        TL = x[4]
        the = p * thm
        c = math.cos(the)
        s = math.sin(the)
        va = u[0]
        vb = u[1]
        vc = u[2]
        if has_dt:
            ial = id_ * c - iq * s
            ibe = id_ * s + iq * c
            ea = -Ve * math.tanh(ial * inv_i0)
            eb = -Ve * math.tanh((-0.5 * ial + SQ3_2 * ibe) * inv_i0)
            ec = -Ve * math.tanh((-0.5 * ial - SQ3_2 * ibe) * inv_i0)
            m = (ea + eb + ec) / 3.0
            va += ea - m
            vb += eb - m
            vc += ec - m
        val = (2.0 * va - vb - vc) / 3.0
        vbe = (vb - vc) / SQ3
        vd = val * c + vbe * s
        vq = -val * s + vbe * c
        R = R0 * (1.0 + alpha * (x[5] - T0)) if has_th else R0
        if has_fh:
            a5 = 6.0 * the + ph5
            a7 = 6.0 * the + ph7
            c5, s5, c7, s7 = math.cos(a5), math.sin(a5), math.cos(a7), math.sin(a7)
            pmd = psi + p5 * c5 + p7 * c7
            pmq = -p5 * s5 + p7 * s7
            dpmd = -6.0 * (p5 * s5 + p7 * s7)
            dpmq = 6.0 * (p7 * c7 - p5 * c5)
        else:
            pmd = psi
            pmq = dpmd = dpmq = 0.0
        if has_sat:
            q = iq * iq * inv_is2
            den = 1.0 + q
            Lqs = Lq0 * (1.0 - a + a / den)
            Lqi = Lq0 * (1.0 - a + a * (1.0 - q) / (den * den))
        else:
            Lqs = Lqi = Lq0
        we = p * w
        psd = Ld * id_ + pmd
        psq = Lqs * iq + pmq
        did = (vd - R * id_ + we * psq - we * dpmd) / Ld
        diq = (vq - R * iq - we * psd - we * dpmq) / Lqi
        Te = k15p * (psd * iq - psq * id_ + id_ * dpmd + iq * dpmq)
        Tcog = 0.0
        if has_cog:
            for k, A, ph in cg:
                Tcog += A * math.sin(k * thm + ph)
        aux[0] = Te
        aux[1] = Tcog
        Tf = B * w
        if has_fr:
            Tf += math.tanh(w * inv_weps) * (Tc + dTs * math.exp(-abs(w) * inv_vs))
        dw = (Te + Tcog - Tf - TL) * invJ
        Pcu = 1.5 * R * (id_ * id_ + iq * iq)
        if has_th:
            q1 = Gwi * (x[5] - x[6])
            dTw = (Pcu - q1) / Cw
            dTf = (q1 + pfe_h * abs(we) + pfe_e * we * we - Gia * (x[6] - Tamb)) / Ci
        else:
            dTw = dTf = 0.0
        return [did, diq, dw, w, (u[3] - TL) * inv_tau, dTw, dTf, 1.5 * (vd * id_ + vq * iq),
                Pcu, Tf * w, TL * w, -Tcog * w, va, vb, vc]

    def phase_currents(x):
        the = p * x[3]
        c, s = math.cos(the), math.sin(the)
        ial = x[0] * c - x[1] * s
        ibe = x[0] * s + x[1] * c
        return (ial, -0.5 * ial + SQ3_2 * ibe, -0.5 * ial - SQ3_2 * ibe)

    def torque(x):
        """Electromagnetic torque [N m] (without cogging)."""
        rhs(x)
        return aux[0]

    def cogging(x):
        """Cogging torque [N m]."""
        rhs(x)
        return aux[1]

    def stored_energy(x):
        return 0.5 * J * x[2] ** 2 + 0.75 * (Ld * x[0] ** 2 + Lq0 * x[1] ** 2)

    lam = (R0 + (Ve / dtl["i0"] if has_dt else 0.0)) / min(Ld, Lq0 * (1 - (a if has_sat else 0) * 1.125))
    return SimpleNamespace(
        rhs=rhs, advance=_advance(rhs), u=u,
        x0=[0.0, 0.0, 0.0, 0.0, 0.0, T0, T0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0],
        I_W=2, I_TH=3, I_TW=5, I_V=12, I_E=7, n_phase=3, p=p,
        phase_currents=phase_currents, torque=torque, cogging=cogging,
        stored_energy=stored_energy, lam_max=lam,
    )


# ----------------------------------------------------------------------------- IM

def make_im(tp: dict, laws: dict, tau_L: float, T0: float):
    """Induction machine (stator frame, flux-linkage states) with main-flux saturation,
    an optional second rotor loop (deep bar), friction, dead time and a three-node thermal
    network (stator winding, rotor cage, stator iron).

    Parameters
    ----------
    tp : dict
        True ``Rs``, ``Rr`` [ohm], ``Lls``, ``Llr``, ``Lm`` [H], ``p``, ``J``, ``B``.
    laws, tau_L, T0
        As for ``make_dc``; ``laws['deep_bar']`` replaces ``(Rr, Llr)`` by the ladder
        ``(R1, L1) || (R2, L2)``.

    Returns
    -------
    types.SimpleNamespace
        As ``make_dc``; ``u = [va*, vb*, vc*, T_L*]``; ``currents(x)`` returns
        ``(i_s_alpha, i_s_beta, psi_m_alpha, psi_m_beta)``.

    Notes
    -----
    State: ``[psi_sa, psi_sb, psi_r1a, psi_r1b, psi_r2a, psi_r2b, w, theta_m, T_L, T_s, T_r,
    T_fe, E_in, E_cu, E_fr, E_L, int va dt, int vb dt, int vc dt]``.
    """
    Rs0, Lls, Lm0, p, J, B = tp["Rs"], tp["Lls"], tp["Lm"], int(tp["p"]), tp["J"], tp["B"]
    fr, dtl, th = _common(tp, laws)
    sat = laws.get("saturation")
    db = laws.get("deep_bar")
    has_fr, has_dt, has_th = fr is not None, dtl is not None, th is not None
    has_sat, has_db = sat is not None, db is not None
    if has_db:
        R10, L1, R20, L2 = db["R1"], db["L1"], db["R2"], db["L2"]
        iL2 = 1.0 / L2
    else:
        R10, L1, R20, L2 = tp["Rr"], tp["Llr"], 0.0, 1.0
        iL2 = 0.0
    iLls, iL1 = 1.0 / Lls, 1.0 / L1
    G = iLls + iL1 + iL2
    Klin = 1.0 / (G + 1.0 / Lm0)
    if has_fr:
        Tc, dTs, inv_vs, inv_weps = fr["T_c"], fr["T_s"] - fr["T_c"], 1 / fr["v_s"], 1 / fr["w_eps"]
    if has_dt:
        Ve, inv_i0 = dtl["V_e"], 1 / dtl["i0"]
    if has_th:
        alpha, Cw, Gwi, Ci, Gia, Tamb = (th["alpha"], th["C_w"], th["G_wi"], th["C_fe"],
                                         th["G_fa"], th["T_ambient"])
        Cr, Gri = th["C_r"], th["G_rf"]
        pfe_h, pfe_e, psi_r = th["pfe_h"], th["pfe_e"], th["psi_ref"]
    if has_sat:
        inv_ps4 = 1.0 / sat["psi_sat"] ** 4
        G0 = G + 1.0 / Lm0
        c5 = inv_ps4 / Lm0
    guess = [0.0]
    invJ, inv_tau = 1 / J, 1 / tau_L
    u = [0.0, 0.0, 0.0, 0.0]
    k15p = 1.5 * p
    aux = [0.0]

    def main_flux(x):
        sa = x[0] * iLls + x[2] * iL1 + x[4] * iL2
        sb = x[1] * iLls + x[3] * iL1 + x[5] * iL2
        if not has_sat:
            return sa * Klin, sb * Klin
        r = math.hypot(sa, sb)
        if r == 0.0:
            return 0.0, 0.0
        m = guess[0]
        if m <= 0.0 or m * G0 > r:
            m = r / G0
        for _ in range(20):  # Newton on m G0 + c5 m^5 = r (monotonic, convex)
            m2 = m * m
            f = m * (G0 + c5 * m2 * m2) - r
            dm = f / (G0 + 5.0 * c5 * m2 * m2)
            m -= dm
            if abs(dm) <= 1e-13 * (m + 1e-30):
                break
        guess[0] = m
        k = m / r
        return sa * k, sb * k

    def rhs(x):
        ma, mb = main_flux(x)
        isa = (x[0] - ma) * iLls
        isb = (x[1] - mb) * iLls
        i1a = (x[2] - ma) * iL1
        i1b = (x[3] - mb) * iL1
        w = x[6]
        TL = x[8]
        va = u[0]
        vb = u[1]
        vc = u[2]
        if has_dt:
            ea = -Ve * math.tanh(isa * inv_i0)
            eb = -Ve * math.tanh((-0.5 * isa + SQ3_2 * isb) * inv_i0)
            ec = -Ve * math.tanh((-0.5 * isa - SQ3_2 * isb) * inv_i0)
            m = (ea + eb + ec) / 3.0
            va += ea - m
            vb += eb - m
            vc += ec - m
        val = (2.0 * va - vb - vc) / 3.0
        vbe = (vb - vc) / SQ3
        if has_th:
            Rs = Rs0 * (1.0 + alpha * (x[9] - T0))
            kr = 1.0 + alpha * (x[10] - T0)
        else:
            Rs = Rs0
            kr = 1.0
        R1 = R10 * kr
        we = p * w
        d0 = val - Rs * isa
        d1 = vbe - Rs * isb
        d2 = -R1 * i1a - we * x[3]
        d3 = -R1 * i1b + we * x[2]
        Pcr = R1 * (i1a * i1a + i1b * i1b)
        if has_db:
            R2 = R20 * kr
            i2a = (x[4] - ma) * iL2
            i2b = (x[5] - mb) * iL2
            d4 = -R2 * i2a - we * x[5]
            d5 = -R2 * i2b + we * x[4]
            Pcr += R2 * (i2a * i2a + i2b * i2b)
        else:
            d4 = d5 = 0.0
        Te = k15p * (x[0] * isb - x[1] * isa)
        aux[0] = Te
        Tf = B * w
        if has_fr:
            Tf += math.tanh(w * inv_weps) * (Tc + dTs * math.exp(-abs(w) * inv_vs))
        dw = (Te - Tf - TL) * invJ
        Pcs = 1.5 * Rs * (isa * isa + isb * isb)
        Pcr *= 1.5
        if has_th:
            q1 = Gwi * (x[9] - x[11])
            q2 = Gri * (x[10] - x[11])
            fw = abs(we)
            rat = (x[0] * x[0] + x[1] * x[1]) / (psi_r * psi_r)
            pfe = rat * (pfe_h * fw + pfe_e * fw * fw)
            dTs_ = (Pcs - q1) / Cw
            dTr = (Pcr - q2) / Cr
            dTf = (q1 + q2 + pfe - Gia * (x[11] - Tamb)) / Ci
        else:
            dTs_ = dTr = dTf = 0.0
        return [d0, d1, d2, d3, d4, d5, dw, w, (u[3] - TL) * inv_tau, dTs_, dTr, dTf,
                1.5 * (val * isa + vbe * isb), Pcs + Pcr, Tf * w, TL * w, va, vb, vc]

    def currents(x):
        ma, mb = main_flux(x)
        return (x[0] - ma) * iLls, (x[1] - mb) * iLls, ma, mb

    def phase_currents(x):
        isa, isb, _, _ = currents(x)
        return (isa, -0.5 * isa + SQ3_2 * isb, -0.5 * isa - SQ3_2 * isb)

    def torque(x):
        """Electromagnetic torque [N m]."""
        rhs(x)
        return aux[0]

    def stored_energy(x):
        ma, mb = main_flux(x)
        isa, isb = (x[0] - ma) * iLls, (x[1] - mb) * iLls
        i1a, i1b = (x[2] - ma) * iL1, (x[3] - mb) * iL1
        e = 0.5 * Lls * (isa ** 2 + isb ** 2) + 0.5 * L1 * (i1a ** 2 + i1b ** 2)
        if has_db:
            e += 0.5 * L2 * (((x[4] - ma) * iL2) ** 2 + ((x[5] - mb) * iL2) ** 2)
        e += 0.5 * (ma ** 2 + mb ** 2) / Lm0
        return 0.5 * J * x[6] ** 2 + 1.5 * e

    # largest electrical eigenvalue at standstill (alpha and beta decouple): d psi/dt = -R C psi
    Ls = [Lls, L1] + ([L2] if has_db else [])
    Rv = [Rs0, R10] + ([R20] if has_db else [])
    n = len(Ls)
    Lmat = np.full((n, n), Lm0 * (1 - (0.3 if has_sat else 0.0))) + np.diag(Ls)
    A = -np.diag(Rv) @ np.linalg.inv(Lmat)
    lam = float(np.max(np.abs(np.linalg.eigvals(A)))) + (Ve / dtl["i0"] / Lls if has_dt else 0.0)
    return SimpleNamespace(
        rhs=rhs, advance=_advance(rhs), u=u,
        x0=[0.0] * 6 + [0.0, 0.0, 0.0, T0, T0, T0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        I_W=6, I_TH=7, I_TW=9, I_V=16, I_E=12, n_phase=3, p=p,
        phase_currents=phase_currents, currents=currents, stored_energy=stored_energy,
        torque=torque,
        lam_max=lam, guess=guess,
    )
