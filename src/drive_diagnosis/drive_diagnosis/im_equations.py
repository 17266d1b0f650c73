"""Induction-machine residual equations: the rig's own T-circuit model with a reconstructed rotor flux.

The plant (:mod:`drive_plant.induction_motor`, seed 000 eq. (1)) in the stationary frame,
amplitude-invariant space vectors, rotor referred to the stator::

    dpsi_s/dt = v_s - Rs i_s                         psi_s = sigma Ls i_s + (Lm/Lr) psi_r
    dpsi_r/dt = -Rr i_r + j p omega_m psi_r          i_r   = (psi_r - Lm i_s) / Lr
    T_e = 3/2 p (psi_s x i_s) = 3/2 p (Lm/Lr) (psi_r x i_s)
    J domega_m/dt = T_e - B omega_m - T_c sg(omega_m) - T_L

``sigma Ls = Ls - Lm^2/Lr``, ``Ls = Lls + Lm``, ``Lr = Llr + Lm``; ``Rs``, ``Rr`` and ``Llr``
may vary from period to period (thermal network: ``Rs(theta_s)``, ``Rr(theta_r)``; deep bar:
``Rr``, ``Llr`` at the slip frequency, :class:`drive_plant.deep_bar.DeepBarRotor`).

**Rotor flux.** It is not measured. It is reconstructed by the *current model* (a flux
observer running on the nominal rotor equation, driven by the measured stator current and
the measured speed): over each period ``[t_k, t_k+1]`` with ``Rr_k``, ``Llr_k`` held (as the
plant holds them), the mean speed from the angle difference and ``i_s`` linear between the
samples, the rotor equation ``dpsi_r/dt = A psi_r + (Rr Lm/Lr) i_s``, ``A = -Rr/Lr + j p
omega_m``, is integrated exactly::

    psi_r(k+1) = e^{A h} psi_r(k) + (Rr Lm/Lr) [phi1 i_k + phi2 (i_k+1 - i_k)],
    phi1 = (e^{A h} - 1)/A,   phi2 = ((e^{A h} - 1)/(A h) - 1)/A.

Why the current model and not the voltage model (``psi_s = int (v - Rs i) dt``): the
voltage model is an open integrator, any voltage or current-sensor offset drifts it without
bound over a recording; the current model is a stable filter (time constant ``Lr/Rr``,
0.1 s here) whose error from a wrong initial flux dies out, so the flux is *re-initialised
from the measurements* continuously. A recording that starts from rest (the rig's runs)
starts it exactly at ``psi_r = 0``; otherwise the first ``5 Lr/Rr`` are masked.

A missing rotor effect (``Rr`` rising with the slip frequency, with the rotor temperature)
then shows in the *stator* voltage equation through the wrong reconstructed flux: to first
order, the residual's derivative with respect to the effect's parameters is the effect's
regressor (:func:`IMModel.jacobian`, a sensitivity by finite differences of the same
observer), so the fit stays linear least squares like the DC and PMSM paths.

**Residuals** (equation-error, one-step-ahead, ``y = measured - nominal``):

    stator (period k, V):  y_s = v_k - Rs_k (i_k + i_k+1)/2 - (psi_s(k+1) - psi_s(k))/h
                           with psi_s(k) = sigma Ls_k i_k + (Lm/Lr_k) psi_r(k)
    then rotated into the reconstructed rotor-flux frame at mid-period: ``Ed``, ``Eq``;
    mechanical (sample k, N m): y_M = T_e(k) - B omega - T_c sg - T_L - J domega/dt;
    zero sequence (A): y_Z = (i_a + i_b + i_c)/3.

Where the voltages are the commands through the nominal inverter and the stator current is
zero (below 2 % of rated: the converter off after a protection trip, the plant's open
stator) the terminal voltage is the decaying rotor flux's back EMF, not the zero command, so
``Ed``/``Eq`` are not used there (nor for the filters' settling either side); ``M`` is.

The slip frequency (deep bar) is the plant's: ``omega_slip = Rr (Lm/Lr) (psi_r x i_s) /
|psi_r|^2`` at ``t_k`` with the previous period's ``Rr``, held below ``|psi_r| = 1 mV s``.

**Current the model takes.** The stator current in all of the above is the measured one
through the nominal model's sensor calibration (``(reading - current_offset) /
current_gain``, :func:`drive_diagnosis.signals.prepare`; 1 and 0 in the machine files), times ``1 - c_i`` for a current-sensor gain effect (:class:`IMVariation`,
``c_i = 1 - 1/g``). With ``i_meas = g i`` the stator equation on the measured current is that
of every impedance (``Rs``, ``Lls``, ``Llr``, ``Lm``, ``Rr``) scaled by ``1/g`` (``psi_r`` and
``psi_s`` are linear in the current at fixed impedances and homogeneous of degree 1 in the
impedances at fixed current, ``Rr/Lr`` unchanged), while the torque ``T_e`` is of degree 2 in
the current and 1 in the impedances: the refinement's uniform direction in the voltages, a
different multiple in the motion (:class:`drive_diagnosis.im_effects.IMSensorGain`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from drive_plant.im_kernels import ladder_bar

from .equations import Context, Equation, _diff, _dilate, lowpass, motion_signals, rest_speed
from .signals import DriveSignals, NominalModel

_PSI_MIN = 1.0e-3      # [V s], the plant's threshold for an undefined slip frequency


@numba.njit(cache=True, error_model="numpy")
def rotor_flux_observer(i_al, i_be, w_e, Rr_T, kt, Llr0, Lm, sR, sL, deep, R_lad, L_lad, R0, L0,
                        dRr, dLlr, psi0_a, psi0_b, h):
    """Current-model rotor flux over the record (module docstring).

    Parameters
    ----------
    i_al, i_be : ndarray
        Measured stator current [A], stationary frame, per sample.
    w_e : ndarray
        Electrical rotor speed ``p omega_m`` over ``[t_k, t_k+1]`` [rad/s].
    Rr_T : ndarray
        DC rotor resistance at the rotor temperature [ohm] per sample.
    kt : ndarray
        Resistivity factor ``1 + alpha_Al (theta_r - T_ref)`` per sample.
    Llr0, Lm : float
        Rotor leakage (DC) and magnetising inductance [H].
    sR, sL : float
        Deep-bar shares of ``Rr`` and ``Llr`` (:class:`~drive_core.im_params.DeepBarRotorParams`).
    deep : bool
        Deep-bar rotor on.
    R_lad, L_lad, R0, L0 : ndarray, ndarray, float, float
        The bar ladder (resistances [ohm/m], inductances [H/m]) and its DC values.
    dRr, dLlr : ndarray
        Additive changes of ``Rr`` [ohm] and ``Llr`` [H] per sample (effects, sensitivities).
    psi0_a, psi0_b : float
        Initial rotor flux [V s].
    h : float
        Sampling period [s].

    Returns
    -------
    psi_a, psi_b, Rr, Llr, f_slip : ndarray
        Rotor flux at ``t_k`` [V s]; ``Rr``, ``Llr`` held over ``[t_k, t_k+1]``; slip
        frequency at ``t_k`` [Hz].
    """
    n = i_al.shape[0]
    pa = np.empty(n)
    pb = np.empty(n)
    Rr = np.empty(n)
    Llr = np.empty(n)
    fs = np.empty(n)
    psi = complex(psi0_a, psi0_b)
    f_prev = 0.0
    Rr_prev = Rr_T[0] + dRr[0]
    Lr_prev = Lm + Llr0 + dLlr[0]
    for k in range(n):
        pa[k] = psi.real
        pb[k] = psi.imag
        n2 = psi.real * psi.real + psi.imag * psi.imag
        if n2 >= _PSI_MIN * _PSI_MIN:
            cross = psi.real * i_be[k] - psi.imag * i_al[k]
            f_prev = Rr_prev * (Lm / Lr_prev) * cross / n2 / (2.0 * math.pi)
        fs[k] = f_prev
        if deep:
            Rb, Lb = ladder_bar(f_prev, kt[k], R_lad, L_lad)
            Rr_k = Rr_T[k] / kt[k] * ((1.0 - sR) * kt[k] + sR * Rb / R0) + dRr[k]
            Llr_k = Llr0 * ((1.0 - sL) + sL * Lb / L0) + dLlr[k]
        else:
            Rr_k = Rr_T[k] + dRr[k]
            Llr_k = Llr0 + dLlr[k]
        Rr[k] = Rr_k
        Llr[k] = Llr_k
        Rr_prev = Rr_k
        Lr = Lm + Llr_k
        Lr_prev = Lr
        if k == n - 1:
            break
        A = complex(-Rr_k / Lr, w_e[k])
        Ah = A * h
        e = np.exp(Ah)
        phi1 = (e - 1.0) / A
        if abs(Ah) > 1e-6:
            phi2 = ((e - 1.0) / Ah - 1.0) / A
        else:
            phi2 = 0.5 * h * (1.0 + Ah / 3.0)
        i0 = complex(i_al[k], i_be[k])
        i1 = complex(i_al[k + 1], i_be[k + 1])
        psi = e * psi + (Rr_k * Lm / Lr) * (phi1 * i0 + phi2 * (i1 - i0))
    return pa, pb, Rr, Llr, fs


@dataclass
class IMVariation:
    """Changes of the nominal IM model (what an effect or a refinement perturbs).

    Arrays are per sample (or scalars); zero means the nominal model.
    """

    dRs: object = 0.0       # [ohm] additive, per sample or scalar
    dRr: object = 0.0       # [ohm]
    dLlr: object = 0.0      # [H]
    dLls: float = 0.0       # [H]
    dLm: float = 0.0        # [H]
    sR: float | None = None  # deep-bar shares replacing the nominal ones (None: nominal)
    sL: float | None = None
    c_i: float = 0.0        # [-] current-sensor gain g: the model takes i = (1 - c_i) i_meas, c_i = 1 - 1/g
    #: [K] rotor temperature change, per sample or scalar: the DC rotor resistance
    #: ``Rr_T = Rr (1 + alpha_r (theta_r - T_ref))`` and the bar ladder's resistivity ``k_T``
    #: (the deep bar's frequency scale ``f / k_T``) follow it, as in the plant
    dT_r: object = 0.0

    def __add__(self, other: "IMVariation") -> "IMVariation":
        """Both changes together (shares: ``other``'s where it sets them; current scales
        multiply: ``1 - c = (1 - c_1)(1 - c_2)``)."""
        return IMVariation(dRs=self.dRs + other.dRs, dRr=self.dRr + other.dRr,
                           dLlr=self.dLlr + other.dLlr, dLls=self.dLls + other.dLls,
                           dLm=self.dLm + other.dLm,
                           sR=other.sR if other.sR is not None else self.sR,
                           sL=other.sL if other.sL is not None else self.sL,
                           c_i=1.0 - (1.0 - self.c_i) * (1.0 - other.c_i),
                           dT_r=self.dT_r + other.dT_r)


@dataclass
class IMNominal:
    """The nominal IM model beyond the T circuit: thermal and deep-bar switches (from the
    recording's description: the plant's ``thermal``/``deep_bar`` parameters)."""

    thermal: bool = False
    deep_bar: bool = False
    ambient: float = 20.0
    thermal_period: float = 0.1
    thermal_params: dict = field(default_factory=dict)
    share_R: float = 0.0
    share_L: float = 0.0

    def to_mapping(self) -> dict:
        return {"thermal": self.thermal, "deep_bar": self.deep_bar, "ambient": self.ambient,
                "thermal_period": self.thermal_period, "thermal_params": dict(self.thermal_params),
                "deep_bar_shares": {"share_R": self.share_R, "share_L": self.share_L}}


def ladder_arrays():
    """The plant's ladder as ``(R, L, R0, L0)`` (the default fit of :class:`LadderParams`)."""
    from drive_core.im_params import LadderParams
    lad = LadderParams()
    R = np.array(lad.resistances, float)
    L = np.array(lad.inductances, float)
    R0, L0 = ladder_bar(0.0, 1.0, R, L)
    return R, L, float(R0), float(L0)


