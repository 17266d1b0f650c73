"""Where the residual lives, in numbers and in an engineer's words.

Inputs are the filtered residuals of the refined nominal model (:mod:`drive_diagnosis.fit`)
per equation. The findings:

* **order spectrum against angle** — Fourier amplitude of the residual at integer orders of
  the mechanical angle (torque) or the electrical angle (PMSM voltages), each sample weighted
  by ``|omega| dt`` so that the sum is an integral over angle: ``A_k = 2 |sum r w e^{-j k
  theta}| / sum w``; a peak above 4 x the median order level is reported;
* **speed regions** — rms of the residual in speed quartiles;
* **sign of speed / current** — mean residual for forward and reverse motion (Coulomb-like
  when the two are opposite), for positive and negative current (dead-time-like);
* **acceleration** — the residual's projection on the acceleration (inertia-like);
* **slow drift** — the residual per ampere in 8 time blocks, its trend over the run;
* **time windows** — the block where the residual is largest;
* **slip frequency** (induction machine) — rms of the residual in quartiles of the
  reconstructed ``|f_slip|`` (a deep-bar rotor shows at high slip frequency).
"""

from __future__ import annotations

import numpy as np


def order_spectrum(r: np.ndarray, theta: np.ndarray, omega: np.ndarray, mask: np.ndarray,
                   max_order: int = 100, stride: int = 1):
    """Amplitudes ``A_k`` (k = 1..max_order) of ``r`` against ``theta`` (module docstring).

    ``stride``: use every stride-th sample (for a residual already low-passed well below
    the sampling rate, e.g. the filtered equations, nothing is lost)."""
    m = mask & np.isfinite(r)
    if stride > 1:
        keep = np.zeros(len(r), bool)
        keep[::stride] = True
        m = m & keep
    if m.sum() < 50:
        return np.arange(1, max_order + 1), np.zeros(max_order)
    w = np.abs(omega[m])
    if w.sum() <= 0:
        return np.arange(1, max_order + 1), np.zeros(max_order)
    rr, th = r[m] - np.average(r[m], weights=w), theta[m]
    orders = np.arange(1, max_order + 1)
    amp = np.empty(max_order)
    for j, k in enumerate(orders):
        z = np.sum(rr * w * np.exp(-1j * k * th))
        amp[j] = 2.0 * abs(z) / w.sum()
    return orders, amp


def _slip_finding(ctx, e: str, r: np.ndarray, m: np.ndarray, what: str, unit: str, rms: float) -> list:
    """Induction machine: the residual against the (reconstructed) slip frequency, in quartiles
    of ``|f_slip|`` (a deep-bar rotor shows where the slip frequency is high)."""
    f = np.abs(ctx.a["f_slip"])
    sel = m & np.isfinite(r)
    if sel.sum() < 200:
        return []
    qs = np.quantile(f[sel], [0.25, 0.5, 0.75])
    bins = np.digitize(f[sel], qs)
    rr = [float(np.sqrt(np.mean(r[sel][bins == b] ** 2))) if (bins == b).any() else 0.0 for b in range(4)]
    edges = [0.0, *qs, float(f[sel].max())]
    if rr[3] > 1.5 * max(rr[0], 1e-300) and rr[3] > 0.5 * rms:
        return [{"equation": e, "kind": "slip", "value": rr[3],
                 "text": f"{what} grows with the slip frequency: {_fmt(rr[3], unit)} rms at |f_slip| "
                         f"{edges[3]:.1f}..{edges[4]:.1f} Hz vs {_fmt(rr[0], unit)} below {edges[1]:.1f} Hz"}]
    return []


def _fmt(x: float, unit: str) -> str:
    return f"{x:.3g} {unit}"


