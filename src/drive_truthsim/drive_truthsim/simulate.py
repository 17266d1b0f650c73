"""Closed-loop simulation of one truth case: resolve the case into truth, laws and drive,
then run the sampled drive against the continuous machine.

Timing of one control period ``k`` (``t_k = k Tc``):

1. sample: phase currents at ``t_k`` (ADC, optional filter), encoder at ``t_k - lambda Tc``
   (linear interpolation between the half-period integration nodes), filtered speed;
2. control: voltage references ``v_k`` from that sample;
3. apply: the period is integrated in two halves (each ``n_sub`` RK4 steps); the half
   starting at ``t_k + h Tc/2`` (``h`` = 0, 1) applies the newest reference ``v_j`` with
   ``j + d <= k + h/2`` - i.e. ``d = 0``: ``v_k, v_k``; ``0.5``: ``v_{k-1}, v_k``;
   ``1``: ``v_{k-1}, v_{k-1}``; ``1.5``: ``v_{k-2}, v_{k-1}`` (references before ``k = 0``
   are 0).  The applied phase voltage adds the inverter law (dead time) to the reference;
   its interval average over ``[t_k, t_k + Tc)`` is the logged ``va``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from . import drive, effects, params, plant as plant_mod, profiles

T_START = {"dc": 0.2, "pmsm": 0.2, "induction": 0.4}


def _sig(x, n=4):
    """Round to ``n`` significant digits (data-sheet style)."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(f"{x:.{n}g}")


def nominal_parameters(vd: dict) -> dict:
    """Data-sheet parameters of a variant (4 significant digits; ``p``, ``Ns`` integers)."""
    out = {}
    for k, v in vd["params"].items():
        out[k] = int(v) if k in ("p", "Ns") else _sig(v)
    return out


