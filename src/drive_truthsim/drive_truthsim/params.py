"""Machine parameter sets, nameplates and data-sheet tolerances of the truth simulator.

Each *variant* is a data-sheet (nominal) parameter set of one machine family with the
converter and sensor hardware around it.  The nameplate (``rated``) of every variant is
computed from its own parameters so that it is consistent with them:

* DC machine (permanent-magnet, SI units so ``Kt = Ke``): rated armature voltage ``V`` and
  current ``I`` give the rated speed ``omega = (V - R I) / Ke`` and torque ``T = Kt I``
  (steady-state armature equation, e.g. Krishnan, *Electric Motor Drives*, ch. 3).
* PMSM (amplitude-invariant dq quantities): ``I`` is the **peak phase current** that gives the
  rated torque with ``i_d = 0``, ``I = T / (1.5 p psi_pm)``; ``V`` is the line-to-line rms
  voltage at the rated point, from the steady dq voltage equations
  ``u_d = R i_d - w_e Lq i_q``, ``u_q = R i_q + w_e (Ld i_d + psi_pm)``
  (Krishnan, *Permanent Magnet Synchronous and Brushless DC Motor Drives*, ch. 4).
* Induction machine: per-phase T-equivalent circuit at rated voltage and frequency
  (Fitzgerald & Kingsley, *Electric Machinery*, ch. 6); the slip is solved for the rated shaft
  power; ``I`` is the **rms** phase (= line, star) current, ``V`` the line-to-line rms voltage,
  with ``cos_phi`` and ``eta`` (copper losses and viscous friction; iron loss is not part of
  the circuit).

The truth of a case differs from the nominal set by uniformly drawn data-sheet tolerances
(``TOLERANCES``); effects override single parameters by larger, stated amounts.
"""

from __future__ import annotations

import math
from copy import deepcopy

import numpy as np
from scipy.optimize import brentq

#: relative data-sheet tolerances (uniform +-) applied to draw the truth from the nominal set
TOLERANCES = {
    "R": 0.05, "Rs": 0.05, "Rr": 0.05,
    "L": 0.10, "Ld": 0.10, "Lq": 0.10, "Lls": 0.10, "Llr": 0.10, "Lm": 0.10,
    "J": 0.10, "Ke": 0.03, "psi_pm": 0.03, "B": 0.30,
}

#: keys of the sidecar ``parameters`` section per machine (full, voltage-logging drives)
SIDECAR_KEYS = {
    "dc": ("R", "L", "Ke", "Kt", "J", "B"),
    "pmsm": ("R", "Ld", "Lq", "psi_pm", "p", "J", "B", "Ns"),
    "induction": ("Rs", "Rr", "Lls", "Llr", "Lm", "p", "J", "B"),
}
#: keys of the sidecar for current-controlled drives (mechanical path only)
SIDECAR_KEYS_MECH = {
    "dc": ("Kt", "J", "B"),
    "pmsm": ("psi_pm", "p", "J", "B"),
}