def findings(ctx, resid: dict) -> list[dict]:
    """Findings of the residuals ``resid`` (eq name -> filtered residual)."""
    out = []
    a = ctx.a
    sig = ctx.sig
    t = sig.t
    names = {"E": "armature-voltage", "Ed": "d-voltage", "Eq": "q-voltage", "M": "torque", "Z": "zero-sequence current"}
    for e, r in resid.items():
        eq = ctx.eqs[e]
        m = eq.mask
        if m.sum() < 100:
            continue
        unit = eq.unit
        what = f"the {names.get(e, e)} residual"
        rms = float(np.sqrt(np.mean(r[m] ** 2)))
        out.append({"equation": e, "kind": "level", "value": rms,
                    "text": f"{what} is {_fmt(rms, unit)} rms over the usable samples"})
        if e == "Z":
            mu = float(np.mean(r[m]))
            I = ctx.spec.rated.I or ctx.spec.rated.I_peak or 1.0
            if abs(mu) < 0.001 * I:
                continue
            out.append({"equation": e, "kind": "offset", "value": mu,
                        "text": f"the three current sensors sum to a constant {mu * 1e3:+.1f} mA "
                                f"(zero sequence): a common sensor offset"})
            continue
        w = a["w_s"]
        stride = max(1, int(1.0 / (5.0 * eq.f_cut * sig.dt)))
        # order spectrum
        if e == "M":
            orders, amp = order_spectrum(r, a["theta"], w, m, 100, stride)
            angle = "mechanical"
        else:
            the = a.get("the", a["theta"])
            orders, amp = order_spectrum(r, the, w, m, 30, stride) if sig.machine == "pmsm" else (np.array([]), np.array([]))
            angle = "electrical"
        if len(amp):
            med = float(np.median(amp)) + 1e-300
            top = np.argsort(amp)[::-1][:3]
            for j in top:
                if amp[j] > 4 * med and amp[j] > 0.05 * rms:
                    k = int(orders[j])
                    sel = m & (np.abs(w) > 0)
                    # where is it strongest in speed
                    q = np.quantile(np.abs(w[sel]), [0.5]) if sel.any() else [0]
                    lo = sel & (np.abs(w) <= q[0])
                    hi = sel & (np.abs(w) > q[0])
                    _, al = order_spectrum(r, a["theta"] if e == "M" else a.get("the", a["theta"]), w, lo, k, stride)
                    _, ah = order_spectrum(r, a["theta"] if e == "M" else a.get("the", a["theta"]), w, hi, k, stride)
                    where = (f"strongest below {q[0]:.0f} rad/s" if al[-1] > 1.3 * ah[-1]
                             else f"strongest above {q[0]:.0f} rad/s" if ah[-1] > 1.3 * al[-1]
                             else "at all speeds")
                    out.append({"equation": e, "kind": "order", "order": k, "angle": angle,
                                "value": float(amp[j]),
                                "text": f"{what} is periodic in {angle} angle at order {k}, "
                                        f"{_fmt(float(amp[j]), unit)} peak ({amp[j] / med:.0f} x the "
                                        f"median order), {where}"})
        # speed quartiles
        sel = m
        if sel.sum() > 200:
            aw = np.abs(w[sel])
            qs = np.quantile(aw, [0.25, 0.5, 0.75])
            bins = np.digitize(aw, qs)
            rr = [float(np.sqrt(np.mean(r[sel][bins == b] ** 2))) if (bins == b).any() else 0.0 for b in range(4)]
            edges = [0.0, *qs, aw.max()]
            bmax = int(np.argmax(rr))
            if max(rr) > 1.5 * max(min(rr), 1e-300):
                out.append({"equation": e, "kind": "speed_region", "value": max(rr),
                            "text": f"{what} is largest at |omega_m| {edges[bmax]:.0f}..{edges[bmax + 1]:.0f} "
                                    f"rad/s ({_fmt(max(rr), unit)} rms vs {_fmt(min(rr), unit)} in the quietest quarter)"})
        # sign of speed
        fw, rv = m & (w > 0), m & (w < 0)
        if fw.sum() > 100 and rv.sum() > 100:
            mf, mr = float(np.mean(r[fw])), float(np.mean(r[rv]))
            if np.sign(mf) != np.sign(mr) and min(abs(mf), abs(mr)) > 0.35 * rms:
                out.append({"equation": e, "kind": "speed_sign", "value": 0.5 * (mf - mr),
                            "text": f"{what} follows the sign of speed: {_fmt(mf, unit)} forward, "
                                    f"{_fmt(mr, unit)} in reverse (a step at each of the "
                                    f"{int(np.sum(np.diff(np.sign(w[m])) != 0))} zero crossings)"})
        # sign of current (electrical)
        if e != "M":
            i = a["i"] if sig.machine == "dc" else a["i_q"]
            ip, ineg = m & (i > 0), m & (i < 0)
            if ip.sum() > 100 and ineg.sum() > 100:
                mp, mn = float(np.mean(r[ip])), float(np.mean(r[ineg]))
                if np.sign(mp) != np.sign(mn) and min(abs(mp), abs(mn)) > 0.35 * rms:
                    out.append({"equation": e, "kind": "current_sign", "value": 0.5 * (mp - mn),
                                "text": f"{what} follows the sign of the current: {_fmt(mp, unit)} at "
                                        f"positive, {_fmt(mn, unit)} at negative current"})
        # acceleration (torque)
        if e == "M":
            acc = eq.filt(a["acc"], sig.dt)
            den = float(np.sum(acc[m] ** 2))
            if den > 0:
                dJ = float(np.sum(r[m] * acc[m]) / den)
                expl = float(np.sqrt(np.mean((dJ * acc[m]) ** 2)))
                if expl > 0.3 * rms:
                    out.append({"equation": e, "kind": "acceleration", "value": dJ,
                                "text": f"{what} follows the acceleration: as if the inertia were "
                                        f"{100 * dJ / ctx.P.J:+.0f} % off ({_fmt(expl, unit)} rms explained)"})
        # drift per ampere over time blocks
        if e != "M":
            i = a["i_m"] if sig.machine == "dc" else (a["iq_m"] if e == "Eq" else a["id_m"])
        else:
            i = None
        blocks = np.arange(sig.n) * 8 // sig.n
        I_r = ctx.spec.rated.I or ctx.spec.rated.I_peak or 1.0
        if i is not None and float(np.sqrt(np.mean(i[m] ** 2))) > 0.05 * I_r:
            ks = []
            for b in range(8):
                s = m & (blocks == b)
                den = float(np.sum(i[s] ** 2))
                ks.append(float(np.sum(r[s] * i[s]) / den) if den > 0 else np.nan)
            ks = np.array(ks)
            if np.isfinite(ks).sum() >= 4:
                tb = (np.arange(8) + 0.5) / 8 * t[-1]
                ok = np.isfinite(ks)
                slope = np.polyfit(tb[ok], ks[ok], 1)[0]
                change = slope * t[-1]
                scatter = np.std(ks[ok] - np.polyval(np.polyfit(tb[ok], ks[ok], 1), tb[ok]))
                explained = abs(change) * float(np.sqrt(np.mean(i[m] ** 2))) / 2
                R = getattr(ctx.P, "R", None) or ctx.P.Rs
                if abs(change) > 0.02 * R and abs(change) > 3 * scatter and explained > 0.3 * rms:
                    out.append({"equation": e, "kind": "drift", "value": float(change),
                                "text": f"{what} per ampere drifts by {change:+.3g} ohm over the run "
                                        f"({100 * change / R:+.1f} % of {'Rs' if sig.machine == 'induction' else 'R'}): "
                                        f"a resistance changing with temperature"})
        if sig.machine == "induction" and e != "Z":
            out += _slip_finding(ctx, e, r, m, what, unit, rms)
        # time windows
        rb = [float(np.sqrt(np.mean(r[m & (blocks == b)] ** 2))) if (m & (blocks == b)).any() else 0.0
              for b in range(8)]
        b = int(np.argmax(rb))
        rest = [x for j, x in enumerate(rb) if j != b and x > 0]
        if rest and rb[b] > 2 * np.median(rest):
            out.append({"equation": e, "kind": "window", "value": rb[b],
                        "text": f"{what} is concentrated in t = {b * t[-1] / 8:.2f}..{(b + 1) * t[-1] / 8:.2f} s "
                                f"({_fmt(rb[b], unit)} rms vs {_fmt(float(np.median(rest)), unit)} elsewhere)"})
    return out
