"""Induction-machine candidates: refinement of the T circuit, deep-bar rotor, thermal drift.

The regressors of the effects that act through the rotor (``Rr``, ``Llr``) are the
first-order sensitivities of the residual equations of :mod:`drive_diagnosis.im_equations`
to the effect's parameters, ``Phi = -(y(theta) - y(0)) / theta`` at a step the size of a
typical effect (a secant, which keeps the linearisation error of the flux observer small
over the range the effect takes), computed with the same current-model flux observer.
Stator-side terms are analytic. The mechanical, dead-time and sensor-offset effects are the
library's own (:mod:`drive_diagnosis.effects`): the physics and the equations are the same.
After the selection, :func:`relinearise` takes one Gauss-Newton pass about the fitted model
(the sizes of two rotor-side effects present together).

=====================  ===============================================  ===============================
effect                 signature                                        parameters
=====================  ===============================================  ===============================
refinement (always)    Ed/Eq/M: i (Rs), sensitivities to the leakage,   dRs, dL_l (Lls = Llr), dLm, dRr
                       Lm, Rr
deep_bar               Rr (and Llr) following the slip frequency        share_R (share_L): the bar shares
                       through the plant's bar ladder (seed 000 Fig.    of DeepBarRotorParams, 0 without
                       3): ``Rr(f) = Rr_T (1 + share_R g_R(f/k_T))``,    a deep-bar rotor
                       ``g_R = R_lad(f)/R_lad(0) - 1``
thermal_resistance     Rs and Rr growing with the accumulated losses    dRs_end, dRr_end -> stator and
                       (first-order network driven by |i_s|^2, tau on    rotor temperature rise
                       a grid): Ed/Eq: i theta_T; rotor: sensitivity
=====================  ===============================================  ===============================
"""

from __future__ import annotations

import math

import numpy as np

from .effects import Coulomb, DeadTime, Effect, Inertia, SensorOffset, Viscous, thermal_shape
from .equations import Context, _mid
from .im_equations import IMVariation, ladder_arrays


def _neg(jac: dict) -> dict:
    return {e: -v for e, v in jac.items()}


def _stack(cols: list[dict], ctx: Context) -> dict:
    """Per-equation ``(n, k)`` matrices of a list of per-equation columns."""
    out = {}
    n = ctx.sig.n
    for e in ("Ed", "Eq", "M"):
        if e not in ctx.eqs:
            continue
        out[e] = np.stack([c.get(e, np.zeros(n)) for c in cols], axis=1)
    return out


def _stator_R(ctx: Context, x: np.ndarray | None = None) -> dict:
    """Regressor of an added stator resistance ``dRs x(t)`` (Ed, Eq: ``+x i``, period mean)."""
    a = ctx.a
    x = np.ones(ctx.sig.n) if x is None else x
    return {"Ed": a["id_m"] * x, "Eq": a["iq_m"] * x}