class IMModel:
    """Evaluates the IM residual equations for a variation of the nominal model."""

    def __init__(self, sig: DriveSignals, model: NominalModel, w_int: np.ndarray):
        self.sig = sig
        self.model = model
        self.P = model.spec.parameters
        self.nom: IMNominal = model.extras if isinstance(model.extras, IMNominal) else IMNominal()
        self.h = sig.dt
        self.w_e = self.P.p * w_int
        self.R_lad, self.L_lad, self.R0, self.L0 = ladder_arrays()
        from drive_core.im_params import ALPHA_ALUMINIUM, ALPHA_COPPER
        tp = self.nom.thermal_params
        self.alpha_s = float(tp.get("alpha_s", ALPHA_COPPER))
        self.alpha_r = float(tp.get("alpha_r", ALPHA_ALUMINIUM))
        n = sig.n
        ia = sig.i_alpha
        i0 = math.hypot(ia[0], sig.i_beta[0])
        self.psi0 = (0.0, 0.0)
        self.settle = 0
        I_r = model.spec.rated.I or 1.0
        if i0 > 0.05 * I_r:
            # not started from rest: the flux's initial value is unknown; the observer's
            # error decays with Lr/Rr
            self.psi0 = (self.P.Lm * ia[0], self.P.Lm * sig.i_beta[0])
            self.settle = int(5.0 * self.P.Lr / self.P.Rr / self.h)
        # nominal temperatures: measured, or the nominal thermal network, or the ambient
        self.T_s = sig.temp_stator if sig.temp_stator is not None else np.full(n, self.nom.ambient)
        self.T_r = sig.temp_rotor if sig.temp_rotor is not None else np.full(n, self.nom.ambient)
        self.temperatures = "measured" if sig.temp_stator is not None else "ambient"
        self.frame = None
        #: the point the sensitivities are taken about (None: the nominal model); see
        #: :meth:`relinearise_at`
        self.offset: IMVariation | None = None
        base = self.evaluate(IMVariation(), keep=True)
        if self.nom.thermal and sig.temp_stator is None:
            self.T_s, self.T_r = self._thermal(base)
            self.temperatures = "nominal thermal network"
            base = self.evaluate(IMVariation(), keep=True)
        self.base = base
        self.nominal_base = base

    # -------------------------------------------------------------- pieces
    def _thermal(self, base) -> tuple[np.ndarray, np.ndarray]:
        """Temperatures from the nominal thermal network driven by the reconstructed losses."""
        from drive_core.im_params import ThermalParams
        from drive_plant.thermal import ThermalNetwork
        P = self.P
        tp = ThermalParams.from_mapping(self.nom.thermal_params or {}, "nominal thermal_params")
        tp = tp.replace(T_ref=P.T_ref, T_ambient=self.nom.ambient)
        net = ThermalNetwork(tp, P.Rs, P.Rr)
        n, h = self.sig.n, self.h
        m = max(1, round(self.nom.thermal_period / h))
        Ts, Tr = np.empty(n), np.empty(n)
        is2 = self.sig.i_alpha ** 2 + self.sig.i_beta ** 2
        ir = base["i_r"]
        ir2 = np.abs(ir) ** 2 * base["Rr"] / (P.Rr * (1 + tp.alpha_r * (self.T_r - P.T_ref)))
        w_sl = 2 * np.pi * base["f_slip"]
        ws = np.abs(w_sl + self.w_e)
        for s in range(0, n, m):
            f = min(n, s + m)
            Ts[s:f], Tr[s:f] = net.theta_s, net.theta_r
            if f - s < 1:
                continue
            net.step((f - s) * h, float(is2[s:f].mean()), float(ir2[s:f].mean()), float(ws[s:f].mean()),
                     float(np.abs(w_sl[s:f]).mean()), float(np.abs(self.w_e[s:f]).mean() / P.p),
                     self.nom.ambient)
        return Ts, Tr

    def shares(self) -> tuple[float, float]:
        """Deep-bar shares ``(share_R, share_L)`` at the linearisation point."""
        o = self.offset
        sR = o.sR if o is not None and o.sR is not None else self.nom.share_R
        sL = o.sL if o is not None and o.sL is not None else self.nom.share_L
        return sR, sL

    def relinearise_at(self, offset: IMVariation | None) -> None:
        """Take the sensitivities (:meth:`jacobian`) about ``nominal + offset`` (None: back to
        the nominal model); the frame stays the nominal model's."""
        self.offset = offset
        self.base = self.evaluate(IMVariation(), keep=True)

    def evaluate(self, var: IMVariation, keep: bool = False) -> dict:
        """Residuals ``{"Ed", "Eq", "M"(without the mechanical parameters' terms: T_e)}``
        for the variation ``var`` (on top of :attr:`offset`), in the nominal model's
        rotor-flux frame."""
        if self.offset is not None:
            var = self.offset + var
        P, sig, h = self.P, self.sig, self.h
        n = sig.n
        nom = self.nom
        one = np.ones(n)
        Lm = P.Lm + var.dLm
        kt = 1.0 + self.alpha_r * (self.T_r + var.dT_r - P.T_ref)
        Rr_T = P.Rr * kt
        sR = nom.share_R if var.sR is None else var.sR
        sL = nom.share_L if var.sL is None else var.sL
        deep = bool(nom.deep_bar or var.sR is not None or var.sL is not None)
        k_i = 1.0 - var.c_i       # the current the model takes per (calibrated) measured ampere
        i_al, i_be = (sig.i_alpha, sig.i_beta) if k_i == 1.0 else (k_i * sig.i_alpha, k_i * sig.i_beta)
        pa, pb, Rr, Llr, fs = rotor_flux_observer(
            i_al, i_be, self.w_e, Rr_T, kt, P.Llr, Lm, sR, sL, deep,
            self.R_lad, self.L_lad, self.R0, self.L0, np.asarray(var.dRr * one, float),
            np.asarray(var.dLlr * one, float), self.psi0[0], self.psi0[1], h)
        psi = pa + 1j * pb
        i = i_al + 1j * i_be
        Lr = Lm + Llr
        Ls = P.Lls + var.dLls + Lm
        sLs = Ls - Lm * Lm / Lr
        Rs = P.Rs * (1.0 + self.alpha_s * (self.T_s - P.T_ref)) + var.dRs * one
        psi_s = sLs * i + (Lm / Lr) * psi
        i_next = np.concatenate([i[1:], i[-1:]])
        ps_next = np.concatenate([psi_s[1:], psi_s[-1:]])
        y_s = sig.v_s - Rs * 0.5 * (i + i_next) - (ps_next - psi_s) / h if sig.v_s is not None else None
        if self.frame is None:
            psi_next = np.concatenate([psi[1:], psi[-1:]])
            self.frame = np.angle(psi + psi_next)          # mid-period flux angle
            self.frame_k = np.angle(psi)
        rot = np.exp(-1j * self.frame)
        T_e = 1.5 * P.p * (Lm / Lr) * (psi.real * i.imag - psi.imag * i.real)
        out = {"T_e": T_e}
        if y_s is not None:
            y = y_s * rot
            y[-1] = 0.0
            out["Ed"], out["Eq"] = y.real, y.imag
        if keep:
            out.update(psi=psi, Rr=Rr, Llr=Llr, f_slip=fs, i_r=(psi - Lm * i) / Lr, Rs=Rs, sLs=sLs)
        return out

    def jacobian(self, var: IMVariation, eps: float = 1.0) -> dict:
        """``(y(var) - y(nominal)) / eps`` per equation (``var`` scaled by ``eps``):
        the regressor of an effect whose size is one unit of ``var``."""
        r = self.evaluate(var)
        out = {}
        for e in ("Ed", "Eq"):
            if e in r:
                out[e] = (r[e] - self.base[e]) / eps
        out["M"] = (r["T_e"] - self.base["T_e"]) / eps
        return out


