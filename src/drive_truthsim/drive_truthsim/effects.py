"""Hidden effects of the truth simulator: which apply where, how big they are, and their laws.

Laws (all written for this simulator, deliberately not the textbook minimum):

* ``coulomb_friction`` - Stribeck friction, smooth through zero speed
  ``T_f = tanh(w / w_eps) [T_c + (T_s - T_c) exp(-|w| / v_s)]``
  (Armstrong-Helouvry, Dupont, Canudas de Wit, Automatica 30 (1994), exponential Stribeck
  curve; ``tanh`` regularisation instead of a sign, ``w_eps`` chosen from the integrator step).
* ``viscous_friction`` - an extra ``dB w`` on top of the true B.
* ``inertia_error`` / ``back_emf_error`` - true J / Ke (psi_pm) = nominal (1 + relative).
* ``thermal_resistance`` - winding resistance ``R(T_w) = R_0 (1 + alpha (T_w - T_0))``,
  ``alpha = 0.00393 /K``; ``T_w`` from a lumped thermal network (winding, stator iron; the IM
  adds a rotor-cage node), heated by copper loss and an iron loss
  ``P_fe = P_fe,r (psi/psi_r)^2 (0.5 |f/f_r| + 0.5 (f/f_r)^2)`` (hysteresis + eddy, Steinmetz
  form); capacities sped up so that a recording shows a 20-80 K rise.
* ``dead_time`` - per inverter leg a voltage error ``dv = -V_e tanh(i / i_0)`` (dead time and
  device drop with a smooth current-sign law; three-phase: the zero sequence of the three leg
  errors is removed, a star with an isolated neutral).  Equivalent dead time
  ``t_d = V_e / (V_dc f_pwm)``.
* ``saturation`` - DC armature / PMSM q axis: secant inductance
  ``L(i) = L_0 [1 - a + a / (1 + (i / i_s)^2)]`` (flux ``psi = L(i) i`` stays monotonic for
  ``a < 8/9``); IM: magnetising inductance a function of the main flux,
  ``L_m(psi_m) = L_m0 / (1 + (|psi_m| / psi_sat)^4)``.
* ``back_emf_error`` - see above.
* ``current_sensor_offset`` / ``current_sensor_gain`` - one phase (or the DC sensor) reads
  ``gain i + offset``.
* ``cogging`` - ``T_cog = sum_m A_m sin(m k_0 theta_m + phi_m)``, ``k_0 = lcm(Ns, 2 p)``
  (Zhu & Howe, IEEE Trans. Energy Conv. 15 (2000): the cogging period is the lcm of slots and
  poles), ``m = 1, 2, 3``.
* ``flux_harmonics`` - 5th and 7th harmonic in the magnet's phase flux linkage,
  ``psi_a = psi_pm cos t + psi_5 cos(5 t + phi_5) + psi_7 cos(7 t + phi_7)`` (t = theta_e);
  in dq (amplitude-invariant Park, d on the magnet) this is
  ``psi_m,dq = psi_pm + psi_5 e^{-j(6t + phi_5)} + psi_7 e^{j(6t + phi_7)}``.
* ``deep_bar`` - the bar's skin effect as a two-loop rotor ladder (two rotor circuits
  ``R1 + s L1`` and ``R2 + s L2`` in parallel on the main flux, the Foster form of the
  double-cage / deep-bar equivalent circuit, Boldea & Nasar, *The Induction Machine
  Handbook*, ch. 9), whose equivalent rotor impedance ``R_eq(f) + j 2 pi f L_eq(f)`` equals
  the single-cage ``Rr``, ``Llr`` at zero slip frequency and rises to ``(1 + rise_50Hz) Rr``
  at 50 Hz.  ``share_R = 1 - R_eq(0)/R_eq(50 Hz)``: the fraction of the 50 Hz (locked-rotor)
  rotor resistance that is frequency dependent.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

ALPHA_CU = 0.00393

ALL_EFFECTS = (
    "cogging", "flux_harmonics", "coulomb_friction", "viscous_friction", "inertia_error",
    "thermal_resistance", "dead_time", "saturation", "back_emf_error",
    "current_sensor_offset", "current_sensor_gain", "deep_bar",
)

#: effects that apply to a drive whose voltages are logged
EFFECTS_VOLTAGE = {
    "dc": ("coulomb_friction", "viscous_friction", "inertia_error", "thermal_resistance",
           "dead_time", "saturation", "back_emf_error", "current_sensor_offset",
           "current_sensor_gain"),
    "pmsm": ("cogging", "flux_harmonics", "coulomb_friction", "viscous_friction",
             "inertia_error", "thermal_resistance", "dead_time", "saturation",
             "back_emf_error", "current_sensor_offset", "current_sensor_gain"),
    "induction": ("coulomb_friction", "viscous_friction", "inertia_error",
                  "thermal_resistance", "dead_time", "saturation", "current_sensor_offset",
                  "current_sensor_gain", "deep_bar"),
}
#: effects for current-controlled drives (no voltages logged): the mechanical path only
EFFECTS_MECH = {
    "dc": ("coulomb_friction", "viscous_friction", "inertia_error", "back_emf_error"),
    "pmsm": ("cogging", "coulomb_friction", "viscous_friction", "inertia_error",
             "back_emf_error"),
}


def draw_effect(rng: np.random.Generator, name: str, machine: str, vd: dict) -> dict:
    """Draw the user-level magnitudes of one effect.

    Parameters
    ----------
    rng : numpy.random.Generator
    name : str
        Effect name (``ALL_EFFECTS``).
    machine : str
    vd : dict
        Variant data (``params.variant_data``).

    Returns
    -------
    dict
        JSON-serialisable magnitudes (SI); completed into a law by ``build_laws``.
    """
    r = vd["rated"]
    Tr, Ir, wr = r["T"], r["I"], r["omega"]
    Ipk = Ir * math.sqrt(2.0) if machine == "induction" else Ir
    sgn = float(rng.choice([-1.0, 1.0]))
    if name == "coulomb_friction":
        Tc = rng.uniform(0.01, 0.05) * Tr
        return dict(dT_c=Tc, T_static=Tc * rng.uniform(1.2, 1.8),
                    v_stribeck=rng.uniform(0.005, 0.03) * wr)
    if name == "viscous_friction":
        return dict(dB_extra=rng.uniform(0.01, 0.05) * Tr / (0.3 * wr))
    if name == "inertia_error":
        return dict(relative=sgn * rng.uniform(0.10, 0.50))
    if name == "back_emf_error":
        return dict(relative=sgn * rng.uniform(0.08, 0.20))
    if name == "thermal_resistance":
        return dict(target_rise_K=rng.uniform(25.0, 70.0), sensor=bool(rng.random() < 0.5),
                    tau_winding_s=rng.uniform(3.0, 8.0), tau_iron_s=rng.uniform(25.0, 60.0))
    if name == "dead_time":
        return dict(dead_time_s=rng.uniform(0.5e-6, 3.0e-6),
                    i0_rel=rng.uniform(0.02, 0.08))
    if name == "saturation":
        if machine == "induction":
            return dict(L_drop_at_rated=rng.uniform(0.08, 0.25))
        a = rng.uniform(0.35, 0.5)
        return dict(a=a, L_drop_at_rated=rng.uniform(0.10, min(0.35, 0.8 * a)))
    if name == "current_sensor_offset":
        ph = "a" if machine == "dc" else str(rng.choice(["a", "b", "c"]))
        return dict(offset_A=sgn * rng.uniform(0.005, 0.03) * Ipk, phase=ph)
    if name == "current_sensor_gain":
        ph = "a" if machine == "dc" else str(rng.choice(["a", "b", "c"]))
        return dict(gain=1.0 + sgn * rng.uniform(0.02, 0.10), phase=ph)
    if name == "cogging":
        return dict(peak_rel=rng.uniform(0.005, 0.03))
    if name == "flux_harmonics":
        return dict(psi5_rel=rng.uniform(0.002, 0.015), psi7_rel=rng.uniform(0.001, 0.01))
    if name == "deep_bar":
        return dict(rise_50Hz=rng.uniform(0.3, 0.7))
    raise ValueError(f"unknown effect {name!r}")


# --------------------------------------------------------------------------- laws

def stribeck(w: float, Tc: float, Ts: float, vs: float, weps: float) -> float:
    """Stribeck friction torque [N m] at speed ``w`` [rad/s] (see module docstring)."""
    return math.tanh(w / weps) * (Tc + (Ts - Tc) * math.exp(-abs(w) / vs))


def cogging_terms(rng: np.random.Generator, k0: int, peak: float) -> dict:
    """Cogging harmonics with orders ``k0, 2 k0, 3 k0`` scaled to a peak torque.

    Parameters
    ----------
    k0 : int
        Fundamental cogging order per mechanical revolution.
    peak : float
        Peak of the summed cogging torque [N m].

    Returns
    -------
    dict
        ``orders``, ``amplitudes_Nm``, ``phases_rad``, ``amplitude_Nm`` (peak of the sum).
    """
    orders = [k0, 2 * k0, 3 * k0]
    rel = [1.0, rng.uniform(0.2, 0.5), rng.uniform(0.05, 0.2)]
    ph = [float(x) for x in rng.uniform(0, 2 * math.pi, 3)]
    return _scale_cogging(orders, rel, ph, peak)


def _scale_cogging(orders, rel, ph, peak):
    th = np.linspace(0, 2 * math.pi / orders[0], 4001)
    s = sum(a * np.sin(k * th + p) for k, a, p in zip(orders, rel, ph))
    scale = peak / float(np.max(np.abs(s)))
    return dict(orders=[int(k) for k in orders], amplitudes_Nm=[float(a * scale) for a in rel],
                phases_rad=ph, amplitude_Nm=float(peak))


def cogging_torque(theta_m, terms: dict):
    """Cogging torque [N m] at mechanical angle(s) ``theta_m`` [rad]."""
    return sum(a * np.sin(k * np.asarray(theta_m) + p)
               for k, a, p in zip(terms["orders"], terms["amplitudes_Nm"], terms["phases_rad"]))


def saturation_is(a: float, drop: float, I_r: float) -> float:
    """Saturation current ``i_s`` [A] of ``L(i) = L0 [1 - a + a/(1 + (i/i_s)^2)]`` that gives
    a secant drop ``drop`` at ``I_r``."""
    x2 = 1.0 / (1.0 - drop / a) - 1.0
    return I_r / math.sqrt(x2)


def saturation_incremental_drop(a: float, i_s: float, i: float) -> float:
    """Relative drop of the incremental inductance ``d psi/di`` at current ``i``."""
    q = (i / i_s) ** 2
    return a * (1.0 - (1.0 - q) / (1.0 + q) ** 2)


def im_psi_sat(drop: float, psi_rated: float) -> float:
    """``psi_sat`` of ``Lm(psi) = Lm0 / (1 + (psi/psi_sat)^4)`` giving ``drop`` at
    ``psi_rated``."""
    return psi_rated / (drop / (1.0 - drop)) ** 0.25


def double_cage(Rr: float, Llr: float, rise: float, lam: float = 0.2) -> dict:
    """Double-cage rotor equivalent to a single cage at zero slip frequency.

    Two rotor circuits ``(R1, L1)`` (outer, resistive) and ``(R2, L2)`` (inner) in parallel on
    the main flux.  Zero-frequency equivalent: ``R1 R2/(R1 + R2) = Rr`` and
    ``(L1 R2^2 + L2 R1^2)/(R1 + R2)^2 = Llr``; ``L1 = lam Llr``; ``R1`` solved so that
    ``R_eq(50 Hz) = (1 + rise) Rr`` (on the low-``R1`` branch, capped at 95 % of the
    largest rise the ladder can give).

    Returns
    -------
    dict
        ``R1, L1, R2, L2`` [ohm, H], ``table`` of ``f_Hz, R_eq, L_eq``, ``share_R``.
    """
    def cage(r):
        R1 = r * Rr
        R2 = Rr * R1 / (R1 - Rr)
        L1 = lam * Llr
        L2 = (Llr * (R1 + R2) ** 2 - L1 * R2 ** 2) / R1 ** 2
        return R1, L1, R2, L2

    def req(r, f):
        R1, L1, R2, L2 = cage(r)
        w = 2 * math.pi * f
        Z1, Z2 = R1 + 1j * w * L1, R2 + 1j * w * L2
        Z = Z1 * Z2 / (Z1 + Z2)
        return Z.real, (Z.imag / w if w > 0 else (L1 * R2 ** 2 + L2 * R1 ** 2) / (R1 + R2) ** 2)

    grid = np.geomspace(1.02, 200.0, 400)
    rises = [req(r, 50.0)[0] / Rr - 1.0 for r in grid]
    r_peak = float(grid[int(np.argmax(rises))])
    rise = min(rise, 0.95 * max(rises))
    # the branch below the peak: both loops carry current at low slip frequency, so the
    # resistance already rises by several per cent at 5-10 Hz (the other branch hides the
    # effect below 20 Hz)
    r = brentq(lambda r: req(r, 50.0)[0] / Rr - 1.0 - rise, 1.02, r_peak)
    R1, L1, R2, L2 = cage(r)
    table = [dict(f_Hz=f, R_eq=req(r, f)[0], L_eq=req(r, f)[1])
             for f in (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)]
    share = 1.0 - Rr / req(r, 50.0)[0]
    return dict(R1=R1, L1=L1, R2=R2, L2=L2, table=table, share_R=share)