class IMRefinement(Effect):
    """The T circuit re-estimated: Rs, the leakages, Lm and Rr a few percent off.

    Without voltages (mechanical path) only ``Lm`` and ``Rr``, through the torque of the
    reconstructed flux (``T_e = 3/2 p Lm/Lr psi_r x i_s``): what a detuned rotor model does
    to the torque the current is taken to make.
    """

    name = "refinement"
    key = "refinement"
    base = True
    signature = "stator and rotor resistance, leakage and magnetising inductance re-estimated"

    def __init__(self):
        self.params = ("dRs", "dL_l", "dLm", "dRr")

    def applicable(self, ctx):
        self.params = ("dRs", "dL_l", "dLm", "dRr") if ctx.sig.has_voltage else ("dLm", "dRr")
        return True

    def regressors(self, ctx):
        im = ctx.a["im"]
        P = ctx.P
        eL, eM, eR = 0.02 * P.Lls, 0.02 * P.Lm, 0.02 * P.Rr
        cols = [_neg(im.jacobian(IMVariation(dLm=eM), eM)),
                _neg(im.jacobian(IMVariation(dRr=eR), eR))]
        if ctx.sig.has_voltage:
            cols = [_stator_R(ctx), _neg(im.jacobian(IMVariation(dLls=eL, dLlr=eL), eL))] + cols
        return _stack(cols, ctx)

    def variation(self, th, ctx) -> IMVariation:
        """The model change the fitted parameters stand for."""
        d = dict(zip(self.params, th))
        dl = d.get("dL_l", 0.0)
        return IMVariation(dRs=d.get("dRs", 0.0), dLls=dl, dLlr=dl, dLm=d["dLm"], dRr=d["dRr"])

    def apply(self, th, ctx, upd):
        P = upd["parameters"]
        d = dict(zip(self.params, th))
        P["Rs"] = max(P["Rs"] + d.get("dRs", 0.0), 1e-6)
        P["Lls"] = max(P["Lls"] + d.get("dL_l", 0.0), 1e-9)
        P["Llr"] = max(P["Llr"] + d.get("dL_l", 0.0), 1e-9)
        P["Lm"] = max(P["Lm"] + d["dLm"], 1e-9)
        P["Rr"] = max(P["Rr"] + d["dRr"], 1e-6)
        return "Rs, Lls = Llr, Lm, Rr re-estimated" if "dRs" in d else "Lm, Rr re-estimated (torque)"


def deep_bar_shapes(f) -> tuple[np.ndarray, np.ndarray]:
    """``(g_R, g_L)``: relative change of the bar's ladder ``R`` and ``L`` at ``f`` [Hz] (at T_ref)."""
    from drive_plant.im_kernels import ladder_bar
    R, L, R0, L0 = ladder_arrays()
    f = np.atleast_1d(np.asarray(f, float))
    out = np.array([ladder_bar(float(x), 1.0, R, L) for x in f])
    return out[:, 0] / R0 - 1.0, out[:, 1] / L0 - 1.0


class DeepBar(Effect):
    """Deep-bar (skin) effect: the rotor resistance rising (and its leakage falling) with the
    slip frequency, through the plant's Boucherot-bar ladder (seed 000 §III.B, Fig. 3).

    Parameterised by the shares of the DC rotor resistance (``share_R``) and leakage
    (``share_L``) that sit in the bars (:class:`drive_core.im_params.DeepBarRotorParams`):
    ``Rr(f) = Rr_T [1 + share_R g_R(f / k_T)]``, ``Llr(f) = Llr [1 + share_L g_L(f / k_T)]``.
    Variant ``R``: ``share_R`` only (``Llr`` constant; its change is ~5 x smaller).
    """

    name = "deep_bar"

    def __init__(self, variant: str = "R"):
        self.variant = variant
        self.key = f"deep_bar[{variant}]"
        self.params = ("dshare_R",) if variant == "R" else ("dshare_R", "dshare_L")
        self.signature = ("rotor resistance rising with the slip frequency (skin effect): the "
                          "voltage and torque residuals follow |f_slip|^2 through the rotor flux")

    def applicable(self, ctx):
        return ctx.sig.has_voltage

    def regressors(self, ctx):
        im = ctx.a["im"]
        sR, sL = im.shares()
        e = 0.5
        cols = [_neg(im.jacobian(IMVariation(sR=sR + e, sL=sL), e))]
        if self.variant == "RL":
            cols.append(_neg(im.jacobian(IMVariation(sR=sR, sL=sL + e), e)))
        return _stack(cols, ctx)

    def variation(self, th, ctx) -> IMVariation:
        sR, sL = self._shares(th, ctx)
        return IMVariation(sR=sR, sL=sL)

    def _f95(self, ctx) -> float:
        m = ctx.eqs["Eq"].mask if "Eq" in ctx.eqs else np.ones(ctx.sig.n, bool)
        f = np.abs(ctx.a["f_slip"][m])
        return float(np.percentile(f, 95)) if len(f) else 0.0

    def _shares(self, th, ctx):
        nom = ctx.a["im"].nom
        sR = nom.share_R + float(th[0])
        sL = nom.share_L + (float(th[1]) if len(th) > 1 else 0.0)
        return sR, sL

    def significant(self, th, sd, ctx):
        f95 = self._f95(ctx)
        gR, _ = deep_bar_shapes([f95])
        rise = float(th[0]) * float(gR[0])
        sR, _ = self._shares(th, ctx)
        return (th[0] > 0 and rise > 0.005,
                f"share_R {sR:.3f}: Rr {100 * rise:+.1f} % at the recording's 95th-percentile slip "
                f"frequency {f95:.1f} Hz")

    def parameters(self, th, sd, ctx):
        sR, sL = self._shares(th, ctx)
        f95 = self._f95(ctx)
        fs = [5.0, 10.0, 20.0, 50.0]
        gR, gL = deep_bar_shapes(fs + [f95])
        out = {"share_R": sR, "share_R_sd": float(sd[0]), "share_L": sL,
               "Rr_rise_at_f95": sR * float(gR[-1]), "f_slip_95_Hz": f95,
               "Rr_rise": {f"{f:g}Hz": sR * float(g) for f, g in zip(fs, gR)},
               "Llr_change": {f"{f:g}Hz": sL * float(g) for f, g in zip(fs, gL)},
               "model": "Rr(f) = Rr_T (1 + share_R g_R(f/k_T)), the plant's bar ladder (seed 000 Fig. 3)"}
        if len(th) > 1:
            out["share_L_sd"] = float(sd[1])
        return out

    def apply(self, th, ctx, upd):
        sR, sL = self._shares(th, ctx)
        ex = upd.setdefault("extras", {})
        ex["deep_bar"] = True
        ex["deep_bar_shares"] = {"share_R": sR, "share_L": sL}
        return ("extras.deep_bar (the plant's deep_bar switch with its ladder; the fitted shares "
                "for a DeepBarRotor)")


