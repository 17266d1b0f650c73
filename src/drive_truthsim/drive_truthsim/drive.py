"""Digital drive of the truth simulator: controller design, the three controllers, sensors.

Conventions of a DSP drive (all per control period ``Tc``, sample instant ``t_k = k Tc``):

* phase currents and the encoder are sampled at ``t_k`` (the encoder optionally ``lambda Tc``
  earlier: read latency); the current ADC reads ``gain i + offset + sigma n`` quantised to
  its LSB, optionally followed by a discrete first-order filter
  ``y_k = y_{k-1} + (1 - exp(-Tc/tau_i)) (x_k - y_{k-1})`` that the controller and the log
  both see;
* the encoder count is ``floor(theta cpr / 2 pi)`` (unwrapped), the speed is the first
  difference of the quantised angle over one period through the discrete first-order filter
  ``w_k = w_{k-1} + (1 - exp(-Tc/tau_w)) ((theta_k - theta_{k-1})/Tc - w_{k-1})``;
* the controller computes the voltage references from the sample ``k``; the simulation loop
  applies them ``d`` periods later (``simulate``).

Control (tuned on the nominal parameters):

* current PI by pole-zero cancellation (technical optimum, Schroeder, *Elektrische Antriebe -
  Regelung von Antriebssystemen*, ch. 7): ``Kp = L w_c``, ``Ki = R w_c`` with
  ``w_c = min(0.4 / T_sigma, 2 pi 800 Hz)`` (a little below the modulus optimum's
  ``0.5 / T_sigma``, keeping margin for a saturated inductance), ``T_sigma = (d + 0.5) Tc + tau_i`` (computation
  delay plus half a period of the zero-order hold plus the current filter);
* speed PI (symmetric-optimum-like): ``Kp = J w_s / K_T``, ``Ki = Kp w_s / 4`` with ``w_s``
  limited by the current loop, the speed filter and the encoder's quantisation noise;
* PI with clamped outputs and conditional integration (anti-windup);
* PMSM: FOC with ``i_d* = 0``, optional dq decoupling feed-forward and angle advance by
  ``(d + 0.5) Tc w_e`` for the inverse Park transform; voltage vector limited to the linear
  range of the modulator (SVPWM ``V_dc/sqrt 3``, sine PWM ``V_dc/2``, 95 %);
* IM: indirect rotor-flux-oriented control (Novotny & Lipo, *Vector Control and Dynamics of
  AC Drives*, ch. 5): rotor flux from the nominal current model
  ``tau_r dpsi_r/dt = Lm i_d* - psi_r``, slip ``w_sl = Lm i_q* / (tau_r psi_r)`` with the
  *nominal* ``tau_r = Lr/Rr``, ``theta_e = p theta_enc + int w_sl dt``.
"""

from __future__ import annotations

import math

SQ3 = math.sqrt(3.0)
SQ3_2 = SQ3 / 2.0


def _clamp(x, lo, hi):
    return lo if x < lo else hi if x > hi else x


def design(machine: str, nom: dict, rated: dict, Tc: float, d: float, tau_w: float,
           tau_i: float, cpr: int, extra: dict | None = None) -> dict:
    """Controller gains from the nominal parameters and the drive's timing.

    Parameters
    ----------
    machine : str
    nom : dict
        Nominal parameters (SI).
    rated : dict
        Nameplate (``I`` DC/PMSM peak, IM rms).
    Tc : float
        Control period [s].
    d : float
        Voltage reference delay [periods].
    tau_w, tau_i : float
        Speed and current filter time constants [s] (``tau_i`` 0: none).
    cpr : int
        Encoder counts per revolution.
    extra : dict, optional
        IM: ``psi_r`` rated rotor flux reference [Wb].

    Returns
    -------
    dict
        ``w_c`` [rad/s], ``Kp_i`` [V/A] (PMSM ``Kp_d``, ``Kp_q``), ``Ki_i`` [V/(A s)],
        ``w_s`` [rad/s], ``Kp_w`` [A s/rad], ``Ki_w`` [A/rad], ``K_T`` [N m/A], ``I_max`` [A].
    """
    T_sig = (d + 0.5) * Tc + tau_i
    w_c = min(0.4 / T_sig, 2 * math.pi * 800.0)
    out = dict(w_c=w_c, T_sigma=T_sig)
    if machine == "dc":
        out.update(Kp_i=nom["L"] * w_c, Ki_i=nom["R"] * w_c)
        K_T = nom["Kt"]
        I_max = 2.0 * rated["I"]
    elif machine == "pmsm":
        out.update(Kp_d=nom["Ld"] * w_c, Kp_q=nom["Lq"] * w_c, Ki_i=nom["R"] * w_c)
        K_T = 1.5 * nom["p"] * nom["psi_pm"]
        I_max = 2.0 * rated["I"]
    else:
        Lr = nom["Llr"] + nom["Lm"]
        Ls = nom["Lls"] + nom["Lm"]
        sig_Ls = Ls - nom["Lm"] ** 2 / Lr
        Rp = nom["Rs"] + nom["Rr"] * (nom["Lm"] / Lr) ** 2
        out.update(Kp_i=sig_Ls * w_c, Ki_i=Rp * w_c, sigma_Ls=sig_Ls, tau_r=Lr / nom["Rr"])
        K_T = 1.5 * nom["p"] * nom["Lm"] / Lr * extra["psi_r"]
        I_max = 2.0 * math.sqrt(2.0) * rated["I"]
    # speed-loop bandwidth: 1/10 of the current loop, 1/4 of the filter corner, and low
    # enough that the quantisation noise of the speed gives < 3 % of the rated current
    sig_w = (2 * math.pi / cpr / Tc) / math.sqrt(12.0) * math.sqrt(Tc / (2.0 * tau_w))
    I_r = rated["I"] * (math.sqrt(2.0) if machine == "induction" else 1.0)
    w_s_q = 0.03 * I_r * K_T / (nom["J"] * sig_w)
    w_s = min(w_c / 10.0, 0.25 / tau_w, w_s_q, 2 * math.pi * 40.0)
    Kp_w = nom["J"] * w_s / K_T
    out.update(w_s=w_s, Kp_w=Kp_w, Ki_w=Kp_w * w_s / 4.0, K_T=K_T, I_max=I_max)
    return out