_BASE = {
    # ~170 W, 48 V permanent-magnet DC servo with a coupled load machine
    "dc_servo_170w": dict(
        machine="dc",
        params=dict(R=1.2, L=2.5e-3, J=2.5e-4, B=2.0e-5),
        rated_in=dict(V=48.0, I=4.0, omega=314.159265),
        converter=dict(V_dc=60.0, f_pwm=20000.0),
        adc=dict(range=12.0, bits=12),
        T_ambient=25.0,
    ),
    # ~115 W, 24 V DC servo
    "dc_servo_115w": dict(
        machine="dc",
        params=dict(R=0.55, L=0.9e-3, J=8.0e-5, B=8.0e-6),
        rated_in=dict(V=24.0, I=5.5, omega=418.879),
        converter=dict(V_dc=30.0, f_pwm=20000.0),
        adc=dict(range=16.0, bits=12),
        T_ambient=25.0,
    ),
    # 750 W, 8-pole (p = 4), 24-slot interior-magnet servo on a 310 V link (slightly salient)
    "pmsm_750w_24s": dict(
        machine="pmsm",
        params=dict(R=1.1, Ld=5.5e-3, Lq=7.0e-3, psi_pm=0.09, p=4, Ns=24, J=4.0e-4, B=1.5e-4),
        rated_in=dict(P=750.0, omega=314.159265),
        converter=dict(V_dc=310.0, f_pwm=10000.0),
        adc=dict(range=15.0, bits=12),
        T_ambient=25.0,
    ),
    # 400 W, 8-pole (p = 4), 36-slot surface-magnet low-voltage servo on a 48 V link
    "pmsm_400w_36s": dict(
        machine="pmsm",
        params=dict(R=0.12, Ld=0.35e-3, Lq=0.35e-3, psi_pm=0.0135, p=4, Ns=36, J=1.5e-4, B=5.0e-5),
        rated_in=dict(P=400.0, omega=314.159265),
        converter=dict(V_dc=48.0, f_pwm=16000.0),
        adc=dict(range=50.0, bits=12),
        T_ambient=25.0,
    ),
    # 1.5 kW, 4-pole (p = 2), 400 V / 50 Hz star-connected cage induction motor
    "im_1500w_4p": dict(
        machine="induction",
        params=dict(Rs=4.4, Rr=3.4, Lls=0.021, Llr=0.021, Lm=0.40, p=2, J=0.010, B=0.002),
        rated_in=dict(P=1500.0, V=400.0, f=50.0),
        converter=dict(V_dc=560.0, f_pwm=8000.0),
        adc=dict(range=15.0, bits=12),
        T_ambient=25.0,
    ),
}

VARIANTS_BY_MACHINE = {
    "dc": ("dc_servo_170w", "dc_servo_115w"),
    "pmsm": ("pmsm_750w_24s", "pmsm_400w_36s"),
    "induction": ("im_1500w_4p",),
}


def im_operating_point(prm: dict, V_ll: float, f: float, s: float) -> dict:
    """Steady state of the induction machine's T-equivalent circuit.

    Parameters
    ----------
    prm : dict
        ``Rs, Rr, Lls, Llr, Lm`` [ohm, H] per phase (star, rotor referred), ``p`` pole pairs.
    V_ll : float
        Line-to-line rms voltage [V].
    f : float
        Supply frequency [Hz].
    s : float
        Slip [-].

    Returns
    -------
    dict
        ``I`` rms phase current [A], ``phi`` current phase angle [rad] (negative lagging),
        ``T`` electromagnetic torque [N m], ``P_ag`` air-gap power [W], ``omega`` rotor speed
        [rad/s], ``Im`` rms magnetising current [A], ``Ir`` rms rotor current [A].
    """
    w = 2 * math.pi * f
    V = V_ll / math.sqrt(3.0)
    Zs = prm["Rs"] + 1j * w * prm["Lls"]
    Zm = 1j * w * prm["Lm"]
    Zr = prm["Rr"] / s + 1j * w * prm["Llr"]
    Zp = Zm * Zr / (Zm + Zr)
    Is = V / (Zs + Zp)
    E = Is * Zp
    Ir = E / Zr
    P_ag = 3 * abs(Ir) ** 2 * prm["Rr"] / s
    T = P_ag / (w / prm["p"])
    return dict(I=abs(Is), phi=float(np.angle(Is)), T=T, P_ag=P_ag,
                omega=(1 - s) * w / prm["p"], Im=abs(E / Zm), Ir=abs(Ir))


