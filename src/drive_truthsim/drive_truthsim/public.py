"""Recordings in the shapes of two public data sets (own models, no data copied).

(a) **Linear ball-screw axis** under a force-controlled DC drive, in the shape of the
    electro-mechanical positioning benchmark data (a prismatic axis, position and motor
    force at 1 kHz): rigid-body model ``M x'' = Kt i - B x' - F_f(x') - F_0`` with Stribeck
    friction ``F_f`` (module ``effects``), a Coulomb level of about 14 % of the peak motor
    force, a small constant offset force ``F_0`` (cable chain) not in the sidecar; a PD
    position loop with velocity feed-forward, a current loop of first order
    (``tau_i di/dt = i* - i``) and an encoder on the screw (lead 5 mm, 16384 counts/rev).
    Logged: ``t``, ``ia`` [A], ``theta_m`` [m] (quantised position).  Sidecar: ``machine:
    dc`` with ``Kt`` [N/A], ``J`` [kg], ``B`` [N s/m] only.
(b) **Hobby BLDC at slow speed** (0.03-0.1 rev/s), in the shape of hobby FOC-drive logs: a
    14-pole (``p = 7``), 12-slot outrunner whose cogging has orders 84 (= lcm(12, 14)) and
    7, 14, 28 (rotor eccentricity and magnet spread) per revolution, bearing friction; a
    cascade P-position / PI-velocity loop at 2 kHz with the q current as a first-order lag;
    a host polls the drive at 270-440 Hz with jitter, dropped replies and a gap, and stamps
    the rows with its own clock.  Logged: ``t``, ``iq`` [A], ``theta_m`` [rad].  Sidecar:
    ``machine: pmsm`` with ``psi_pm``, ``p``, ``J``, ``B`` only.

Each recording gets a truth file in ``<out>/truth/``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import yaml

from . import recording
from .plant import rk4
from .simulate import _sig

AXIS_TRUE = dict(M=95.1, Kt=35.15, B=203.5, F_0=-3.1, lead=0.005, cpr=16384)
BLDC_TRUE = dict(psi_pm=0.00219, p=7, Ns=12, J=1.05e-4, B=4.0e-6)


def _stribeck(v, Tc, Ts, vs, eps):
    return math.tanh(v / eps) * (Tc + (Ts - Tc) * math.exp(-abs(v) / vs))


# ------------------------------------------------------------------------------ axis

def _axis_run(tr, Fc, rng_ref, rng_noise, duration, dt=1e-3, n_sub=4):
    M, Kt, B, F0 = tr["M"], tr["Kt"], tr["B"], tr["F_0"]
    Ts, vs, tau_i = 1.25 * Fc, 0.004, 4e-4
    eps = max(2 * Ts * (dt / n_sub) / M, 1e-5)
    # reference: smoothed point-to-point moves between random positions
    N = int(round(duration / dt))
    t = np.arange(N) * dt
    pts, tt, x = [(0.0, 0.0)], 0.5, 0.0
    while tt < duration:
        tgt = float(rng_ref.uniform(0.0, 0.25))
        vmax = float(rng_ref.uniform(0.05, 0.2))
        T_mv = max(abs(tgt - x) / vmax * 1.6, 0.3)
        pts.append((tt, x))
        pts.append((tt + T_mv, tgt))
        tt += T_mv + float(rng_ref.uniform(0.3, 1.2))
        x = tgt
    # cosine-blended segments (continuous velocity)
    xr = np.zeros(N)
    for (t0, x0), (t1, x1) in zip(pts[:-1], pts[1:]):
        m = (t >= t0) & (t < t1)
        s = (t[m] - t0) / (t1 - t0)
        xr[m] = x0 + (x1 - x0) * (0.5 - 0.5 * np.cos(np.pi * s))
        xr[t >= t1] = x1
    vr = np.gradient(xr, dt)
    Kp, Kd = 1.2e5, 3.0e3             # N/m, N s/m (PD on the nominal mass)
    Imax = 10.0
    st = [0.0, 0.0, 0.0]              # i, v, x
    u = [0.0]

    def rhs(z):
        i, v = z[0], z[1]
        F = Kt * i - B * v - _stribeck(v, Fc, Ts, vs, eps) - F0
        return [(u[0] - i) / tau_i, F / M, v]

    q = tr["lead"] / tr["cpr"]
    lsb = 2 * 10.0 / 4096
    ia = np.empty(N)
    xq = np.empty(N)
    Fm = np.empty(N)
    noise = rng_noise.standard_normal(N).tolist()
    xprev = None
    vf = 0.0
    for k in range(N):
        xm = q * math.floor(st[2] / q)
        vraw = 0.0 if xprev is None else (xm - xprev) / dt
        xprev = xm
        vf += 0.3 * (vraw - vf)
        F_ref = Kp * (xr[k] - xm) + Kd * (vr[k] - vf) + B * vr[k]
        u[0] = max(-Imax, min(Imax, F_ref / Kt))
        im = lsb * math.floor((st[0] + 0.004 * noise[k]) / lsb + 0.5)
        ia[k], xq[k], Fm[k] = im, xm, Kt * st[0]
        for _ in range(n_sub):
            st = rk4(rhs, st, dt / n_sub)
    return t, ia, xq, Fm, dict(T_s=Ts, v_s=vs, w_eps=eps, tau_i=tau_i, Kp=Kp, Kd=Kd,
                               quantum_m=q, adc_lsb_A=lsb)


def axis_recording(out_dir: Path, seed: int = 0, duration: float = 24.8) -> Path:
    """Write the ball-screw axis recording ``axis_<seed>``; return the CSV path."""
    r_tol = np.random.default_rng([seed, 1])
    tr = dict(AXIS_TRUE)
    nom = dict(Kt=_sig(tr["Kt"] * (1 + r_tol.uniform(-0.03, 0.03))),
               J=_sig(tr["M"] * (1 + r_tol.uniform(-0.1, 0.1))),
               B=_sig(tr["B"] * (1 + r_tol.uniform(-0.3, 0.3))))
    Fc = 20.0
    for it in range(6):               # Coulomb level about 14 % of the peak motor force
        t, ia, xq, Fm, info = _axis_run(tr, Fc, np.random.default_rng([seed, 11]),
                                        np.random.default_rng([seed, 12]), duration)
        ratio = Fc / float(np.max(np.abs(Fm)))
        if abs(ratio / 0.14 - 1.0) < 0.05:
            break
        Fc = 0.14 * float(np.max(np.abs(Fm))) if it < 2 else Fc * (0.14 / ratio) ** 0.5
    name = f"axis_{seed}"
    out_dir = Path(out_dir)
    (out_dir / "truth").mkdir(parents=True, exist_ok=True)
    csv = out_dir / f"{name}.csv"
    np.savetxt(csv, np.column_stack([t, ia, xq]), fmt=["%.3f", "%.6g", "%.9g"], delimiter=",",
               header="t,ia,theta_m", comments="")
    with open(out_dir / f"{name}.yaml", "w") as f:
        yaml.safe_dump(dict(machine="dc", parameters=nom), f, sort_keys=False)
    truth = dict(
        name=name, csv=csv.name, machine="dc", shape="linear ball-screw axis (position only)",
        units=dict(Kt="N/A", J="kg", B="N s/m", theta_m="m", ia="A"),
        true=dict(Kt=tr["Kt"], J=tr["M"], B=tr["B"]), nominal=nom,
        effects=[dict(name="coulomb_friction", dT_c=Fc, T_static=info["T_s"],
                      v_stribeck=info["v_s"], w_eps=info["w_eps"],
                      relative_to_peak_force=Fc / float(np.max(np.abs(Fm))),
                      law="F_f = tanh(v/eps) [F_c + (F_s - F_c) exp(-|v|/v_s)] (N, m/s)"),
                 dict(name="offset_force", F_0=tr["F_0"], law="constant force opposing +x")],
        effect_names=["coulomb_friction"],
        timing=dict(control_period=1e-3, logging=dict(mode="decimated", decimation=1),
                    current_loop_tau=info["tau_i"], position_quantum_m=info["quantum_m"]),
        drive=dict(Kp=info["Kp"], Kd=info["Kd"], adc_lsb_A=info["adc_lsb_A"]),
        peak_force_N=float(np.max(np.abs(Fm))),
    )
    with open(out_dir / "truth" / f"{name}.json", "w") as f:
        json.dump(recording._jsonable(truth), f, indent=1)
    return csv


# ------------------------------------------------------------------------------ BLDC

def _cog_bldc(rng):
    orders = [7, 14, 28, 84]
    amps = [0.0020, 0.0014, 0.0009, 0.0075]
    amps = [a * float(rng.uniform(0.8, 1.25)) for a in amps]
    ph = [float(x) for x in rng.uniform(0, 2 * math.pi, 4)]
    th = np.linspace(0, 2 * math.pi, 20001)
    s = sum(a * np.sin(k * th + p) for k, a, p in zip(orders, amps, ph))
    return dict(orders=orders, amplitudes_Nm=amps, phases_rad=ph,
                amplitude_Nm=float(np.max(np.abs(s))))


def bldc_recording(out_dir: Path, seed: int, run: int, rev_per_s: float,
                   duration: float) -> Path:
    """Write one slow-speed BLDC run ``bldc_<seed>_<run>``; return the CSV path."""
    r_tol = np.random.default_rng([seed, 2])          # same motor for every run of a seed
    tr = dict(BLDC_TRUE)
    nom = dict(psi_pm=_sig(tr["psi_pm"] * (1 + r_tol.uniform(-0.03, 0.03))), p=tr["p"],
               J=_sig(tr["J"] * (1 + r_tol.uniform(-0.1, 0.1))),
               B=_sig(tr["B"] * (1 + r_tol.uniform(-0.3, 0.3))))
    cog = _cog_bldc(r_tol)
    fr = dict(T_c=0.0028, T_s=0.0040, v_s=0.3)
    rng = np.random.default_rng([seed, 100 + run])
    Tc, n_sub, tau_q, cpr = 5e-4, 2, 3e-4, 8192
    Kt = 1.5 * tr["p"] * tr["psi_pm"]
    Kt_n = 1.5 * nom["p"] * nom["psi_pm"]
    eps = max(2 * fr["T_s"] * (Tc / n_sub) / tr["J"], 1e-3)
    J, B = tr["J"], tr["B"]
    cg = list(zip(cog["orders"], cog["amplitudes_Nm"], cog["phases_rad"]))
    u = [0.0]

    def rhs(z):
        iq, w, th = z
        T = Kt * iq - B * w - _stribeck(w, fr["T_c"], fr["T_s"], fr["v_s"], eps)
        for k, a, p in cg:
            T += a * math.sin(k * th + p)
        return [(u[0] - iq) / tau_q, T / J, w]

    w_set = 2 * math.pi * rev_per_s
    N = int(round(duration / Tc))
    th0 = float(rng.uniform(0, 2 * math.pi))
    st = [0.0, 0.0, th0]
    q = 2 * math.pi / cpr
    ws_bw = 2 * math.pi * 12.0                         # velocity loop bandwidth
    Kv = nom["J"] * ws_bw / Kt_n
    Kvi = Kv * ws_bw / 4
    Kpos = ws_bw / 4
    a_w = 1 - math.exp(-Tc / 2e-3)
    Imax = 8.0
    lsb = 2 * 20.0 / 4096
    noise = rng.standard_normal(N).tolist()
    I = 0.0
    cnt_prev = None
    wf = 0.0
    iq_l, th_l = np.empty(N), np.empty(N)
    pos_ref = None
    for k in range(N):
        t = k * Tc
        w_ref_t = w_set * min(1.0, t / 0.5)            # 0.5 s ramp to the set speed
        cnt = math.floor(st[2] / q)
        thq = cnt * q
        if pos_ref is None:
            pos_ref = thq
        pos_ref += w_ref_t * Tc
        raw = 0.0 if cnt_prev is None else (cnt - cnt_prev) * q / Tc
        cnt_prev = cnt
        wf += a_w * (raw - wf)
        w_cmd = w_ref_t + Kpos * (pos_ref - thq)
        e = w_cmd - wf
        iu = Kv * e + I
        iref = max(-Imax, min(Imax, iu))
        if iref == iu:
            I += Kvi * Tc * e
        u[0] = iref
        iq_l[k] = lsb * math.floor((st[0] + 0.012 * noise[k]) / lsb + 0.5)
        th_l[k] = thq
        for _ in range(n_sub):
            st = rk4(rhs, st, Tc / n_sub)
    lg = dict(mode="irregular", mean_rate=float(rng.uniform(270, 440)),
              jitter=float(rng.uniform(0.1, 0.35)), drop=float(rng.uniform(0.01, 0.06)),
              n_gaps=1, latency_s=[2e-4, 1.5e-3], timestamp="host")
    idx, t_log, info = recording.log_rows(dict(logging=lg), np.arange(N) * Tc, Tc, rng)
    name = f"bldc_{seed}_{run:02d}"
    out_dir = Path(out_dir)
    (out_dir / "truth").mkdir(parents=True, exist_ok=True)
    csv = out_dir / f"{name}.csv"
    np.savetxt(csv, np.column_stack([t_log, iq_l[idx], th_l[idx]]),
               fmt=["%.6f", "%.5g", "%.10g"], delimiter=",", header="t,iq,theta_m", comments="")
    with open(out_dir / f"{name}.yaml", "w") as f:
        yaml.safe_dump(dict(machine="pmsm", parameters=nom), f, sort_keys=False)
    truth = dict(
        name=name, csv=csv.name, machine="pmsm", shape="hobby BLDC, slow speed, host-polled",
        rev_per_s=rev_per_s, true=dict(tr), nominal=nom,
        effects=[dict(name="cogging", **cog, law="T_cog = sum A_k sin(k theta_m + phi_k)"),
                 dict(name="coulomb_friction", dT_c=fr["T_c"], T_static=fr["T_s"],
                      v_stribeck=fr["v_s"], w_eps=eps,
                      law="T_f = tanh(w/eps) [T_c + (T_s - T_c) exp(-|w|/v_s)]")],
        effect_names=["cogging", "coulomb_friction"],
        timing=dict(control_period=Tc, current_loop_tau=tau_q, encoder_cpr=cpr,
                    speed_filter_tau=2e-3, logging=info),
        drive=dict(Kv=Kv, Kvi=Kvi, Kpos=Kpos, I_max=Imax, adc_lsb_A=lsb),
    )
    with open(out_dir / "truth" / f"{name}.json", "w") as f:
        json.dump(recording._jsonable(truth), f, indent=1)
    return csv


BLDC_SPEEDS = (0.03, -0.035, 0.04, -0.045, 0.05, -0.055, 0.06, -0.07, 0.075, -0.08, 0.09, -0.1)


def public_shapes(out_dir, seed: int = 0, scale: float = 1.0) -> list[Path]:
    """Write 1 ball-screw axis recording and 12 slow BLDC runs.

    Parameters
    ----------
    out_dir : str or pathlib.Path
    seed : int
    scale : float
        Duration scale (1: full length; tests use less).

    Returns
    -------
    list of pathlib.Path
        The CSV paths.
    """
    out_dir = Path(out_dir)
    out = [axis_recording(out_dir, seed, duration=24.8 * scale)]
    for i, v in enumerate(BLDC_SPEEDS):
        dur = min(50.0, max(15.0, 1.5 / abs(v))) * scale
        out.append(bldc_recording(out_dir, seed, i, v, dur))
    return out