# ---------------------------------------------------------------------------- sensors

def make_adc(lsb: float, full: float):
    """Bipolar ADC reading ``x`` [A] to ``lsb * round(x / lsb)`` within ``[-full, full - lsb]``."""
    lo, hi = -full, full - lsb

    def adc(x):
        q = lsb * math.floor(x / lsb + 0.5)
        return lo if q < lo else hi if q > hi else q
    return adc


class SpeedMeter:
    """Quantised encoder angle and the drive's filtered speed.

    Parameters
    ----------
    cpr : int
        Counts per revolution.
    Tc : float
        Control period [s].
    tau_w : float
        Speed filter time constant [s].
    """

    def __init__(self, cpr, Tc, tau_w):
        self.cpr = cpr
        self.q = 2 * math.pi / cpr
        self.Tc = Tc
        self.a = 1.0 - math.exp(-Tc / tau_w)
        self.count = None
        self.w = 0.0

    def sample(self, theta):
        """Return ``(theta_q, w_f)`` [rad, rad/s] for the true angle ``theta`` [rad]."""
        c = math.floor(theta / self.q)
        if self.count is None:
            self.count = c
        raw = (c - self.count) * self.q / self.Tc
        self.count = c
        self.w += self.a * (raw - self.w)
        return c * self.q, self.w


class PI:
    """PI controller with output clamp and conditional integration.

    ``y = Kp e + I``; ``I += Ki Tc e`` unless the output is clamped and ``e`` drives it
    further into the clamp.
    """

    def __init__(self, Kp, Ki, Tc, lim):
        self.Kp, self.KiT, self.lim, self.I = Kp, Ki * Tc, lim, 0.0

    def step(self, e, ff=0.0, lim=None):
        lim = self.lim if lim is None else lim
        yu = self.Kp * e + self.I + ff
        y = _clamp(yu, -lim, lim)
        if y == yu or (yu > lim and e < 0) or (yu < -lim and e > 0):
            self.I = _clamp(self.I + self.KiT * e, -lim, lim)
        return y


# -------------------------------------------------------------------------- controllers

def make_dc_controller(g: dict, nom: dict, Tc: float, V_max: float, emf_ff: bool):
    """Cascade speed/current PI for the DC chopper.

    Returns
    -------
    callable
        ``step(i_meas, w_f, w_ref) -> (v_ref, i_ref)`` [V, A].
    """
    spd = PI(g["Kp_w"], g["Ki_w"], Tc, g["I_max"])
    cur = PI(g["Kp_i"], g["Ki_i"], Tc, V_max)
    Ke = nom["Ke"] if emf_ff else 0.0

    def step(i_m, w_f, w_ref):
        i_ref = spd.step(w_ref - w_f)
        v = cur.step(i_ref - i_m, ff=Ke * w_f)
        return v, i_ref
    return step


def _limit_circle(vd, vq, vmax):
    m = math.hypot(vd, vq)
    if m > vmax:
        k = vmax / m
        return vd * k, vq * k, True
    return vd, vq, False