def build_truth(case: dict, rng: np.random.Generator):
    """True parameters and effect laws of a case.

    Parameters
    ----------
    case : dict
        Completed case (``cases.complete_case``).
    rng : numpy.random.Generator
        Truth stream.

    Returns
    -------
    tuple
        ``(vd, nominal, true, laws, effects_truth)``: variant data, nominal parameters,
        true parameters, the laws the plant uses, and the effect report for the truth file
        (``thermal_resistance`` is completed after the profile is known).
    """
    machine = case["machine"]
    vd = params.variant_data(case["variant"])
    nom = nominal_parameters(vd)
    true = params.draw_truth(rng, vd["params"], machine)
    r = vd["rated"]
    Ipk = r["I"] * (math.sqrt(2.0) if machine == "induction" else 1.0)
    laws, rep = {}, {}
    Tc = case["control_period"]
    h_half = Tc / 2
    eff = case["effects"]
    if "inertia_error" in eff:
        true["J"] = nom["J"] * (1.0 + eff["inertia_error"]["relative"])
        rep["inertia_error"] = dict(relative=true["J"] / nom["J"] - 1.0, J_true=true["J"],
                                    J_nominal=nom["J"], law="J_true = J_nominal (1 + relative)")
    if "back_emf_error" in eff:
        key = "Ke" if machine == "dc" else "psi_pm"
        true[key] = nom[key] * (1.0 + eff["back_emf_error"]["relative"])
        if machine == "dc":
            true["Kt"] = true["Ke"]
        rep["back_emf_error"] = dict(relative=true[key] / nom[key] - 1.0, parameter=key,
                                     true=true[key], nominal=nom[key],
                                     law=f"{key}_true = {key}_nominal (1 + relative)"
                                     + (" (Kt = Ke)" if machine == "dc" else ""))
    if "viscous_friction" in eff:
        true["B"] = true["B"] + eff["viscous_friction"]["dB_extra"]
        rep["viscous_friction"] = dict(dB=true["B"] - nom["B"],
                                       dB_extra=eff["viscous_friction"]["dB_extra"],
                                       B_true=true["B"], B_nominal=nom["B"],
                                       law="T = B_true w; dB = B_true - B_nominal "
                                           "(tolerance draw plus the extra)")
    if "coulomb_friction" in eff:
        e = eff["coulomb_friction"]
        w_eps = max(2.0 * e["T_static"] * h_half / true["J"], 1e-4 * r["omega"] * 0.01)
        laws["coulomb_friction"] = dict(T_c=e["dT_c"], T_s=e["T_static"], v_s=e["v_stribeck"],
                                        w_eps=w_eps)
        rep["coulomb_friction"] = dict(dT_c=e["dT_c"], T_static=e["T_static"],
                                       v_stribeck=e["v_stribeck"], w_eps=w_eps,
                                       law="T_f = tanh(w/w_eps) [T_c + (T_s - T_c) exp(-|w|/v_s)]")
    if "dead_time" in eff:
        e = eff["dead_time"]
        V_e = e["dead_time_s"] * vd["converter"]["V_dc"] * vd["converter"]["f_pwm"]
        i0 = e["i0_rel"] * Ipk
        laws["dead_time"] = dict(V_e=V_e, i0=i0)
        rep["dead_time"] = dict(dead_time_s=e["dead_time_s"], V_e=V_e, i0_A=i0,
                                V_dc=vd["converter"]["V_dc"], f_pwm=vd["converter"]["f_pwm"],
                                law=("v_applied = v_ref - V_e tanh(i/i0) (armature)"
                                     if machine == "dc" else
                                     "per leg e_x = -V_e tanh(i_x/i0); v_x = v_x_ref + e_x - "
                                     "mean(e_a, e_b, e_c)"))
    if "saturation" in eff:
        e = eff["saturation"]
        if machine == "induction":
            psi_m_r = true["Lm"] * vd["id_rated"]
            ps = effects.im_psi_sat(e["L_drop_at_rated"], psi_m_r)
            laws["saturation"] = dict(psi_sat=ps)
            rep["saturation"] = dict(psi_sat_Wb=ps, L_drop_at_rated=e["L_drop_at_rated"],
                                     psi_m_rated_Wb=psi_m_r, inductance="Lm",
                                     law="Lm(psi_m) = Lm0 / (1 + (|psi_m|/psi_sat)^4); "
                                         "L_drop_at_rated at the rated magnetising flux")
        else:
            i_s = effects.saturation_is(e["a"], e["L_drop_at_rated"], Ipk)
            laws["saturation"] = dict(a=e["a"], i_s=i_s)
            rep["saturation"] = dict(
                a=e["a"], i_s_A=i_s, L_drop_at_rated=e["L_drop_at_rated"],
                L_drop_incremental_at_rated=effects.saturation_incremental_drop(e["a"], i_s, Ipk),
                at_current_A=Ipk, inductance="L" if machine == "dc" else "Lq",
                law="L(i) = L0 [1 - a + a/(1 + (i/i_s)^2)] (secant: psi = L(i) i); "
                    "L_drop_at_rated is the secant drop")
    if "cogging" in eff:
        k0 = math.lcm(int(nom["Ns"]), 2 * int(nom["p"]))
        terms = effects.cogging_terms(rng, k0, eff["cogging"]["peak_rel"] * r["T"])
        laws["cogging"] = terms
        rep["cogging"] = dict(terms, law="T_cog = sum A_m sin(k_m theta_m + phi_m), "
                                        "k_m = m lcm(Ns, 2p), torque accelerating +theta")
    if "flux_harmonics" in eff:
        e = eff["flux_harmonics"]
        psi = true["psi_pm"]
        p5, p7 = e["psi5_rel"] * psi, e["psi7_rel"] * psi
        f5, f7 = (float(x) for x in rng.uniform(0, 2 * math.pi, 2))
        laws["flux_harmonics"] = dict(psi5=p5, psi7=p7, phi5=f5, phi7=f7)
        z5, z7 = p5 * np.exp(1j * f5), p7 * np.exp(1j * f7)
        rep["flux_harmonics"] = dict(
            psi5_Wb=p5, psi7_Wb=p7, phi5_rad=f5, phi7_rad=f7,
            Psi_q6=float(abs(7 * z7 - 5 * z5)), Psi_d6=float(abs(7 * z7 + 5 * z5)),
            psi_md6_Wb=float(abs(z5 + z7)), psi_mq6_Wb=float(abs(z7 - z5)),
            law="psi_a = psi_pm cos t + psi5 cos(5t + phi5) + psi7 cos(7t + phi7), t = p theta_m; "
                "dq: psi_m = psi_pm + psi5 e^{-j(6t+phi5)} + psi7 e^{j(6t+phi7)}; Psi_q6, Psi_d6: "
                "6th-harmonic amplitudes of the EMF fluxes (back-EMF/w_e) Psi_q = psi_md + "
                "dpsi_mq/dt, Psi_d = dpsi_md/dt - psi_mq; psi_md6/psi_mq6: of the flux linkages")
    if "deep_bar" in eff:
        dc = effects.double_cage(true["Rr"], true["Llr"], eff["deep_bar"]["rise_50Hz"])
        laws["deep_bar"] = dc
        rep["deep_bar"] = dict(share_R=dc["share_R"], rise_50Hz=dc["table"][-1]["R_eq"] / true["Rr"] - 1,
                               R1=dc["R1"], L1=dc["L1"], R2=dc["R2"], L2=dc["L2"], table=dc["table"],
                               law="rotor = two loops (R1 + s L1) || (R2 + s L2) on the main flux; "
                                   "R_eq(0) = Rr, L_eq(0) = Llr; share_R = 1 - R_eq(0)/R_eq(50 Hz)")
    for name in ("current_sensor_offset", "current_sensor_gain"):
        if name in eff:
            rep[name] = dict(eff[name], law=("reading = gain i + offset on the named phase"
                                             if machine != "dc" else
                                             "reading = gain i + offset (armature sensor)"))
    return vd, nom, true, laws, rep