def nameplate(variant: str) -> dict:
    """Nameplate (``rated``) of a variant, consistent with its nominal parameters.

    Parameters
    ----------
    variant : str
        Key of the variant (see ``VARIANTS_BY_MACHINE``).

    Returns
    -------
    dict
        ``T`` [N m], ``I`` [A] (DC armature; PMSM peak phase; IM rms phase), ``V`` [V]
        (DC armature; three-phase line-to-line rms), ``omega`` [rad/s], ``P`` [W], ``f`` [Hz]
        (three-phase), ``cos_phi`` and ``eta`` (IM).
    """
    b = _BASE[variant]
    prm = b["params"]
    ri = b["rated_in"]
    if b["machine"] == "dc":
        Ke = (ri["V"] - prm["R"] * ri["I"]) / ri["omega"]
        T = Ke * ri["I"]
        return dict(T=T, I=ri["I"], V=ri["V"], omega=ri["omega"], P=T * ri["omega"])
    if b["machine"] == "pmsm":
        w = ri["omega"]
        T = ri["P"] / w
        iq = T / (1.5 * prm["p"] * prm["psi_pm"])
        we = prm["p"] * w
        ud = -we * prm["Lq"] * iq
        uq = prm["R"] * iq + we * prm["psi_pm"]
        V_ll = math.sqrt(3.0) * math.hypot(ud, uq) / math.sqrt(2.0)
        return dict(T=T, I=iq, V=V_ll, omega=w, P=ri["P"], f=we / (2 * math.pi))
    # induction
    V, f = ri["V"], ri["f"]

    def shaft(s):
        op = im_operating_point(prm, V, f, s)
        return (1 - s) * op["P_ag"] - prm["B"] * op["omega"] ** 2 - ri["P"]

    s = brentq(shaft, 1e-4, 0.3)
    op = im_operating_point(prm, V, f, s)
    P_in = 3 * (V / math.sqrt(3.0)) * op["I"] * math.cos(op["phi"])
    return dict(T=ri["P"] / op["omega"], I=op["I"], V=V, omega=op["omega"], P=ri["P"], f=f,
                cos_phi=math.cos(op["phi"]), eta=ri["P"] / P_in)


def variant_data(variant: str) -> dict:
    """Full nominal data of a variant.

    Returns
    -------
    dict
        ``machine``, ``params`` (nominal, SI, DC gets ``Ke = Kt`` from the nameplate),
        ``rated``, ``converter``, ``adc`` (``range`` [A], ``bits``), ``T_ambient`` [degC] and,
        for the IM, ``flux_rated`` (rated rotor flux linkage amplitude [Wb]) and
        ``id_rated`` (peak magnetising current [A]).
    """
    b = deepcopy(_BASE[variant])
    rated = nameplate(variant)
    prm = b["params"]
    if b["machine"] == "dc":
        prm["Ke"] = prm["Kt"] = rated["T"] / rated["I"]
    out = dict(machine=b["machine"], variant=variant, params=prm, rated=rated,
               converter=b["converter"], adc=b["adc"], T_ambient=b["T_ambient"])
    if b["machine"] == "induction":
        w = 2 * math.pi * rated["f"]
        Ls = prm["Lls"] + prm["Lm"]
        id_r = math.sqrt(2.0) * rated["V"] / math.sqrt(3.0) / (w * Ls)
        out["id_rated"] = id_r
        out["flux_rated"] = prm["Lm"] * id_r
    return out


def draw_truth(rng: np.random.Generator, nominal: dict, machine: str) -> dict:
    """Draw the true parameters from the nominal ones within data-sheet tolerances.

    Parameters
    ----------
    rng : numpy.random.Generator
    nominal : dict
        Nominal parameters (SI).
    machine : str
        ``dc``, ``pmsm`` or ``induction``.

    Returns
    -------
    dict
        True parameters; ``p`` and ``Ns`` are exact; DC ``Kt`` equals the true ``Ke``
        (power balance ``e i = T w``).
    """
    true = dict(nominal)
    for k in sorted(nominal):
        tol = TOLERANCES.get(k)
        if tol is not None:
            true[k] = nominal[k] * (1.0 + rng.uniform(-tol, tol))
    if machine == "dc":
        true["Kt"] = true["Ke"]
    return true