def make_pmsm_controller(g: dict, nom: dict, Tc: float, d: float, V_max: float,
                         decoupling: bool, angle_comp: bool):
    """FOC speed control of the PMSM.

    Returns
    -------
    callable
        ``step(ia, ib, ic, theta_q, w_f, w_ref) -> (va, vb, vc, id, iq, iq_ref)``; voltages
        phase-to-neutral references [V], currents [A] in the encoder's dq frame.
    """
    p = int(nom["p"])
    spd = PI(g["Kp_w"], g["Ki_w"], Tc, g["I_max"])
    Kpd, Kpq, KiT = g["Kp_d"], g["Kp_q"], g["Ki_i"] * Tc
    Ld, Lq, psi = nom["Ld"], nom["Lq"], nom["psi_pm"]
    adv = (d + 0.5) * Tc if angle_comp else 0.0
    st = [0.0, 0.0]  # integrators d, q

    def step(ia, ib, ic, thq, w_f, w_ref):
        the = p * thq
        c, s = math.cos(the), math.sin(the)
        ial = (2.0 * ia - ib - ic) / 3.0
        ibe = (ib - ic) / SQ3
        i_d = ial * c + ibe * s
        i_q = -ial * s + ibe * c
        iq_ref = spd.step(w_ref - w_f)
        we = p * w_f
        ed, eq = -i_d, iq_ref - i_q
        ffd = -we * Lq * i_q if decoupling else 0.0
        ffq = we * (Ld * i_d + psi) if decoupling else 0.0
        vd, vq, lim = _limit_circle(Kpd * ed + st[0] + ffd, Kpq * eq + st[1] + ffq, V_max)
        if not lim:
            st[0] += KiT * ed
            st[1] += KiT * eq
        else:  # integrate only the parts that pull the vector back inside
            if ed * vd < 0:
                st[0] += KiT * ed
            if eq * vq < 0:
                st[1] += KiT * eq
        th_o = the + we * adv
        co, so = math.cos(th_o), math.sin(th_o)
        val = vd * co - vq * so
        vbe = vd * so + vq * co
        return (val, -0.5 * val + SQ3_2 * vbe, -0.5 * val - SQ3_2 * vbe, i_d, i_q, iq_ref)
    return step


def make_im_controller(g: dict, nom: dict, Tc: float, d: float, V_max: float,
                       decoupling: bool, angle_comp: bool, psi_rated: float):
    """Indirect rotor-flux-oriented speed control of the IM (slip from the nominal tau_r).

    Returns
    -------
    callable
        ``step(ia, ib, ic, theta_q, w_f, w_ref, psi_ref) -> (va, vb, vc, id, iq, iq_ref)``.
    """
    p = int(nom["p"])
    Lm = nom["Lm"]
    Lr = nom["Llr"] + Lm
    tau_r = Lr / nom["Rr"]
    sLs = g["sigma_Ls"]
    spd = PI(g["Kp_w"] * g["K_T"], g["Ki_w"] * g["K_T"], Tc, 1e9)  # output: torque [N m]
    KpI, KiT = g["Kp_i"], g["Ki_i"] * Tc
    I_max = g["I_max"]
    adv = (d + 0.5) * Tc if angle_comp else 0.0
    a_r = 1.0 - math.exp(-Tc / tau_r)
    st = dict(Id=0.0, Iq=0.0, psi=0.0, th_sl=0.0, w_sl=0.0)
    kT = 1.5 * p * Lm / Lr
    psi_min = 0.05 * psi_rated

    def step(ia, ib, ic, thq, w_f, w_ref, psi_ref):
        the = p * thq + st["th_sl"]
        c, s = math.cos(the), math.sin(the)
        ial = (2.0 * ia - ib - ic) / 3.0
        ibe = (ib - ic) / SQ3
        i_d = ial * c + ibe * s
        i_q = -ial * s + ibe * c
        id_ref = psi_ref / Lm
        psi = max(st["psi"], psi_min)
        iq_lim = math.sqrt(max(I_max ** 2 - id_ref ** 2, 0.0))
        T_lim = kT * psi * iq_lim
        T_ref = spd.step(w_ref - w_f, lim=T_lim)
        iq_ref = T_ref / (kT * psi)
        w_sl = Lm * iq_ref / (tau_r * psi)
        we = p * w_f + w_sl
        ed, eq = id_ref - i_d, iq_ref - i_q
        ffd = -we * sLs * i_q if decoupling else 0.0
        ffq = we * (sLs * i_d + Lm / Lr * st["psi"]) if decoupling else 0.0
        vd, vq, lim = _limit_circle(KpI * ed + st["Id"] + ffd, KpI * eq + st["Iq"] + ffq, V_max)
        if not lim or ed * vd < 0:
            st["Id"] += KiT * ed
        if not lim or eq * vq < 0:
            st["Iq"] += KiT * eq
        th_o = the + we * adv
        co, so = math.cos(th_o), math.sin(th_o)
        val = vd * co - vq * so
        vbe = vd * so + vq * co
        # current-model rotor flux and slip angle for the next sample
        st["psi"] += a_r * (Lm * id_ref - st["psi"])
        st["th_sl"] += w_sl * Tc
        return (val, -0.5 * val + SQ3_2 * vbe, -0.5 * val - SQ3_2 * vbe, i_d, i_q, iq_ref)
    return step
