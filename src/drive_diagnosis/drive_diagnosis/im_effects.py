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
                       to the rotor temperature (Rr_T and the ladder)
current_sensor_gain    sensitivity to the current the model takes,      c = 1 - 1/g -> gain g
                       i = (1 - c) i_meas: Ed/Eq ``-(Rs i + dpsi_s/dt)``
                       (= the refinement's uniform impedance scale),
                       M ``+2 T_e`` (the torque is quadratic in i)
=====================  ===============================================  ===============================
"""

from __future__ import annotations

import numpy as np

from .effects import (Coulomb, DeadTime, Effect, Inertia, SensorGain, SensorOffset, Viscous, loss_response,
                      thermal_shape)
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


#: the smallest bar share written to a model file (the plant requires shares > 0; a share of
#: 1e-9 is none)
MIN_SHARE = 1e-9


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
        """``extras.deep_bar`` with the fitted shares, within the plant's ``(0, 1]``
        (:class:`drive_core.im_params.DeepBarRotorParams`): a share fitted above 1 (more than
        the whole DC rotor resistance in the bars) is written as 1, one not fitted or at or
        below 0 (the ``R`` variant leaves ``share_L`` at the nominal 0) as :data:`MIN_SHARE`,
        and the returned text says so."""
        sR, sL = self._shares(th, ctx)
        shares, clipped = {}, []
        for k, v in (("share_R", sR), ("share_L", sL)):
            c = min(max(v, MIN_SHARE), 1.0)
            shares[k] = c
            if c != v and not (k == "share_L" and len(th) == 1 and v == 0.0):
                clipped.append(f"{k} {v:.4g} written as {c:g}")
        ex = upd.setdefault("extras", {})
        ex["deep_bar"] = True
        ex["deep_bar_shares"] = shares
        return ("extras.deep_bar (the plant's deep_bar switch with its ladder; the fitted shares "
                "for a DeepBarRotor" + (f"; {', '.join(clipped)}: a share lies in (0, 1]" if clipped else "")
                + ")")


def rotor_loss_shape(ctx: Context, tau: float) -> np.ndarray:
    """:func:`~drive_diagnosis.effects.thermal_shape` of the rotor: the rotor copper loss
    ``Rr |i_r|^2`` of the reconstructed rotor current through the first-order network."""
    b = ctx.a["im"].nominal_base
    q = b["Rr"] * np.abs(b["i_r"]) ** 2
    x = loss_response(q / max(float(np.mean(q)), 1e-12), ctx.sig.dt, tau)
    return x / max(x[-1], 1e-12)


class IMThermal(Effect):
    """Stator and rotor resistance drifting with temperature, each through a first-order
    network driven by its own copper loss (stator ``|i_s|^2``, rotor ``Rr |i_r|^2`` of the
    reconstructed rotor current; tau on a grid, or the accumulated loss).

    The rotor's drift is a rotor *temperature* (:class:`~drive_diagnosis.im_equations.IMVariation`
    ``dT_r = dRr_end x_r(t) / (alpha_r Rr)``), not an added resistance: with a deep bar the
    resistivity ``k_T`` scales the bar ladder as in the plant (seed 000 §III.B,
    ``Rr = Rr_T [(1 - share_R) + share_R R_lad(f, k_T) / (k_T R_lad(0))]``, the skin effect at
    ``f / k_T``), so the hot bar adds about ``1/k_T`` of the cold bar's rise. About the nominal
    model (no deep bar) the two are the same; the Gauss-Newton pass about a fitted deep bar
    (:func:`relinearise`) is where it matters: with an added ``dRr`` the bench's deep bar
    beside a 62 K rotor heating came out share_R 0.489 for 0.569, with the temperature 0.567.

    Shapes: on the bench's recordings the plant's own two-node network (``C_r = 0.4 C_s``,
    coupled through ``G_sr``) gives no better sizes than the first-order shapes: with the true
    temperature trajectories as the regressors' shapes the stator rise moved by < 1 % and the
    rotor's by 2-3 % (and the held-out score was no better than ``tau = 3 T``'s), so there is
    no second pass with the network (unlike the DC winding,
    :meth:`drive_diagnosis.effects.ThermalResistance.reshaped`).
    """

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
        k = 1.0 / (im.alpha_r * ctx.P.Rr)       # rotor temperature per ohm of Rr [K/ohm]
        cols = [_stator_R(ctx, _mid(x)), _neg(im.jacobian(IMVariation(dT_r=k * e * xr), e))]
        return _stack(cols, ctx)

    def variation(self, th, ctx) -> IMVariation:
        im = ctx.a["im"]
        return IMVariation(dRs=float(th[0]) * _mid(thermal_shape(ctx, self.tau)),
                           dT_r=float(th[1]) / (im.alpha_r * ctx.P.Rr) * rotor_loss_shape(ctx, self.tau))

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


class IMSensorGain(SensorGain):
    """Current-sensor gain on the induction machine: ``i_meas = g i`` on all three sensors.

    The regressor is the residuals' sensitivity to the current the model takes,
    ``i = (1 - c) i_meas`` (``c = 1 - 1/g``, the DC/PMSM parameter), through the same flux
    observer (a secant at ``c = 0.02``). Physics (:mod:`drive_diagnosis.im_equations`,
    "Current the model takes"): ``psi_r``, ``psi_s`` are linear in the current, so in the
    stator equation a gain is every impedance scaled by ``1/g`` -- exactly the direction of
    the refinement's uniform change of ``Rs``, ``Lls = Llr``, ``Lm``, ``Rr``; the torque
    ``T_e = 3/2 p (Lm/Lr) psi_r x i_s`` is of degree 2 in the current but 1 in the
    impedances, so a uniform impedance scale ``s`` moves ``M`` by ``s T_e`` and the gain by
    ``2 c T_e``. After the refinement has taken the impedances from the voltages, what is
    left in the motion proportional to ``T_e`` is the gain: the IM's counterpart of the
    DC/PMSM ratio of the back-EMF constant seen in the voltage to the torque constant seen in
    the motion. ``T_e`` is not collinear with ``J domega/dt`` because the load torque is
    recorded. Voltages are needed: without them a gain is a torque-constant (``Lm``) error,
    which the mechanical path's refinement takes.

    Sized by :func:`relinearise` (re-weighted Gauss-Newton passes, the inertia refined
    beside it: :meth:`nuisance`). Forced into the model of bench recordings without a gain it
    reads within +-0.1 % (sd 0.13-0.28 %; clean, friction, deep bar, offset), so the tolerance
    is the DC/PMSM one (``GAIN_TOLERANCE``); beside a dead time of 1.5-3 us it reads +0.5 to
    +4 %, which the held-out selection rejects in most recordings (docs/diagnosis.md,
    "Current-sensor gain on the induction machine"). A selectable variant with the inertia
    as its second parameter was tried: its held-out gain then came from the inertia and it
    named a gain in a dead-time recording; the inertia is a sizing nuisance only.
    """

    signature = ("every impedance of the T circuit seen 1/g in the voltages (the refinement's "
                 "uniform scale), the torque seen through the current off by g: i_meas = g i")
    key = "current_sensor_gain"
    params = ("c",)
    EPS = 0.02          # the secant's step in c

    def applicable(self, ctx):
        return ctx.sig.has_voltage and "Ed" in ctx.eqs

    def regressors(self, ctx):
        im = ctx.a["im"]
        # about a relinearised model with its own c_1 (relinearise): the step that makes the
        # model's current (1 - c_1 - EPS) i_meas, so that c stays additive
        c1 = im.offset.c_i if im.offset is not None else 0.0
        step = self.EPS / (1.0 - c1)
        return _stack([_neg(im.jacobian(IMVariation(c_i=step), self.EPS))], ctx)

    def nuisance(self) -> list[Effect]:
        """Refined beside the gain when it is sized (:func:`relinearise`), if not selected:
        the inertia. ``J domega/dt`` is most of ``T_e`` in the accelerations, so an inertia
        error below its tolerance moves the gain: a 1.8 % one took a gain of 1.83 % to 2.77 %
        (bench seed 7, hard sizes, case 0; 1.89 % with the inertia refined)."""
        return [Inertia()]

    def variation(self, th, ctx) -> IMVariation:
        """The model change the fitted ``c`` stands for (Gauss-Newton pass: the torque's
        ``1 - (1 - c)^2`` is not linear in ``c``)."""
        return IMVariation(c_i=float(th[0]))

    def apply(self, th, ctx, upd):
        """``sensors.current_gain`` times ``g``. The refinement fitted beside the gain has
        the impedances of the true current (the model took ``(1 - c) i_meas``), so the
        machine file keeps them; the diagnosis against it divides the measured current by
        its gain."""
        g = 1.0 / (1.0 - float(th[0]))
        upd["sensors"]["current_gain"] = upd["sensors"].get("current_gain", 1.0) * g
        return "sensors.current_gain"


def candidates_im(ctx: Context) -> list[Effect]:
    """Every applicable IM candidate: the library's mechanical, dead-time and offset effects
    plus the deep bar, the thermal drift and the current-sensor gain."""
    T = max(ctx.sig.t[-1], 1e-3)
    out: list[Effect] = [DeepBar("R"), DeepBar("RL"), Inertia(), Viscous(), Coulomb(), Coulomb(5.0),
                         Coulomb(15.0), DeadTime(), SensorOffset(), IMSensorGain()]
    out += [IMThermal(tau) for tau in (0.3 * T, 3 * T, float("inf"))]
    return [e for e in out if e.applicable(ctx) and e.regressors(ctx)]


def _reweight(sel, ctx: Context, resid: dict) -> None:
    """Equation weights ``1/rms`` of the fitted model's residual (all used samples), for the
    Gauss-Newton refit: the selection's weights come from the refined nominal residual, in
    which the effects' own errors set each equation's scale."""
    for e in sel.eq_names:
        m = ctx.eqs[e].mask & sel.stride[e]
        r = resid[e][m]
        if len(r):
            sel.w[e] = 1.0 / max(float(np.sqrt(np.mean(r ** 2))), 1e-12)


def relinearise(sel, fit, ctx: Context, passes: int = 6, rtol: float = 0.05):
    """Gauss-Newton pass(es) for the IM's rotor-side effects: the sensitivities are taken
    again about the fitted model (nominal + refinement + deep bar + thermal drift at their
    fitted values) and the same designs refitted on all samples, the IM effects' parameters
    as increments, the library's linear ones as they are. Returns the corrected
    ``(theta, sd)`` per design of ``fit`` (with the nuisance designs it appended to
    ``fit.designs``); the context is restored to the nominal model.

    Why: the regressors are secants about the nominal model; with two rotor-side effects (a
    deep bar and a rotor heating) each changes the other's sensitivity, and the second one's
    size came out up to 25 % off. A current-sensor gain changes every sensitivity (the model's
    current is ``(1 - c) i_meas``) and its only evidence apart from the refinement is in the
    motion, whose selection weight was set by the gain's own torque error: so each pass
    re-weights the equations by the fitted model's residual (:func:`_reweight`), and passes
    repeat (at most ``passes``) until every increment of an IM effect is below ``rtol`` of
    its standard error. Bench seed 5, case 1 (gain 1.0858): 1.101 after one pass at the
    selection's weights, 1.0858 re-weighted with the inertia refined beside it.
    """
    from .fit import design
    im = ctx.a["im"]
    # an effect's nuisance parameters (IMSensorGain: the inertia) join the refit when not
    # selected: appended to ``fit.designs`` (fitted from zero; the caller applies them as it
    # applies the others, as refinements within their tolerance)
    fit.designs, fit.theta, fit.sd = list(fit.designs), list(fit.theta), list(fit.sd)
    names = {d.effect.name for d in fit.designs}
    for d in list(fit.designs):
        for eff in (d.effect.nuisance() if hasattr(d.effect, "nuisance") else []):
            if eff.name not in names and eff.applicable(ctx):
                dn = design(eff, ctx)
                fit.designs.append(dn)
                fit.theta.append(np.zeros(dn.k))
                fit.sd.append(np.full(dn.k, np.inf))
                names.add(eff.name)
    nonlin = [hasattr(d.effect, "variation") for d in fit.designs]
    if not any(nonlin) or "Eq" not in ctx.eqs:
        return list(fit.theta), list(fit.sd)
    theta = [np.array(t, float) for t in fit.theta]
    sd = list(fit.sd)
    saved = {e: (eq.y, eq.yf) for e, eq in ctx.eqs.items()}
    w_saved = dict(sel.w)
    T_e0 = im.nominal_base["T_e"]
    resid = fit.resid
    try:
        for _ in range(passes):
            _reweight(sel, ctx, resid)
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
            resid = f2.resid
            if all(np.all(np.abs(dth) <= rtol * np.asarray(s_)) for dth, s_, nl
                   in zip(f2.theta, f2.sd, nonlin) if nl):
                break
    finally:
        sel.w.update(w_saved)
        im.relinearise_at(None)
        for e, (y, yf) in saved.items():
            ctx.eqs[e].y, ctx.eqs[e].yf = y, yf
    return theta, sd