def build_im(sig: DriveSignals, model: NominalModel) -> Context:
    """Residual equations of the nominal IM model on ``sig`` (module docstring)."""
    ctx = Context(sig, model)
    dt, n = sig.dt, sig.n
    a = ctx.a
    # the mechanical band: the second difference of a 1024-count encoder angle at 5 kHz
    # (the IM rig) has 1.4 N m rms of quantisation noise below 150 Hz (J domega/dt), 0.02 N m
    # below 30 Hz (it grows as f_cut^2.5); the mechanical dynamics are far slower
    f_m = min(30.0, 0.1 / dt)
    f_e = motion_signals(sig, a)
    w_int, w_c, acc, w_s = a["w_int"], a["w_c"], a["acc"], a["w_s"]
    im = IMModel(sig, model, w_int)
    a["im"] = im
    b = im.base
    P = ctx.P
    # the reconstructed rotor-flux frame: d on psi_r
    rot_k = np.exp(-1j * im.frame_k)
    i = sig.i_alpha + 1j * sig.i_beta
    idq = i * rot_k
    sig.i_d, sig.i_q = idq.real, idq.imag
    i_mid = 0.5 * (i + np.concatenate([i[1:], i[-1:]]))
    idq_m = i_mid * np.exp(-1j * im.frame)
    di = np.concatenate([np.diff(i), [0.0]]) / dt
    didq = di * np.exp(-1j * im.frame)
    the_mid = im.frame            # used by the dq image of the dead-time error
    w_psi = lowpass(_diff(np.unwrap(im.frame_k), dt), min(200.0, 0.1 / dt), dt)
    a.update(i_d=sig.i_d, i_q=sig.i_q, id_m=idq_m.real, iq_m=idq_m.imag, did=didq.real, diq=didq.imag,
             the=im.frame_k, the_mid=the_mid, we_int=w_psi, sg=np.sign(w_s), s_T=np.ones(n),
             T_e=b["T_e"], psi_r=np.abs(b["psi"]), f_slip=b["f_slip"], Rr_nom=b["Rr"])
    edge = max(int(round(2.0 / (f_m * dt))), 5)
    valid = np.ones(n, bool)
    valid[:edge] = valid[-edge:] = False
    valid[:im.settle] = False
    if sig.in_gap is not None:
        valid &= ~_dilate(sig.in_gap, 2)      # interpolated across a gap: never fitted
    # flux build-up (the slip frequency, and with it the deep-bar rotor, is undefined there)
    pr = np.abs(b["psi"])
    # the flux level of the run: its median (robust to a run whose flux leaves its reference)
    ref = float(np.median(pr)) if n else 0.0
    weak = _dilate(pr < 0.25 * ref, edge)
    valid &= ~weak
    # the flux build-up from rest runs at slip frequencies of hundreds of hertz (where the
    # deep-bar Rr is several times its DC value); its flux error decays with Lr/Rr: the
    # first 3 Lr/Rr after the flux reaches half its level are not used either
    up = np.nonzero(pr >= 0.5 * ref)[0]
    if len(up):
        valid[:min(n, up[0] + int(3.0 * P.Lr / P.Rr / dt))] = False
    moving = _dilate(np.abs(w_s) < rest_speed(w_s, sig), edge)
    T_L = sig.T_L
    y_m = b["T_e"] - P.B * w_c - P.T_coulomb * np.sign(w_s) - T_L - P.J * acc
    ctx.eqs["M"] = Equation("M", y_m, "N m", "theta_m", 2, P.J, "dJ", valid & ~moving, f_m)
    if sig.has_voltage:
        sLs = float(np.median(b["sLs"]))
        # no stator current with the flux still there: the converter is off (a protection
        # trip, the open stator of the plant): the terminal voltage is the decaying rotor
        # flux's back EMF, not the (zero) command the voltages are taken from, so the stator
        # equation does not hold there (its residual would be the whole EMF, and a thermal
        # drift fitted to it came out 20 % high); recorded terminal voltages are that EMF
        I_r = model.spec.rated.I or 1.0
        off = np.zeros(n, bool)
        if sig.v_source == "command":
            off = _dilate(np.hypot(sig.i_alpha, sig.i_beta) < 0.02 * I_r, edge)
        ctx.eqs["Ed"] = Equation("Ed", b["Ed"], "V", "id", 1, sLs, None, valid & ~off, f_e)
        ctx.eqs["Eq"] = Equation("Eq", b["Eq"], "V", "iq", 1, sLs, None, valid & ~off, f_e)
    if sig.has_voltage and sig.i_abc is not None:
        # the currents whose signs the converter's error follows, as on the PMSM path: the
        # phase currents about a common sensor offset (the median zero sequence: the true
        # currents sum to zero); effects.expected_sign takes them with their noise
        a["i_sign"] = sig.i_abc - float(np.median(sig.i_abc.sum(axis=1) / 3.0))
    if sig.i_abc is not None:
        y_z = sig.i_abc.sum(axis=1) / 3.0
        ctx.eqs["Z"] = Equation("Z", y_z, "A", "i0", 0, 1.0, None, np.ones(n, bool) & valid, f_e)
    for eq in ctx.eqs.values():
        eq.yf = eq.filt(eq.y, dt)
    return ctx
