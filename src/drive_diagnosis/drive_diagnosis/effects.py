"""The effect library: each candidate is a parameterised physical model with a signature.

A candidate adds ``Phi theta`` to the residual equations of :mod:`drive_diagnosis.equations`
(``y = g_nom - g_true`` etc., linear in its parameters ``theta``; hyper-parameters such as
an order or a time constant are a small grid of *variants*, the best fitted one kept). Signs
follow ``y = nominal - truth`` so that ``theta`` is ``truth - nominal``.

=====================  ===================================================  ====================
effect                 regressors (equation: column)                        parameters
=====================  ===================================================  ====================
refinement (always)    E: i, di/dt (DC); Ed/Eq: i, di/dt, omega_e i         dR, dL (dLd, dLq)
                       (PMSM: an axis whose di/dt is not excited above the
                       current sensors' noise keeps its inductance:
                       inductance_excited)
back_emf_error         E/Eq: omega;  M: -i (DC) / -3/2 p i_q                dKe, dKt / dPsi
                       (common: one constant for both; separate; drift:
                       omega theta_T(t), the magnet heating)
current_sensor_gain    E: -(R i + L di/dt (+ omega_e L i)); M: +T_e          c = 1 - 1/g
current_sensor_offset  DC E: -R, M: +Kt;  PMSM Z: 1 (zero sequence)          offset [A]
inertia_error          M: domega/dt                                          dJ
viscous_friction       M: omega                                              dB
coulomb_friction       M: sg(omega) (+ sg(omega) exp(-(omega/w_s)^2))        dT_c (dT_s)
cogging                M: -cos(k theta_m), -sin(k theta_m), k = N_c, 2 N_c   a_k, b_k
flux_harmonics         Ed: omega_e sin(6,12 theta_e); Eq: omega_e cos(..);   Psi_d6, Psi_d12,
                       M: -3/2 p (sin(..) i_d, cos(..) i_q)                  Psi_q6, Psi_q12
dead_time              E: sign(i) (DC);  Ed/Eq: -dv_dq(sign(i_abc)) (three-  dV
                       phase: the secant of the nominal inverter, limit
                       included; PMSM second pass: the signs given the
                       period's residual; at the inverter's limit: the
                       secant at the fitted size)
thermal_resistance     E: i theta_T(t) (theta_T: copper loss through a       dR_end
                       first-order thermal network, tau on a grid; DC
                       second pass: the plant's network, loss growing
                       with R, at the fitted size, tau refined)
saturation             E: -3 L i^2 di/dt (Eq: -3 Lq i_q^2 di_q/dt,           k_sat
                       Ed: omega_e Lq i_q^3);  L(i) = L (1 - k i^2) (PMSM
                       second pass: the atan flux map's shape, iterated)
=====================  ===================================================  ====================

``tolerance`` says what counts as missing physics rather than a nominal value a few percent
off (a tuning): a parametric effect smaller than it is kept in the updated model as a
*refinement* but not reported as an effect.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from drive_plant.im_kernels import inverter_limit

from .equations import Context, _mid


class Effect:
    """Base of the candidates (see the module table)."""

    name = ""
    key = ""
    params: tuple = ()
    signature = ""
    base = False

    def applicable(self, ctx: Context) -> bool:
        return True

    def regressors(self, ctx: Context) -> dict:
        raise NotImplementedError

    def significant(self, th: np.ndarray, sd: np.ndarray, ctx: Context) -> tuple[bool, str]:
        """Beyond the tuning tolerance? ``(yes, magnitude in words)``."""
        return True, ""

    def parameters(self, th: np.ndarray, sd: np.ndarray, ctx: Context) -> dict:
        out = {}
        for n, v, s in zip(self.params, th, sd):
            out[n] = float(v)
            out[n + "_sd"] = float(s)
        return out

    def apply(self, th: np.ndarray, ctx: Context, upd: dict) -> str:
        """Write the fitted parameters into the updated model mapping; say what was done."""
        return "not representable in the rig's machine file (reported only)"

    def tstat(self, th: np.ndarray, sd: np.ndarray) -> float:
        """Evidence that the effect is there: its largest parameter in standard errors."""
        return float(np.max(np.abs(th) / np.maximum(sd, 1e-300))) if len(th) else 0.0

    def named(self, th: np.ndarray, sd: np.ndarray, ctx: Context) -> list[tuple[str, dict, str]]:
        """The vocabulary effects this fit amounts to: ``[(name, parameters, words)]`` (empty
        when within the tuning tolerance)."""
        ok, words = self.significant(th, sd, ctx)
        return [(self.name, self.parameters(th, sd, ctx), words)] if ok else []

    def label(self) -> str:
        return self.key or self.name


def _zeros(ctx, k):
    return np.zeros((ctx.sig.n, k))


def _col(*xs):
    return np.stack(xs, axis=1)


class Refinement(Effect):
    name = "refinement"
    key = "refinement"
    base = True
    signature = "winding resistance and inductance re-estimated (nominal values a few % off)"

    def applicable(self, ctx):
        self._params = ("dR", "dL") if ctx.sig.machine == "dc" else ("dR", "dLd", "dLq")
        self.held = ()           # PMSM: the inductances kept (axis not excited, inductance_excited)
        return ctx.sig.has_voltage

    @property
    def params(self):
        return self._params

    def regressors(self, ctx):
        a = ctx.a
        if ctx.sig.machine == "dc":
            self._params = ("dR", "dL")
            return {"E": _col(a["i_m"], a["di"])}
        we = a["we_int"]
        Ed = {"dR": a["id_m"], "dLd": a["did"], "dLq": -we * a["iq_m"]}
        Eq = {"dR": a["iq_m"], "dLd": we * a["id_m"], "dLq": a["diq"]}
        self.held = tuple(n for n, x in (("dLd", "did"), ("dLq", "diq")) if not inductance_excited(ctx, x))
        self._params = tuple(n for n in ("dR", "dLd", "dLq") if n not in self.held)
        return {"Ed": _col(*(Ed[n] for n in self._params)), "Eq": _col(*(Eq[n] for n in self._params))}

    def apply(self, th, ctx, upd):
        P = upd["parameters"]
        if ctx.sig.machine == "dc":
            P["R"] = max(P["R"] + th[0], 1e-6)
            P["L"] = max(P["L"] + th[1], 1e-9)
            return "R, L re-estimated"
        for n, v in zip(self._params, th):
            k = n[1:]
            P[k] = max(P[k] + v, 1e-6 if k == "R" else 1e-9)
        held = [n[1:] for n in self.held]
        if held:
            return (f"R, L re-estimated; {', '.join(held)} kept at the nominal value (the axis current "
                    f"is not excited above the current sensors' noise: not identifiable)")
        return "R, L re-estimated"


#: in-band excitation of a current derivative over its noise floor (std ratio) needed to
#: refine that axis' inductance: the errors-in-variables bias is about the variance ratio,
#: so 10 keeps it below 1 %
EXCITATION_SNR = 10.0


def current_derivative_floor(ctx, eq) -> float:
    """Standard deviation [A/s] of the state-variable-filtered period difference ``di/dt`` of a
    rotor-frame current due to the current sensors alone (white noise ``current_sigma``, seed
    003's amplitude-invariant Park of three sensors: ``sqrt(2/3) sigma``), through the
    equation's filter ``eq`` (:func:`drive_diagnosis.equations.lowpass`): ``sigma_d sqrt(sum
    g_k^2)``, ``g`` the filtered difference of a unit impulse."""
    from .equations import current_sigma
    s = current_sigma(ctx.spec) * (math.sqrt(2.0 / 3.0) if ctx.sig.i_abc is not None else 1.0)
    dt = ctx.sig.dt
    m = int(min(ctx.sig.n, 20.0 / (eq.f_cut * dt) + 64))
    imp = np.zeros(m)
    imp[m // 2] = 1.0
    g = eq.filt(np.diff(imp) / dt, dt)
    return float(s * np.sqrt(np.sum(g * g)))


def inductance_excited(ctx, deriv: str) -> bool:
    """Is the axis' inductance identifiable from this recording (the PMSM refinement)?

    The inductance's regressor is the period difference ``di/dt`` of the measured current
    (equations, seed 003 eq. (2)); its sensor noise is in the target too (``-L n'``), so least
    squares on a derivative whose in-band excitation is not well above that noise is an
    errors-in-variables estimate biased towards ``-L`` (the fraction ``var(n')/var(di/dt)``; in
    closed loop, where the controller feeds the noise back, by more). With FOC at ``i_d = 0``
    the d current's in-band derivative is *below* the noise floor (0.7 A/s against 1.2 A/s on
    the rig's PMSM), which put the updated ``Ld`` 12-46 % low on exact-model recordings: such
    an axis is not excited and its inductance is kept. True when the filtered derivative's std
    on the equation's mask is at least :data:`EXCITATION_SNR` times
    :func:`current_derivative_floor`."""
    eq = ctx.eqs["Ed" if deriv == "did" else "Eq"]
    x = eq.filt(ctx.a[deriv], ctx.sig.dt)[eq.mask]
    return bool(len(x) and np.std(x) >= EXCITATION_SNR * current_derivative_floor(ctx, eq))


class BackEMF(Effect):
    """Back-EMF / torque-constant error (DC Ke, Kt; PMSM psi_pm), optionally drifting (magnet heating)."""

    name = "back_emf_error"
    signature = ("voltage residual proportional to speed and torque residual proportional to "
                 "current; drift variant: growing with the losses (magnet temperature)")

    def __init__(self, mode: str = "common", tau: float | None = None):
        self.mode = mode
        self.tau = tau
        self.key = f"back_emf_error[{mode}{'' if tau is None else f',tau={tau:.3g}s'}]"

    def applicable(self, ctx):
        self._dc = ctx.sig.machine == "dc"
        if self.mode == "separate" and not ctx.sig.has_voltage:
            return False
        return True

    @property
    def params(self):
        if self.mode == "separate":
            return ("dKe", "dKt") if self._dc else ("dPsi_emf", "dPsi_torque")
        if self.mode == "drift":
            return ("dK_end",) if self._dc else ("dPsi_end",)
        return ("dK",) if self._dc else ("dPsi",)

    def regressors(self, ctx):
        a = ctx.a
        self._dc = ctx.sig.machine == "dc"
        shape = thermal_shape(ctx, self.tau) if self.mode == "drift" else None
        if self._dc:
            e, m, eq = a["w_int"], -a["i"], "E"
        else:
            p = ctx.P.p
            e, m, eq = a["we_int"] * _mid(a["s_T"]), -1.5 * p * a["i_q"] * a["s_T"], "Eq"
        out = {}
        if self.mode == "separate":
            out[eq] = _col(e, np.zeros_like(e))
            out["M"] = _col(np.zeros_like(m), m)
        else:
            if shape is not None:
                e, m = e * _mid(shape), m * shape
            if ctx.sig.has_voltage:
                out[eq] = e[:, None]
            out["M"] = m[:, None]
        return out

    def _nominal(self, ctx):
        if self._dc:
            # Ke unknown (a mechanical-only sidecar): in SI it is the torque constant
            return (ctx.P.Ke if ctx.P.Ke is not None else ctx.P.Kt), ctx.P.Kt
        return ctx.P.psi_pm, ctx.P.psi_pm

    def significant(self, th, sd, ctx):
        ke, kt = self._nominal(ctx)
        if self.mode == "separate":
            re, rt = th[0] / ke, th[1] / kt
            ok = abs(re) > 0.05
            return ok, f"{'Ke' if self._dc else 'psi_pm (EMF)'} {100 * re:+.1f} %, " \
                       f"{'Kt' if self._dc else 'psi_pm (torque)'} {100 * rt:+.1f} %"
        r = th[0] / ke
        return abs(r) > 0.05, f"{100 * r:+.1f} %" + (" by the end of the run" if self.mode == "drift" else "")

    def _consistent_nominal(self, ctx) -> bool:
        ke, kt = self._nominal(ctx)
        return abs(ke / kt - 1.0) < 0.02

    def named(self, th, sd, ctx):
        """Separate fit: the EMF constant from the voltage, the torque constant from the motion.

        Physically (SI) the two are one constant (DC ``Kt = Ke``; PMSM ``psi_pm`` in both). If
        the nominal model has them equal, an EMF error moves both, while a torque constant
        off with the EMF right is the current sensor's gain: ``g = K_emf / K_torque``. If the
        nominal model has them unequal (seed 002's datasheet: ``Kt/Ke = sqrt 3``) the fit says
        which of them the recording contradicts.
        """
        if self.mode != "separate":
            return super().named(th, sd, ctx)
        ke, kt = self._nominal(ctx)
        kef, ktf = ke + th[0], kt + th[1]
        re, rt = th[0] / ke, th[1] / kt
        out = []
        params = self.parameters(th, sd, ctx)
        Kn = ("Ke", "Kt") if self._dc else ("psi_pm (back-EMF)", "psi_pm (torque)")
        if self._consistent_nominal(ctx):
            if abs(re) > 0.05:
                out.append((self.name, params, f"{Kn[0]} {100 * re:+.1f} % ({kef:.4g}), {Kn[1]} {100 * rt:+.1f} %"))
            g = kef / ktf
            if abs(g - 1.0) > GAIN_TOLERANCE:
                out.append(("current_sensor_gain", {"gain": g, "gain_sd": float(np.hypot(sd[0] / ktf, kef * sd[1] / ktf ** 2))},
                            f"gain {g:.4f}: the torque constant seen through the current sensor is "
                            f"{ktf:.4g}, the back-EMF constant {kef:.4g}"))
        elif max(abs(re), abs(rt)) > 0.05:
            out.append((self.name, params,
                        f"the nominal {Kn[0]}/{Kn[1]} = {ke / kt:.4f} but the recording gives {kef:.4g} / {ktf:.4g} "
                        f"= {kef / ktf:.4f}; {Kn[0]} {100 * re:+.1f} %, {Kn[1]} {100 * rt:+.1f} %"))
        return out

    def parameters(self, th, sd, ctx):
        out = super().parameters(th, sd, ctx)
        ke, kt = self._nominal(ctx)
        if self._dc:
            if self.mode == "separate":
                out.update(Ke=ke + th[0], Kt=kt + th[1], Ke_over_Kt=(ke + th[0]) / (kt + th[1]))
            elif self.mode == "common":
                out.update(Ke=ke + th[0], Kt=kt + th[0])
        else:
            if self.mode == "separate":
                out.update(psi_pm_emf=ke + th[0], psi_pm_torque=kt + th[1])
            elif self.mode == "common":
                out.update(psi_pm=ke + th[0], relative=th[0] / ke)
            else:
                alpha = ctx.model.extras.thermal.alpha_pm
                out.update(relative_end=th[0] / ke, magnet_temperature_rise_K=th[0] / ke / alpha,
                           tau_s=self.tau)
        return out

    def apply(self, th, ctx, upd):
        P = upd["parameters"]
        if self.mode == "drift":
            return "a drift: the plant's magnet thermal model carries it (not written)"
        if self.mode == "separate" and self._consistent_nominal(ctx):
            ke, kt = self._nominal(ctx)
            g = (ke + th[0]) / (kt + th[1])
            upd["sensors"]["current_gain"] = upd["sensors"].get("current_gain", 1.0) * g
            # the refinement's impedances are those seen through the sensor (R / g): the plant's
            # winding has g times them
            for k in ("R", "L", "Ld", "Lq"):
                if k in P:
                    P[k] = P[k] * g
            if self._dc:
                P["Ke"] = P["Kt"] = P["Ke"] + th[0]
                return "Ke = Kt from the back-EMF, sensors.current_gain from their ratio"
            P["psi_pm"] = P["psi_pm"] + th[0]
            return "psi_pm from the back-EMF, sensors.current_gain from the torque constant"
        if self._dc:
            dke, dkt = (th[0], th[1]) if self.mode == "separate" else (th[0], th[0])
            if "Ke" not in P:    # a mechanical-only sidecar: the torque constant is what was seen
                P["Kt"] = P["Kt"] + dkt
                return "Kt (Ke is unknown: the recording's sidecar does not give it)"
            P["Ke"] = P["Ke"] + dke
            P["Kt"] = P["Kt"] + dkt
            return "Ke, Kt"
        P["psi_pm"] = P["psi_pm"] + th[0]
        return "psi_pm" + (" (from the back-EMF; the torque estimate is in the parameters)"
                           if self.mode == "separate" else "")


#: a current-sensor gain beyond this is named (|g - 1|). The signature is the ratio of the
#: back-EMF constant seen in the voltage to the torque constant seen through the current in
#: the motion; a detuned nominal model moves both alike (one physical constant, Kt = Ke in
#: SI), so the ratio does not carry the nominal model's few-percent errors: on clean
#: benchmark recordings it stays within 0.05 % once J, B and T_c are refined with it.
GAIN_TOLERANCE = 0.005


class SensorGain(Effect):
    name = "current_sensor_gain"
    key = "current_sensor_gain"
    params = ("c",)
    signature = "every current-proportional term off by one factor, back-EMF right: i_meas = g i"

    def applicable(self, ctx):
        # without voltages a gain is the same signature as a torque-constant error (M: T_e);
        # that case is named back_emf_error (docs/diagnosis.md, "Limits")
        return ctx.sig.has_voltage

    def regressors(self, ctx):
        a = ctx.a
        P = ctx.P
        out = {}
        if ctx.sig.machine == "dc":
            if ctx.sig.has_voltage:
                out["E"] = -(P.R * a["i_m"] + P.L * a["di"])[:, None]
            out["M"] = (P.Kt * a["i"])[:, None]
        else:
            we = a["we_int"]
            if ctx.sig.has_voltage:
                out["Ed"] = -(P.R * a["id_m"] + P.Ld * a["did"] - we * P.Lq * a["iq_m"])[:, None]
                out["Eq"] = -(P.R * a["iq_m"] + P.Lq * a["diq"] + we * P.Ld * a["id_m"])[:, None]
            out["M"] = a["T_e"][:, None]
        return out

    def significant(self, th, sd, ctx):
        g = 1.0 / (1.0 - th[0])
        return abs(g - 1.0) > GAIN_TOLERANCE, f"gain {g:.4f} ({100 * (g - 1):+.2f} %)"

    def parameters(self, th, sd, ctx):
        g = 1.0 / (1.0 - th[0])
        return {"gain": g, "gain_sd": float(sd[0]) * g * g}

    def apply(self, th, ctx, upd):
        upd["sensors"]["current_gain"] = 1.0 / (1.0 - th[0])
        return "sensors.current_gain"


class SensorOffset(Effect):
    name = "current_sensor_offset"
    key = "current_sensor_offset"
    params = ("offset_A",)
    signature = "constant voltage drop -R o and constant torque Kt o (DC); zero-sequence current (3 phases)"

    def regressors(self, ctx):
        n = ctx.sig.n
        one = np.ones(n)
        if ctx.sig.machine == "dc":
            out = {"M": (ctx.P.Kt * one)[:, None]}
            if ctx.sig.has_voltage:
                out["E"] = (-ctx.P.R * one)[:, None]
            return out
        if "Z" not in ctx.eqs:
            return {}
        return {"Z": one[:, None]}

    def applicable(self, ctx):
        return ctx.sig.machine == "dc" or "Z" in ctx.eqs

    def significant(self, th, sd, ctx):
        I = ctx.spec.rated.I or ctx.spec.rated.I_peak or 1.0
        return abs(th[0]) > 0.002 * I, f"{th[0] * 1e3:+.1f} mA ({100 * th[0] / I:+.2f} % of rated current)"

    def apply(self, th, ctx, upd):
        upd["sensors"]["current_offset"] = upd["sensors"].get("current_offset", 0.0) + float(th[0])
        return "sensors.current_offset"


class Inertia(Effect):
    name = "inertia_error"
    key = "inertia_error"
    params = ("dJ",)
    signature = "torque residual proportional to the acceleration"

    def regressors(self, ctx):
        return {"M": ctx.a["acc"][:, None]}

    def significant(self, th, sd, ctx):
        r = th[0] / ctx.P.J
        return abs(r) > 0.08, f"J {100 * r:+.1f} %"

    def parameters(self, th, sd, ctx):
        return {"J": ctx.P.J + th[0], "dJ": float(th[0]), "dJ_sd": float(sd[0]), "relative": th[0] / ctx.P.J}

    def apply(self, th, ctx, upd):
        upd["parameters"]["J"] = max(upd["parameters"]["J"] + th[0], 1e-9)
        return "J"


def _w_ref(ctx):
    w = ctx.a["w_s"][ctx.eqs["M"].mask]
    return float(np.sqrt(np.mean(w ** 2))) if len(w) else 1.0


class Viscous(Effect):
    name = "viscous_friction"
    key = "viscous_friction"
    params = ("dB",)
    signature = "torque residual proportional to speed (odd, through zero)"

    def regressors(self, ctx):
        return {"M": ctx.a["w_s"][:, None]}

    def significant(self, th, sd, ctx):
        tol = max(0.07 * ctx.P.B, 0.004 * ctx.T_rated / max(_w_ref(ctx), 1.0))
        return abs(th[0]) > tol, f"B {th[0]:+.3g} N m s/rad ({th[0] * _w_ref(ctx):+.3g} N m at the rms speed)"

    def parameters(self, th, sd, ctx):
        return {"B": ctx.P.B + th[0], "dB": float(th[0]), "dB_sd": float(sd[0])}

    def apply(self, th, ctx, upd):
        upd["parameters"]["B"] = max(upd["parameters"]["B"] + th[0], 0.0)
        return "B"


class Coulomb(Effect):
    name = "coulomb_friction"

    def __init__(self, w_s: float | None = None):
        self.w_s = w_s
        self.key = "coulomb_friction" + ("" if w_s is None else f"[stribeck w_s={w_s:g}]")
        self.params = ("dT_c",) if w_s is None else ("dT_c", "dT_s")
        self.signature = ("torque residual following the sign of speed, a step at each speed reversal"
                          + ("; larger near standstill (Stribeck)" if w_s else ""))

    def tstat(self, th, sd):
        # the Stribeck term must stand on its own, not ride on the Coulomb one
        t = np.abs(th) / np.maximum(sd, 1e-300)
        return float(t.min() if self.w_s is not None else t.max())

    def regressors(self, ctx):
        sg = np.sign(ctx.a["w_s"])
        if self.w_s is None:
            return {"M": sg[:, None]}
        return {"M": _col(sg, sg * np.exp(-(ctx.a["w_s"] / self.w_s) ** 2))}

    def significant(self, th, sd, ctx):
        Tr = ctx.T_rated
        peak = th[0] + (th[1] if len(th) > 1 else 0.0)
        return max(abs(th[0]), abs(peak)) > 0.004 * Tr, f"T_c {th[0]:+.4f} N m ({100 * th[0] / Tr:+.2f} % of rated)"

    def parameters(self, th, sd, ctx):
        out = super().parameters(th, sd, ctx)
        out["T_coulomb"] = ctx.P.T_coulomb + th[0]
        if self.w_s is not None:
            out.update(T_static=ctx.P.T_coulomb + th[0] + th[1], w_stribeck=self.w_s)
        return out

    def apply(self, th, ctx, upd):
        P = upd["parameters"]
        P["T_coulomb"] = max(P.get("T_coulomb", 0.0) + th[0], 0.0)
        if ctx.sig.machine in ("dc", "induction"):    # the plants with a breakaway torque
            if self.w_s is not None:
                P["T_static"] = max(P["T_coulomb"] + th[1], P["T_coulomb"])
            elif P.get("T_static", 0.0) and P["T_static"] < P["T_coulomb"]:
                P["T_static"] = P["T_coulomb"]
            return "T_coulomb" + (", T_static" if self.w_s is not None else "")
        return "T_coulomb"


def cogging_base(ctx) -> int | None:
    P = ctx.P
    Ns = getattr(P, "Ns", None)
    p = getattr(P, "p", 1)
    if Ns:
        from drive_core.pmsm_params import cogging_base_order
        return cogging_base_order(Ns, p)
    return None


class Cogging(Effect):
    name = "cogging"

    def __init__(self, orders: tuple):
        self.orders = tuple(int(k) for k in orders)
        self.key = f"cogging[{','.join(map(str, self.orders))}]"
        self.params = tuple(x for k in self.orders for x in (f"a{k}", f"b{k}"))
        self.signature = "torque residual periodic in the mechanical angle at the slot orders, independent of current"

    def regressors(self, ctx):
        th = ctx.a["theta"]
        s2 = ctx.a.get("s_T", np.ones(ctx.sig.n)) ** 2
        cols = []
        for k in self.orders:
            cols += [-np.cos(k * th) * s2, -np.sin(k * th) * s2]
        return {"M": np.stack(cols, axis=1)}

    def amplitudes(self, th):
        return {k: math.hypot(th[2 * j], th[2 * j + 1]) for j, k in enumerate(self.orders)}

    def significant(self, th, sd, ctx):
        amps = self.amplitudes(th)
        peak = max(amps.values())
        return peak > 0.002 * ctx.T_rated, ", ".join(f"order {k}: {a:.4f} N m" for k, a in amps.items())

    def parameters(self, th, sd, ctx):
        amps = self.amplitudes(th)
        k0 = max(amps, key=amps.get)
        out = {"order": k0, "amplitude_Nm": amps[k0],
               "orders": {str(k): {"a": float(th[2 * j]), "b": float(th[2 * j + 1]), "amplitude_Nm": amps[k]}
                          for j, k in enumerate(self.orders)},
               "amplitude_sd": float(np.max(sd))}
        return out

    def apply(self, th, ctx, upd):
        base = cogging_base(ctx)
        if ctx.sig.machine != "pmsm" or base is None:
            return "the DC plant has no cogging model (reported only)"
        cog = upd.setdefault("extras", {}).setdefault("cogging", {})
        for j, k in enumerate(self.orders):
            nu = k // base
            if k % base == 0 and 1 <= nu <= 3:
                cog[f"a{nu}"] = cog.get(f"a{nu}", 0.0) + float(th[2 * j])
                cog[f"b{nu}"] = cog.get(f"b{nu}", 0.0) + float(th[2 * j + 1])
        return "extras.cogging"


class FluxHarmonics(Effect):
    name = "flux_harmonics"
    key = "flux_harmonics"
    params = ("Psi_d6", "Psi_d12", "Psi_q6", "Psi_q12")
    signature = ("back-EMF periodic in the electrical angle at orders 6 and 12 (rotor frame), "
                 "torque ripple at the same orders proportional to current")

    def applicable(self, ctx):
        return ctx.sig.machine == "pmsm"

    def regressors(self, ctx):
        a = ctx.a
        p = ctx.P.p
        the, thm, we = a["the"], a["the_mid"], a["we_int"]
        s, sm = a["s_T"], _mid(a["s_T"])
        z = np.zeros(ctx.sig.n)
        out = {}
        if ctx.sig.has_voltage:
            out["Ed"] = _col(we * sm * np.sin(6 * thm), we * sm * np.sin(12 * thm), z, z)
            out["Eq"] = _col(z, z, we * sm * np.cos(6 * thm), we * sm * np.cos(12 * thm))
        k = -1.5 * p * s
        out["M"] = _col(k * np.sin(6 * the) * a["i_d"], k * np.sin(12 * the) * a["i_d"],
                        k * np.cos(6 * the) * a["i_q"], k * np.cos(12 * the) * a["i_q"])
        return out

    def significant(self, th, sd, ctx):
        r = np.max(np.abs(th)) / ctx.P.psi_pm
        return r > 0.003, ", ".join(f"{n} {v * 1e3:+.2f} mV s" for n, v in zip(self.params, th))

    def apply(self, th, ctx, upd):
        fe = upd.setdefault("extras", {}).setdefault("flux_emf", {})
        for n, v in zip(self.params, th):
            fe[n] = fe.get(n, 0.0) + float(v)
        return "extras.flux_emf"


def expected_sign(ctx) -> np.ndarray:
    """``E[sign(i_true) | measured] = erf(i_s / (sqrt 2 sigma))`` of the measured currents
    ``i_s`` (DC: ``i_a``; PMSM: the phase currents about their common offset, ``i_sign`` of
    :func:`drive_diagnosis.equations.build`; else the phase currents) with the noise of a
    reading about the true current, ``sigma`` (:func:`drive_diagnosis.equations.current_sigma`).

    The converter's error follows the sign of the *true* current; near a zero crossing the
    measured one reads the wrong sign or 0 a good part of the time, and a hard sign then puts
    the full ``2 dV`` step as an outlier into the voltage residual at every crossing. The
    expected sign is the least-squares regressor given what was measured. (Wider
    transitions, ``erf(i / (sqrt 2 k sigma))`` with k = 4, 16 as variants, and the sign of
    low-passed phase currents were tried on the benchmark's saturation-with-dead-time
    recordings: never chosen, resp. worse.)
    """
    from scipy.special import erf

    from .equations import current_sigma
    i = ctx.a["i"] if ctx.sig.machine == "dc" else ctx.a.get("i_sign", ctx.sig.i_abc)
    sigma = current_sigma(ctx.spec)
    if not sigma > 0.0:
        return np.sign(i)
    return erf(i / (math.sqrt(2.0) * sigma))


def voltage_angle(ctx) -> np.ndarray:
    """Electrical angle [rad] the recorded voltages of each period were turned into the rotor
    frame with: PMSM, the period's midpoint angle plus half an encoder count (the encoder reads
    below the true angle by half a count on average; :func:`drive_diagnosis.signals.prepare`);
    else ``the_mid``. A stationary-frame converter error is rotated with it, so that it
    cancels against the voltage it is part of (with ``the_mid`` alone the 3 mrad between the two
    left 0.05 V of a 9 V dead time in the d-axis voltage)."""
    if ctx.sig.machine != "pmsm":
        return ctx.a["the_mid"]
    return ctx.a["the_mid"] + ctx.P.p * math.pi / ctx.spec.sensors.encoder_cpr


def dq_deadtime_unit(ctx, signs: np.ndarray | None = None):
    """Rotor-frame voltage error of a unit per-leg error ``-sign(i_x)`` (zero sequence removed;
    the sign as :func:`expected_sign` of the phase currents, or ``signs`` (n, 3)), turned with
    the voltages' angle (:func:`voltage_angle`): the linear range of the inverter
    (:func:`deadtime_secant` through its limit)."""
    from .signals import clarke, park
    e = -(expected_sign(ctx) if signs is None else signs)
    al, be = clarke(e[:, 0], e[:, 1], e[:, 2])
    return park(voltage_angle(ctx), al, be)


#: secant step of the dead-time regressor's first pass, as a dead time [s] (its per-leg error
#: ``t_d f_pwm V_dc``: 5.6 V on the IM rig, 3 V on the PMSM's); the second pass takes the fitted size
DEADTIME_STEP = 1e-6


@numba.njit(cache=True, error_model="numpy")
def _inverter_vectors(v_ref, e, V_dc, overmodulation, v_max):
    """:meth:`drive_plant.three_phase_plant.ThreePhaseInverter.applied_vector` on arrays: the
    period-average vectors ``(v_alpha, v_beta)`` (n, 2) [V] of the references ``v_ref`` (n, 3)
    [V] with the per-leg errors ``e`` (n, 3) [V] (the inverter's ``-sign(i_x) dv_error``), each
    through the compiled limit :func:`drive_plant.im_kernels.inverter_limit`."""
    n = v_ref.shape[0]
    out = np.empty((n, 2))
    r3 = math.sqrt(3.0)
    for k in range(n):
        a, b, c = v_ref[k, 0], v_ref[k, 1], v_ref[k, 2]
        va, vb = inverter_limit((2.0 * a - b - c) / 3.0, (b - c) / r3, V_dc, overmodulation, v_max)
        ea, eb, ec = e[k, 0], e[k, 1], e[k, 2]
        va, vb = inverter_limit(va + (2.0 * ea - eb - ec) / 3.0, vb + (eb - ec) / r3, V_dc, overmodulation, v_max)
        out[k, 0] = va
        out[k, 1] = vb
    return out


def deadtime_secant(ctx, signs: np.ndarray, delta: float, rows: np.ndarray | None = None):
    """Rotor-frame voltage change per volt of added per-leg error through the nominal inverter:
    ``(u(e_0 + delta) - u(e_0)) / delta`` with ``u(e)`` the applied vector of the recorded
    references with the per-leg error ``-e s_x`` (:func:`_inverter_vectors`; seed 003 eq. (2)'s
    converter, :class:`~drive_plant.three_phase_plant.ThreePhaseInverter` with the path's
    overmodulation setting, ``e_0`` the nominal ``t_d f_pwm V_dc + V_device``), turned with the
    voltages' angle (:func:`voltage_angle`; IM: the reconstructed flux frame) as the voltages are.

    Where neither vector is limited it is :func:`dq_deadtime_unit`; where the reference is on
    the limit (the IM's IRFOC in overmodulation) and the error points out of it, the limit
    takes it back: the linear image was off by 13.3 V rms of its 15.4 V on 12.6 % of the
    samples of ``rig diagnose-bench --machines induction --effect thermal_resistance --n 6
    --seed 7`` case 0 (2.07 us), and a deep bar and 16 % of stator heating were named for it.

    Parameters
    ----------
    ctx : Context
        A three-phase context whose signals keep the references (``sig.v_abc_ref``).
    signs : ndarray, (n, 3) or (3,)
        The phase currents' (expected) signs ``s_x`` in [-1, 1].
    delta : float
        Secant step of the per-leg error [V], > 0.
    rows : ndarray of bool or int, optional
        Only these samples (``signs`` then has their rows, or is one triple).

    Returns
    -------
    (ndarray, ndarray)
        d- and q-axis images [V/V].
    """
    from drive_plant.three_phase_plant import ThreePhaseInverter

    from .signals import park
    sig = ctx.sig
    inv = ThreePhaseInverter(ctx.spec.converter, overmodulation=sig.overmodulation)
    vr = sig.v_abc_ref if rows is None else sig.v_abc_ref[rows]
    vr = np.ascontiguousarray(vr, dtype=float)
    s = np.ascontiguousarray(np.broadcast_to(np.asarray(signs, dtype=float), vr.shape))
    e0 = inv.dv_error
    v0 = _inverter_vectors(vr, -e0 * s, inv.V_dc, inv.overmodulation, inv.v_max)
    v1 = _inverter_vectors(vr, -(e0 + delta) * s, inv.V_dc, inv.overmodulation, inv.v_max)
    d = (v1 - v0) / delta
    the = voltage_angle(ctx)
    return park(the if rows is None else the[rows], d[:, 0], d[:, 1])


def deadtime_unit(ctx, signs: np.ndarray, delta: float):
    """The dead-time regressor's rotor-frame image of a unit per-leg error (d, q) [V/V]:
    :func:`deadtime_secant` at the step ``delta`` [V] where the references were recorded
    (``v_source`` "command"), else the linear :func:`dq_deadtime_unit`."""
    if ctx.sig.v_abc_ref is None:
        return dq_deadtime_unit(ctx, signs)
    return deadtime_secant(ctx, signs, delta)


#: a phase's sign is ambiguous where its expected sign (:func:`expected_sign`) is below this
AMBIGUOUS_SIGN = 1.0 - 1e-6


def posterior_sign(ctx, dV: float, resid: dict) -> np.ndarray:
    """``E[sign(i_true) | measured currents, one-step voltage residual]`` of the PMSM's phase
    currents (n, 3): the second pass of the dead-time regressor (seed 003 eq. (2) with the
    converter's per-leg error ``-dV sign(i_x)`` of the three-phase plant's inverter).

    Near a zero crossing the converter's error drives the true current through zero every
    period (a chatter of ``dV dt / L``, 0.45 A at 9 V), while the reading there (noise and
    ADC quantum 0.01-0.02 A) says little about its sign: :func:`expected_sign` gives those
    periods a fraction of the step, and the rest, ``+-dV`` in one period, is left in the
    residual, a part of it in the d-axis voltage where saturation's ``omega_e Lq i_q^3`` takes
    it. The period's own voltage residual does tell the sign: the hypotheses differ by
    ``2 dV`` in one leg. For each period with an ambiguous phase (``|E[sign]| <``
    :data:`AMBIGUOUS_SIGN`) every sign triple ``s`` is weighted by its prior from the reading,
    ``prod_x Phi(s_x i_x / sigma)``, times the Gaussian likelihood of the rotor-frame
    residual ``r = resid - dV park(clarke(s))`` with each equation's noise (robust scale of
    the residual at the unambiguous periods); the weighted mean of ``s`` is returned (the
    other periods keep :func:`expected_sign`). The images of the error are the nominal
    inverter's at ``dV`` (:func:`deadtime_unit`, :func:`deadtime_secant`).

    Parameters
    ----------
    ctx : Context
        A PMSM context with phase currents.
    dV : float
        Per-leg voltage error of the first pass [V].
    resid : dict
        ``{"Ed": r_d, "Eq": r_q}``: unfiltered residual of the model without the dead time
        (the nominal residual less every other fitted effect) [V].
    """
    from scipy.special import log_ndtr

    from .equations import current_sigma
    from .signals import clarke, park
    E = expected_sign(ctx)
    sigma = current_sigma(ctx.spec)
    amb = (np.abs(E) < AMBIGUOUS_SIGN).any(axis=1)
    if not (sigma > 0.0 and dV > 0.0 and amb.any()):
        return E
    i = ctx.a.get("i_sign", ctx.sig.i_abc)[amb] / sigma
    the = voltage_angle(ctx)[amb]
    r = [resid[e] for e in ("Ed", "Eq")]
    # each equation's one-period noise: robust scale where every sign is clear
    ud, uq = deadtime_unit(ctx, E, dV)
    ok = ~amb & ctx.eqs["Ed"].mask
    scale = []
    for rr, u in zip(r, (ud, uq)):
        x = (rr + dV * u)[ok]
        scale.append(max(1.4826 * float(np.median(np.abs(x - np.median(x)))) if len(x) else 1.0, 1e-6))
    hyp = np.array([(a, b, c) for a in (-1.0, 1.0) for b in (-1.0, 1.0) for c in (-1.0, 1.0)])
    logw = np.empty((len(hyp), int(amb.sum())))
    for h, s in enumerate(hyp):
        if ctx.sig.v_abc_ref is None:
            al, be = clarke(*s)
            cd, cq = park(the, al, be)
        else:     # the image of -s, through the inverter's limit
            cd, cq = deadtime_secant(ctx, s, dV, rows=amb)
            cd, cq = -cd, -cq
        ll = -0.5 * (((r[0][amb] - dV * cd) / scale[0]) ** 2 + ((r[1][amb] - dV * cq) / scale[1]) ** 2)
        logw[h] = ll + log_ndtr(s[None, :] * i).sum(axis=1)
    w = np.exp(logw - logw.max(axis=0))
    w /= w.sum(axis=0)
    out = E.copy()
    out[amb] = w.T @ hyp
    return out


class DeadTime(Effect):
    name = "dead_time"
    key = "dead_time"
    params = ("dV",)
    signature = "voltage error following the sign of the current (dead time, device or brush drop)"

    def __init__(self, signs: np.ndarray | None = None, delta: float | None = None):
        # the phase currents' expected signs of the second pass (:meth:`reshaped`), else
        # :func:`expected_sign` of the readings
        self.signs = signs
        # the secant step [V] through the nominal inverter (:func:`deadtime_secant`): the
        # second pass's fitted error, else DEADTIME_STEP's
        self.delta = delta
        if signs is not None:
            self.key = "dead_time[posterior sign]"

    def _signs(self, ctx):
        return expected_sign(ctx) if self.signs is None else self.signs

    def _step(self, ctx) -> float:
        c = ctx.spec.converter
        return self.delta if self.delta is not None else DEADTIME_STEP * c.f_pwm * c.V_dc

    def limited(self, ctx) -> bool:
        """Does the nominal inverter's limit change the regressor anywhere (the references at
        or near the hexagon/circle: the secant is not the linear image)?"""
        if ctx.sig.machine == "dc" or ctx.sig.v_abc_ref is None:
            return False
        s = self._signs(ctx)
        ud, uq = deadtime_secant(ctx, s, self._step(ctx))
        ld, lq = dq_deadtime_unit(ctx, s)
        return bool(max(np.max(np.abs(ud - ld)), np.max(np.abs(uq - lq))) > 1e-8)

    def applicable(self, ctx):
        if ctx.sig.v_source != "command":
            return False
        return ctx.sig.machine == "dc" or ctx.sig.i_abc is not None

    def regressors(self, ctx):
        if ctx.sig.machine == "dc":
            return {"E": expected_sign(ctx)[:, None]}
        ud, uq = deadtime_unit(ctx, self._signs(ctx), self._step(ctx))
        return {"Ed": -ud[:, None], "Eq": -uq[:, None]}

    def reshaped(self, th, ctx, resid=None) -> list:
        """The second pass: (PMSM) the same error on the phase currents' signs given the
        period's residual as well as the reading (:func:`posterior_sign`, from the first
        pass's ``dV`` and the residual ``resid`` of the other fitted effects); where the
        nominal inverter's limit shapes the regressor (:meth:`limited`), its secant at the
        fitted ``dV`` (refined by :meth:`iterate`); empty for the DC machine, a second pass
        already, no positive error, or nothing to change."""
        if ctx.sig.machine == "dc" or self.signs is not None or self.delta is not None or not th[0] > 0.0:
            return []
        dV = float(th[0])
        lim = self.limited(ctx)
        if ctx.sig.machine == "pmsm" and resid is not None and {"Ed", "Eq"} <= set(resid):
            return [DeadTime(posterior_sign(ctx, dV, resid), delta=dV if lim else None)]
        return [DeadTime(None, delta=dV)] if lim else []

    def iterate(self, th, ctx) -> "DeadTime | None":
        """The second pass's fixed point: the secant again at the refitted ``dV`` while it
        moves by more than 2 % (only where :meth:`limited`: in the linear range the secant
        does not depend on its step); None when converged."""
        if self.delta is None or not th[0] > 0.0 or abs(float(th[0]) - self.delta) <= 0.02 * self.delta \
                or not self.limited(ctx):
            return None
        return DeadTime(self.signs, delta=float(th[0]))

    def _td(self, dv, ctx):
        c = ctx.spec.converter
        return dv / ((2.0 if ctx.sig.machine == "dc" else 1.0) * c.f_pwm * c.V_dc)

    def significant(self, th, sd, ctx):
        return th[0] > 0.0005 * ctx.spec.converter.V_dc, f"{th[0]:.2f} V ({self._td(th[0], ctx) * 1e6:.2f} us)"

    def parameters(self, th, sd, ctx):
        return {"dV_V": float(th[0]), "dV_sd": float(sd[0]), "dead_time_s": self._td(th[0], ctx),
                "note": "dead time and device drop give the same average error; reported as dead time"}

    def apply(self, th, ctx, upd):
        upd["converter"]["dead_time"] = upd["converter"].get("dead_time", 0.0) + max(self._td(th[0], ctx), 0.0)
        return "converter.dead_time"


def loss_response(u: np.ndarray, dt: float, tau: float | None) -> np.ndarray:
    """Response ``x`` of a first-order thermal network ``tau dx/dt = u - x``, ``x(0) = 0``, to a
    normalised loss ``u`` per sample (exact per sample for a held input); ``tau`` None or
    infinite: the accumulated loss ``int u dt`` [s]."""
    if tau is None or not math.isfinite(tau):
        return np.cumsum(u) * dt
    from scipy.signal import lfilter
    b = 1.0 - math.exp(-dt / tau)
    return lfilter([b], [1.0, -(1.0 - b)], u)


def thermal_shape(ctx, tau: float, scale: bool = False):
    """Normalised temperature rise of a first-order thermal network driven by the copper loss.

    ``tau dx/dt = P_cu(t)/mean(P_cu) - x``, ``x(0) = 0``, scaled to ``x(t_end) = 1``
    (``tau = inf``: the accumulated loss, ``x = int P_cu/mean(P_cu) dt``). With ``scale``
    also ``(x_end, mean(i^2))`` of the unscaled ``x`` [-, or s for tau = inf; A^2].
    """
    a = ctx.a
    sq = a["i"] ** 2 if ctx.sig.machine == "dc" else a["i_d"] ** 2 + a["i_q"] ** 2
    x = loss_response(sq / max(np.mean(sq), 1e-12), ctx.sig.dt, tau)
    if scale:
        return x / max(x[-1], 1e-12), float(x[-1]), float(np.mean(sq))
    return x / max(x[-1], 1e-12)


class ThermalResistance(Effect):
    name = "thermal_resistance"

    def __init__(self, tau: float, shape: np.ndarray | None = None):
        self.tau = tau
        self.shape = shape
        self.key = f"thermal_resistance[tau={tau:.3g}s]"
        self.params = ("dR_end",)
        self.signature = "resistive voltage residual growing over the run with the accumulated copper loss"

    def applicable(self, ctx):
        return ctx.sig.has_voltage

    def regressors(self, ctx):
        x = _mid(thermal_shape(ctx, self.tau) if self.shape is None else self.shape)
        a = ctx.a
        if ctx.sig.machine == "dc":
            return {"E": (a["i_m"] * x)[:, None]}
        return {"Ed": (a["id_m"] * x)[:, None], "Eq": (a["iq_m"] * x)[:, None]}

    def _alpha(self, ctx):
        if ctx.sig.machine == "dc":
            return ctx.P.alpha_w
        return ctx.model.extras.thermal.alpha_cu

    def _dT(self, th, ctx):
        return th[0] / (self._alpha(ctx) * ctx.P.R)

    def winding(self, th, ctx) -> dict | None:
        """The DC winding thermal network (DCMachineParams ``C_w``, ``G_wa``) this fit amounts
        to: ``C_w dtheta/dt = R i^2 - G_wa theta`` gives ``theta = R <i^2> x / G_wa`` with
        ``tau = C_w / G_wa`` (``tau = inf``: ``G_wa = 0``, ``theta = R <i^2> x / C_w``, ``x``
        in s), ``x`` the unscaled :func:`thermal_shape`, matched to the fitted end rise; then
        corrected (a few fixed-point steps) so that the plant's own network, whose loss
        grows with the resistance ``R (1 + alpha_cu theta)``
        (:func:`drive_plant.plant_kernels.winding_response`), driven by the recorded current
        ends at the fitted rise."""
        dT = self._dT(th, ctx)
        if not dT > 0.0:
            return None
        from drive_plant.plant_kernels import motor_parameters, winding_response
        _, x_end, mi2 = thermal_shape(ctx, self.tau, scale=True)
        k = ctx.P.R * mi2 * x_end / dT
        finite = math.isfinite(self.tau)
        i = np.ascontiguousarray(ctx.a["i"], dtype=float)

        def net(k):
            return {"C_w": k * self.tau, "G_wa": k} if finite else {"C_w": k, "G_wa": 0.0}
        for _ in range(4):
            P = ctx.P.replace(**net(k), alpha_cu=self._alpha(ctx))
            end = float(winding_response(i, ctx.sig.dt, motor_parameters(P))[-1])
            if not end > 0.0:
                break
            k *= end / dT
        return net(k)

    #: the second pass's time constants around a variant's, in decades (the first pass's
    #: grid is a decade apart); the accumulated-loss variant's from 3 T upwards
    RESHAPE_DECADES = (-0.5, -0.25, 0.0, 0.25, 0.5)

    def reshaped(self, th, ctx, resid=None) -> list:
        """The second pass of the fit (DC): the rise's shape of the plant's own network.

        The first pass's regressor :func:`thermal_shape` heats with the loss at the nominal
        resistance, ``R i^2``; the winding's loss grows with its resistance,
        ``C_w dtheta/dt = R (1 + alpha_cu theta) i^2 - G_wa theta`` (seed 000 eq. (2), one
        node; :func:`drive_plant.plant_kernels.winding_response`), so a large rise bends
        upwards late in the run and the linear shape leaves a residual another effect
        (saturation, dead time) takes. For time constants around this variant's
        (:data:`RESHAPE_DECADES`; the accumulated loss: 3 T x 10^(1/4 .. 1) and infinite) the
        fitted end rise gives the network (:meth:`winding`); its response to the recorded
        current, scaled to 1 at the end, is a refit's shape, the caller keeping the best on
        held-out data (empty: not a DC recording, already reshaped, or no positive rise)."""
        if ctx.sig.machine != "dc" or self.shape is not None or not self._dT(th, ctx) > 0.0:
            return []
        from drive_plant.plant_kernels import motor_parameters, winding_response
        T = max(ctx.sig.t[-1], 1e-3)
        if math.isfinite(self.tau):
            taus = [self.tau * 10.0 ** d for d in self.RESHAPE_DECADES]
        else:
            taus = [3.0 * T * 10.0 ** (0.25 * k) for k in (1, 2, 3, 4)] + [float("inf")]
        i = np.ascontiguousarray(ctx.a["i"], dtype=float)
        out = []
        for tau in taus:
            probe = ThermalResistance(tau)
            w = probe.winding(th, ctx)
            if w is None:
                continue
            P = ctx.P.replace(**w, alpha_cu=self._alpha(ctx))
            rise = winding_response(i, ctx.sig.dt, motor_parameters(P))
            if rise[-1] > 0.0 and np.all(np.isfinite(rise)):
                out.append(ThermalResistance(tau, rise / rise[-1]))
        return out

    def significant(self, th, sd, ctx):
        dT = self._dT(th, ctx)
        return dT > 8.0, f"R +{100 * th[0] / ctx.P.R:.1f} % by the end, a winding temperature rise of {dT:.0f} K"

    def parameters(self, th, sd, ctx):
        out = {"dR_end_ohm": float(th[0]), "dR_end_sd": float(sd[0]),
               "temperature_rise_K": float(self._dT(th, ctx)), "tau_s": self.tau}
        if ctx.sig.machine == "dc":
            out.update(self.winding(th, ctx) or {})
        return out

    def apply(self, th, ctx, upd):
        w = self.winding(th, ctx) if ctx.sig.machine == "dc" else None
        if w is None:
            return "not representable in the rig's machine file (reported only)"
        upd["parameters"].update(w, alpha_cu=self._alpha(ctx))
        return "parameters C_w, G_wa, alpha_cu (the DC plant's winding thermal network, from the start temperature)"


class Saturation(Effect):
    """Magnetic saturation, ``L(i) = L (1 - k i^2)`` (the module table); with ``i_sat`` (the
    PMSM's second pass, :meth:`reshaped`) the shape of the plant's q-axis atan flux map
    ``F(i) = Lq i_sat atan(i / i_sat)`` (:class:`drive_core.pmsm_params.SaturationParams`,
    seed 003 eq. (2) with the saturated ``psi_q``), scaled so that ``k_sat`` stays its
    small-current ``1/(3 i_sat^2)``:

    * Ed: ``omega_e (Lq i_q - F(i_q)) / k_g``  (the cross-coupling with the saturated flux),
    * Eq: ``-(Lq (i_q,k+1 - i_q,k) - (F(i_q,k+1) - F(i_q,k))) / (dt k_g)``  (the period's flux
      change), ``k_g = 1/(3 i_sat^2)``.
    """

    name = "saturation"
    key = "saturation"
    params = ("k_sat",)
    signature = "inductance falling with current: voltage residual ~ i^2 di/dt"

    #: the second pass's fixed point: stop when the atan shape's amplitude is within this of 1
    AMPLITUDE_TOL = 0.005

    def __init__(self, i_sat: float | None = None):
        self.i_sat = i_sat
        if i_sat is not None:
            self.key = f"saturation[atan, i_sat={i_sat:.3g} A]"

    def applicable(self, ctx):
        return ctx.sig.has_voltage

    def regressors(self, ctx):
        a = ctx.a
        if ctx.sig.machine == "dc":
            return {"E": (-3.0 * ctx.P.L * a["i_m"] ** 2 * a["di"])[:, None]}
        Lq = ctx.P.Lq
        if self.i_sat is not None:
            i_s = self.i_sat
            k_g = 1.0 / (3.0 * i_s * i_s)

            def F(i):   # SaturationParams.axis_flux, on arrays
                return Lq * i_s * np.arctan(i / i_s)
            iq = a["i_q"]
            dpsi = np.diff(Lq * iq - F(iq)) / ctx.sig.dt
            dpsi = np.concatenate([dpsi, dpsi[-1:]])
            return {"Ed": (a["we_int"] * (Lq * a["iq_m"] - F(a["iq_m"])) / k_g)[:, None],
                    "Eq": (-dpsi / k_g)[:, None]}
        return {"Ed": (a["we_int"] * Lq * a["iq_m"] ** 3)[:, None],
                "Eq": (-3.0 * Lq * a["iq_m"] ** 2 * a["diq"])[:, None]}

    def reshaped(self, th, ctx, resid=None) -> list:
        """The second pass (PMSM): the atan map's shape at the first pass's ``i_sat =
        1/sqrt(3 k)``, iterated by :meth:`iterate`, beside the first pass's own shape; the
        caller keeps the better on held-out data (empty: not a PMSM recording, a second pass
        already, no positive ``k``, or an ``i_sat`` so far above the recording's currents that
        the map is its first term)."""
        if ctx.sig.machine != "pmsm" or self.i_sat is not None or not th[0] > 0.0:
            return []
        i0 = 1.0 / math.sqrt(3.0 * th[0])
        if i0 > 100.0 * float(np.max(np.abs(ctx.a["i_q"]))):
            return []
        return [Saturation(), Saturation(i0)]

    def iterate(self, th, ctx) -> "Saturation | None":
        """The next shape of the second pass's fixed point, or None when it has converged.

        The atan map is one parameter: the shape at ``i_g`` fitted with a free amplitude
        ``a = k / k_g`` says the small-current secant ``i_g / sqrt(a)``; the shape is moved
        there until ``|a - 1| <`` :data:`AMPLITUDE_TOL` (then shape and amplitude are the
        same map). The first term alone reads a strong saturation's ``i_sat`` up to 16 %
        high (the map's ``x^4/5`` term); a shape picked by held-out score with its amplitude
        free, a weak one's up to 11 % low (the shape is barely determined when the recording's
        currents stay well below ``i_sat``)."""
        if self.i_sat is None or not th[0] > 0.0:
            return None
        a = float(th[0]) * 3.0 * self.i_sat ** 2
        if abs(a - 1.0) < self.AMPLITUDE_TOL:
            return None
        return Saturation(self.i_sat / math.sqrt(a))

    def _drop(self, th, imax: float) -> float:
        """Secant inductance drop at ``imax`` [-]: ``k imax^2``, or the atan map's
        ``a (1 - atan(x)/x)``, ``x = imax / i_sat``, ``a = k / k_g``."""
        if self.i_sat is None:
            return float(th[0]) * imax ** 2
        x = imax / self.i_sat
        return float(th[0]) * 3.0 * self.i_sat ** 2 * (1.0 - math.atan(x) / x) if x > 0 else 0.0

    def _imax(self, ctx) -> float:
        i = ctx.a["i"] if ctx.sig.machine == "dc" else ctx.a["i_q"]
        return float(np.percentile(np.abs(i), 99))

    def significant(self, th, sd, ctx):
        imax = self._imax(ctx)
        drop = self._drop(th, imax)
        return drop > 0.03, f"L falls by {100 * drop:.1f} % at {imax:.2f} A"

    def i_sat_of(self, th) -> float | None:
        """The saturation current [A] of the fit: ``1/sqrt(3 k)`` (for the second pass the
        small-current secant of the atan shape at its amplitude)."""
        return 1.0 / math.sqrt(3.0 * th[0]) if th[0] > 0.0 else None

    def parameters(self, th, sd, ctx):
        imax = self._imax(ctx)
        # the model-independent size: how far the secant inductance fell at the largest
        # currents of the recording (the 99th percentile)
        out = {"k_sat_per_A2": float(th[0]), "k_sat_sd": float(sd[0]),
               "secant_L_drop": self._drop(th, imax), "at_current_A": imax}
        i_sat = self.i_sat_of(th)
        if i_sat is not None:
            # the plant's atan flux map has the secant L (1 - i^2/(3 i_sat^2) + ...):
            # i_sat = 1/sqrt(3 k), its sd by the delta method
            out[f"i_sat_{'q' if ctx.sig.machine == 'pmsm' else 'a'}_A"] = i_sat
            out["i_sat_sd"] = 0.5 * i_sat * float(sd[0]) / float(th[0])
        if self.i_sat is not None:
            out["shape"] = "atan flux map"
            out["i_sat_shape_A"] = self.i_sat
            out["shape_amplitude"] = float(th[0]) * 3.0 * self.i_sat ** 2
        return out

    def apply(self, th, ctx, upd):
        if ctx.sig.machine != "pmsm":
            return "the DC plant has no saturation model (reported only)"
        i_sat = self.i_sat_of(th)
        if i_sat is None:
            return "inductance rising with current: not a saturation (reported only)"
        upd.setdefault("extras", {}).setdefault("saturation", {})["i_sat_q"] = i_sat
        return "extras.saturation (i_sat_q = 1/sqrt(3 k_sat): the atan flux map's small-current secant)"


def candidates(ctx: Context) -> list[Effect]:
    """Every applicable candidate variant for this recording (induction machine:
    :func:`drive_diagnosis.im_effects.candidates_im`)."""
    if ctx.sig.machine == "induction":
        from .im_effects import candidates_im
        return candidates_im(ctx)
    T = max(ctx.sig.t[-1], 1e-3)
    out: list[Effect] = [BackEMF("common"), BackEMF("separate"), SensorGain(), SensorOffset(),
                         Inertia(), Viscous(), Coulomb(), Coulomb(5.0), Coulomb(15.0),
                         DeadTime(), Saturation(), FluxHarmonics()]
    out += [ThermalResistance(tau) for tau in (0.3 * T, 3 * T, float("inf"))]
    if ctx.sig.machine == "pmsm":
        out += [BackEMF("drift", tau) for tau in (0.3 * T, float("inf"))]
    base = cogging_base(ctx)
    if base:
        out += [Cogging((base,)), Cogging((base, 2 * base))]
    else:
        from .locate import order_spectrum
        eq = ctx.eqs["M"]
        orders, amp = order_spectrum(eq.yf, ctx.a["theta"], ctx.a["w_s"], eq.mask, 120,
                                     max(1, int(1.0 / (5.0 * eq.f_cut * ctx.sig.dt))))
        if len(amp):
            k = int(orders[int(np.argmax(amp[2:])) + 2])
            out += [Cogging((k,))]
    return [e for e in out if e.applicable(ctx) and e.regressors(ctx)]