def design_thermal(case, vd, nom, t, w_ref, TL, g, target, tau_w, tau_fe):
    """Thermal network sized so that the estimated winding rise over the run is ``target``.

    The copper loss is estimated by a reduced rigid-shaft model under the designed speed PI
    with its current limit (``J dw/dt = K_T i - B w - T_L``, nominal parameters), and the
    winding resistance rising with the estimated temperature; every capacity and conductance
    scales with ``C_w``, which is found by a fixed-point iteration.

    Returns
    -------
    dict
        Network for ``plant`` (``C_w, G_wi, C_fe, G_fa``; IM ``C_r, G_rf``; iron-loss
        coefficients) and the estimate.
    """
    machine = case["machine"]
    r = vd["rated"]
    dt = t[1] - t[0]
    Kp, KiT, Imax, KT = g["Kp_w"], g["Ki_w"] * dt, g["I_max"], g["K_T"]
    J, B = nom["J"], nom["B"]
    w = I = 0.0
    wl, il = w_ref.tolist(), TL.tolist()
    ia = np.empty(len(wl))
    wa = np.empty(len(wl))
    for k in range(len(wl)):
        e = wl[k] - w
        iu = Kp * e + I
        i = Imax if iu > Imax else -Imax if iu < -Imax else iu
        if i == iu or iu * e < 0:
            I += KiT * e
        w += dt * (KT * i - B * w - il[k]) / J
        ia[k] = i
        wa[k] = w
    P_fe_r = 0.02 * r["P"]
    if machine == "dc":
        R, Pcu0 = nom["R"], nom["R"] * ia ** 2
        wn, wx = r["omega"], np.abs(wa)
    elif machine == "pmsm":
        R, Pcu0 = nom["R"], 1.5 * nom["R"] * ia ** 2
        wn, wx = nom["p"] * r["omega"], np.abs(nom["p"] * wa)
    else:
        Lr = nom["Lm"] + nom["Llr"]
        idr = vd["id_rated"] * case["drive"].get("flux_ratio", 1.0)
        Pcu0 = 1.5 * nom["Rs"] * (ia ** 2 + idr ** 2)
        P_rotor = 1.5 * nom["Rr"] * (nom["Lm"] / Lr) ** 2 * ia ** 2
        wn, wx = nom["p"] * r["omega"], np.abs(nom["p"] * wa)
    pfe_h, pfe_e = 0.5 * P_fe_r / wn, 0.5 * P_fe_r / wn ** 2
    Pfe = pfe_h * wx + pfe_e * wx ** 2
    if machine == "induction":   # the rotor node passes its loss on to the iron
        Pfe = Pfe + P_rotor
    step = max(1, int(round(2e-3 / dt)))
    P_s, Pfe_s = Pcu0[::step], Pfe[::step]
    h = dt * step
    scale = float(np.mean(Pcu0)) * t[-1] / target + 1e-12   # adiabatic first guess
    for _ in range(30):
        Cw, Cfe = scale, 4.0 * scale
        Gwi, Gfa = Cw / tau_w, Cfe / tau_fe
        Tw = Tf = 0.0
        for Pc, Pf in zip(P_s.tolist(), Pfe_s.tolist()):
            Pc *= 1.0 + effects.ALPHA_CU * Tw
            q1 = Gwi * (Tw - Tf)
            Tw += h * (Pc - q1) / Cw
            Tf += h * (q1 + Pf - Gfa * Tf) / Cfe
        ratio = Tw / target
        scale *= ratio ** 0.8
        if abs(ratio - 1.0) < 1e-3:
            break
    out = dict(alpha=effects.ALPHA_CU, C_w=scale, G_wi=scale / tau_w, C_fe=4 * scale,
               G_fa=4 * scale / tau_fe, pfe_h=pfe_h, pfe_e=pfe_e, T_ambient=vd["T_ambient"],
               estimated_Pcu_mean_W=float(np.mean(Pcu0)), tau_winding_s=tau_w, tau_iron_s=tau_fe)
    if machine == "induction":
        out.update(C_r=scale, G_rf=scale / tau_w, psi_ref=nom["Lm"] * vd["id_rated"]
                   * (nom["Lls"] + nom["Lm"]) / nom["Lm"])
    return out