def rotor_loss_shape(ctx: Context, tau: float) -> np.ndarray:
    """:func:`~drive_diagnosis.effects.thermal_shape` of the rotor: the rotor copper loss
    ``Rr |i_r|^2`` of the reconstructed rotor current through the first-order network."""
    from scipy.signal import lfilter
    b = ctx.a["im"].nominal_base
    q = b["Rr"] * np.abs(b["i_r"]) ** 2
    u = q / max(float(np.mean(q)), 1e-12)
    dt = ctx.sig.dt
    if tau is None or not math.isfinite(tau):
        x = np.cumsum(u) * dt
    else:
        k = 1.0 - math.exp(-dt / tau)
        x = lfilter([k], [1.0, -(1.0 - k)], u)
    return x / max(x[-1], 1e-12)


class IMThermal(Effect):
    """Stator and rotor resistance drifting with temperature, each through a first-order
    network driven by its own copper loss (stator ``|i_s|^2``, rotor ``Rr |i_r|^2`` of the
    reconstructed rotor current; tau on a grid, or the accumulated loss)."""

    name = "thermal_resistance"

    def __init__(self, tau: float):
        self.tau = tau
        self.key = f"thermal_resistance[tau={tau:.3g}s]"
        self.params = ("dRs_end", "dRr_end")
        self.signature = ("resistive voltage residual and rotor-flux error growing over the run "
                          "with the accumulated losses (winding heating)")

    def applicable(self, ctx):
        return ctx.sig.has_voltage

    def regressors(self, ctx):
        x = thermal_shape(ctx, self.tau)
        xr = rotor_loss_shape(ctx, self.tau)
        im = ctx.a["im"]
        e = 0.05 * ctx.P.Rr
        cols = [_stator_R(ctx, _mid(x)), _neg(im.jacobian(IMVariation(dRr=e * xr), e))]
        return _stack(cols, ctx)

    def variation(self, th, ctx) -> IMVariation:
        return IMVariation(dRs=float(th[0]) * _mid(thermal_shape(ctx, self.tau)),
                           dRr=float(th[1]) * rotor_loss_shape(ctx, self.tau))

    def _rises(self, th, ctx):
        im = ctx.a["im"]
        return float(th[0]) / (im.alpha_s * ctx.P.Rs), float(th[1]) / (im.alpha_r * ctx.P.Rr)

    def significant(self, th, sd, ctx):
        dTs, dTr = self._rises(th, ctx)
        ok = max(dTs, dTr) > 8.0 and min(dTs, dTr) > -8.0
        return ok, (f"Rs {100 * th[0] / ctx.P.Rs:+.1f} %, Rr {100 * th[1] / ctx.P.Rr:+.1f} % by the end: "
                    f"stator {dTs:+.0f} K, rotor {dTr:+.0f} K")

    def parameters(self, th, sd, ctx):
        dTs, dTr = self._rises(th, ctx)
        return {"dRs_end_ohm": float(th[0]), "dRs_end_sd": float(sd[0]), "dRr_end_ohm": float(th[1]),
                "dRr_end_sd": float(sd[1]), "temperature_rise_K": dTs, "rotor_temperature_rise_K": dTr,
                "tau_s": self.tau}


