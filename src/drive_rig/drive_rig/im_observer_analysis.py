"""Findings of the ``im_observers`` experiment (seed 001 §9.2.2, §9.3.2) from its recording.

``im_observers`` (registered into :data:`drive_rig.analysis._ANALYSES`): once the speed has
settled (``t >= t_settled``), the MRAS speed estimate against the measured shaft speed
(mean and RMS error, and the error relative to the slip the loaded machine needs), the
MRAS rotor resistance at the end, and the Gopinath flux estimate's magnitude (mean, ripple).
With the IRFOC's speed loop closed on the MRAS (``speed_source = mras``, seed 001 Fig. 9-15)
the measured speed's error against the reference; with ``adapt_Rr`` the MRAS's Rr at the
start of the adaptation and over the last ``window`` s against the machine file's (the true
value when the plant's rotor is ideal: no thermal or deep-bar model), seed 001 (9.27)-(9.31).
"""

from __future__ import annotations

import numpy as np

from drive_core.machines import load_machine_with_overrides


def _im_observers(scenario, rec, t, w, cfg, out):
    t0 = cfg["t_settled"]
    d = {}
    if rec.has("mras_estimate"):
        m = rec.topic("mras_estimate")
        sel = m.t >= t0
        w_meas = np.interp(m.t[sel], t, w)
        err = m.x[sel] - w_meas
        d.update(mras_mean_error=float(np.mean(err)), mras_rms_error=float(np.sqrt(np.mean(err ** 2))),
                 speed=float(np.mean(w_meas)), mras_Rr_end=float(m.y[-1]))
        out["lines"].append(f"MRAS speed (no sensor): mean error {d['mras_mean_error']:+.3f} rad/s, rms "
                            f"{d['mras_rms_error']:.3f} rad/s at {d['speed']:.1f} rad/s; its Rr at the end "
                            f"{d['mras_Rr_end']:.3f} ohm")
        ref = rec.topic("speed_reference")
        w_ref = np.interp(m.t[sel], ref.t, ref.velocity)
        d["speed_mean_error"] = float(np.mean(w_meas - w_ref))
        out["lines"].append(f"measured speed against the reference: mean error {d['speed_mean_error']:+.3f} rad/s "
                            f"(speed loop on the {scenario.parameters.get('speed_source', 'simulated_motor')})")
        if scenario.parameters.get("adapt_Rr"):
            plant = scenario.nodes["plant"].config
            Rr_file = load_machine_with_overrides(plant["machine"], plant.get("machine_overrides", "")).parameters.Rr
            window = float(cfg.get("window", 0.25))
            t_a = float(scenario.parameters.get("adapt_Rr_from", 0.0))
            last = m.t >= m.t[-1] - window
            d.update(Rr_file=Rr_file, Rr_at_adapt_start=float(np.interp(t_a, m.t, m.y)),
                     Rr_end_mean=float(np.mean(m.y[last])),
                     Rr_end_ratio=float(np.mean(m.y[last])) / Rr_file)
            out["lines"].append(f"MRAS Rr adapted from t = {t_a:g} s: {d['Rr_at_adapt_start']:.3f} ohm -> "
                                f"{d['Rr_end_mean']:.3f} ohm over the last {window:g} s ({d['Rr_end_ratio']:.3f} "
                                f"of the machine file's {Rr_file:.4f} ohm)")
    if rec.has("rotor_flux_estimate"):
        f = rec.topic("rotor_flux_estimate")
        sel = f.t >= t0
        d.update(flux_mean=float(np.mean(f.z[sel])), flux_ptp=float(np.ptp(f.z[sel])))
        out["lines"].append(f"Gopinath rotor flux |psi_r|: {d['flux_mean']:.4f} V s mean, "
                            f"{d['flux_ptp']:.4f} V s peak to peak")
    out["metrics"]["im_observers"] = d


def register(analyses: dict) -> None:
    """Add this module's analyses to ``analyses`` (drive_rig.analysis._ANALYSES)."""
    analyses["im_observers"] = _im_observers