def setup(case: dict) -> SimpleNamespace:
    """Resolve a completed case into everything the loop needs (deterministic)."""
    ss = np.random.SeedSequence(int(case["seed"]))
    r_truth, r_prof, r_noise, r_log = (np.random.default_rng(s) for s in ss.spawn(4))
    machine = case["machine"]
    vd, nom, true, laws, rep = build_truth(case, r_truth)
    rated = vd["rated"]
    Tc = case["control_period"]
    N = int(round(case["duration"] / Tc))
    t = np.arange(N) * Tc
    sen = case["sensors"]
    drv = case["drive"]
    d = float(case["voltage_ref_delay"])
    # excitation
    kind = case["profile"]
    heavy = "thermal_resistance" in case["effects"]
    if machine == "induction":   # the IM at rated flux needs nearly the whole link at 0.8
        w_frac = 0.8 if drv["modulation"] == "svpwm" else 0.65
    else:
        w_frac = 0.9
    wpts = profiles.speed_points(r_prof, case["duration"], rated["omega"], kind,
                                 T_START[machine], w_frac)
    lpts = profiles.load_points(r_prof, case["duration"], rated["T"], kind,
                                T_START[machine] + 0.3, heavy)
    w_ref = profiles.sample_linear(wpts, t)
    TLc = profiles.sample_steps(lpts, t)
    extra = None
    psi_ref = None
    if machine == "induction":
        psi_r = vd["flux_rated"]
        fpts = profiles.flux_points(r_prof, case["duration"], psi_r, drv["flux_ratio"],
                                    "saturation" in case["effects"])
        psi_ref = profiles.sample_steps(fpts, t)
        extra = dict(psi_r=psi_r * drv["flux_ratio"])
    g = drive.design(machine, nom, rated, Tc, d, sen["speed_filter_tau"],
                     sen["current_filter_tau"], sen["encoder_cpr"], extra)
    if "thermal_resistance" in case["effects"]:
        e = case["effects"]["thermal_resistance"]
        laws["thermal_resistance"] = design_thermal(case, vd, nom, t, w_ref, TLc, g,
                                                    e["target_rise_K"], e["tau_winding_s"],
                                                    e["tau_iron_s"])
    tau_L = case["load_tau"]
    T0 = vd["T_ambient"]
    maker = dict(dc=plant_mod.make_dc, pmsm=plant_mod.make_pmsm, induction=plant_mod.make_im)[machine]
    pl = maker(true, laws, tau_L, T0)
    n_sub = max(1, int(math.ceil(0.5 * Tc * pl.lam_max / 0.4)))
    conv = vd["converter"]
    if machine == "dc":
        V_max = 0.95 * conv["V_dc"]
    else:
        V_max = 0.95 * conv["V_dc"] / (math.sqrt(3.0) if drv["modulation"] == "svpwm" else 2.0)
    theta0 = float(r_truth.uniform(0, 2 * math.pi))
    return SimpleNamespace(case=case, machine=machine, vd=vd, nom=nom, true=true, laws=laws,
                           rep=rep, rated=rated, Tc=Tc, N=N, t=t, d=d, w_ref=w_ref, TLc=TLc,
                           psi_ref=psi_ref, g=g, plant=pl, n_sub=n_sub, V_max=V_max,
                           theta0=theta0, r_noise=r_noise, r_log=r_log, wpts=wpts, lpts=lpts,
                           tau_L=tau_L, T0=T0)


