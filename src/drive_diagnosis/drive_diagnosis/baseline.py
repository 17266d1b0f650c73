"""Generic baseline: sparse regression (PySINDy STLSQ) of the residual on a generic library.

The same recordings and the same nominal residual equations as the project's diagnosis
(:mod:`drive_diagnosis.equations`: the voltage and torque residuals of the nominal model,
with the same state-variable filter), but instead of physical effect models a *generic*
library of named terms — polynomials up to degree 2 in the measured current, speed and
acceleration, signs of speed and current, a constant, time-weighted current, and Fourier
terms of the mechanical angle (orders 1-6, 12, 24, 48) and, for a PMSM, speed-weighted
Fourier terms of the electrical angle (orders 6, 12) — regressed with sequentially
thresholded least squares (``pysindy.optimizers.STLSQ``, columns normalised). Surviving
terms are mapped to effect names (``TERM_EFFECT``). The threshold is chosen on separate
development recordings (best exact naming there) and then applied unchanged.

Induction machine (:func:`library_im`): the same residuals of the nominal T circuit
(:mod:`drive_diagnosis.im_equations`, rotor flux from the nominal current model, the
voltage residual in its frame: ``Ed``, ``Eq``); the library is built the same way from what
the recording gives in that frame — the axis current ``i`` and the other axis' ``i_o``,
their derivative, the flux-frame speed ``w``, the reconstructed slip frequency ``f`` [Hz] —
up to degree 2 (cross terms ``w*i``, ``w*i_o``), time-weighted currents (``t*i``,
``t*i_o``: a drift), the slip-weighted currents ``f^2*i``, ``f^2*i_o`` (a rotor
resistance following the slip frequency: skin effect) and ``sign(i)``, the flux-frame
image of the signs of the phase currents (about their median common offset). The nominal
parameters' own directions are in it unnamed, as ``i``, ``di``, ``w`` are on the DC/PMSM
(a resistance, an inductance, a flux constant a few percent off): on the IM a detuned
``Lm`` or ``Rr`` acts through the reconstructed rotor flux (a filter of time constant
``Lr/Rr``), so these columns are the residual's sensitivities to ``Rs``, ``Lls = Llr``,
``Lm``, ``Rr`` (:class:`drive_diagnosis.im_effects.IMRefinement`'s regressors); without
them the detuning leaks into every term. No angle Fourier terms: the cage rotor has no
magnets (no cogging, no flux harmonics among its candidates). The torque library is the
DC/PMSM one without them (``i`` = ``i_q``; the torque constant ``3/2 p (Lm/Lr) |psi_r|``
for the relative size), with the ``Lm``, ``Rr`` directions and ``f^2*i`` (the skin
effect's torque error through the flux). A current-sensor offset is
named from the zero-sequence current (``Z``: a constant), not from a constant in the
flux frame (there it is a rotating error).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

GRID = (0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3)
#: relative size a parameter-like term (current, speed, acceleration) must reach to be named
#: rather than taken for a detuned nominal value; chosen on the development recordings too
REL_GRID = (0.02, 0.05, 0.08, 0.12, 0.2)


def library(ctx, eq: str) -> tuple[np.ndarray, list[str]]:
    a = ctx.a
    sig = ctx.sig
    if sig.machine == "dc":
        i = a["i"]
        di = a["di"]
    else:
        i = a["i_q"]
        di = a["diq"]
    w = a["w_s"]
    acc = a["acc"]
    s = sig.t / max(sig.t[-1], 1e-9)
    cols = {"1": np.ones(sig.n), "i": i, "w": w, "sign(w)": np.sign(w), "sign(i)": np.sign(i),
            "i^2": i * i, "w^2": w * w, "i*w": i * w, "t*i": s * i, "t": s}
    if eq == "M":
        cols["acc"] = acc
        for k in (1, 2, 3, 4, 5, 6, 12, 24, 48):
            cols[f"sin({k} th)"] = np.sin(k * a["theta"])
            cols[f"cos({k} th)"] = np.cos(k * a["theta"])
    else:
        cols["di"] = di
        cols["i^2*di"] = i * i * di
        if sig.machine == "pmsm":
            for k in (6, 12):
                cols[f"w*sin({k} the)"] = a["we_int"] * np.sin(k * a["the_mid"])
                cols[f"w*cos({k} the)"] = a["we_int"] * np.cos(k * a["the_mid"])
    names = list(cols)
    return np.stack([cols[n] for n in names], 1), names


def library_im(ctx, eq: str) -> tuple[np.ndarray, list[str]]:
    """The generic library of an induction-machine residual ``eq`` ("M", "Ed" or "Eq";
    module docstring), columns and names."""
    a = ctx.a
    sig = ctx.sig
    s = sig.t / max(sig.t[-1], 1e-9)
    w = a["w_s"]
    if eq == "M":
        i = a["i_q"]
        cols = {"1": np.ones(sig.n), "i": i, "w": w, "sign(w)": np.sign(w), "sign(i)": np.sign(i),
                "i^2": i * i, "w^2": w * w, "i*w": i * w, "t*i": s * i, "t": s, "acc": a["acc"],
                "f^2*i": a["f_slip"] ** 2 * i}
    else:
        d = eq == "Ed"
        i, i_o = (a["id_m"], a["iq_m"]) if d else (a["iq_m"], a["id_m"])
        di = a["did"] if d else a["diq"]
        we = a["we_int"]
        f = a["f_slip"]
        cols = {"1": np.ones(sig.n), "i": i, "i_o": i_o, "di": di, "w": we, "f": f,
                "w*i": we * i, "w*i_o": we * i_o, "i^2": i * i, "i_o^2": i_o * i_o, "i*i_o": i * i_o,
                "w^2": we * we, "f^2": f * f, "t": s, "t*i": s * i, "t*i_o": s * i_o,
                "f^2*i": f * f * i, "f^2*i_o": f * f * i_o}
        if sig.i_abc is not None:
            from .signals import clarke
            i_c = sig.i_abc - float(np.median(sig.i_abc.sum(axis=1) / 3.0))
            sg = np.sign(i_c)
            al, be = clarke(sg[:, 0], sg[:, 1], sg[:, 2])
            u = (al + 1j * be) * np.exp(-1j * a["the_mid"])
            cols["sign(i)"] = u.real if d else u.imag
    if "im_directions" not in a:
        from .im_effects import IMRefinement
        ref = IMRefinement()
        ref.applicable(ctx)
        a["im_directions"] = (ref.params, ref.regressors(ctx))
    params, R = a["im_directions"]
    for k, name in enumerate(params):
        cols[f"<{name}>"] = R[eq][:, k]
    names = list(cols)
    return np.stack([cols[n] for n in names], 1), names


def term_effect_im(eq: str, term: str) -> str | None:
    """The effect a surviving term of the IM library (``eq``: "M", "E" = Ed or Eq, "Z") is
    taken for (None: a detuned nominal parameter of the T circuit or the mechanics, not named)."""
    if eq == "M":
        return {"sign(w)": "coulomb_friction", "w": "viscous_friction", "acc": "inertia_error",
                "f^2*i": "deep_bar"}.get(term)
    if eq == "Z":
        return "current_sensor_offset" if term == "1" else None
    return {"sign(i)": "dead_time", "t*i": "thermal_resistance", "t*i_o": "thermal_resistance",
            "f^2*i": "deep_bar", "f^2*i_o": "deep_bar"}.get(term)


def term_effect(eq: str, term: str) -> str | None:
    if "th)" in term:
        return "cogging"
    if "the)" in term:
        return "flux_harmonics"
    if eq == "M":
        return {"sign(w)": "coulomb_friction", "w": "viscous_friction", "acc": "inertia_error",
                "i": "back_emf_error", "1": "current_sensor_offset"}.get(term)
    return {"sign(i)": "dead_time", "w": "back_emf_error", "t*i": "thermal_resistance",
            "1": "current_sensor_offset", "i^2*di": "saturation"}.get(term)


def analyse(bag: str, grid=GRID) -> dict:
    """Named effects per threshold for one recording."""
    from .equations import build
    from .signals import load_recording, nominal_model, prepare

    rec = load_recording(bag)
    nom = nominal_model(rec)
    return analyse_context(build(prepare(rec, nom), nom), grid)


def analyse_context(ctx, grid=GRID) -> dict:
    """Named effects per threshold for the residual equations ``ctx``
    (:func:`drive_diagnosis.equations.build`): ``{threshold: {effect: relative size}}``."""
    import pysindy as ps

    out = {str(th): {} for th in grid}
    P = ctx.P
    im = ctx.sig.machine == "induction"
    if im:
        # the torque per i_q of the nominal model's reconstructed flux; no EMF term is named
        kt = 1.5 * P.p * P.Lm / P.Lr * float(np.median(ctx.a["psi_r"]))
        ke = float("nan")
    else:
        kt = P.Kt if ctx.sig.machine == "dc" else 1.5 * P.p * P.psi_pm
        ke = P.Ke if ctx.sig.machine == "dc" else P.p * P.psi_pm
    w_rms = float(np.sqrt(np.mean(ctx.a["w_s"] ** 2))) or 1.0
    B_ref = max(P.B, 0.004 * (ctx.spec.rated.T or 1.0) / w_rms)
    nominal = {("M", "i"): kt, ("M", "w"): B_ref, ("M", "acc"): P.J, ("E", "w"): ke}
    for eq_name, eq in ctx.eqs.items():
        if eq_name == "Z":
            X, names = np.ones((ctx.sig.n, 1)), ["1"]
        elif im:
            X, names = library_im(ctx, eq_name)
        else:
            X, names = library(ctx, "M" if eq_name == "M" else "E")
        Xf = eq.filt(X, ctx.sig.dt)[eq.mask]
        y = eq.yf[eq.mask]
        ys = y / max(float(np.sqrt(np.mean(y ** 2))), 1e-300)
        scale = np.sqrt(np.mean(Xf ** 2, axis=0))
        scale[scale == 0] = 1.0
        Xs = Xf / scale
        for th in grid:
            opt = ps.STLSQ(threshold=th, alpha=1e-6, max_iter=30)
            opt.fit(Xs, ys[:, None])
            coef = np.asarray(opt.coef_).ravel()
            ry = max(float(np.sqrt(np.mean(y ** 2))), 1e-300)
            for c, n, sc in zip(coef, names, scale):
                if c != 0.0:
                    key = ("M" if eq_name == "M" else "E", n)
                    e = term_effect_im("Z" if eq_name == "Z" else key[0], n) if im else term_effect(*key)
                    if e:
                        phys = c * ry / sc
                        rel = abs(phys) / nominal[key] if key in nominal else float("inf")
                        d = out[str(th)]
                        d[e] = max(d.get(e, 0.0), rel)
    return out


def names_at(res: dict, th: str, rel: float) -> list[str]:
    return sorted(e for e, r in res[th].items() if r > rel)


def main(argv=None) -> int:
    import argparse
    import warnings
    warnings.simplefilter("ignore")
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("bags", nargs="+")
    a = p.parse_args(argv)
    res = [analyse(b) for b in a.bags]
    Path(a.out).write_text(json.dumps(res))
    return 0


def run_baseline_subprocess(bags: list, truths: list | None, out: Path, threshold: str | None = None):
    """Run the baseline in a separate process; with ``truths`` choose the threshold (dev set),
    else return ``[{"effects": [...]}]`` per bag at ``threshold``."""
    js = Path(out) / ("baseline_dev.json" if truths is not None else "baseline.json")
    subprocess.run([sys.executable, "-m", "drive_diagnosis.baseline", str(js), *bags], check=True)
    res = json.loads(js.read_text())
    if truths is not None:
        best, best_acc = None, -1
        for th in map(str, GRID):
            for rel in REL_GRID:
                acc = sum(names_at(r, th, rel) == sorted(t) for r, t in zip(res, truths))
                if acc > best_acc:
                    best, best_acc = (th, rel), acc
        return best
    th, rel = threshold
    return [{"effects": [{"name": n} for n in names_at(r, th, rel)]} for r in res]


if __name__ == "__main__":
    sys.exit(main())