def candidates_im(ctx: Context) -> list[Effect]:
    """Every applicable IM candidate: the library's mechanical, dead-time and offset effects
    plus the deep bar and the thermal drift."""
    T = max(ctx.sig.t[-1], 1e-3)
    out: list[Effect] = [DeepBar("R"), DeepBar("RL"), Inertia(), Viscous(), Coulomb(), Coulomb(5.0),
                         Coulomb(15.0), DeadTime(), SensorOffset()]
    out += [IMThermal(tau) for tau in (0.3 * T, 3 * T, float("inf"))]
    return [e for e in out if e.applicable(ctx) and e.regressors(ctx)]


def relinearise(sel, fit, ctx: Context, passes: int = 1):
    """Gauss-Newton pass(es) for the IM's rotor-side effects: the sensitivities are taken
    again about the fitted model (nominal + refinement + deep bar + thermal drift at their
    fitted values) and the same designs refitted on all samples, the IM effects' parameters
    as increments, the library's linear ones as they are. Returns the corrected
    ``(theta, sd)`` per design of ``fit``; the context is restored to the nominal model.

    Why: the regressors are secants about the nominal model; with two rotor-side effects (a
    deep bar and a rotor heating) each changes the other's sensitivity, and the second one's
    size came out up to 25 % off.
    """
    from .fit import design
    im = ctx.a["im"]
    nonlin = [hasattr(d.effect, "variation") for d in fit.designs]
    if not any(nonlin) or "Eq" not in ctx.eqs:
        return list(fit.theta), list(fit.sd)
    theta = [np.array(t, float) for t in fit.theta]
    sd = list(fit.sd)
    saved = {e: (eq.y, eq.yf) for e, eq in ctx.eqs.items()}
    T_e0 = im.nominal_base["T_e"]
    try:
        for _ in range(passes):
            off = IMVariation()
            for d, th, nl in zip(fit.designs, theta, nonlin):
                if nl:
                    off = off + d.effect.variation(th, ctx)
            im.relinearise_at(off)
            b = im.base
            for e, eq in ctx.eqs.items():
                if e in ("Ed", "Eq"):
                    eq.y = b[e]
                elif e == "M":
                    eq.y = saved["M"][0] + (b["T_e"] - T_e0)
                else:
                    continue
                eq.yf = eq.filt(eq.y, ctx.sig.dt)
            designs = [design(d.effect, ctx) if nl else d for d, nl in zip(fit.designs, nonlin)]
            f2 = sel.fit(designs, mask=np.ones(ctx.sig.n, bool))
            theta = [th + dth if nl else dth for th, dth, nl in zip(theta, f2.theta, nonlin)]
            sd = list(f2.sd)
    finally:
        im.relinearise_at(None)
        for e, (y, yf) in saved.items():
            ctx.eqs[e].y, ctx.eqs[e].yf = y, yf
    return theta, sd