def _sensor_chain(S):
    """Per-channel ADC readers ``f(i_true, noise) -> reading`` for the current sensors."""
    sen = S.case["sensors"]
    adc_d = S.vd["adc"]
    full = adc_d["range"]
    lsb = 2 * full / 2 ** adc_d["bits"]
    sigma = sen["noise_lsb"] * lsb
    adc = drive.make_adc(lsb, full)
    nch = 1 if S.machine == "dc" else sen["n_current_sensors"]
    gains, offs = [1.0] * 3, [0.0] * 3
    eff = S.case["effects"]
    idx = dict(a=0, b=1, c=2)
    if "current_sensor_gain" in eff:
        gains[idx[eff["current_sensor_gain"]["phase"]]] = eff["current_sensor_gain"]["gain"]
    if "current_sensor_offset" in eff:
        offs[idx[eff["current_sensor_offset"]["phase"]]] = eff["current_sensor_offset"]["offset_A"]
    return adc, nch, gains, offs, sigma, lsb


def run(S: SimpleNamespace) -> dict:
    """Run the closed loop of a resolved case.

    Returns
    -------
    dict of numpy.ndarray
        Per control period: ``t``, ``i_meas`` (N x 1|3), ``idq`` (PMSM: N x 2, encoder-frame
        measured), ``v_ref`` and ``v_app`` (N x 1|3; ``v_app`` the average over the period
        starting at the sample), ``theta_q``, ``omega_f``, ``torque_load_cmd``, ``omega_ref``,
        ``temp_sensor`` and the truth at ``t_k``: ``omega_true``, ``theta_true``, ``T_winding``,
        ``i_true`` (N x 1|3); ``x_end`` the final plant state.
    """
    pl = S.plant
    machine = S.machine
    case = S.case
    sen = case["sensors"]
    drv = case["drive"]
    Tc, N, d, n_sub = S.Tc, S.N, S.d, S.n_sub
    h = Tc / 2 / n_sub
    nph = pl.n_phase
    I_TH, I_W, I_TW, I_V = pl.I_TH, pl.I_W, pl.I_TW, pl.I_V
    x = list(pl.x0)
    x[I_TH] = S.theta0
    adc, nch, gains, offs, sigma, lsb = _sensor_chain(S)
    noise = S.r_noise.standard_normal((N, 3)).tolist()
    meter = drive.SpeedMeter(sen["encoder_cpr"], Tc, sen["speed_filter_tau"])
    lat = float(sen["encoder_latency"])
    a_i = 1.0 - math.exp(-Tc / sen["current_filter_tau"]) if sen["current_filter_tau"] > 0 else 1.0
    tsen = case.get("temp_sensor") or {}
    a_T = 1.0 - math.exp(-Tc / tsen.get("tau", 1.0))
    T_meas = S.T0
    w_ref = S.w_ref.tolist()
    TLc = S.TLc.tolist()
    g = S.g
    nom = S.nom
    if machine == "dc":
        ctrl = drive.make_dc_controller(g, nom, Tc, S.V_max, drv["emf_feedforward"])
    elif machine == "pmsm":
        ctrl = drive.make_pmsm_controller(g, nom, Tc, d, S.V_max, drv["decoupling"],
                                          drv["angle_compensation"])
    else:
        ctrl = drive.make_im_controller(g, nom, Tc, d, S.V_max, drv["decoupling"],
                                        drv["angle_compensation"], S.vd["flux_rated"])
        psi_ref = S.psi_ref.tolist()
    o0 = int(math.ceil(d))
    o1 = int(math.ceil(d - 0.5))
    zero = (0.0,) * nph
    ring = [zero, zero, zero]
    th_prev = th_half = S.theta0
    u = pl.u
    advance = pl.advance
    phase_currents = pl.phase_currents
    i_f = [0.0, 0.0, 0.0]
    L_im, L_v, L_va, L_th, L_w, L_T, L_wt, L_tt, L_it, L_dq, L_thr = ([] for _ in range(11))
    g0, g1, g2 = gains
    f0, f1, f2 = offs
    two = nch == 2
    for k in range(N):
        th_now = x[I_TH]
        if lat <= 0.5:
            th_read = th_now + (th_half - th_now) * (lat * 2.0)
        else:
            th_read = th_half + (th_prev - th_half) * (lat * 2.0 - 1.0)
        thq, wf = meter.sample(th_read)
        it = phase_currents(x)
        L_wt.append(x[I_W])
        L_tt.append(x[I_TW])
        L_thr.append(th_now)
        T_meas += a_T * (x[I_TW] - T_meas)
        nz = noise[k]
        wr = w_ref[k]
        if machine == "dc":
            r0 = adc(g0 * it[0] + f0 + sigma * nz[0])
            i_f[0] += a_i * (r0 - i_f[0])
            v, _ = ctrl(i_f[0], wf, wr)
            ref = (v,)
            L_im.append((i_f[0],))
        else:
            r0 = adc(g0 * it[0] + f0 + sigma * nz[0])
            r1 = adc(g1 * it[1] + f1 + sigma * nz[1])
            r2 = -r0 - r1 if two else adc(g2 * it[2] + f2 + sigma * nz[2])
            i_f[0] += a_i * (r0 - i_f[0])
            i_f[1] += a_i * (r1 - i_f[1])
            i_f[2] += a_i * (r2 - i_f[2])
            if machine == "pmsm":
                va, vb, vc, i_d, i_q, _ = ctrl(i_f[0], i_f[1], i_f[2], thq, wf, wr)
            else:
                va, vb, vc, i_d, i_q, _ = ctrl(i_f[0], i_f[1], i_f[2], thq, wf, wr, psi_ref[k])
            ref = (va, vb, vc)
            L_im.append((i_f[0], i_f[1], i_f[2]))
            L_dq.append((i_d, i_q))
        ring = [ref, ring[0], ring[1]]
        v0 = ring[o0]
        v1 = ring[o1]
        for j in range(nph):
            x[I_V + j] = 0.0
        u[-1] = TLc[k]
        for j in range(nph):
            u[j] = v0[j]
        x = advance(x, h, n_sub)
        th_prev = th_now
        th_half = x[I_TH]
        for j in range(nph):
            u[j] = v1[j]
        x = advance(x, h, n_sub)
        L_v.append(ref)
        L_va.append(tuple(x[I_V + j] / Tc for j in range(nph)))
        L_th.append(thq)
        L_w.append(wf)
        L_T.append(T_meas)
        L_it.append(it)
    out = dict(
        t=S.t, i_meas=np.array(L_im), v_ref=np.array(L_v), v_app=np.array(L_va),
        theta_q=np.array(L_th), omega_f=np.array(L_w), torque_load_cmd=S.TLc,
        omega_ref=S.w_ref, temp_sensor=np.round(np.array(L_T), 1), omega_true=np.array(L_wt),
        T_winding=np.array(L_tt), i_true=np.array(L_it), theta_true=np.array(L_thr), x_end=x,
    )
    if L_dq:
        out["idq"] = np.array(L_dq)
    return out
