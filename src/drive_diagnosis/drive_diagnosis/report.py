"""Markdown report with PNG figures for a :class:`~drive_diagnosis.diagnose.Diagnosis`.

Figures: (1) overlay of the measured signal and the nominal/updated shooting predictions on a
held-out stretch; (2) residual order spectra against the mechanical (torque) and, for a
PMSM, electrical (voltage) angle, before and after; (3) the torque residual against the
mechanical angle and against speed, before and after. Then the ranked candidate table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .locate import order_spectrum


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _slip_figure(plt, ctx, base_fit, held_fit, out: Path):
    """Induction machine: rms of the q-voltage and torque residuals in bins of the
    reconstructed slip frequency, before and after (a deep-bar rotor rises with it)."""
    f = np.abs(ctx.a["f_slip"])
    eqs = [e for e in ("Eq", "M") if e in ctx.eqs]
    fig, axes = plt.subplots(1, len(eqs), figsize=(5 * len(eqs), 3.4), squeeze=False)
    for ax, e in zip(axes[0], eqs):
        m = ctx.eqs[e].mask
        if m.sum() < 100:
            continue
        edges = np.unique(np.quantile(f[m], np.linspace(0, 1, 11)))
        c = 0.5 * (edges[1:] + edges[:-1])
        for r, lab in ((base_fit.resid[e], "before (refined nominal)"), (held_fit.resid[e], "after")):
            idx = np.clip(np.digitize(f[m], edges) - 1, 0, len(c) - 1)
            rr = [np.sqrt(np.mean(r[m][idx == b] ** 2)) if (idx == b).any() else np.nan for b in range(len(c))]
            ax.plot(c, rr, "o-", ms=3, label=lab)
        ax.set_xlabel("|slip frequency| [Hz] (reconstructed)")
        ax.set_ylabel(f"{e} residual rms [{ctx.eqs[e].unit}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Residual against the slip frequency (deep-bar signature)")
    fig.tight_layout()
    p = out / "diagnosis_slip.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    return p


def write_report(diag, out: Path) -> Path:
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    ctx = diag.context
    sig = ctx.sig
    eb, ea = diag.extra["errs_before"], diag.extra["errs_after"]
    base_fit, held_fit = diag.extra["base_fit"], diag.extra["held_fit"]
    figs = []
    # (1) overlay of predictions on held-out windows
    names = [s for s in ("ia", "iq", "id", "theta_m") if s in eb]
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.4 * len(names)), squeeze=False)
        for ax, s in zip(axes[:, 0], names):
            e0, e1 = eb[s], ea.get(s)
            ok = np.nonzero(np.isfinite(e0))[0]
            if not len(ok):
                continue
            k0 = ok[0]
            span = slice(k0, min(k0 + (400 if s == "theta_m" else 200), sig.n))
            t = sig.t[span]
            if s == "theta_m":
                ax.plot(t, 1e3 * e0[span], label="nominal model")
                if e1 is not None:
                    ax.plot(t, 1e3 * e1[span], label="updated model")
                ax.set_ylabel("angle prediction\nerror [mrad]")
            else:
                from .shooting import signal_of
                x = signal_of(ctx, s)
                ax.plot(t, x[span], "k", lw=1, label=f"measured {s}")
                ax.plot(t, (x - e0)[span], label="nominal (shooting)")
                if e1 is not None:
                    ax.plot(t, (x - e1)[span], "--", label="updated (shooting)")
                ax.set_ylabel(f"{s} [A]")
            ax.legend(fontsize=7, loc="best")
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("t [s] (held-out block)")
        fig.suptitle("Measured vs re-simulated (multiple shooting) on held-out data")
        fig.tight_layout()
        p = out / "diagnosis_overlay.png"
        fig.savefig(p, dpi=80)
        plt.close(fig)
        figs.append(("Overlay", p))
    # (2) order spectra before/after
    eqs = [e for e in ("M", "Eq", "E") if e in ctx.eqs]
    fig, axes = plt.subplots(len(eqs), 1, figsize=(9, 2.6 * len(eqs)), squeeze=False)
    for ax, e in zip(axes[:, 0], eqs):
        eq = ctx.eqs[e]
        th = ctx.a["theta"] if (e == "M" or sig.machine == "dc") else ctx.a["the"]
        kmax = 60 if e == "M" else 30
        o, a0 = order_spectrum(base_fit.resid[e], th, ctx.a["w_s"], eq.mask, kmax)
        _, a1 = order_spectrum(held_fit.resid[e], th, ctx.a["w_s"], eq.mask, kmax)
        ax.bar(o - 0.2, a0, 0.4, label="before (refined nominal)")
        ax.bar(o + 0.2, a1, 0.4, label="after (with fitted effects)")
        ax.set_ylabel(f"{e} residual [{eq.unit}]")
        ax.set_xlabel(f"order of the {'mechanical' if th is ctx.a['theta'] else 'electrical'} angle")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Residual order spectra, before and after")
    fig.tight_layout()
    p = out / "diagnosis_spectra.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    figs.append(("Residual spectra", p))
    # (3) torque residual vs angle and speed
    eq = ctx.eqs["M"]
    m = eq.mask
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    ang = np.mod(ctx.a["theta"], 2 * np.pi)
    w = ctx.a["w_s"]
    for r, lab in ((base_fit.resid["M"], "before"), (held_fit.resid["M"], "after")):
        bins = np.linspace(0, 2 * np.pi, 361)
        idx = np.digitize(ang[m], bins) - 1
        mean = np.array([r[m][idx == b].mean() if (idx == b).any() else np.nan for b in range(360)])
        a1.plot(np.degrees(bins[:-1]), mean, lw=0.8, label=lab)
        wb = np.linspace(w[m].min(), w[m].max(), 41)
        iw = np.digitize(w[m], wb) - 1
        mw = np.array([r[m][iw == b].mean() if (iw == b).any() else np.nan for b in range(40)])
        a2.plot(0.5 * (wb[1:] + wb[:-1]), mw, "o-", ms=3, label=lab)
    a1.set_xlabel("mechanical angle [deg]")
    a1.set_ylabel("torque residual [N m]")
    a2.set_xlabel("speed [rad/s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("Torque residual against angle and speed")
    fig.tight_layout()
    p = out / "diagnosis_angle_speed.png"
    fig.savefig(p, dpi=80)
    plt.close(fig)
    figs.append(("Residual vs angle and speed", p))

    if sig.machine == "induction":
        p = _slip_figure(plt, ctx, base_fit, held_fit, out)
        if p is not None:
            figs.append(("Residual vs slip frequency", p))

    lines = [f"# Diagnosis of `{Path(sig.source).name}`", "",
             f"- machine: {diag.machine}; comparison path: {diag.path}",
             f"- wall time: {diag.wall_time:.1f} s", ""]
    if diag.effects:
        lines += ["## Missing effects", "", "| effect | parameters | held-out rms ratio | evidence |", "|---|---|---|---|"]
        for e in diag.effects:
            ps = ", ".join(f"{k} = {v:.4g}" for k, v in e["parameters"].items()
                           if isinstance(v, (int, float)) and not k.endswith("_sd"))
            lines.append(f"| {e['name']} | {ps} | {e['improvement']:.2f} | {e['evidence']} |")
    else:
        lines += ["## Nothing missing", "", "No candidate effect beyond the tuning tolerance improves the "
                  "held-out fit by more than its parameter penalty."]
    lines += ["", "## Where the residual lives (refined nominal model)", ""]
    lines += [f"- {f['text']}" for f in diag.findings]
    lines += ["", "## Fit on held-out data (multiple shooting)", "",
              "Prediction errors in the fit's band (each equation's state-variable filter, cut-off "
              "`band`); `wideband`: unfiltered, floored by the sensor noise and the encoder count. "
              "`refined`: the nominal model with its refinements only (what the named effects alone improve on).", "",
              "| signal | band [Hz] | rms nominal | rms refined | rms updated | NRMSE nominal | NRMSE updated "
              "| wideband rms nominal | wideband rms updated |",
              "|---|---|---|---|---|---|---|---|---|"]
    nan = float("nan")
    for s, b in diag.fit_before.items():
        a = diag.fit_after.get(s, {})
        r = diag.fit_refined.get(s, {})
        lines.append(f"| {s} | {b.get('band_Hz', nan):.0f} | {b['rms']:.4g} | {r.get('rms', nan):.4g} | "
                     f"{a.get('rms', nan):.4g} | {b['nrmse']:.4g} | {a.get('nrmse', nan):.4g} | "
                     f"{b.get('rms_wideband', nan):.4g} | {a.get('rms_wideband', nan):.4g} |")
    lines += ["", "## Candidates (ranked by held-out log-likelihood gain net of the parameter penalty)", "",
              "| candidate | parameters | gain | net | t | held-out rms ratio | selected |", "|---|---|---|---|---|---|---|"]
    for c in diag.candidates:
        lines.append(f"| {c['candidate']} | {c['parameters']} | {c['loglik_gain']:.1f} | {c['net_of_penalty']:.1f} | "
                     f"{c['t_stat']:.1f} | {c['held_out_rms_ratio']:.3f} | {'yes' if c['selected'] else ''} |")
    if diag.refinements:
        lines += ["", "## Refinements (nominal values re-estimated, within tolerance)", ""]
        for r in diag.refinements:
            ps = ", ".join(f"{k} = {v:.4g}" for k, v in r["parameters"].items()
                           if isinstance(v, (int, float)) and not k.endswith("_sd"))
            lines.append(f"- {r.get('variant', r['name'])}: {ps}")
    rep = getattr(diag, "reproduction", None)
    if isinstance(rep, dict) and rep.get("refused"):
        lines += ["", "## Reproducing the recording", "", rep["refused"]]
    elif rep is not None:
        fig = None if rep.figure is None else Path(rep.figure)
        if fig is not None:
            fig = fig.relative_to(out) if fig.is_relative_to(out) else fig.resolve()
        lines += [""] + rep.markdown(None if fig is None else str(fig))
    lines += ["", "## Figures", ""]
    lines += [f"![{t}]({p.name})" for t, p in figs]
    lines += ["", "## Notes", ""] + [f"- {n}" for n in diag.notes]
    rp = out / "report.md"
    rp.write_text("\n".join(lines) + "\n")
    return rp
